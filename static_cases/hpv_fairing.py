"""Human-powered vehicle fairing: the dissertation's test case 1 (Section 4.2), the default case.

What comes from the dissertation (docs/theory.md section 10 and Section 4.2)
-----------------------------------------------------------------------
- A closed streamlined fairing 2.5 m long around a recumbent rider lying inside, feet first;
  the wheels (and their fairings) are left out.
- 90 km/h (25 m/s) in air, ν = 1.5e-5 m²/s: Re = U L / ν ≈ 4.2·10⁶; α = 0; bilateral symmetry
  plane y = 0 and a ground plane z = 0 (images, docs/theory.md section 3); no wake (a non-lifting,
  symmetric body at α = 0).
- 720 panels on the half body (the dissertation's mesh-convergence choice).
- The whole fairing is one patch with 12 × 7 control points (12 streamwise), unbounded.
- d along the surface normal, normalised in the middle of the body and tapered to zero toward
  nose and tail with 16 u² (1 − u)² (Eq. 4.5, two-sided in the streamwise u), so nose and tail
  stay where they are and the length is kept.
- Constraint points around the rider and the mechanics where the surface may not contract
  (h ≥ 0, Eq. 3.26; free to expand everywhere).
- Stratford G_M ≤ 0.35 with a0 = 130 and the soft Heaviside weight a1 = 0.2, a2 = 0.01
  (Eqs. 3.35–3.40); one L_lam averaged over three equally spaced surface streamlines from the
  nose (``LaminarLength("streamlines")`` with three seeds near the nose at different heights).
- Bias presets b = 0, −0.1, −0.2 1/m (Eq. 3.34; Fig. 4.7).

The dissertation's own geometry is not available: the shape below is this project's, a
Varna/Aerovelo-like low racer with the proportions above.

Geometry
--------
Axes: x downstream from the nose (x = 0) to the tail (x = L), y to starboard, z up from the
road (z = 0, the ground plane). With ξ = x / L the body is given by three profiles,

- the half-width w(ξ) (plan view),
- the top z_top(ξ) and the bottom z_bot(ξ) (side view),

each a single smooth hump (:class:`Hump`): a power-law forebody f_m (2s − s²)^q, s = ξ/ξ_m,
joined with equal value, slope (0) and curvature at its extremum ξ_m to a quartic afterbody
that ends with a given value and slope at the tail. The nose is a point (all three profiles
start there; q = 0.5 would make it round, q = 1 pointed). Width and top peak between the
rider's hips and shoulders (``max_width_x_frac``, ``max_height_x_frac``; the afterbody still
clears the helmet), the bottom is lowest under the seat (``lowest_x_frac``),
``ground_clearance_m`` above the road;
nose point and tail are at different heights, so the side view is cambered. The width closes
to zero at the tail with the half-angle ``tail_plan_angle_deg`` while top and bottom stay
``tail_edge_height_m`` apart: the tail is a short vertical knife edge in the symmetry plane,
as on many HPV fairings, meshed with quads. Why not a point: with ``n_girth`` = 18 panels
around the half girth, the fan of triangles at a pointed tail would have the aspect ratio
n_girth / (half girth / distance to the tip) ≈ 18 / (tan β_top + tan β_bottom), 15 to 50 for
tail angles β between 30° and 10°. The ends of the knife edge are corners of the side view;
where top and bottom meet the edge steeply, or the edge is short, the potential flow has
suction peaks there that grow with mesh refinement. At 720 panels a 0.12 m edge met at 20°
(top) and 12° (bottom) has Cp ≈ −1.06 at its top corner, which then is the body's Cp_min
and moves the Stratford recovery start x_m onto the tail; the default 0.20 m edge met at 10°
and 8° keeps Cp ≥ 0.01 over the last 5 % of the length (−0.11 at 1620 panels, −0.20 at 2880)
against Cp_min ≈ −0.55 under the seat (ground effect). :class:`Params` therefore bounds the
edge height below and the tail angles above.

Stratford region: the panels over the last 5 % of the patch coordinate u (next to the tail
edge) are left out of G (``StratfordSettings.region_idx``). Their steep, corner-driven rise
of Cp below the Heaviside threshold a1 gives G ≈ 1.1 at the original shape (0.37 elsewhere),
and the taper leaves the design almost no authority there (16 u² (1 − u)² < 0.04), so
keeping them would make G_M ≤ 0.35 unreachable. The Heaviside weight of the dissertation
removes the high-pressure region along the edge itself (Cp > a1). With these two the
constraint is mesh-converged (docs/mesh_convergence.md): G_M(k = 0) = 0.342, 0.340, 0.339 on
720, 1425 and 2880 panels (cubic fit, recovery per streamline; −0.9 % from the default to 4×
the panels; F +1.8 %; with one recovery for the region 0.369, 0.367, 0.366).

Each cross-section is an "egg" of two half-ellipses with the common half-width w(ξ), joined
at the equator z_eq = z_bot + λ (z_top − z_bot) (λ = ``equator_frac``, the widest line of each
section): semi-axes λ h below and (1 − λ) h above, h = z_top − z_bot. Its full area is
π w h / 2.

Mesh and patch
--------------
Structured quads (:mod:`static_cases.structured`): ``n_streamwise`` panel rows from nose to
tail, ``n_girth`` panels around the half girth from the bottom (on y = 0) over the side to the
top (on y = 0), a triangle fan at the nose point and quads onto the tail edge. Stations are
spaced along the mean meridian (the curve of the equivalent radius, half girth / π) with a
spacing proportional to the local half girth where the section is small, so the panels stay
near square toward nose and tail; nodes on a ring are at equal arc length. Default:
40 × 18 = 720 panels. Open edges lie exactly on y = 0; normals point into the fluid.

Patch coordinates: u = mean-meridian arc length from the nose over its total (0 nose, 1 tail),
v = arc-length fraction around the ring (0 bottom, 1 top, both on y = 0). Deformation
vectors d = n̂ · 16 u² (1 − u)² with n̂ the node normals of :func:`solver.deformation.
node_normals` (their y component is zero on y = 0, so those nodes stay in the plane).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import ClassVar

import numpy as np

from solver.deformation import Deformation, Patch, node_normals, taper_two_sided
from solver.mesh import PanelMesh
from solver.problem import (
    ConstraintPoints,
    CostSettings,
    DesignProblem,
    FlowConditions,
    LaminarLength,
    StratfordSettings,
)

from .case import Case, CutLine, DisplayHints
from .params import POSITIVE, Range, check_params
from .structured import (
    arc_length_fractions,
    equidistributed,
    half_body_mesh,
    parameters_at_fractions,
)

NAME = "hpv_fairing"
SYMMETRY = ("y", "z")
PATCH_NAME = "fairing"

#: Parts of the rider and the mechanics the fairing must enclose: (name, (x, y, z) [m]) with
#: x from the nose, y ≥ 0 to starboard, z up from the road. A recumbent rider of about 1.80 m,
#: feet first, reclined about 30°, on a low racer with the bottom bracket in the nose. They
#: become the no-contraction points of the surface next to them.
RIDER_POINTS_M: tuple[tuple[str, tuple[float, float, float]], ...] = (
    ("toes, front of the pedal circle", (0.17, 0.07, 0.47)),
    ("toes, top of the pedal circle", (0.22, 0.08, 0.62)),
    ("chainring, lowest point", (0.34, 0.04, 0.30)),
    ("knee, top of the stroke", (0.78, 0.13, 0.80)),
    ("hip on the seat", (1.10, 0.16, 0.23)),
    ("elbow", (1.30, 0.24, 0.45)),
    ("shoulder", (1.45, 0.23, 0.65)),
    ("helmet, top", (1.62, 0.0, 0.93)),
    ("helmet, side", (1.62, 0.12, 0.82)),
    ("rear wheel, top of the tyre", (1.95, 0.04, 0.66)),
)
#: The smallest distance [m] between a rider point and the skin (measured in the cross-section,
#: from the section's centre outwards) that the geometry must leave.
MIN_RIDER_CLEARANCE_M = 0.02

#: Bounds on the tail that keep the corners at the ends of the tail edge benign (module docstring).
MIN_TAIL_EDGE_M = 0.10
MAX_TAIL_ANGLE_DEG = 20.0

#: Panels whose mean node u is above this are left out of the Stratford constraint: the
#: corners at the ends of the tail edge (module docstring), where the taper leaves the design
#: less than 4 % of its authority (16 u² (1 − u)² < 0.04).
STRATFORD_U_MAX = 0.95

#: Patch coordinate u of the three L_lam seed points (near the nose) and their girth fractions
#: v (below the equator, about at it, above it: three equally spaced streamlines).
SEED_U = 0.04
SEED_V = (0.25, 0.5, 0.75)

#: Station spacing: where the half girth P is below this share of its maximum, the spacing
#: shrinks in proportion to P (keeps panels near square toward nose and tail) ...
SPACING_GIRTH_SHARE = 0.6
#: ... but not below this share of the spacing in the middle (the nose is a point).
SPACING_FLOOR = 0.12
#: Samples of the fine grids that place stations and ring nodes (the nodes themselves are
#: evaluated on the analytic surface).
N_FINE_XI = 1601
N_FINE_THETA = 241


# --- parameters ----------------------------------------------------------------------------
_HUMP = Range(0.2, 0.8, why=" (a hump too close to nose or tail cannot be smooth)")
_STEEP = Range(
    0.0, MAX_TAIL_ANGLE_DEG, why=" (steeper tails make suction peaks at the ends of the tail edge)"
)


@dataclass(frozen=True)
class Params:
    """Parameters of the fairing case (JSON-friendly: floats, ints; units in the names).

    Geometry (see the module docstring)
        length_m, width_m, height_m : overall length, largest width, top minus lowest point
        ground_clearance_m : lowest point above the road (the ground plane z = 0)
        max_width_x_frac, max_height_x_frac, lowest_x_frac : x / L of the widest section,
            of the highest point and of the lowest point (under the seat)
        nose_z_frac, tail_z_frac : height of the nose point and of the middle of the tail
            edge above the lowest point, as a fraction of ``height_m``
        tail_edge_height_m : height of the vertical knife edge the tail closes to
        tail_plan_angle_deg : half-angle of the tail in plan view
        tail_top_angle_deg, tail_bottom_angle_deg : slope of the top (falling) and of the
            bottom (rising) where they meet the tail edge
        nose_exponent : q of the forebody (2s − s²)^q: 0.5 round, 1 pointed
        equator_frac : height of each section's widest line as a fraction of its height
    Mesh
        n_streamwise, n_girth : panel rows nose to tail and panels around the half girth
    Flow
        speed_km_h : 90 km/h in the dissertation; nu_m2_s : air
    Design (docs/theory.md sections 6–8)
        n_control_u, n_control_v : control points streamwise and around the girth (12 × 7)
        slider_range_m : the workbench sliders span ±this (the problem itself is unbounded)
        bias_per_m : b of F_b (Eq. 3.34); angle_weight : must be 0 (one design angle, α = 0)
        g_crit, a0, a1, a2 : Stratford limit, soft-maximum sharpness, Heaviside weight
    """

    length_m: float = 2.5
    width_m: float = 0.56
    height_m: float = 0.90
    ground_clearance_m: float = 0.10
    max_width_x_frac: float = 0.50
    max_height_x_frac: float = 0.50
    lowest_x_frac: float = 0.40
    nose_z_frac: float = 0.45
    tail_z_frac: float = 0.55
    tail_edge_height_m: float = 0.20
    tail_plan_angle_deg: float = 12.0
    tail_top_angle_deg: float = 10.0
    tail_bottom_angle_deg: float = 8.0
    nose_exponent: float = 0.6
    equator_frac: float = 0.45
    n_streamwise: int = 40
    n_girth: int = 18
    speed_km_h: float = 90.0
    nu_m2_s: float = 1.5e-5
    n_control_u: int = 12
    n_control_v: int = 7
    slider_range_m: float = 0.15
    bias_per_m: float = 0.0
    angle_weight: float = 0.0
    g_crit: float = 0.35
    a0: float = 130.0
    a1: float = 0.2
    a2: float = 0.01

    # Upper mesh limits keep the half body below ~20 000 panels (a dense 20 000² system is
    # 3.2 GB): beyond that the panel method no longer fits this kind of machine.
    RANGES: ClassVar[dict[str, Range]] = {
        "length_m": POSITIVE,
        "width_m": POSITIVE,
        "height_m": POSITIVE,
        "ground_clearance_m": POSITIVE,
        "max_width_x_frac": _HUMP,
        "max_height_x_frac": _HUMP,
        "lowest_x_frac": _HUMP,
        "nose_z_frac": Range(0.05, 0.95),
        "tail_z_frac": Range(0.05, 0.95),
        "tail_edge_height_m": Range(
            MIN_TAIL_EDGE_M,
            why=" m (a shorter edge turns its ends into sharp corners with spurious suction peaks; "
            "see the module docstring)",
        ),
        "tail_plan_angle_deg": Range(1.0, 45.0),
        "tail_top_angle_deg": _STEEP,
        "tail_bottom_angle_deg": _STEEP,
        "nose_exponent": Range(0.5, 1.0, why=" (0.5 round nose, 1 pointed)"),
        "equator_frac": Range(0.2, 0.8),
        "n_streamwise": Range(8, 400),
        "n_girth": Range(6, 100),
        "speed_km_h": POSITIVE,
        "nu_m2_s": POSITIVE,
        "n_control_u": Range(2),
        "n_control_v": Range(1),
        "slider_range_m": POSITIVE,
        "angle_weight": Range(
            0.0,
            0.0,
            why=" for the fairing: it has one design angle (α = 0; a sideslip would break the y = 0 "
            "symmetry plane)",
        ),
        "g_crit": POSITIVE,
        "a0": POSITIVE,
        "a2": POSITIVE,
    }

    def __post_init__(self) -> None:
        check_params(self)
        if self.width_m >= self.length_m or self.height_m >= self.length_m:
            raise ValueError(
                f"a streamlined fairing is longer than wide and high: length_m={self.length_m}, "
                f"width_m={self.width_m}, height_m={self.height_m}."
            )
        half_edge = 0.5 * self.tail_edge_height_m
        mid = self.tail_z_frac * self.height_m
        if mid - half_edge <= 0 or mid + half_edge >= self.height_m:
            raise ValueError(
                f"the tail edge ({self.tail_edge_height_m} m tall, centred "
                f"{mid:.3f} m above the lowest point) must lie strictly between the lowest "
                f"point and the top ({self.height_m} m): make it shorter or move tail_z_frac "
                f"toward 0.5."
            )
        if self.n_streamwise * self.n_girth > 20000:
            raise ValueError(
                f"n_streamwise × n_girth = {self.n_streamwise * self.n_girth} panels is more than "
                "20 000: choose a coarser mesh."
            )
        if self.n_control_u > self.n_streamwise or self.n_control_v > self.n_girth + 1:
            raise ValueError(
                f"more control points ({self.n_control_u} × {self.n_control_v}) than mesh "
                f"rings ({self.n_streamwise}) or ring nodes ({self.n_girth + 1}): refine the "
                f"mesh or use fewer control points."
            )

    @property
    def speed_m_s(self) -> float:
        return self.speed_km_h / 3.6


# --- profiles --------------------------------------------------------------------------------
@dataclass(frozen=True)
class Hump:
    """A smooth single-hump profile f(ξ) on [0, 1] [m], zero at the nose.

    Forebody (ξ ≤ ξ_m): f_m (2s − s²)^q, s = ξ / ξ_m (extremum f_m at ξ_m, slope 0 there,
    f ~ (2s)^q at the nose). Afterbody (ξ ≥ ξ_m): f_1 + (f_m − f_1) k(t), t = (ξ − ξ_m)/(1 − ξ_m),
    k = 1 + k2 t² + k3 t³ + k4 t⁴ with k2 matching the forebody curvature at ξ_m (C²), k(1) = 0
    and the end slope df/dx = ``end_slope`` (per metre, x = ξ L).

    Parameters
    ----------
    name : str, for messages
    x_max_frac : ξ_m
    f_max_m : f_m (> f_1 and > 0)
    f_end_m : f_1, the value at the tail (may be negative)
    end_slope : df/dx at the tail (≤ 0: falling)
    length_m : L
    exponent : q in [0.5, 1]
    """

    name: str
    x_max_frac: float
    f_max_m: float
    f_end_m: float
    end_slope: float
    length_m: float
    exponent: float

    @cached_property
    def afterbody_coefficients(self) -> tuple[float, float, float]:
        xm, q, fm, f1 = self.x_max_frac, self.exponent, self.f_max_m, self.f_end_m
        # forebody f'' at ξ_m in ξ units: f_m q (2s − s²)^(q−1) (−2) / ξ_m² at s = 1
        k2 = -q * fm * (1.0 - xm) ** 2 / (xm**2 * (fm - f1))
        sigma = self.end_slope * self.length_m * (1.0 - xm) / (fm - f1)
        # k(1) = 0: k3 + k4 = −1 − k2;  k'(1) = σ: 3 k3 + 4 k4 = σ − 2 k2
        k4 = sigma - 2.0 * k2 - 3.0 * (-1.0 - k2)
        k3 = -1.0 - k2 - k4
        return float(k2), float(k3), float(k4)

    def __call__(self, xi: np.ndarray) -> np.ndarray:
        """f(ξ) [m] for ξ in [0, 1] (any shape)."""
        xi = np.asarray(xi, dtype=float)
        xm = self.x_max_frac
        s = np.clip(xi / xm, 0.0, 1.0)
        t = np.clip((xi - xm) / (1.0 - xm), 0.0, 1.0)
        k2, k3, k4 = self.afterbody_coefficients
        fore = self.f_max_m * (s * (2.0 - s)) ** self.exponent
        aft = self.f_end_m + (self.f_max_m - self.f_end_m) * (1.0 + t * t * (k2 + t * (k3 + t * k4)))
        return np.where(xi <= xm, fore, aft)

    def check_single_hump(self) -> None:
        """Refuse an afterbody that is not monotonic (it would bulge or dip before the tail)."""
        k2, k3, k4 = self.afterbody_coefficients
        t = np.linspace(0.0, 1.0, 401)[1:]
        dk = t * (2.0 * k2 + t * (3.0 * k3 + 4.0 * k4 * t))
        if np.any(dk > 1e-12):
            raise ValueError(
                f"the {self.name} profile would not fall monotonically from its extremum at "
                f"x/L = {self.x_max_frac} to the tail (it bulges again at x/L ≈ "
                f"{self.x_max_frac + (1 - self.x_max_frac) * t[np.argmax(dk)]:.2f}): move the "
                f"extremum forward, or change the tail angles."
            )


@dataclass(frozen=True)
class FairingShape:
    """The analytic fairing: profiles, egg cross-sections, and the quantities derived from them.

    Build with :meth:`from_params`. ξ = x / L everywhere; θ ∈ [0, π] runs around a section from
    the bottom (θ = 0) over the side (θ = π/2, the equator) to the top (θ = π).
    """

    length_m: float
    z_nose_m: float
    half_width: Hump
    top: Hump  # z_top = z_nose + top(ξ)
    depth: Hump  # z_bot = z_nose − depth(ξ)
    equator_frac: float

    @classmethod
    def from_params(cls, p: Params) -> FairingShape:
        L, H, c = p.length_m, p.height_m, p.ground_clearance_m
        z_nose = c + p.nose_z_frac * H
        z_tail_mid = c + p.tail_z_frac * H
        half_edge = 0.5 * p.tail_edge_height_m
        q = p.nose_exponent
        half_width = Hump(
            "plan-view (width)",
            p.max_width_x_frac,
            0.5 * p.width_m,
            0.0,
            -np.tan(np.radians(p.tail_plan_angle_deg)),
            L,
            q,
        )
        top = Hump(
            "top",
            p.max_height_x_frac,
            c + H - z_nose,
            z_tail_mid + half_edge - z_nose,
            -np.tan(np.radians(p.tail_top_angle_deg)),
            L,
            q,
        )
        depth = Hump(
            "bottom",
            p.lowest_x_frac,
            z_nose - c,
            z_nose - (z_tail_mid - half_edge),
            -np.tan(np.radians(p.tail_bottom_angle_deg)),
            L,
            q,
        )
        for hump in (half_width, top, depth):
            hump.check_single_hump()
        return cls(L, z_nose, half_width, top, depth, p.equator_frac)

    # --- profiles ---
    def z_top(self, xi):
        return self.z_nose_m + self.top(xi)

    def z_bottom(self, xi):
        return self.z_nose_m - self.depth(xi)

    def section_height(self, xi):
        """h(ξ) = z_top − z_bot [m]."""
        return self.top(xi) + self.depth(xi)

    def z_equator(self, xi):
        return self.z_bottom(xi) + self.equator_frac * self.section_height(xi)

    def section_area_m2(self, xi):
        """Full (both sides) cross-section area π w h / 2 [m²]."""
        return 0.5 * np.pi * self.half_width(xi) * self.section_height(xi)

    def half_girth_m(self, xi):
        """Half girth (y ≥ 0) [m]: two quarter ellipses (Ramanujan's perimeter, ~1e-4 exact)."""
        w = self.half_width(xi)
        h = self.section_height(xi)
        total = 0.0
        for a in (self.equator_frac * h, (1.0 - self.equator_frac) * h):
            total = total + 0.25 * np.pi * (3 * (w + a) - np.sqrt((3 * w + a) * (w + 3 * a)))
        return total

    def surface_points(self, xi, theta) -> np.ndarray:
        """(..., 3) [m]: the surface point at (ξ, θ) (broadcasting); y ≥ 0, exactly 0 at θ = 0, π."""
        xi, theta = np.broadcast_arrays(np.asarray(xi, float), np.asarray(theta, float))
        w = self.half_width(xi)
        h = self.section_height(xi)
        z_eq = self.z_bottom(xi) + self.equator_frac * h
        c = np.cos(theta)
        semi = np.where(c > 0, self.equator_frac * h, (1.0 - self.equator_frac) * h)
        y = np.where((theta <= 0.0) | (theta >= np.pi), 0.0, w * np.sin(theta))
        return np.stack([xi * self.length_m, y, z_eq - semi * c], axis=-1)

    def section_coordinates(self, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For points (k, 3) [m]: ξ, θ of the ray from the section centre, and the normalised
        radius ρ (< 1 inside the section, 1 on the skin)."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        xi = points[:, 0] / self.length_m
        w = self.half_width(xi)
        h = self.section_height(xi)
        dz = points[:, 2] - (self.z_bottom(xi) + self.equator_frac * h)
        semi = np.where(dz < 0, self.equator_frac * h, (1.0 - self.equator_frac) * h)
        Y, Z = points[:, 1] / w, dz / semi
        return xi, np.arctan2(np.abs(Y), -Z), np.hypot(Y, Z)

    def frontal_area_m2(self, n: int = 401) -> float:
        """Area [m²] of the body's projection on the y–z plane (the union of all sections)."""
        xi = 0.5 * (1.0 - np.cos(np.linspace(0.0, np.pi, n)))
        z = np.linspace(float(self.z_bottom(xi).min()), float(self.z_top(xi).max()), n)
        w = self.half_width(xi)[:, None]
        h = self.section_height(xi)[:, None]
        dz = z[None, :] - self.z_equator(xi)[:, None]
        semi = np.where(dz < 0, self.equator_frac * h, (1.0 - self.equator_frac) * h)
        with np.errstate(divide="ignore", invalid="ignore"):
            r2 = np.where(semi > 0, 1.0 - (dz / np.where(semi > 0, semi, 1.0)) ** 2, -1.0)
        y_max = (w * np.sqrt(np.clip(r2, 0.0, None))).max(axis=0)
        return float(2.0 * np.trapezoid(y_max, z))


# --- mesh ------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class FairingMesh:
    """The half-body mesh with its patch coordinates.

    mesh : PanelMesh, the half y ≥ 0
    node_uv : (n_nodes, 2) float, patch coordinates (u streamwise, v around the girth)
    station_xi : (n_streamwise + 1,) float, ξ of the rings (0 nose … 1 tail)
    station_u : (n_streamwise + 1,) float, u of the rings
    xi_fine, u_fine : (m,) float, the fine ξ → u table (for constraint and seed points)
    """

    mesh: PanelMesh
    node_uv: np.ndarray
    station_xi: np.ndarray
    station_u: np.ndarray
    xi_fine: np.ndarray
    u_fine: np.ndarray


def _girth_fractions(shape: FairingShape, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """θ samples (m,) and the arc-length fraction (len(xi), m) at each of them."""
    theta = np.linspace(0.0, np.pi, N_FINE_THETA)
    pts = shape.surface_points(np.asarray(xi, float)[:, None], theta[None, :])
    return theta, arc_length_fractions(pts[..., 1:])


def _theta_at(shape: FairingShape, xi: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(len(xi), len(v)) θ of the girth fractions v on the sections ξ."""
    theta, frac = _girth_fractions(shape, xi)
    return parameters_at_fractions(theta, frac, np.asarray(v, float))


def build_mesh(shape: FairingShape, n_streamwise: int, n_girth: int) -> FairingMesh:
    """Structured half-body mesh of ``shape`` (see the module docstring)."""
    L = shape.length_m
    # --- mean meridian: arc length of the equivalent radius r_eq = half girth / π ---
    xi_f = 0.5 * (1.0 - np.cos(np.linspace(0.0, np.pi, N_FINE_XI)))
    girth = shape.half_girth_m(xi_f)
    s_f = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(xi_f) * L, np.diff(girth) / np.pi))])
    u_f = s_f / s_f[-1]
    # --- stations: spacing ∝ girth where the section is small, floored at the nose point ---
    rel = np.clip(girth / (SPACING_GIRTH_SHARE * girth.max()), SPACING_FLOOR, 1.0)
    s_st = equidistributed(s_f, 1.0 / rel, n_streamwise)
    xi_st = np.interp(s_st, s_f, xi_f)
    xi_st[0], xi_st[-1] = 0.0, 1.0
    u_st = s_st / s_f[-1]
    # --- ring nodes at equal arc length; ring 0 is the nose point ---
    v = np.linspace(0.0, 1.0, n_girth + 1)
    theta = _theta_at(shape, xi_st, v)
    theta[:, 0], theta[:, -1] = 0.0, np.pi
    rings = shape.surface_points(xi_st[:, None], theta)
    rings[-1, :, 1] = 0.0  # w(1) = 0 up to rounding: the tail edge lies on y = 0 exactly
    mesh, node_idx = half_body_mesh(rings, group_name=PATCH_NAME)
    uv = np.zeros((mesh.n_nodes, 2))
    uv[node_idx.ravel(), 0] = np.repeat(u_st, n_girth + 1)
    uv[node_idx.ravel(), 1] = np.tile(v, n_streamwise + 1)
    uv[node_idx[0, 0]] = (0.0, 0.5)  # the nose point: every v at once
    return FairingMesh(mesh, uv, xi_st, u_st, xi_f, u_f)


# --- case --------------------------------------------------------------------------------------
def rider_clearances(shape: FairingShape) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where the rider points (:data:`RIDER_POINTS_M`) meet the skin, and how much room they have.

    Returns
    -------
    skin_m : (c, 3) float [m], the skin point on the ray from the section centre (y = 0,
        z = z_eq) through each rider point, in the rider point's cross-section
    xi, theta : (c,) float, the (ξ, θ) of those skin points
    clearance_m : (c,) float [m], the distance from the rider point out to the skin along
        that ray (negative: the point is outside the fairing)
    """
    pts = np.array([p for _, p in RIDER_POINTS_M], dtype=float)
    xi, theta, _ = shape.section_coordinates(pts)
    skin = shape.surface_points(xi, theta)
    centre = np.stack([pts[:, 0], np.zeros(len(pts)), shape.z_equator(xi)], axis=1)
    clearance = np.linalg.norm(skin - centre, axis=1) - np.linalg.norm(pts - centre, axis=1)
    return skin, xi, theta, clearance


def _girth_fraction_of(shape: FairingShape, xi: np.ndarray, theta: np.ndarray) -> np.ndarray:
    t, frac = _girth_fractions(shape, xi)
    return np.array([np.interp(th, t, f) for th, f in zip(theta, frac)])


def build(params: Params = Params()) -> Case:
    """The HPV fairing case (dissertation Section 4.2) for ``params``.

    Raises
    ------
    ValueError
        Parameters out of range (:class:`Params`), a profile that is not a single smooth hump,
        or a fairing that no longer encloses the rider (:data:`RIDER_POINTS_M`).
    """
    if not isinstance(params, Params):
        raise ValueError(f"params must be a hpv_fairing.Params; got {type(params).__name__}.")
    p = params
    shape = FairingShape.from_params(p)

    # --- the rider must fit inside ---
    skin, rider_xi, rider_theta, clearance = rider_clearances(shape)
    tight = np.nonzero((clearance < MIN_RIDER_CLEARANCE_M) | (rider_xi <= 0) | (rider_xi >= 1))[0]
    if len(tight):
        i = tight[0]
        name, pos = RIDER_POINTS_M[i]
        raise ValueError(
            f"the fairing does not enclose the rider's {name} at {pos} m with "
            f"{MIN_RIDER_CLEARANCE_M} m to spare (clearance {clearance[i]:.3f} m"
            f"{'' if len(tight) == 1 else f'; {len(tight) - 1} more points'}): make it larger "
            f"there (width_m, height_m, length_m, or the positions of the humps)."
        )

    # --- mesh and patch ---
    fm = build_mesh(shape, p.n_streamwise, p.n_girth)
    mesh = fm.mesh
    vectors = node_normals(mesh, SYMMETRY) * taper_two_sided(fm.node_uv[:, 0])[:, None]
    patch = Patch(PATCH_NAME, np.arange(mesh.n_nodes), fm.node_uv, vectors, p.n_control_u, p.n_control_v)
    deformation = Deformation(mesh, (patch,))

    # --- constraint points: h ≥ 0 on the skin next to each rider point ---
    rider_u = np.interp(rider_xi, fm.xi_fine, fm.u_fine)
    rider_v = _girth_fraction_of(shape, rider_xi, rider_theta)
    constraints = ConstraintPoints(
        PATCH_NAME, np.stack([rider_u, rider_v], axis=1), np.zeros(len(rider_u)), skin
    )

    # --- Stratford region: all but the panels next to the tail edge (module docstring) ---
    panel_u = fm.node_uv[mesh.corner_idx, 0].mean(axis=1)
    stratford_idx = np.nonzero(panel_u <= STRATFORD_U_MAX)[0]

    # --- L_lam seeds: three points near the nose at different heights ---
    seed_xi = float(np.interp(SEED_U, fm.u_fine, fm.xi_fine))
    seed_theta = _theta_at(shape, np.array([seed_xi]), np.array(SEED_V))[0]
    seeds = shape.surface_points(np.full(len(SEED_V), seed_xi), seed_theta)

    flow = FlowConditions(alphas_deg=(0.0,), speed_m_s=p.speed_m_s, nu_m2_s=p.nu_m2_s)
    problem = DesignProblem(
        mesh=mesh,
        symmetry=SYMMETRY,
        deformation=deformation,
        flow=flow,
        cost=CostSettings(bias_per_m=p.bias_per_m, angle_weight=p.angle_weight),
        stratford=StratfordSettings(
            g_crit=p.g_crit,
            a0=p.a0,
            heaviside=(p.a1, p.a2),
            region_idx=stratford_idx,
            laminar=LaminarLength("streamlines", seeds_m=tuple(map(tuple, seeds.tolist()))),
        ),
        constraints=(constraints,),
        wake_builder=None,
    )

    # --- display and reference quantities ---
    L = p.length_m
    z_mid = p.ground_clearance_m + 0.5 * p.height_m
    display = DisplayHints(
        camera_position_m=(-0.35 * L, 0.95 * L, 0.6 * L),
        look_at_m=(0.45 * L, 0.0, z_mid),
        up=(0.0, 0.0, 1.0),
        slider_range_m=(-p.slider_range_m, p.slider_range_m),
        bias_presets_per_m=(0.0, -0.1, -0.2),
    )
    xi_line = fm.station_xi
    mid_line = np.stack([xi_line * L, shape.half_width(xi_line), shape.z_equator(xi_line)], axis=1)
    mid_line[[0, -1], 1] = 0.0
    frontal = shape.frontal_area_m2()
    extra = {
        "volume_m3": float(_volume(shape)),
        "frontal_area_m2": frontal,
        "wetted_area_m2": float(2.0 * mesh.areas.sum()),
        "reynolds": p.speed_m_s * L / p.nu_m2_s,
        "rider_points": [
            {"name": n, "position_m": list(q), "skin_m": s.tolist(), "clearance_m": float(c)}
            for (n, q), s, c in zip(RIDER_POINTS_M, skin, clearance)
        ],
    }
    return Case(
        name=NAME,
        title="Human-powered vehicle fairing (dissertation Section 4.2)",
        problem=problem,
        display=display,
        reference_length_m=L,
        reference_speed_m_s=p.speed_m_s,
        s_ref_m2=frontal,
        c_ref_m=L,
        b_ref_m=p.width_m,
        moment_ref_m=(0.5 * L, 0.0, z_mid),
        cut_lines=(CutLine(mid_line, "mid-height streamline"),),
        params=p,
        notes=(
            f"Recumbent HPV fairing, {L:g} m long, {p.width_m:g} m wide, {p.height_m:g} m high, "
            f"{p.ground_clearance_m:g} m above the road; {p.speed_km_h:g} km/h "
            f"(Re = {p.speed_m_s * L / p.nu_m2_s:.2g}), α = 0, symmetry y = 0 and ground z = 0, "
            f"no wake. Whole fairing one patch of {p.n_control_u} × {p.n_control_v} control "
            f"points along the normal, Eq. 4.5 taper; {len(RIDER_POINTS_M)} no-contraction "
            f"points around the rider; Stratford G_M ≤ {p.g_crit:g} (a0 = {p.a0:g}, "
            f"a1 = {p.a1:g}, a2 = {p.a2:g})."
        ),
        extra=extra,
    )


def _volume(shape: FairingShape, n: int = 2001) -> float:
    """Volume of the whole body [m³]: ∫ section area dx (cosine-spaced trapezoids)."""
    xi = 0.5 * (1.0 - np.cos(np.linspace(0.0, np.pi, n)))
    return float(np.trapezoid(shape.section_area_m2(xi), xi * shape.length_m))
