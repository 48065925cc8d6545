"""Wing–fuselage junction fairing: the dissertation's test case 2 (Section 4.3).

What comes from the dissertation (docs/theory.md section 10 and Section 4.3)
-----------------------------------------------------------------------
- A mid wing with a cambered (non-symmetric) section on a cylindrical fuselage, no tail
  surfaces, bilateral symmetry (plane y = 0; the half model y >= 0 is meshed).
- A lifting case at α1 = 0° and α2 = 8°, the costs weighted F_w = (1 − w) F(α1) + w F(α2)
  (Eq. 4.6; the dissertation ran w = 0, 0.25, 0.5, 0.75, 1).
- A wake behind the whole body, flat, leaving the trailing edge along the bisector of the
  trailing-edge angle and about 30 chords long (Section 3.1.4): wake A behind the wing with the
  Kutta condition, wake B behind the fuselage with the constant strength of the wing-root strip
  (no vorticity shed by the fuselage, no free vortex at the junction).
- About 1150 panels on the half model (the dissertation's mesh-convergence choice).
- One fairing patch around the wing root with 12 × 4 control points (12 around the fairing, 4
  spanwise), bounds ±0.4 m; d along the span, along the leading edge near the leading edge and
  along the trailing edge near the trailing edge, normalised, and tapered with Eq. 4.5 on the
  half of the patch next to the fuselage (0 <= u <= 0.5) so that it stays tangent to the fixed
  fuselage.
- Stratford G_M <= 0.50 with a0 = 50 and no Heaviside weight; L_lam varying linearly across the
  span from the fuselage (maximum) to the wing (minimum).

The dissertation's own geometry and mesh are not available: the shape below is this project's
(:mod:`static_cases.junction_mesh`: the geometry, the structured mesh and why it is built the
way it is). Default: a 7 m fuselage of radius 0.55 m with an ellipsoidal nose and a tail cone
closing to a point; a trapezoidal NACA 4412 wing of 1.8 m root chord (at the centre line),
1.1 m tip chord and 4.5 m semi-span, leading edge 2.4 m behind the nose, chord plane on the
fuselage axis (mid wing, no incidence relative to the fuselage); the junction is a sharp
corner. The fuselage's upwash (2 U sin α at the side of a cylinder in cross-flow) makes the
root fly at a larger incidence than the outer wing: at α = 8° its suction peak is the deepest
of the wing (Cp ≈ −3.1 against −2.4 at mid-span). U = 35 m/s in air: the speed at which the
α = 8° lift (CL ≈ 1) carries a light aircraft's wing loading of about 75 kg/m² (the
dissertation gives no speed); Re ≈ 4·10⁶ on the root chord, inside its 10⁶–10⁷.

Mesh: 1150 quadrilateral-equivalent panels (the dissertation's count, 14 × 2 around the
wing, 16 strips, 16 × 43 on the fuselage); the 276 fuselage quads that the patch can move are
each split into two planar triangles (same nodes, same resolution), so the solver sees 1426
panels. Ours, and why: the solver's own-panel influence 1/2 holds for a flat panel only, and
the fuselage quads beside the root are twisted (rows follow the root section) and are twisted
further by every shape change; on a twisted quad the discrete Gauss identity fails by up to
1.4 %, which (μ being the total potential, ≈ 85 m²/s there) put a spurious suction column on
the fuselage just behind the root leading edge (Cp = −1.2 at α = 0° where the wing root has
−0.4; Cp,min of the region, hence x_m and the normalisation of C'p, came from it). See
:mod:`static_cases.junction_mesh` ("Planar panels near the junction").

Stratford constraint (Eqs. 3.35–3.40): what is ours
---------------------------------------------------
- Region: the fairing panels *above* the wing (the upper fuselage block and the wing's upper
  surface among the panels with a moving corner; ``stratford_surface="both"`` takes all of
  them). The dissertation's problem is the root separation on the suction side at 8°. Cp,min
  and x_m are measured on each panel's own streamline (the solver's default recovery, docs/
  theory.md section 8): the fuselage panels in the corner ahead of the root's leading edge,
  whose streamlines run into the junction's attachment, carry no recovery (measured from the
  nose's minimum they had G = 1.36 at 0°), and the root's upper surface is measured from its own
  minimum behind the attachment line. Original G_M per streamline (first-order fit, every
  region panel at full weight, ``laminar="fixed"``): 0.392 at 0°, 0.527 at 8° (with one minimum
  for the region, ``recovery="region"``: 0.413 / 0.541; that minimum, with both surfaces,
  sat on the wing's lower-surface leading edge at 0°, a minimum the upper flow never passed:
  G_M(0°) 0.48 with both surfaces).
- Mesh convergence (docs/mesh_convergence.md): G on the panels next to the wing's trailing
  edge and next to the junction grows without bound as the mesh is refined (the trailing-edge
  stagnation point of potential flow; the least accurate panels of the body along the corner),
  and G_M followed it: 0.54 → 0.74 → 1.01 at 8° on 1426, 2861 and 5902 panels (first-order
  fit, one recovery for the region). The region therefore leaves out the panels within 3 % of
  the local chord of either line and tapers G to full weight at 15 %
  (``stratford_edges="tapered"``, the default; :mod:`static_cases.singular_edges`; the local
  chord is the wing's at the panel's span, the root chord on the fuselage). With that G_M
  converged, measured with one recovery for the region and the fixed L_lam: 0.184 / 0.339
  (0° / 8°) on the default mesh, 0.181 / 0.340 on the 4× one (−1.7 % / +0.4 %, cubic fit).
  With the defaults (recovery per streamline, L_lam traced per angle, cubic fit) the original
  has G_M 0.204 / 0.397 (first-order fit 0.241 / 0.402; ``laminar="fixed"`` 0.183 / 0.336),
  0.238 / 0.423 on the 2× mesh and 0.259 / 0.396 on the 4× one (8°: −0.4 %; 0°: +27 %):
  by this converged criterion it meets G_crit = 0.50 at both angles, and the separation the
  next bullet describes was carried by the panels beside the trailing edge at the root. With
  ``stratford_edges="full"`` the dissertation's separated start is back with the first-order
  fit (0.430 / 0.750 traced); the cubic fit resolves the singular corner more sharply
  (0.711 / 0.890, separated at 0° too). The cost is not tapered and converges less well:
  F_w(k = 0) 17.25, 18.89, 21.40 on 1426, 2861 and 5902 panels (+24 %). What the taper
  leaves out is reported beside G_M, not constrained (``Evaluation.G_edges``: the largest
  unweighted G on those panels): 0.72 / 0.90 on the original with the cubic fit, above
  G_crit at both angles, at the root trailing-edge corner the next bullet describes.
- Before the taper (``stratford_edges="full"``, first-order fit), where G is largest: at
  α = 8°, on the fuselage panels in the corner just ahead of the root trailing edge (x ≈ 4.1 m,
  G ≈ 0.58 per streamline, recovery from the root's suction peak
  −3.11 over 1.6 m), where the recoveries of the wing's upper surface and of the fuselage meet;
  the wing's own trailing edge outboard stays at G ≈ 0.50. At 0° the same corner reaches
  G ≈ 0.43 (from its mid-chord minimum −0.57). The original junction separates at 8° and not
  at 0°, the dissertation's starting point.
- Geometry sensitivity (same mesh and settings, before the taper, G_M at 0° / 8°): NACA 2412
  0.35 / 0.48 and 2415 0.44 / 0.50 (too little camber), 4415 0.47 / 0.56, 4418 0.53 / 0.58 and
  6412 0.48 / 0.60 (thick or highly cambered sections separate at 0° too); fuselage radius 0.45 m 0.44 / 0.60,
  0.65 m 0.40 / 0.50 (a thinner fuselage relative to the chord sharpens the corner). The default
  4412 on R = 0.55 m sits inside the window with margin at both angles; no incidence or other
  change was needed.
- L_lam (the laminar-history length of Stratford's x') varies linearly across the span from
  the fuselage side of the fairing (y <= R) to its wing side (y >= R + ``fairing_reach_wing_m``),
  as in the dissertation. By default (``laminar="traced"``, :func:`laminar_blend`) the two end
  values are streamline integrals ∫ (V/Vmax)⁵ ds, recomputed with the other Stratford
  parameters and so for each design angle: along the fuselage from the nose stagnation point
  to the pressure minimum upstream of the fairing's fuselage border above mid-chord, and from
  the wing's stagnation line to the minimum upstream of the fairing's wing border at
  mid-chord, each with that streamline's own Vmax (the recovery per streamline measures
  Cp,min on the same streamline). On the original shape: fuselage 0.47 m (0°) and 1.81 m
  (8°), wing 0.30 m and 0.026 m; G_M(0°, 8°) = 0.431 / 0.750 before the taper (first-order
  fit; 0.204 / 0.397 with the defaults, bullet above). ``laminar="fixed"`` keeps one
  law for both angles, the earlier defaults 0.12 m and 0.013 m: the 8° integrals with the
  region's Vmax (the wing's suction peak, −3.11, so the fuselage's (V/Vmax)⁵ is about 0.03),
  G_M = 0.392 / 0.527 before the taper.
- G_crit = 0.50, a0 = 50, no Heaviside weight: the dissertation's.

The fairing patch: what u and v mean
-----------------------------------
The junction loop (the wing-root intersection, a closed curve around the root section on the
fuselage) is the line u = 0.5.

- u runs across the junction, from the fuselage to the wing. On the fuselage, u = 0.5 (1 − ρ)
  with ρ the distance of a node from the junction loop in the unrolled fuselage surface
  (axial x, girth arc σ), scaled by ``fairing_reach_axial_m`` along x and
  ``fairing_reach_girth_m`` along σ: the fuselage border u = 0 is the curve ρ = 1 around the
  root, that far ahead of the leading edge, behind the trailing edge, above and below the wing.
  On the wing, u = 0.5 + 0.5 (y − y_root)/``fairing_reach_wing_m`` along each generator
  (the wing border u = 1 is that far outboard of the root).
- v runs once around the loop, in proportion to its arc length: from a *seam* on the lower
  surface at chord parameter ``fairing_seam_xi`` forwards along the lower surface, round the
  leading edge, along the upper surface to the trailing edge and along the lower surface back
  to the seam. A fuselage node takes the v of its nearest point on the loop; a wing node that
  of its generator's root node.

Deformation vectors d_i = τ_u(u) τ_v(v) ĝ_i:

- ĝ: the unit generator of the wing surface through the node (wing nodes) or through the
  node's nearest point on the junction loop (fuselage nodes) — spanwise, along the leading edge
  at the leading edge and along the trailing edge at the trailing edge (the ruled wing surface
  contains them exactly, so moving a wing node along ĝ keeps it on the wing: the wing keeps
  its shape, and the junction slides along it).
- τ_u = 16 u² (1 − u)² (Eq. 4.5). On the fuselage half (u <= 0.5) this is the dissertation's
  taper: zero with zero slope at the fuselage border, tangent to the fixed fuselage. On the wing
  half it is its mirror image: since d is tangent to the wing there it does not change the
  shape at all, only spreads the wing nodes between the moved junction and the fixed wing
  border, so that the patch border stays where it is and no panel folds (with |h| <= 0.4 m this
  needs ``fairing_reach_wing_m`` >= 0.62 m, checked).
- τ_v = 1 except within ``fairing_seam_band`` of the seam, where it falls to zero with zero
  slope (Eq. 4.5 again, on the band): the Bernstein surface is not periodic in v, so the two
  ends of the loop meet at the seam with different control points; pinning the seam keeps the
  surface continuous (and C¹) there. The seam sits on the lower surface, where the flow
  accelerates or is nearly uniform at both design angles; the upper surface, the leading edge
  and the trailing edge are free.

Every patch border node (u = 0, u = 1, the seam) is therefore fixed, and no patch node lies on
y = 0 (the patch is far from the plane; their y component would be zeroed).

The wake
--------
Wake A: one strip per wing trailing-edge edge, upper/lower panels of that edge (Kutta). Wake B:
one strip per edge of the fuselage's attachment line (the intersection of the wake plane with
the fuselage, from the root trailing edge to the tail tip, which is a line of mesh nodes), each
copying the upper/lower pair of the root strip of wake A; together they fill the wake plane
between the fuselage and wake A's root strip, so the sheet has no gap and its only free edge
is the tip. All strips end on the line 30 chords (of the root chord) behind the trailing edge.
``Wake.te_nodes`` of every strip are its two upstream mesh nodes; ``wake_builder(nodes)``
translates each strip corner with its node (fixed strip directions and lengths).

Across the attachment line the body doublet jumps by μ_wake, as across the wing's trailing
edge, but the fuselage is smooth there: the least-squares stencils must not difference across
it. :func:`solver.surface.build_stencil` takes the wake for that (its ``te_nodes`` lines are
barriers), and :class:`solver.analysis.Evaluator` passes it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np

from solver.deformation import Deformation, Patch, taper_two_sided
from solver.problem import (
    CostSettings,
    DesignProblem,
    FlowConditions,
    LaminarLength,
    StratfordSettings,
)
from solver.wake import Wake
from solver.wing import parse_naca4

from .case import Case, CutLine, DisplayHints
from .junction_mesh import JunctionGeometry, JunctionMesh, MeshResolution, build_junction_mesh
from .params import NON_NEGATIVE, POSITIVE, Range, check_params
from .singular_edges import stratford_region_near_edges

NAME = "wing_fuselage"
SYMMETRY = ("y",)
PATCH_NAME = "fairing"

#: Samples per side of the dense junction loop used for the patch coordinates.
N_LOOP_PER_SIDE = 240
#: Smallest wing reach of the patch for which the tapered wing nodes cannot fold at |h| = bound:
#: the wing nodes keep their order when 2 reach > max|dτ/du| · bound, max|dτ/du| = 3.08 on the
#: wing half (at u = (3 + √3)/6).
MAX_TAPER_SLOPE = 3.08


# --- parameters ----------------------------------------------------------------------------
#: |α| < 20°: beyond it the flow is no longer the attached potential flow the method assumes.
_ATTACHED = Range(
    -20.0, 20.0, lo_open=True, hi_open=True, why="° (beyond 20° the flow is no longer attached)"
)


@dataclass(frozen=True)
class Params:
    """Parameters of the wing–fuselage case (JSON-friendly; units in the names).

    Geometry (:mod:`static_cases.junction_mesh`)
        fuselage_length_m, fuselage_radius_m : L and R of the fuselage
        nose_length_m, tail_length_m : the ellipsoidal nose and the tail cone (the wing root
            must lie on the cylinder between them)
        wing_le_x_m : leading edge at the centre line of the planform
        wing_root_chord_m, wing_tip_chord_m : chord at the centre line and at the tip
        wing_semi_span_m : centre line to tip
        naca : NACA 4-digit section (cambered, e.g. "4412" or "2412")
    Mesh
        n_chordwise, n_spanwise : wing panels per surface and wing strips
        n_fuselage_above, n_fuselage_below : fuselage rows above and below the wing
        n_fuselage_ahead, n_fuselage_behind : fuselage stations ahead of and behind the root
    Wake
        wake_length_chords : strip length in root chords (30 in the dissertation)
    Flow
        speed_m_s, nu_m2_s : U and air's ν; alpha1_deg, alpha2_deg : the two design angles
        angle_weight : w of Eq. 4.6
    Fairing patch (see the module docstring for u, v and d)
        n_control_around, n_control_spanwise : control points along v and along u (12 × 4)
        control_bound_m : |k| <= this (0.4 m)
        fairing_reach_axial_m, fairing_reach_girth_m : patch extent on the fuselage ahead
            of / behind the root and above / below it
        fairing_reach_wing_m : patch extent along the wing from the root
        fairing_seam_xi : chord parameter of the seam on the lower surface
        fairing_seam_band : share of the loop over which d is tapered to zero at the seam
    Stratford (Eqs. 3.35–3.40)
        g_crit, a0 : 0.50 and 50
        stratford_surface : "upper" (the fairing panels above the wing, default) or "both"
        stratford_edges : "tapered" (default: G left out within 3 % of the local chord of the
            trailing edge and the junction and tapered to full weight at 15 %,
            :mod:`static_cases.singular_edges`, the mesh-converged constraint) or "full" (every
            region panel at full weight: the dissertation's set-up, not mesh-converged)
        laminar : "traced" (default: L_lam from streamlines per design angle, laminar_blend)
            or "fixed" (the two lengths below at every angle)
        laminar_length_fuselage_m, laminar_length_wing_m : with laminar = "fixed", L_lam at the
            fuselage (y <= R) and at the wing side of the patch (y >= R + fairing_reach_wing_m),
            linear between
    """

    fuselage_length_m: float = 7.0
    fuselage_radius_m: float = 0.55
    nose_length_m: float = 1.2
    tail_length_m: float = 2.6
    wing_le_x_m: float = 2.4
    wing_root_chord_m: float = 1.8
    wing_tip_chord_m: float = 1.1
    wing_semi_span_m: float = 4.5
    naca: str = "4412"
    n_chordwise: int = 14
    n_spanwise: int = 16
    n_fuselage_above: int = 8
    n_fuselage_below: int = 8
    n_fuselage_ahead: int = 14
    n_fuselage_behind: int = 15
    wake_length_chords: float = 30.0
    speed_m_s: float = 35.0
    nu_m2_s: float = 1.5e-5
    alpha1_deg: float = 0.0
    alpha2_deg: float = 8.0
    angle_weight: float = 0.5
    n_control_around: int = 12
    n_control_spanwise: int = 4
    control_bound_m: float = 0.4
    fairing_reach_axial_m: float = 0.6
    fairing_reach_girth_m: float = 0.35
    fairing_reach_wing_m: float = 0.8
    fairing_seam_xi: float = 0.5
    fairing_seam_band: float = 0.12
    g_crit: float = 0.5
    a0: float = 50.0
    stratford_surface: Literal["upper", "both"] = "upper"
    stratford_edges: Literal["tapered", "full"] = "tapered"
    laminar_length_fuselage_m: float = 0.12
    laminar_length_wing_m: float = 0.013
    laminar: Literal["traced", "fixed"] = "traced"

    RANGES: ClassVar[dict[str, Range]] = {
        "fuselage_length_m": POSITIVE,
        "fuselage_radius_m": POSITIVE,
        "nose_length_m": POSITIVE,
        "tail_length_m": POSITIVE,
        "wing_le_x_m": POSITIVE,
        "wing_root_chord_m": POSITIVE,
        "wing_tip_chord_m": POSITIVE,
        "wing_semi_span_m": POSITIVE,
        "n_chordwise": Range(4),
        "n_spanwise": Range(4),
        "n_fuselage_above": Range(4),
        "n_fuselage_below": Range(4),
        "n_fuselage_ahead": Range(4),
        "n_fuselage_behind": Range(4),
        "wake_length_chords": POSITIVE,
        "speed_m_s": POSITIVE,
        "nu_m2_s": POSITIVE,
        "alpha1_deg": _ATTACHED,
        "alpha2_deg": _ATTACHED,
        "angle_weight": Range(0.0, 1.0),
        "n_control_around": Range(2, why=" (the patch needs at least 2 × 2 control points)"),
        "n_control_spanwise": Range(2, why=" (the patch needs at least 2 × 2 control points)"),
        "control_bound_m": POSITIVE,
        "fairing_reach_axial_m": POSITIVE,
        "fairing_reach_girth_m": POSITIVE,
        "fairing_reach_wing_m": POSITIVE,
        "fairing_seam_xi": Range(0.05, 0.95),
        "fairing_seam_band": Range(0.0, 0.25, lo_open=True),
        "g_crit": POSITIVE,
        "a0": POSITIVE,
        "laminar_length_fuselage_m": NON_NEGATIVE,
        "laminar_length_wing_m": NON_NEGATIVE,
    }

    def __post_init__(self) -> None:
        check_params(self)
        m, _, _ = parse_naca4(self.naca)  # raises on a malformed code
        if m == 0:
            raise ValueError(
                f"naca must be a cambered section (the case is about a non-symmetric airfoil, "
                f"whose trailing-edge bisector sets the wake plane); got {self.naca!r}: use e.g. "
                f"'4412' or '2412'."
            )
        if self.wing_tip_chord_m > self.wing_root_chord_m:
            raise ValueError(
                f"wing_tip_chord_m ({self.wing_tip_chord_m}) must not exceed wing_root_chord_m "
                f"({self.wing_root_chord_m}): the planform tapers towards the tip."
            )
        if self.wing_semi_span_m <= self.fuselage_radius_m + self.fairing_reach_wing_m:
            raise ValueError(
                f"the wing (semi-span {self.wing_semi_span_m} m) must reach beyond the fairing "
                f"(fuselage radius {self.fuselage_radius_m} m + fairing_reach_wing_m "
                f"{self.fairing_reach_wing_m} m)."
            )
        if self.n_control_around > 2 * self.n_chordwise or self.n_control_spanwise > 8:
            raise ValueError(
                f"{self.n_control_around} × {self.n_control_spanwise} control points are more "
                f"than the patch's nodes resolve (at most 2 n_chordwise = {2 * self.n_chordwise} "
                f"around and 8 spanwise): refine the mesh or use fewer."
            )
        if self.fairing_reach_wing_m * 2.0 <= MAX_TAPER_SLOPE * self.control_bound_m:
            raise ValueError(
                f"fairing_reach_wing_m = {self.fairing_reach_wing_m} m is too short for control "
                f"points of ±{self.control_bound_m} m: the wing nodes of the patch could fold. "
                f"Use at least {MAX_TAPER_SLOPE * self.control_bound_m / 2:.2f} m or a smaller "
                f"control_bound_m."
            )
        if self.fairing_reach_girth_m >= 0.5 * np.pi * self.fuselage_radius_m:
            raise ValueError(
                f"fairing_reach_girth_m ({self.fairing_reach_girth_m} m) must stay below a "
                f"quarter of the fuselage girth ({0.5 * np.pi * self.fuselage_radius_m:.3f} m): "
                f"the patch may not reach the symmetry plane."
            )

    @property
    def geometry(self) -> JunctionGeometry:
        return JunctionGeometry(
            self.fuselage_length_m,
            self.fuselage_radius_m,
            self.nose_length_m,
            self.tail_length_m,
            self.wing_le_x_m,
            self.wing_root_chord_m,
            self.wing_tip_chord_m,
            self.wing_semi_span_m,
            self.naca,
        )

    @property
    def resolution(self) -> MeshResolution:
        return MeshResolution(
            self.n_chordwise,
            self.n_spanwise,
            self.n_fuselage_above,
            self.n_fuselage_below,
            self.n_fuselage_ahead,
            self.n_fuselage_behind,
        )


# --- wake --------------------------------------------------------------------------------------
def build_junction_wake(jm: JunctionMesh, length_m: float) -> Wake:
    """Wake A behind the wing and wake B behind the fuselage (see the module docstring).

    Strip corners c1, c2 are the strip's upstream nodes (c1 the outboard/upstream one, so that
    the normal (c3 − c1) × (c4 − c2) points up), c4, c3 their far points on the line
    ``length_m`` behind the trailing edge along the wake direction. Every strip is one panel.
    """
    g = jm.geometry
    x = jm.mesh.nodes
    d = g.wake_direction
    te = jm.te_node_idx  # root .. tip
    att = jm.attachment_node_idx  # root trailing edge .. tail tip

    # far point of each upstream node: on the wake plane, length_m behind the trailing-edge line
    def far(nodes_idx):
        p = x[nodes_idx]
        back = (p[:, 0] - g.te_x(p[:, 1])) / d[0]  # distance already behind the TE line
        return p + (length_m - back)[:, None] * d[None, :]

    a_first = np.stack([te[1:], te[:-1]], axis=1)  # outboard, inboard
    b_first = np.stack([att[:-1], att[1:]], axis=1)  # upstream, downstream
    first = np.vstack([a_first, b_first])
    corners = np.stack([x[first[:, 0]], x[first[:, 1]], far(first[:, 1]), far(first[:, 0])], axis=1)
    n_a, n_b = len(a_first), len(b_first)
    upper = np.concatenate([jm.upper_te_panel_idx, np.full(n_b, jm.upper_te_panel_idx[0])])
    lower = np.concatenate([jm.lower_te_panel_idx, np.full(n_b, jm.lower_te_panel_idx[0])])
    return Wake(
        corners,
        upper,
        lower,
        first,
        strip_idx=np.arange(n_a + n_b),
        is_wake_b=np.concatenate([np.zeros(n_a, bool), np.ones(n_b, bool)]),
        anchor_points=x[first],
    )


# --- the fairing patch ---------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class FairingPatch:
    """The fairing patch and the quantities behind it.

    patch : Patch
    node_uv : (n_nodes, 2) float, (u, v) of every mesh node (NaN off the patch's reach)
    loop_points_m : (m, 3) float, the dense junction loop from the seam (v = arc fraction)
    """

    patch: Patch
    node_uv: np.ndarray
    loop_points_m: np.ndarray


def _dense_loop(g: JunctionGeometry, seam_xi: float):
    """The junction loop from the seam: lower forwards, upper aft, lower forwards to the seam.

    Returns points (m, 3), generators (m, 3), v (m,) in [0, 1] by arc length.
    """
    t = 0.5 * (1.0 - np.cos(np.linspace(0.0, np.pi, N_LOOP_PER_SIDE + 1)))
    xi_fore = seam_xi * (1.0 - t)  # seam → LE on the lower surface
    xi_aft = 1.0 - (1.0 - seam_xi) * t  # TE → seam on the lower surface
    xi = np.concatenate([xi_fore, t[1:], xi_aft[1:]])
    upper = np.concatenate(
        [np.zeros(len(xi_fore), bool), np.ones(len(t) - 1, bool), np.zeros(len(xi_aft) - 1, bool)]
    )
    pts = g.root_points(xi, upper)
    gen = g.generator(xi, upper)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    return pts, gen, arc / arc[-1]


def _unrolled(g: JunctionGeometry, pts: np.ndarray) -> np.ndarray:
    """(k, 2) [m]: (x, σ) of points on the fuselage, σ = r (θ − 90°) the girth arc from the side."""
    theta = g.fuselage_theta(pts)
    return np.stack([pts[:, 0], g.radius(pts[:, 0]) * (theta - 0.5 * np.pi)], axis=1)


def _nearest_on_polyline(p: np.ndarray, a: np.ndarray):
    """Distance (k,), segment (k,) and fraction along it (k,) of points p (k, 2) to polyline a."""
    seg = a[1:] - a[:-1]  # (m-1, 2)
    rel = p[:, None, :] - a[None, :-1, :]
    length2 = np.sum(seg * seg, axis=1)
    t = np.clip(np.sum(rel * seg[None], axis=2) / length2[None], 0.0, 1.0)
    dist2 = np.sum((rel - t[..., None] * seg[None]) ** 2, axis=2)
    j = np.argmin(dist2, axis=1)
    rows = np.arange(len(p))
    return np.sqrt(dist2[rows, j]), j, t[rows, j]


def build_fairing_patch(jm: JunctionMesh, p: Params) -> FairingPatch:
    """The fairing patch of ``p`` on the junction mesh (u, v and d: see the module docstring)."""
    g = jm.geometry
    mesh = jm.mesh
    x = mesh.nodes
    loop, loop_gen, loop_v = _dense_loop(g, p.fairing_seam_xi)
    scale = np.array([p.fairing_reach_axial_m, p.fairing_reach_girth_m])
    loop_2d = _unrolled(g, loop) / scale

    uv = np.full((mesh.n_nodes, 2), np.nan)
    gen = np.zeros((mesh.n_nodes, 3))

    # --- the junction loop (u = 0.5) and the fuselage (u < 0.5): nearest point on the loop ---
    root = jm.root_node_idx
    fus_nodes = np.unique(np.concatenate([jm.fuselage_upper_idx.ravel(), jm.fuselage_lower_idx.ravel()]))
    on_fuselage = np.setdiff1d(fus_nodes, root)
    cand = on_fuselage[
        (x[on_fuselage, 0] > loop[:, 0].min() - p.fairing_reach_axial_m)
        & (x[on_fuselage, 0] < loop[:, 0].max() + p.fairing_reach_axial_m)
    ]
    for nodes_idx, is_root in ((cand, False), (root, True)):
        rho, j, t = _nearest_on_polyline(_unrolled(g, x[nodes_idx]) / scale, loop_2d)
        v = loop_v[j] + t * (loop_v[j + 1] - loop_v[j])
        if is_root:
            keep = np.ones(len(nodes_idx), bool)
            u = np.full(len(nodes_idx), 0.5)
            ghat = g.generator(jm.section_xi, jm.section_upper)
        else:
            keep = rho < 1.0
            u = 0.5 * (1.0 - rho)
            ghat = (1.0 - t)[:, None] * loop_gen[j] + t[:, None] * loop_gen[j + 1]
            ghat /= np.linalg.norm(ghat, axis=1)[:, None]
        uv[nodes_idx[keep]] = np.stack([u, v], axis=1)[keep]
        gen[nodes_idx[keep]] = ghat[keep]

    # --- the wing (u > 0.5): along each generator from its root node ---------------------------
    y_root = x[root, 1]
    v_root = uv[root, 1]
    for s in range(1, jm.wing_node_idx.shape[1]):
        idx = jm.wing_node_idx[:, s]
        u = 0.5 + 0.5 * (x[idx, 1] - y_root) / p.fairing_reach_wing_m
        keep = u < 1.0
        if not np.any(keep):
            break
        uv[idx[keep], 0] = u[keep]
        uv[idx[keep], 1] = v_root[keep]
        gen[idx[keep]] = g.generator(jm.section_xi, jm.section_upper)[keep]

    # --- tapers: Eq. 4.5 across the junction, and to zero at the seam ---------------------------
    has = ~np.isnan(uv[:, 0])
    u, v = uv[has, 0], uv[has, 1]
    band = p.fairing_seam_band
    tau_v = np.where(
        v < band,
        taper_two_sided(0.5 * v / band),
        np.where(v > 1.0 - band, taper_two_sided(0.5 * (1.0 - v) / band), 1.0),
    )
    tau = taper_two_sided(u) * tau_v
    vec = tau[:, None] * gen[has]
    # nodes on the symmetry plane stay on it (none should be within reach; kept for safety)
    vec[np.abs(x[has, 1]) <= 1e-12 * mesh.size, 1] = 0.0
    moving = tau > 0.0
    node_idx = np.nonzero(has)[0][moving]
    patch = Patch(
        PATCH_NAME,
        node_idx,
        uv[node_idx],
        vec[moving],
        p.n_control_spanwise,
        p.n_control_around,
        -p.control_bound_m,
        p.control_bound_m,
    )
    return FairingPatch(patch, uv, loop)


# --- the case -------------------------------------------------------------------------------------
def laminar_blend(mesh, g: JunctionGeometry, p: Params) -> LaminarLength:
    """L_lam traced per design angle (issue 10, Section 4.3.1), linear across the span from the
    fuselage side of the fairing (y <= R) to its wing side (y >= R + ``fairing_reach_wing_m``).

    Fuselage group: the streamline through the fuselage above the root at mid-chord, at the
    fairing's girth border (from the nose stagnation point along the fuselage). Wing group:
    the streamline through the upper surface at mid-chord at the fairing's wing border (from
    the wing's stagnation line). Each length is the seed panel's own L_lam as the recovery per
    streamline measures it (solver.stratford.blended_laminar_lengths: from the attachment to the
    pressure minimum upstream of the seed, with that minimum's Vmax). Both seeds are on the
    upper side, as the default Stratford region (``stratford_surface="upper"``); with "both"
    the lower-surface panels use the same law.
    Each seed is the centroid of the nearest panel of its group, so it lies on the surface.
    """
    R, reach = p.fuselage_radius_m, p.fairing_reach_wing_m
    c = mesh.centroids
    root_mid = g.wing_point(np.array([0.5]), True, R)[0]
    phi = np.arcsin(np.clip(root_mid[2] / R, -1.0, 1.0)) + p.fairing_reach_girth_m / R
    fuselage_seed = np.array([root_mid[0], R * np.cos(phi), R * np.sin(phi)])
    wing_seed = g.wing_point(np.array([0.5]), True, R + reach)[0]

    def snapped(point, group: str) -> tuple[float, float, float]:
        idx = mesh.panels_in_group(group)
        nearest = idx[np.argmin(np.linalg.norm(c[idx] - point, axis=1))]
        return tuple(float(v) for v in c[nearest])  # type: ignore[return-value]

    t = np.clip((c[:, 1] - R) / reach, 0.0, 1.0)
    return LaminarLength(
        "blend",
        seed_groups_m=((snapped(fuselage_seed, "fuselage"),), (snapped(wing_seed, "wing"),)),
        panel_weights=tuple(map(tuple, np.stack([1.0 - t, t], axis=1).tolist())),
    )


def _section_line(g: JunctionGeometry, y: float, n: int = 61) -> np.ndarray:
    """(2n − 1, 3): a wing section at span y from the TE along the lower side to the LE and back."""
    t = 0.5 * (1.0 - np.cos(np.linspace(0.0, np.pi, n)))
    lower = g.wing_point(t[::-1], False, y)
    upper = g.wing_point(t[1:], True, y)
    return np.vstack([lower, upper])


#: The indented start shape's control points as a fraction of the bound (see build).
INDENTED_START_FRACTION = 0.5


def build(params: Params = Params()) -> Case:
    """The wing–fuselage case (dissertation Section 4.3) for ``params``.

    Raises
    ------
    ValueError
        Parameters out of range (:class:`Params`) or a geometry the mesh cannot represent
        (:func:`static_cases.junction_mesh.check_geometry`).
    """
    if not isinstance(params, Params):
        raise ValueError(f"params must be a wing_fuselage.Params; got {type(params).__name__}.")
    p = params
    g = p.geometry
    jm = build_junction_mesh(g, p.resolution)
    fairing = build_fairing_patch(jm, p)  # node-based: unchanged by the triangulation below
    # every fuselage quad the patch can move becomes two planar triangles (junction_mesh:
    # "Planar panels near the junction"); the wing quads are planar whatever k
    moves = np.zeros(jm.mesh.n_nodes, bool)
    moves[fairing.patch.node_idx] = True
    corner_moves = np.where(jm.mesh.panels >= 0, moves[np.maximum(jm.mesh.panels, 0)], False)
    fuselage = jm.mesh.group_idx == jm.mesh.group_names.index("fuselage")
    jm = jm.with_triangles(np.nonzero(corner_moves.any(axis=1) & fuselage)[0])
    mesh = jm.mesh

    wake = build_junction_wake(jm, p.wake_length_chords * p.wing_root_chord_m)
    deformation = Deformation(mesh, (fairing.patch,))
    deformation.check_symmetry_planes(SYMMETRY)
    fairing_panels = deformation.moving_panel_idx
    if p.stratford_surface == "upper":
        stratford_panels = fairing_panels[jm.panel_side[fairing_panels] > 0]
    else:
        stratford_panels = fairing_panels
    # G does not converge next to the trailing edge and the junction (static_cases.singular_edges)
    stratford_weights: np.ndarray | None = None
    edge_panels: np.ndarray | None = None
    if p.stratford_edges == "tapered":
        local_chords = g.chord(np.maximum(mesh.centroids[:, 1], g.fuselage_radius_m))
        stratford_panels, stratford_weights, edge_panels = stratford_region_near_edges(
            stratford_panels,
            mesh.centroids,
            local_chords,
            trailing_edges=[mesh.nodes[jm.te_node_idx]],
            junctions=[fairing.loop_points_m],
        )

    R = p.fuselage_radius_m
    flow = FlowConditions(alphas_deg=(p.alpha1_deg, p.alpha2_deg), speed_m_s=p.speed_m_s, nu_m2_s=p.nu_m2_s)
    stratford = StratfordSettings(
        g_crit=p.g_crit,
        a0=p.a0,
        heaviside=None,
        region_idx=stratford_panels,
        panel_weights=stratford_weights,
        edge_idx=edge_panels,
        laminar=laminar_blend(mesh, g, p)
        if p.laminar == "traced"
        else LaminarLength(
            "linear",
            values_m=(p.laminar_length_fuselage_m, p.laminar_length_wing_m),
            span_range_m=(R, R + p.fairing_reach_wing_m),
            span_axis=1,
        ),
    )
    problem = DesignProblem(
        mesh=mesh,
        symmetry=SYMMETRY,
        deformation=deformation,
        flow=flow,
        cost=CostSettings(angle_weight=p.angle_weight),
        stratford=stratford,
        constraints=(),
        wake_builder=wake.with_nodes,
    )

    # --- reference quantities: the trapezoid stretched to the centre line (both sides) -------
    cr, ct, b2 = p.wing_root_chord_m, p.wing_tip_chord_m, p.wing_semi_span_m
    taper = ct / cr
    s_ref = b2 * (cr + ct)
    mac = 2.0 / 3.0 * cr * (1.0 + taper + taper**2) / (1.0 + taper)
    # the first view fills with the fuselage and the inner half of the wing, where the junction
    # fairing is: framed on the whole span the junction would be a few pixels across (issue 16)
    reach = 0.5 * b2
    display = DisplayHints(
        frame_box_m=((-1.0, -reach, -2.0 * R), (p.fuselage_length_m + 1.0, reach, 2.0 * R)),
        camera_position_m=(0.1 * p.fuselage_length_m, 1.6 * b2, 1.1 * b2),
        look_at_m=(0.5 * p.fuselage_length_m, 0.35 * b2, 0.0),
        up=(0.0, 0.0, 1.0),
        slider_range_m=(-p.control_bound_m, p.control_bound_m),
        bias_presets_per_m=(0.0,),
    )
    cut_lines = (
        CutLine(_section_line(g, R + 0.1 * cr), "wing root section (0.1 root chords outboard)"),
        CutLine(_section_line(g, 0.5 * (R + b2)), "mid exposed span section"),
    )
    extra = {
        "junction_mesh": jm,
        "wake": wake,
        "fairing_panel_idx": fairing_panels,
        "stratford_panel_idx": stratford_panels,
        "node_uv": fairing.node_uv,
        "junction_loop_m": fairing.loop_points_m,
        "wake_slope_deg": float(np.degrees(np.arctan(g.wake_slope))),
        "reynolds_root_chord": p.speed_m_s * cr / p.nu_m2_s,
        "wetted_area_m2": float(2.0 * mesh.areas.sum()),
        # A second initial shape (Section 4.3 found that the start decides which optimum is
        # reached; its own two families start from the w = 0 and w = 1 optima, a sweep with
        # --start RUN_ID: docs/sweeps.md):
        # every control point at −INDENTED_START_FRACTION of the bound, the fuselage pressed in
        # along the span around the whole root (half the bound: inside the range every design
        # of which is a valid mesh). `workbench optimise wing_fuselage --start indented`.
        "start_shapes": {
            "indented": np.full(deformation.n_design, -INDENTED_START_FRACTION * p.control_bound_m)
        },
    }
    return Case(
        name=NAME,
        title="Wing–fuselage junction fairing (dissertation Section 4.3)",
        problem=problem,
        display=display,
        reference_length_m=cr,
        reference_speed_m_s=p.speed_m_s,
        s_ref_m2=s_ref,
        c_ref_m=mac,
        b_ref_m=2.0 * b2,
        moment_ref_m=(g.quarter_chord_x_m, 0.0, 0.0),
        cut_lines=cut_lines,
        params=p,
        notes=(
            f"Mid wing (NACA {p.naca}, chords {cr:g}/{ct:g} m, semi-span {b2:g} m) on a "
            f"{p.fuselage_length_m:g} m fuselage of radius {R:g} m, no tail; {p.speed_m_s:g} m/s "
            f"(Re = {p.speed_m_s * cr / p.nu_m2_s:.2g} on the root chord), α = "
            f"{p.alpha1_deg:g}° and {p.alpha2_deg:g}°, w = {p.angle_weight:g}; symmetry y = 0; "
            f"wake A behind the wing, wake B behind the fuselage, {p.wake_length_chords:g} root "
            f"chords. {p.resolution.n_panels} quadrilateral-equivalent panels on the half "
            f"model. Fairing patch of "
            f"{p.n_control_around} × {p.n_control_spanwise} control points (around × spanwise), "
            f"±{p.control_bound_m:g} m, d along the wing's generators (span, LE, TE), Eq. 4.5 "
            f"taper; Stratford G_M ≤ {p.g_crit:g} (a0 = {p.a0:g}) on the fairing "
            f"({'above the wing' if p.stratford_surface == 'upper' else 'both surfaces'}), "
            f"{len(stratford_panels)} panels; the patch's fuselage quads split into planar "
            f"triangles ({mesh.n_panels} panels in all); L_lam "
            + (
                "traced per design angle, linear from the fuselage to the wing."
                if p.laminar == "traced"
                else f"from {p.laminar_length_fuselage_m:g} m (fuselage) to "
                f"{p.laminar_length_wing_m:g} m (wing)."
            )
        ),
        extra=extra,
    )
