"""Sailboat bulb keel: the dissertation's test case 3 (Section 4.4; docs/theory.md section 10).

What comes from the dissertation
--------------------------------
- The hull below the waterline, a fin and a bulb; the two fairings hull–fin and fin–bulb are
  optimised. Water at Re ≥ 10⁷: here U = 3 m/s, ν = 1.0e-6 m²/s on a 10 m hull, Re = 3·10⁷.
- Leeway α1 = 0° and α2 = 4°. Leeway is a sideslip β in the x–y plane
  (``FlowConditions(angle_plane="beta")``): the freestream stays in the waterline plane z = 0,
  which is a symmetry plane (images, docs/theory.md section 3; waves and heel are ignored). There is
  no y = 0 plane (leeway breaks it), but the shape is left–right symmetric and stays so: the
  nodes at (x, ±y, z) share their control points (same (u, v), mirrored vectors).
- The wake leaves the fin's trailing edge (Kutta condition, wake A) in the body's plane of
  symmetry y = 0 and runs about thirty fin chords downstream; behind the hull and the bulb it
  continues with constant strength (wake B): the strips behind the hull copy the fin-root
  strip, those behind the bulb the fin-tip strip, so only the lower edge of the sheet behind
  the bulb sheds a free vortex (Section 4.4.1).
- About 1780 panels (the dissertation's mesh-convergence choice): 1768 panels as the solver
  sees them, i.e. 1544 cells of which the 224 O-ring cells around the fin root and tip are
  split into two planar triangles each (see "Mesh accuracy at the junctions"). The defaults
  n_span = 14, hull_n_columns = 30 were chosen for that count (and to keep a slider re-solve
  short: docs/bench_latency.json); n_span = 18, hull_n_columns = 36 give 2004 panels
  and G_M of the original within 0.003 of these.
- Two patches, hull–fin and fin–bulb, of 14 × 6 control points each (14 streamwise around the
  fairing, 6 spanwise). The deformation vectors point along the span of the fin, along the
  leading edge near the LE and along the trailing edge near the TE (which keeps the fin's own
  geometry), at full length at the fin–fairing junction and tapered to zero with zero slope
  toward the hull and the bulb (Eq. 4.5). The dissertation bounds k by ±1 m; that is not
  possible on this keel (see "Range of validity"): here |k| ≤ 0.2 m.
- Cost Σ|∇Cp| S (Eq. 3.32, b = 0) with the angle weight w of Eq. 4.6 (the dissertation ran
  w = 0, 0.5, 1); Stratford G_M ≤ 0.39 (convex recovery) with a0 = 100, no Heaviside weight;
  L_lam varying linearly across the span of each fairing, largest at the hull and the bulb,
  smallest at the fin.

The dissertation's geometry is not available: the shape is this project's, a 10 m cruiser-
racer canoe body with a plumb stem, a 1.5 m tapered NACA 0012 fin with a vertical trailing
edge and a 3 m torpedo bulb of 0.5 m diameter (:mod:`static_cases.keel_mesh`).

Conventions of this case
------------------------
- The body is the part z ≤ 0 (the water is below the waterline); its open edges lie exactly
  on z = 0 and its normals point into the water (``check_mesh(mesh, ("z",))`` accepts a body
  on the negative side of its plane; for images either side is valid, docs/theory.md section 3).
- The fin's trailing edge is the Kutta edge. The wake's "upper" side (its normal) is +y
  (starboard): μ_wake = μ_starboard − μ_port. At leeway β > 0 the flow comes from port, the
  starboard side is the suction side, the side force is +y and μ_wake < 0 (the potential
  jump Φ_+y − Φ_−y = −μ_wake > 0). The lines where wake B leaves the hull's keel line and the
  bulb's top carry that jump; :class:`solver.analysis.Evaluator` passes the wake to
  :func:`solver.surface.build_stencil`, so no least-squares fit differences across them
  (without the barrier the panels beside the bulb's line read Cp off by O(100) at 4°).
- Positive control points add material: on the hull–fin patch the vectors point down the
  span (−z), on the fin–bulb patch up the span (+z), so k > 0 grows a fillet in both.
- Patch coordinates (:func:`fairing_patch`): u = (x − x_min)/(x_max − x_min) over the ring
  nodes (streamwise, the same on both sides). The fairing surface proper is the O-ring on
  the hull (bulb) around the fin root (tip): there v = 1 − w, w the ring's radial fraction
  (v = 1 on the junction loop, 0 on the ring's fixed outer border), and the vectors carry
  the Eq. 4.5 taper 16 (v/2)² (1 − v/2)², zero with zero slope on the border, full length
  with zero slope at the junction. The fin rows within ``fairing_fin_extent_m`` of the
  junction move too, but only along the fin's straight lines of constant chord fraction
  (the fin does not change), by the magnitude h(u, 1) of the junction node on their line
  times 1 − σ (σ the spanwise distance from the junction over the extent): they make room
  for the moved junction and nothing else. Giving them their own (u, v) would let control points merely
  redistribute panels on the unchanged fin (discretisation, not shape), and the Eq. 4.5
  taper there would fold them at |h| ≈ 0.65 × extent instead of 1 × extent.
- Range of validity: the fin rows of a patch are squeezed by 1 − h/extent when the junction
  moves toward the fin border (h > 0, a fillet), so they fold at h = extent (0.35 m by
  default); k < 0 sinks the fin–bulb junction into the bulb, of radius 0.25 m. Since
  |h| ≤ max |k| (Bernstein partition of unity), :class:`Params` requires
  bound_m ≤ 0.8 extent and ≤ 0.8 bulb radius, and the default 0.2 m keeps every design in
  the box a valid mesh (no panel turns over or collapses: checked at the box's corners,
  uniform ±bound and random sign patterns). The dissertation's ±1 m would ask for a fillet
  reaching 1 m down a 1.5 m fin.
  The bound does not limit the optimum: at w = 0.5 with ``fairing_fin_extent_m`` = 0.45 m,
  100 iterations ended at F = 5.3531 with |k| ≤ 0.3 m and 5.3533 with 0.2 m, and the
  optimised fairings move no node by more than about 5 cm (the few control points that
  reach the bound act where the taper is small).
- Cost region: the patch panels (every panel with a node that can move). The rest of the
  body changes little with k, and the model has a singular point that would swamp a
  whole-body F: the free vortex at the outer edge of the wake starts at the bulb's tail
  point, where at leeway the smallest panels reach Cp ≈ −30 (β = 4°, default mesh; finer
  panels go further; at β = 0 the sheet has no strength). Neither region reaches the tail.
- Stratford region: the hull and bulb panels of the patches (the fairings proper), where the
  shape changes; Cp,min and x_m are measured on each panel's own streamline (the solver's
  default, docs/theory.md section 8): the hull and bulb panels ahead of the fin's leading edge,
  whose streamlines run into its attachment, carry no recovery, and the rest are measured from
  their own minimum (original G_M 0.388 at 0°, 0.459 at 4°; with one minimum for the region,
  ``recovery="region"``, 0.366 / 0.494). The fin panels of the patches are
  left out: they keep the fin's section, whose recovery toward the sharp trailing edge gives
  G ≈ 0.27–0.32 at 0° and 0.35–0.43 at 4° on every fin row (also far from both junctions,
  with the region's Cp,min, x_m and L_lam = ``laminar_fin_m``), which no fairing shape can
  lower; with them in the region SLSQP chased that unreachable bound and diverged. The
  bulb's tail, where the free vortex starts, is in neither region. The largest G of the
  original shape then lie in the junction corners beside the trailing edge: G_M = 0.37 at 0°
  and 0.49 at 4° on the bulb (the hull's corner: max G 0.30 and 0.40), a genuine junction
  effect that the optimiser removes.
- Mesh accuracy at the junctions: the colleague's open problem of a Cp scatter of ±0.3–0.6
  on the bulb's O-ring beside the fin-tip LE and TE (G_M(k = 0) ≈ 1.2–1.3) came from warped
  ring quads with the flat-panel self term (:mod:`static_cases.keel_mesh` explains it); the
  ring cells are now triangles, and the solver's closure diagonal would remove it as well.
  G at the junction corners beside the trailing edge depends on the mesh (a corner
  stagnation point): G_M(k = 0) = 0.37 / 0.49 here, 0.45 / 0.56 on the mesh with 2× the
  panels and 0.74 / 0.88 with 4× (first-order fit, one recovery for the region, the earlier
  fixed L_lam; docs/mesh_convergence.md).
- Mesh convergence: the region therefore leaves out the hull and bulb panels within 3 % of
  the local fin chord of the fin's trailing edge or of either junction line, and tapers G to
  full weight at 15 % (:mod:`static_cases.singular_edges`; the chord of the fin at the
  panel's depth, clipped to the root and tip chords). Measured with one recovery for the
  region and the fixed L_lam: G_M(k = 0) = 0.137 / 0.226 (0° / 4°) on the default mesh and
  0.127 / 0.223 on the 4× one (−7 % / −1.5 %, cubic fit). With the defaults (recovery per
  streamline, L_lam traced per angle, cubic fit) G_M(k = 0) = 0.181 / 0.259 (linear fit
  0.155 / 0.282; without the panel weights, the region still trimmed at 3 %, 0.346 / 0.422),
  0.213 / 0.275 on the 2× mesh and 0.197 / 0.256 on the 4× one (4°: −1.2 %; 0°: +8.7 %):
  the original meets G_crit = 0.39 at both angles; the junction-corner G that the previous
  bullet describes (and that the optimiser removed) is what grew with the mesh. That G is
  still reported, unweighted, beside G_M (``Evaluation.G_edges``): 0.35 / 0.42 on the
  original (cubic fit), above G_crit at 4°. ``stratford_edges="full"`` with the first-order
  fit is the dissertation's set-up (G_M 0.430 / 0.441 with the defaults' L_lam and recovery).
- L_lam: linear in the ring's radial fraction across each fairing, from the fin's length at
  the junction to the hull's (bulb's) at the fairing's outer border: maxima at the hull and
  bulb, minima at the fin (Section 4.4.1), for one fairing or both. By default
  (``laminar="traced"``, :func:`laminar_blend`) the three lengths are streamline integrals
  ∫ (V/Vmax)⁵ ds (port and starboard averaged, each from the attachment to the pressure
  minimum upstream of its seed, with that minimum's Vmax), recomputed with the other Stratford
  parameters and so for each leeway angle; on the original shape fin / hull / bulb 0.12 /
  2.91 / 0.65 m at 0° and 0.19 / 2.95 / 0.52 m at 4° (first-order fit, before the taper:
  G_M = 0.430 / 0.441). ``laminar="fixed"`` keeps one law (``LaminarLength("panels")``,
  :func:`laminar_lengths`) for both angles with the round lengths ``laminar_fin_m``,
  ``laminar_hull_m``, ``laminar_bulb_m`` (before the taper G_M = 0.388 / 0.459).
  The dissertation optimised the fairings one after the other
  (``fairings="hull_fin"``, then ``"fin_bulb"``); the default optimises both at once (each panel's
  recovery measured on its own streamline; with ``recovery="region"`` one Cp,min and x_m served
  the two, the fin–bulb fairing's deeper suction peak). The cost region is the patch panels of
  both fairings (see "Cost region" above).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np

from solver.deformation import Deformation, Patch, taper_two_sided
from solver.mesh import PanelMesh
from solver.problem import (
    CostSettings,
    DesignProblem,
    FlowConditions,
    LaminarLength,
    StratfordSettings,
)
from solver.wake import Wake

from .case import Case, CutLine, DisplayHints
from .keel_mesh import KeelGeometry, KeelMesh, KeelResolution, build_keel_mesh
from .params import NON_NEGATIVE, POSITIVE, Range, check_params
from .singular_edges import stratford_region_near_edges

NAME = "bulb_keel"
SYMMETRY = ("z",)
HULL_FIN = "hull_fin"
FIN_BULB = "fin_bulb"
#: The patches in the design vector (``Params.fairings``): both fairings, or one of them.
FairingChoice = Literal["both", "hull_fin", "fin_bulb"]
#: |k| ≤ bound_m ≤ this × fairing_fin_extent_m: the fin rows of a patch keep at least 20 % of
#: their spacing when the junction moves toward the patch's fin border (they fold at 1).
MAX_FIN_COMPRESSION = 0.8
#: |k| ≤ bound_m ≤ this × the bulb radius: how deep the fin–bulb junction may sink into the bulb.
MAX_BULB_INDENT = 0.8


# --- parameters ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Params:
    """Parameters of the bulb-keel case (JSON-friendly; units in the names).

    Hull (canoe body below the waterline; fractions of the hull length unless said)
        hull_length_m, hull_beam_m (at the waterline), hull_draft_m (canoe body)
        hull_max_beam_x_frac, hull_max_draft_x_frac : stations of the widest and deepest
            sections
        hull_stem_depth_frac : depth of the plumb stem / hull_draft_m
        hull_transom_beam_frac : half-beam where the stern meets the waterline / the largest
    Fin (vertical, vertical trailing edge, NACA 00xx)
        fin_root_chord_m (at z = −hull_draft_m), fin_tip_chord_m (at the top of the bulb)
        fin_span_m : from the canoe-body draft to the top of the bulb
        fin_thickness_frac : thickness / chord; fin_root_le_x_m : root LE from the bow
    Bulb (body of revolution, elliptic nose and tail)
        bulb_length_m, bulb_diameter_m
        bulb_lead_m : how far its nose is ahead of the fin-tip LE
        bulb_max_diameter_x_frac : widest station / bulb length from the nose
    Mesh (:class:`static_cases.keel_mesh.KeelResolution`)
        n_chord (per fin side), n_span, hull_n_columns, hull_rows_per_side,
        hull_fairing_rows, hull_ring_layers, hull_fairing_width_m, hull_fairing_margin_m,
        bulb_n_columns, bulb_n_around, bulb_fairing_rows, bulb_ring_layers,
        bulb_fairing_margin_m, bulb_fairing_half_angle_deg
        wake_length_chords : wake length in mean fin chords (about 30)
    Flow
        speed_m_s, nu_m2_s (water), leeway_deg : the two design leeway angles (α1, α2)
    Design (docs/theory.md sections 6–9)
        fairings : "both", "hull_fin" or "fin_bulb" (the patches in the design vector)
        n_control_u, n_control_v : control points per patch (14 streamwise × 6 spanwise)
        bound_m : |k| ≤ bound_m (1 m in the dissertation; 0.2 m here, see the module
            docstring: at most 0.8 fairing_fin_extent_m and 0.8 bulb radius)
        fairing_fin_extent_m : how far each patch reaches along the fin from its junction
        slider_range_m : the workbench sliders span ±this (at most bound_m)
        bias_per_m, angle_weight : b of Eq. 3.34 and w of Eq. 4.6
        g_crit, a0 : Stratford limit and soft-maximum sharpness
        stratford_edges : "tapered" (default: G left out within 3 % of the local fin chord of
            the fin's trailing edge and its two junctions and tapered to full weight at 15 %,
            :mod:`static_cases.singular_edges`, the mesh-converged constraint; the left-out G
            is reported) or "full" (every region panel at full weight: the dissertation's
            set-up, not mesh-converged)
        laminar : "traced" (default: the lengths from streamlines per leeway angle,
            :func:`laminar_blend`) or "fixed" (the three lengths below at every angle)
        laminar_hull_m, laminar_fin_m, laminar_bulb_m : with laminar = "fixed", L_lam at the
            hull junction, on the fin and at the bulb junction (see the module docstring)
    """

    hull_length_m: float = 10.0
    hull_beam_m: float = 3.0
    hull_draft_m: float = 0.5
    hull_max_beam_x_frac: float = 0.6
    hull_max_draft_x_frac: float = 0.45
    hull_stem_depth_frac: float = 0.3
    hull_transom_beam_frac: float = 0.6
    fin_root_chord_m: float = 1.45
    fin_tip_chord_m: float = 1.0
    fin_span_m: float = 1.5
    fin_thickness_frac: float = 0.12
    fin_root_le_x_m: float = 4.1
    bulb_length_m: float = 3.0
    bulb_diameter_m: float = 0.5
    bulb_lead_m: float = 0.7
    bulb_max_diameter_x_frac: float = 0.4
    n_chord: int = KeelResolution.n_chord  # mesh defaults: one source, KeelResolution
    n_span: int = KeelResolution.n_span
    hull_n_columns: int = KeelResolution.hull_n_columns
    hull_rows_per_side: int = KeelResolution.hull_rows_per_side
    hull_fairing_rows: int = KeelResolution.hull_fairing_rows
    hull_ring_layers: int = KeelResolution.hull_ring_layers
    hull_fairing_width_m: float = KeelResolution.hull_fairing_width_m
    hull_fairing_margin_m: float = KeelResolution.hull_fairing_margin_m
    bulb_n_columns: int = KeelResolution.bulb_n_columns
    bulb_n_around: int = KeelResolution.bulb_n_around
    bulb_fairing_rows: int = KeelResolution.bulb_fairing_rows
    bulb_ring_layers: int = KeelResolution.bulb_ring_layers
    bulb_fairing_margin_m: float = KeelResolution.bulb_fairing_margin_m
    bulb_fairing_half_angle_deg: float = KeelResolution.bulb_fairing_half_angle_deg
    wake_length_chords: float = 30.0
    speed_m_s: float = 3.0
    nu_m2_s: float = 1.0e-6
    leeway_deg: tuple[float, float] = (0.0, 4.0)
    fairings: FairingChoice = "both"
    n_control_u: int = 14
    n_control_v: int = 6
    bound_m: float = 0.2
    fairing_fin_extent_m: float = 0.35
    slider_range_m: float = 0.2
    bias_per_m: float = 0.0
    angle_weight: float = 0.5
    g_crit: float = 0.39
    a0: float = 100.0
    laminar_hull_m: float = 1.0
    laminar_fin_m: float = 0.3
    laminar_bulb_m: float = 0.5
    laminar: Literal["traced", "fixed"] = "traced"
    stratford_edges: Literal["tapered", "full"] = "tapered"

    RANGES: ClassVar[dict[str, Range]] = {
        "hull_length_m": POSITIVE,
        "hull_beam_m": POSITIVE,
        "hull_draft_m": POSITIVE,
        "hull_max_beam_x_frac": Range(0.3, 0.8),
        "hull_max_draft_x_frac": Range(0.2, 0.8),
        "hull_stem_depth_frac": Range(0.05, 0.9, why=" (a plumb stem of some depth; 1 is no forefoot)"),
        "hull_transom_beam_frac": Range(0.1, 1.0),
        "fin_root_chord_m": POSITIVE,
        "fin_tip_chord_m": POSITIVE,
        "fin_span_m": POSITIVE,
        "fin_thickness_frac": Range(0.04, 0.24),
        "fin_root_le_x_m": POSITIVE,
        "bulb_length_m": POSITIVE,
        "bulb_diameter_m": POSITIVE,
        "bulb_lead_m": NON_NEGATIVE,
        "bulb_max_diameter_x_frac": Range(0.2, 0.6),
        "n_chord": Range(6),
        "n_span": Range(6),
        "hull_ring_layers": Range(1),
        "hull_fairing_width_m": POSITIVE,
        "hull_fairing_margin_m": POSITIVE,
        "bulb_ring_layers": Range(1),
        "bulb_fairing_margin_m": POSITIVE,
        "bulb_fairing_half_angle_deg": POSITIVE,
        "wake_length_chords": Range(5.0, 100.0, why=" (the dissertation uses about 30)"),
        "speed_m_s": POSITIVE,
        "nu_m2_s": POSITIVE,
        "leeway_deg": Range(
            -20.0, 20.0, why=" (leeway angles beyond 20° are outside attached flow for a keel)"
        ),
        "n_control_u": Range(2, why=" (a patch needs at least 2 × 2 control points)"),
        "n_control_v": Range(2, why=" (a patch needs at least 2 × 2 control points)"),
        "bound_m": POSITIVE,
        "fairing_fin_extent_m": POSITIVE,
        "slider_range_m": POSITIVE,
        "angle_weight": Range(0.0, 1.0),
        "g_crit": POSITIVE,
        "a0": POSITIVE,
        "laminar_hull_m": NON_NEGATIVE,
        "laminar_fin_m": NON_NEGATIVE,
        "laminar_bulb_m": NON_NEGATIVE,
    }

    def __post_init__(self) -> None:
        check_params(self)
        self._check_layout()
        self._check_design_bounds()

    def _check_layout(self) -> None:
        """Hull, fin and bulb must fit together, and the flat wake must miss hull and bulb."""
        if not (self.hull_beam_m < self.hull_length_m and self.hull_draft_m < self.hull_beam_m):
            raise ValueError(
                f"a canoe body is longer than wide and wider than deep: hull_length_m="
                f"{self.hull_length_m}, hull_beam_m={self.hull_beam_m}, hull_draft_m="
                f"{self.hull_draft_m}."
            )
        te_x = self.fin_root_le_x_m + self.fin_root_chord_m
        if te_x <= self.hull_max_draft_x_frac * self.hull_length_m:
            raise ValueError(
                f"the fin's trailing edge (x = {te_x:.2f} m) must lie aft of the deepest hull "
                f"section (x = {self.hull_max_draft_x_frac * self.hull_length_m:.2f} m), or the "
                f"flat wake behind it would cut the hull: move the fin aft or the deepest "
                f"section forward."
            )
        tip_le_x = te_x - self.fin_tip_chord_m
        bulb_nose_x = tip_le_x - self.bulb_lead_m
        bulb_max_x = bulb_nose_x + self.bulb_max_diameter_x_frac * self.bulb_length_m
        if bulb_max_x >= te_x:
            raise ValueError(
                f"the bulb's widest station (x = {bulb_max_x:.2f} m) must lie ahead of the fin's "
                f"trailing edge (x = {te_x:.2f} m), or the flat wake would cut the bulb: increase "
                f"bulb_lead_m or reduce bulb_max_diameter_x_frac."
            )
        half_thickness = 0.5 * self.fin_thickness_frac * max(self.fin_root_chord_m, self.fin_tip_chord_m)
        if half_thickness >= 0.4 * self.bulb_diameter_m:
            raise ValueError(
                "the fin is too thick for the bulb (its half-thickness must stay below 0.4 bulb "
                "diameters): use a thinner section or a larger bulb_diameter_m."
            )

    def _check_design_bounds(self) -> None:
        """The patches must not meet, and no shape within the bounds may fold a mesh."""
        if 2.0 * self.fairing_fin_extent_m >= 0.8 * self.fin_span_m:
            raise ValueError(
                f"the two fairing patches would meet on the fin: fairing_fin_extent_m "
                f"({self.fairing_fin_extent_m} m) must stay below 0.4 fin_span_m "
                f"({0.4 * self.fin_span_m:.2f} m)."
            )
        if self.bound_m > MAX_FIN_COMPRESSION * self.fairing_fin_extent_m:
            raise ValueError(
                f"bound_m ({self.bound_m} m) must not exceed {MAX_FIN_COMPRESSION} "
                f"fairing_fin_extent_m ({MAX_FIN_COMPRESSION * self.fairing_fin_extent_m:.3g} m):"
                f" a junction moved by h along the fin squeezes the fin rows of the patch by "
                f"1 − h/extent, and they fold at h = extent. Lower bound_m or lengthen "
                f"fairing_fin_extent_m."
            )
        if self.bound_m > MAX_BULB_INDENT * 0.5 * self.bulb_diameter_m:
            raise ValueError(
                f"bound_m ({self.bound_m} m) must not exceed {MAX_BULB_INDENT} bulb radii "
                f"({MAX_BULB_INDENT * 0.5 * self.bulb_diameter_m:.3g} m): k = −bound_m sinks the "
                f"fin–bulb junction that far into the bulb. Lower bound_m."
            )
        if self.slider_range_m > self.bound_m:
            raise ValueError(
                f"slider_range_m ({self.slider_range_m} m) must not exceed bound_m "
                f"({self.bound_m} m): shapes beyond the bounds need not be valid meshes."
            )

    @property
    def geometry(self) -> KeelGeometry:
        return KeelGeometry(
            self.hull_length_m,
            self.hull_beam_m,
            self.hull_draft_m,
            self.hull_max_beam_x_frac,
            self.hull_max_draft_x_frac,
            self.hull_stem_depth_frac,
            self.hull_transom_beam_frac,
            self.fin_root_chord_m,
            self.fin_tip_chord_m,
            self.fin_span_m,
            self.fin_thickness_frac,
            self.fin_root_le_x_m,
            self.bulb_length_m,
            self.bulb_diameter_m,
            self.bulb_lead_m,
            self.bulb_max_diameter_x_frac,
        )

    @property
    def resolution(self) -> KeelResolution:
        return KeelResolution(
            n_chord=self.n_chord,
            n_span=self.n_span,
            hull_n_columns=self.hull_n_columns,
            hull_rows_per_side=self.hull_rows_per_side,
            hull_fairing_rows=self.hull_fairing_rows,
            hull_ring_layers=self.hull_ring_layers,
            hull_fairing_width_m=self.hull_fairing_width_m,
            hull_fairing_margin_m=self.hull_fairing_margin_m,
            bulb_n_columns=self.bulb_n_columns,
            bulb_n_around=self.bulb_n_around,
            bulb_fairing_rows=self.bulb_fairing_rows,
            bulb_ring_layers=self.bulb_ring_layers,
            bulb_fairing_margin_m=self.bulb_fairing_margin_m,
            bulb_fairing_half_angle_deg=self.bulb_fairing_half_angle_deg,
        )


# --- patches ---------------------------------------------------------------------------------
def _fin_row_reaching(km: KeelMesh, from_row: int, extent_m: float) -> int:
    """The fin row whose mean distance along the span from ``from_row`` is nearest extent_m."""
    z = km.mesh.nodes[km.fin_node_idx, 2].mean(axis=1)
    dist = np.abs(z - z[from_row])
    dist[from_row] = np.inf  # at least one row of fin in the patch
    return int(np.argmin(np.abs(dist - extent_m)))


def fairing_patch(name: str, km: KeelMesh, g: KeelGeometry, p: Params, *, at_bulb: bool) -> Patch:
    """The hull–fin (``at_bulb=False``) or fin–bulb patch (see the module docstring).

    Nodes: the O-ring around the fin root (tip) on the hull (bulb) without its outer border,
    the junction loop and the fin rows up to ``fairing_fin_extent_m`` from the junction.

    - Body nodes (O-ring layer l at radial fraction w_l): v = 1 − w_l (1 at the junction,
      0 on the fixed border), d = ∓ t̂ τ(v) with the Eq. 4.5 taper τ(v) = 16 (v/2)² (1 − v/2)²
      (zero with zero slope on the border, one with zero slope at the junction) and t̂ the
      unit tangent of the fin line of constant chord fraction at the node's clipped chord
      fraction and side (:meth:`KeelGeometry.fin_span_tangents`), pointing away from the hull
      (bulb).
    - Fin nodes (junction loop and the rows beyond): u of the junction node on the same fin
      line and v = 1, i.e. the junction's magnitude h(u_J, 1), and d = ∓ t̂ (1 − σ) with σ
      the node's spanwise distance from the junction over the patch's fin extent (0 at the
      junction, 1 on the fixed fin border row).
    - u = (x − x_min)/(x_max − x_min) over the ring's nodes (streamwise, equal on both sides).

    The fin nodes slide along the straight lines of the fin, so the fin keeps its shape; they
    only make room for the moved junction, and a node row at σ moves by (1 − σ) h: the row
    spacing scales by 1 − h / L (L the extent along that line), so no fin panel folds while
    h < L. They take the junction's magnitude rather than their own (u, v), so that no control
    point merely redistributes panels on the unchanged fin (which would let the optimiser
    trade discretisation error for cost).
    """
    ns = km.fin_node_idx.shape[0] - 1
    ring, w = (km.bulb_ring_idx, km.bulb_ring_w) if at_bulb else (km.hull_ring_idx, km.hull_ring_w)
    junction = ns if at_bulb else 0
    border = _fin_row_reaching(km, junction, p.fairing_fin_extent_m)
    rows = np.arange(border, junction) if at_bulb else np.arange(1, border + 1)
    eta = km.fin_eta
    sigma_rows = (eta[rows] - eta[junction]) / (eta[border] - eta[junction])
    x = km.mesh.nodes
    reach = np.linalg.norm(x[km.fin_node_idx[border]] - x[km.fin_node_idx[junction]], axis=1)
    if p.bound_m > MAX_FIN_COMPRESSION * reach.min():
        raise ValueError(
            f"the {name} patch reaches only {reach.min():.3g} m along the fin (the mesh row "
            f"nearest fairing_fin_extent_m = {p.fairing_fin_extent_m} m): bound_m = "
            f"{p.bound_m} m would squeeze its fin rows below {1 - MAX_FIN_COMPRESSION:.0%} of "
            f"their spacing. Lower bound_m, lengthen fairing_fin_extent_m or refine n_span."
        )

    n_loop = ring.shape[1]
    body_idx = ring[1:].ravel()
    body_v = np.repeat(1.0 - w[1:], n_loop)
    fin_idx = np.concatenate([ring[0], km.fin_node_idx[rows].ravel()])
    fin_sigma = np.concatenate([np.zeros(n_loop), np.repeat(sigma_rows, n_loop)])
    n_fin_rows = 1 + len(rows)
    fin_xi = np.tile(km.loop_xi, n_fin_rows)
    fin_side = np.tile(km.loop_side, n_fin_rows)

    xb = x[body_idx]
    body_xi = np.clip((xb[:, 0] - g.fin_le_x(xb[:, 2])) / g.fin_chord(xb[:, 2]), 0.0, 1.0)
    body_side = np.sign(xb[:, 1])

    idx = np.concatenate([body_idx, fin_idx])
    v = np.concatenate([body_v, np.ones(len(fin_idx))])
    share = np.concatenate([body_taper(body_v), 1.0 - fin_sigma])
    tangents = g.fin_span_tangents(np.concatenate([body_xi, fin_xi]), np.concatenate([body_side, fin_side]))
    sign = 1.0 if at_bulb else -1.0  # away from the body the patch sits on
    vectors = sign * tangents * share[:, None]
    # u streamwise over the ring; a fin node takes the u of the junction node on its fin line,
    # so that a whole line moves with the junction's magnitude (exact squeeze 1 − h/L)
    xs = x[body_idx, 0]
    x_lo, x_hi = xs.min(), xs.max()
    u_body = (xs - x_lo) / (x_hi - x_lo)
    u_fin = np.tile((x[ring[0], 0] - x_lo) / (x_hi - x_lo), n_fin_rows)
    u = np.concatenate([u_body, u_fin])
    return Patch(
        name,
        idx,
        np.stack([u, v], axis=1),
        vectors,
        p.n_control_u,
        p.n_control_v,
        lower=-p.bound_m,
        upper=p.bound_m,
    )


def body_taper(v: np.ndarray) -> np.ndarray:
    """τ(v) = 16 (v/2)² (1 − v/2)² (Eq. 4.5 on half its range): 0 with zero slope at v = 0
    (the patch border on the hull or bulb), 1 with zero slope at v = 1 (the junction)."""
    return taper_two_sided(0.5 * np.asarray(v, dtype=float))


# --- wake ------------------------------------------------------------------------------------
def keel_wake(km: KeelMesh, g: KeelGeometry, wake_length_chords: float = 30.0) -> Wake:
    """Wake A behind the fin's TE and wake B behind hull and bulb, all in the plane y = 0.

    Every strip is one flat panel from a pair of mesh nodes straight downstream (+x, the TE
    bisector of the symmetric section) to x_TE + ``wake_length_chords`` mean chords, its
    first corners on the nodes (lower node first, so the normal is +y, the upper side):

    - wake A: one strip per TE edge of the fin (Kutta: the starboard and port TE panels);
    - wake B behind the hull: one strip per keel edge from the root TE node aft to the stern
      (its last node on z = 0, where the sheet meets its image), copying the root strip;
    - wake B behind the bulb: one strip per edge along the bulb's top from the tip TE node to
      the tail point, copying the tip strip; beyond the tail the sheet's lower edge is free.

    The strips are anchored to their nodes (``Wake.te_nodes``): :meth:`Wake.with_nodes`
    moves them with a deformed keel line, TE or bulb top.
    """
    if not (np.isfinite(wake_length_chords) and wake_length_chords > 0):
        raise ValueError(f"wake_length_chords must be a positive number of chords; got {wake_length_chords}.")
    x = km.mesh.nodes
    c_mean = 0.5 * (g.fin_root_chord_m + g.fin_tip_chord_m)
    x_end = g.fin_te_x_m + wake_length_chords * c_mean
    te = km.te_node_idx
    pair_list, upper, lower, is_b = [], [], [], []
    n_strips = len(te) - 1
    for j in range(n_strips):  # root (j = 0) to tip
        pair_list.append((te[j + 1], te[j]))
        upper.append(km.te_upper_panel_idx[j])
        lower.append(km.te_lower_panel_idx[j])
        is_b.append(False)
    for chain, src in ((km.keel_chain_idx, 0), (km.bulb_chain_idx, n_strips - 1)):
        for a, b in zip(chain[:-1], chain[1:]):
            pair_list.append((a, b) if x[a, 2] < x[b, 2] else (b, a))
            upper.append(upper[src])
            lower.append(lower[src])
            is_b.append(True)
    pairs = np.array(pair_list, dtype=np.int64)
    lo, hi = x[pairs[:, 0]], x[pairs[:, 1]]
    far_lo, far_hi = lo.copy(), hi.copy()
    far_lo[:, 0] = x_end
    far_hi[:, 0] = x_end
    corners = np.stack([lo, hi, far_hi, far_lo], axis=1)
    return Wake(
        corners,
        np.array(upper),
        np.array(lower),
        pairs,
        strip_idx=np.arange(len(pairs)),
        is_wake_b=np.array(is_b),
    )


def side_force_measure(mu_wake: np.ndarray, wake: Wake) -> np.ndarray:
    """(F,) Σ_w μ_w Δz_w [m³/s] over the wake's downstream edges (Trefftz plane).

    Δz is the height of each strip's far edge (upper minus lower corner). The side force of
    the real half (z ≤ 0) is Y = −ρ U Σ μ_w Δz (Kutta–Joukowski with the circulation −μ_w of
    each trailing strip; the image doubles it for the whole unfolded body).
    """
    mu_wake = np.atleast_2d(np.asarray(mu_wake, dtype=float))
    if mu_wake.shape[1] != wake.n_panels:
        raise ValueError(
            f"mu_wake must have one strength per wake panel ({wake.n_panels}); got shape "
            f"{mu_wake.shape}: pass FlowSolution.mu_wake of a solve with this wake."
        )
    dz = wake.corners[:, 2, 2] - wake.corners[:, 3, 2]
    return mu_wake @ dz


# --- the case --------------------------------------------------------------------------------
def build(params: Params = Params()) -> Case:
    """The bulb-keel case (dissertation Section 4.4) for ``params``.

    Raises
    ------
    ValueError
        Parameters out of range (:class:`Params`) or a block layout that does not fit the
        geometry (:func:`static_cases.keel_mesh.build_keel_mesh`).
    """
    if not isinstance(params, Params):
        raise ValueError(f"params must be a bulb_keel.Params; got {type(params).__name__}.")
    t0 = time.perf_counter()
    p = params
    g = p.geometry
    km = build_keel_mesh(g, p.resolution)
    mesh = km.mesh

    # --- patches and deformation ---
    names = (HULL_FIN, FIN_BULB) if p.fairings == "both" else (p.fairings,)
    patches = tuple(fairing_patch(n, km, g, p, at_bulb=(n == FIN_BULB)) for n in names)
    if len(patches) == 2 and np.intersect1d(patches[0].node_idx, patches[1].node_idx).size:
        raise ValueError(
            "the hull–fin and fin–bulb patches share fin nodes: reduce fairing_fin_extent_m or refine n_span."
        )
    deformation = Deformation(mesh, patches)
    deformation.check_symmetry_planes(SYMMETRY)

    # --- wake ---
    wake = keel_wake(km, g, p.wake_length_chords)

    # --- cost region = the patch panels; Stratford region = the fairing surfaces proper (the
    # moving hull and bulb panels: the fin panels of a patch only slide along the unchanged
    # fin); L_lam linear across each fairing (module docstring) ---
    junction_z = {
        HULL_FIN: float(mesh.nodes[km.fin_node_idx[0], 2].mean()),
        FIN_BULB: float(mesh.nodes[km.fin_node_idx[-1], 2].mean()),
    }
    region = deformation.moving_panel_idx
    strat_region = region[mesh.group_idx[region] != mesh.group_names.index("fin")]
    # G does not converge next to the fin's trailing edge and its two junctions
    # (static_cases.singular_edges); chords measured at the panel's depth on the fin
    z_fin = np.clip(mesh.centroids[:, 2], g.fin_tip_z_m, g.fin_root_z_m)
    loops = [
        np.vstack([row, row[:1]]) for row in (mesh.nodes[km.fin_node_idx[0]], mesh.nodes[km.fin_node_idx[-1]])
    ]
    strat_weights: np.ndarray | None = None
    edge_panels: np.ndarray | None = None
    if p.stratford_edges == "tapered":
        strat_region, strat_weights, edge_panels = stratford_region_near_edges(
            strat_region,
            mesh.centroids,
            g.fin_chord(z_fin),
            trailing_edges=[mesh.nodes[km.te_node_idx]],
            junctions=loops,
        )
    l_lam = laminar_lengths(km, p)
    stratford = StratfordSettings(
        g_crit=p.g_crit,
        a0=p.a0,
        heaviside=None,
        region_idx=strat_region,
        panel_weights=strat_weights,
        edge_idx=edge_panels,
        streamwise_axis=(1.0, 0.0, 0.0),
        laminar=laminar_blend(km, g)
        if p.laminar == "traced"
        else LaminarLength("panels", panel_values_m=tuple(l_lam.tolist())),
    )
    flow = FlowConditions(
        alphas_deg=p.leeway_deg, speed_m_s=p.speed_m_s, nu_m2_s=p.nu_m2_s, angle_plane="beta"
    )
    problem = DesignProblem(
        mesh=mesh,
        symmetry=SYMMETRY,
        deformation=deformation,
        flow=flow,
        cost=CostSettings(bias_per_m=p.bias_per_m, angle_weight=p.angle_weight, region_idx=region),
        stratford=stratford,
        constraints=(),
        wake_builder=wake.with_nodes,
    )

    # --- reference quantities: the fin planform cut at the hull and stretched to the middle
    # of the bulb (the dissertation's reference area for C_L, C_D, Section 4.4.2) ---
    z_root, z_axis = junction_z[HULL_FIN], g.bulb_axis_z_m
    b_ref = z_root - z_axis
    s_ref = 0.5 * (float(g.fin_chord(z_root)) + float(g.fin_chord(z_axis))) * b_ref
    c_ref = s_ref / b_ref
    z_mid = 0.5 * (z_root + z_axis)
    x_quarter = float(g.fin_le_x(z_mid)) + 0.25 * float(g.fin_chord(z_mid))

    # --- cut lines: starboard fin sections next to the hull, at mid-span and next to the bulb,
    # and the hull's first ring layer around the root (LE to TE) ---
    nc, ns = km.n_chord, km.fin_node_idx.shape[0] - 1
    cent = mesh.centroids
    cut_lines = (
        CutLine(cent[km.fin_panel_idx[0, :nc]], "fin section at the hull (starboard, LE → TE)"),
        CutLine(cent[km.fin_panel_idx[ns // 2, :nc]], "fin section at mid-span (starboard)"),
        CutLine(cent[km.fin_panel_idx[ns - 1, :nc]], "fin section at the bulb (starboard)"),
        CutLine(
            mesh.nodes[km.hull_ring_idx[1, : nc + 1]],
            "hull beside the fin root (starboard, first ring, LE → TE)",
        ),
    )
    # the first view fills with the fin, the bulb and the hull around the root: framed on the
    # whole 10 m hull the two fairings would be a few pixels across (issue 16)
    appendage = cent[np.concatenate([mesh.panels_in_group("fin"), mesh.panels_in_group("bulb")])]
    margin = 0.2 * float(np.ptp(appendage[:, 0]))
    lo, hi = appendage.min(axis=0) - margin, appendage.max(axis=0) + margin
    display = DisplayHints(
        frame_box_m=(tuple(float(a) for a in lo), (float(hi[0]), float(hi[1]), 0.0)),  # type: ignore[arg-type]
        camera_position_m=(g.fin_te_x_m - 8.0, -9.0, -3.5),
        look_at_m=(x_quarter, 0.0, z_mid),
        up=(0.0, 0.0, 1.0),
        slider_range_m=(-p.slider_range_m, p.slider_range_m),
        bias_presets_per_m=(0.0,),
    )
    build_s = time.perf_counter() - t0
    ar = km.aspect_ratios
    extra = {
        "keel_mesh": km,
        "geometry": g,
        "mirror_node_idx": km.mirror_node_idx,
        "te_node_idx": km.te_node_idx,
        "fairing_panel_idx": {pt.name: _panels_of(mesh, pt) for pt in patches},
        "laminar_m": l_lam,
        "stratford_region_idx": strat_region,
        "wake_x_end_m": float(wake.corners[:, 2, 0].max()),
        "reynolds": p.speed_m_s * p.hull_length_m / p.nu_m2_s,
        "volume_m3": _half_volume(mesh),
        "wetted_area_m2": float(mesh.areas.sum()),
        "max_aspect_ratio": {n: float(ar[mesh.panels_in_group(n)].max()) for n in mesh.group_names},
        "build_time_s": build_s,
    }
    return Case(
        name=NAME,
        title="Sailboat bulb keel: hull–fin and fin–bulb fairings (dissertation Section 4.4)",
        problem=problem,
        display=display,
        reference_length_m=p.hull_length_m,
        reference_speed_m_s=p.speed_m_s,
        s_ref_m2=s_ref,
        c_ref_m=c_ref,
        b_ref_m=b_ref,
        moment_ref_m=(x_quarter, 0.0, z_mid),
        cut_lines=cut_lines,
        params=p,
        notes=(
            f"{p.hull_length_m:g} m canoe body (beam {p.hull_beam_m:g} m, draft "
            f"{p.hull_draft_m:g} m), {p.fin_span_m:g} m "
            f"NACA 00{round(100 * p.fin_thickness_frac):02d} "
            f"fin ({p.fin_root_chord_m:g}–{p.fin_tip_chord_m:g} m chord), {p.bulb_length_m:g} m "
            f"bulb of {p.bulb_diameter_m:g} m diameter; {mesh.n_panels} panels. Water, "
            f"{p.speed_m_s:g} m/s (Re = {p.speed_m_s * p.hull_length_m / p.nu_m2_s:.2g}); leeway "
            f"β = {p.leeway_deg[0]:g}° and {p.leeway_deg[1]:g}°, waterline z = 0 as symmetry "
            f"plane; wake A behind the fin and wake B behind hull and bulb in y = 0, "
            f"{p.wake_length_chords:g} chords. Patches {', '.join(names)}: {p.n_control_u} × "
            f"{p.n_control_v} control points, |k| ≤ {p.bound_m:g} m, d along the fin span "
            f"(LE/TE directions near them), Eq. 4.5 taper; Stratford G_M ≤ {p.g_crit:g} "
            f"(a0 = {p.a0:g}), L_lam linear across the span."
        ),
        extra=extra,
    )


def laminar_lengths(km: KeelMesh, p: Params) -> np.ndarray:
    """(N,) float [m]: L_lam of every panel, linear across each fairing (Section 4.4.1).

    On an O-ring cell of the hull (bulb) L_lam = L_fin + w̄ (L_body − L_fin), with w̄ the mean
    radial fraction of its corners (0 on the junction loop, 1 on the ring's outer border):
    the minimum at the fin, the maximum at the hull (bulb) side of the fairing, as in the
    dissertation; both fairings in one law. Fin panels get L_fin, the rest of the hull
    ``laminar_hull_m`` and of the bulb ``laminar_bulb_m`` (outside the Stratford region).
    """
    weights = laminar_weights(km)  # columns: fin, hull, bulb
    return weights @ np.array([p.laminar_fin_m, p.laminar_hull_m, p.laminar_bulb_m])


def laminar_weights(km: KeelMesh) -> np.ndarray:
    """(N, 3) float: each panel's share of the fin, hull and bulb lengths in the law of
    :func:`laminar_lengths` (rows sum to 1): 1 − w̄ of the fin and w̄ of its own body on a
    ring cell, the fin's alone on the fin, the body's alone elsewhere."""
    mesh = km.mesh
    node_w = np.full(mesh.n_nodes, np.nan)
    for ring, w in ((km.hull_ring_idx, km.hull_ring_w), (km.bulb_ring_idx, km.bulb_ring_w)):
        node_w[ring] = w[:, None]
    corners = mesh.corner_idx  # a triangle repeats its third corner: weights it twice
    distinct = np.where(mesh.is_triangle[:, None], [1.0, 1.0, 1.0, 0.0], 1.0)
    w_corner = node_w[corners]
    fin = mesh.group_idx == mesh.group_names.index("fin")
    in_ring = ~np.isnan(w_corner).any(axis=1) & ~fin
    w_bar = np.where(in_ring, np.sum(np.nan_to_num(w_corner) * distinct, axis=1) / distinct.sum(axis=1), 1.0)
    w_bar[fin] = 0.0
    bulb = mesh.group_idx == mesh.group_names.index("bulb")
    return np.stack([1.0 - w_bar, np.where(bulb, 0.0, w_bar), np.where(bulb, w_bar, 0.0)], axis=1)


def laminar_blend(km: KeelMesh, g: KeelGeometry) -> LaminarLength:
    """L_lam traced per leeway angle (issue 10, Section 4.4.1): the law of
    :func:`laminar_lengths` with the fin, hull and bulb lengths each the mean ∫ (V/Vmax)⁵ ds
    of two streamlines, port and starboard: the seed panel's own L_lam as the recovery per
    streamline measures it (solver.stratford.blended_laminar_lengths). Seeds at mid-chord:
    on the fin at mid-span, and on the hull (bulb) at the fairing's outer border beside the
    fin root (tip). Each seed is the centroid of the nearest panel of its group, so it lies
    on the surface."""
    mesh, c = km.mesh, km.mesh.centroids

    def snapped(point, group: str) -> tuple[float, float, float]:
        idx = mesh.panels_in_group(group)
        nearest = idx[np.argmin(np.linalg.norm(c[idx] - point, axis=1))]
        return tuple(float(v) for v in c[nearest])  # type: ignore[return-value]

    def border_seeds(ring: np.ndarray, z_row: float, group: str) -> tuple:
        outer = mesh.nodes[ring[-1]]
        x_mid = float(g.fin_le_x(z_row)) + 0.5 * float(g.fin_chord(z_row))
        seeds = []
        for side in (1.0, -1.0):
            on_side = outer[np.sign(outer[:, 1]) == side]
            seeds.append(snapped(on_side[np.argmin(np.abs(on_side[:, 0] - x_mid))], group))
        return tuple(seeds)

    z_root = float(mesh.nodes[km.fin_node_idx[0], 2].mean())
    z_tip = float(mesh.nodes[km.fin_node_idx[-1], 2].mean())
    z_mid = 0.5 * (z_root + z_tip)
    x_mid = float(g.fin_le_x(z_mid)) + 0.5 * float(g.fin_chord(z_mid))
    fin_seeds = tuple(snapped(np.array([x_mid, side, z_mid]), "fin") for side in (1.0, -1.0))
    return LaminarLength(
        "blend",
        seed_groups_m=(
            fin_seeds,
            border_seeds(km.hull_ring_idx, z_root, "hull"),
            border_seeds(km.bulb_ring_idx, z_tip, "bulb"),
        ),
        panel_weights=tuple(map(tuple, laminar_weights(km).tolist())),
    )


def _panels_of(mesh: PanelMesh, patch: Patch) -> np.ndarray:
    """(r,) int: panels with at least one node of the patch that can move."""
    moving = np.zeros(mesh.n_nodes, dtype=bool)
    moving[patch.node_idx[np.any(patch.vectors != 0, axis=1)]] = True
    return np.nonzero(moving[mesh.corner_idx].any(axis=1))[0]


def _half_volume(mesh: PanelMesh) -> float:
    """Volume [m³] below the waterline: Σ centroid · S / 3 with the origin on z = 0 (the
    missing cap on z = 0 contributes nothing, as its points and the origin lie in the plane)."""
    return float(np.sum(mesh.centroids * mesh.area_vectors) / 3.0)
