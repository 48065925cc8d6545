"""The definition of one shape-optimisation problem (docs/theory.md sections 6–9, Eq. 3.26).

    min_k F_w(k)  subject to  G_M(k; α) − G_crit ≤ 0,  h(u_c, v_c) ≥ h_min,c,  lb ≤ k ≤ ub

A :class:`DesignProblem` gathers everything the analysis, the adjoint and the SQP driver need:
the mesh with its symmetry planes and wake, the deformation patches, the flow conditions,
the cost settings, the Stratford settings and the geometric constraints. It knows nothing
about display or files; the static cases build one and add their display hints.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal, get_args

import numpy as np

from .deformation import Deformation
from .gradient_fits import DEFAULT_GRADIENT, GRADIENT_FITS
from .mesh import PanelMesh, normalise_symmetry
from .wake import Wake

#: The plane of the design angles: "alpha" (pitch, x–z plane) or "beta" (sideslip, x–y plane).
AnglePlane = Literal["alpha", "beta"]
#: How L_lam is set (see :class:`LaminarLength`).
LaminarMode = Literal["constant", "linear", "streamlines", "panels", "blend"]
#: How Cp,min and x_m are measured (docs/theory.md section 8): on each panel's own surface
#: streamline (the default), or one suction peak for the whole region.
RecoveryMode = Literal["streamline", "region"]


@dataclass(frozen=True)
class FlowConditions:
    """Freestream of the design problem.

    alphas_deg : the design angles (α1, α2) [deg] (incidence, or leeway for a keel: then
        ``angle_plane="beta"``, the angles are sideslip β)
    speed_m_s : U [m/s]
    nu_m2_s : kinematic viscosity ν [m²/s] (air ≈ 1.5e-5, water ≈ 1.0e-6)
    angle_plane : "alpha" (pitch, x–z plane) or "beta" (sideslip/leeway, x–y plane)
    """

    alphas_deg: tuple[float, ...] = (0.0,)
    speed_m_s: float = 1.0
    nu_m2_s: float = 1.5e-5
    angle_plane: AnglePlane = "alpha"

    def __post_init__(self) -> None:
        if self.angle_plane not in get_args(AnglePlane):
            raise ValueError(f"angle_plane must be 'alpha' or 'beta'; got {self.angle_plane!r}.")
        if not (np.isfinite(self.speed_m_s) and self.speed_m_s > 0):
            raise ValueError(f"the speed must be positive; got {self.speed_m_s} m/s.")
        if not (np.isfinite(self.nu_m2_s) and self.nu_m2_s > 0):
            raise ValueError(f"the kinematic viscosity must be positive; got {self.nu_m2_s} m²/s.")
        object.__setattr__(self, "alphas_deg", tuple(float(a) for a in self.alphas_deg))

    def angles(self) -> tuple[np.ndarray, np.ndarray]:
        """(alphas_deg, betas_deg) arrays for ``solve_flow``."""
        a = np.asarray(self.alphas_deg, dtype=float)
        if self.angle_plane == "alpha":
            return a, np.zeros_like(a)
        return np.zeros_like(a), a


@dataclass(frozen=True)
class LaminarLength:
    """How L_lam (the laminar-history length of Stratford's x', docs/theory.md section 8) is set.

    mode : "constant" (``value_m``), "linear" (from ``values_m[0]`` at span coordinate
        ``span_range_m[0]`` to ``values_m[1]`` at ``span_range_m[1]``, clamped, along
        ``span_axis``), "streamlines" (∫ (V/Vmax)⁵ dx along surface streamlines from the
        stagnation point, averaged over the seeds ``seeds_m`` (s, 3) on the body), or
        "panels" (one value per panel of the problem's mesh, ``panel_values_m`` (N,) [m]: a
        law the case computes in its own surface coordinates, e.g. linear across each of
        several fairings; like "linear" it is not recomputed), or "blend" (per panel a
        weighted mix Σ_g w_ig L_g of group lengths, each L_g the mean ∫ (V/Vmax)⁵ ds over the
        streamlines through its seeds ``seed_groups_m[g]`` (placed in the recovery region),
        from the attachment to the pressure minimum upstream of the seed, as the recovery per
        streamline measures it for the seed's panel;
        ``panel_weights`` (N, G), rows summing to 1, e.g. linear across the span between a
        fuselage and a wing group; recomputed with the other parameters, so each design
        angle has its own)
    """

    mode: LaminarMode = "constant"
    value_m: float = 0.0
    values_m: tuple[float, float] = (0.0, 0.0)
    span_range_m: tuple[float, float] = (0.0, 1.0)
    span_axis: int = 1
    seeds_m: tuple[tuple[float, float, float], ...] = ()
    panel_values_m: tuple[float, ...] = ()
    seed_groups_m: tuple[tuple[tuple[float, float, float], ...], ...] = ()
    panel_weights: tuple[tuple[float, ...], ...] = ()

    def __post_init__(self) -> None:
        if self.mode not in get_args(LaminarMode):
            raise ValueError(
                f"LaminarLength.mode must be one of {', '.join(map(repr, get_args(LaminarMode)))}; "
                f"got {self.mode!r}."
            )
        if self.mode == "blend":
            w = np.asarray(self.panel_weights, dtype=float)
            groups = len(self.seed_groups_m)
            if groups == 0 or any(len(g) == 0 for g in self.seed_groups_m):
                raise ValueError("LaminarLength mode 'blend' needs at least one seed in every group.")
            if w.ndim != 2 or w.shape[1] != groups:
                raise ValueError(
                    f"LaminarLength mode 'blend' needs panel_weights of shape (N, {groups}) (one "
                    f"column per seed group); got shape {w.shape}."
                )
            if not (np.all(np.isfinite(w)) and np.all(w >= 0) and np.allclose(w.sum(axis=1), 1.0)):
                raise ValueError("LaminarLength panel_weights must be >= 0 with every row summing to 1.")


@dataclass(frozen=True)
class StratfordSettings:
    """The Stratford separation constraint G_M ≤ G_crit (Eqs. 3.35–3.40).

    g_crit : critical Stratford number (0.35, 0.39, 0.50 in the dissertation's cases)
    a0 : soft-maximum sharpness (larger: fewer panels count)
    heaviside : (a1, a2) of the soft Heaviside weight 1/(1 + exp((Cp − a1)/a2)), or None
    region_idx : panels where G is evaluated (None: all)
    streamwise_axis : unit vector of the streamwise coordinate x (default +x)
    laminar : how L_lam is set
    n_free_iterations : iterations during which x_m, Cp,min, Vmax and L_lam are recomputed
        before they are frozen (Section 3.2.3)
    recovery : "streamline" (Cp,min and x_m per panel, from the pressure minimum upstream on
        the panel's own surface streamline) or "region" (one minimum for the whole region)
    panel_weights : (N,) fixed factors in [0, 1] on each panel's G (None: all 1): a soft edge
        of the region, e.g. G tapered to zero towards a trailing edge or a junction corner
        where the potential-flow pressure gradient is singular and G does not converge with
        the mesh (the cases' choice and its measurement: docs/mesh_convergence.md)
    edge_idx : panels next to such singular lines (those the cases leave out of the region or
        weight down), where G is computed unweighted for the report only: it is not part of
        G_M and not differentiated, so that a corner the constraint does not see is still
        shown (``Evaluation.G_edges``). None: no report.
    """

    g_crit: float = 0.35
    a0: float = 100.0
    heaviside: tuple[float, float] | None = None
    region_idx: np.ndarray | None = None
    streamwise_axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    laminar: LaminarLength = field(default_factory=LaminarLength)
    n_free_iterations: int = 3
    recovery: RecoveryMode = "streamline"
    panel_weights: np.ndarray | None = None
    edge_idx: np.ndarray | None = None


@dataclass(frozen=True)
class CostSettings:
    """The pressure functional (Eqs. 3.32, 3.34, 4.6).

    bias_per_m : b [1/m] of F_b (0: the plain Σ|∇Cp| S)
    angle_weight : w of F_w = (1 − w) F(α1) + w F(α2)
    region_idx : panels summed (None: the whole body)
    epsilon : smoothing of the norm, sqrt(x² + ε²), ε small against typical |∇Cp| [1/m]
    """

    bias_per_m: float = 0.0
    angle_weight: float = 0.0
    region_idx: np.ndarray | None = None
    epsilon: float = 1e-3

    def __post_init__(self) -> None:
        if not 0.0 <= self.angle_weight <= 1.0:
            raise ValueError(f"the angle weight w must lie in [0, 1]; got {self.angle_weight}.")
        if not np.isfinite(self.bias_per_m):
            raise ValueError("the bias b must be a finite number [1/m].")


@dataclass(frozen=True)
class ConstraintPoints:
    """No-contraction constraints h(u_c, v_c) ≥ h_min,c on one patch (linear in k).

    patch : name of the patch
    uv : (c, 2) surface coordinates of the constraint points
    h_min_m : (c,) minimum magnitude [m] (0: the surface may not move inwards there)
    positions_m : (c, 3) where the points sit on the original body (for display)
    """

    patch: str
    uv: np.ndarray
    h_min_m: np.ndarray
    positions_m: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class DesignProblem:
    """Everything one optimisation needs; ``wake_builder(nodes) -> Wake`` rebuilds the wake
    when the trailing-edge nodes move (None for non-lifting bodies); ``check_intersections``
    refuses every shape whose moving panels cross the surface or its images
    (:mod:`solver.self_intersection`) before its flow is solved; ``gradient`` is the
    surface-gradient fit of V, Cp and ∇Cp: "cubic" (the default) or "quadratic" (the
    second-order fits of :mod:`solver.polynomial_fit`), or "linear" (the first-order fit of
    Eq. 3.23; docs/theory.md section 5)."""

    mesh: PanelMesh
    symmetry: tuple[str, ...]
    deformation: Deformation
    flow: FlowConditions
    cost: CostSettings = field(default_factory=CostSettings)
    stratford: StratfordSettings | None = None
    constraints: tuple[ConstraintPoints, ...] = ()
    wake_builder: Callable[[np.ndarray], Wake] | None = None
    check_intersections: bool = False
    gradient: str = DEFAULT_GRADIENT

    def __post_init__(self) -> None:
        if self.gradient not in GRADIENT_FITS:
            raise ValueError(f"gradient must be one of {', '.join(GRADIENT_FITS)}; got {self.gradient!r}.")
        object.__setattr__(self, "symmetry", normalise_symmetry(self.symmetry))
        object.__setattr__(self, "constraints", tuple(self.constraints))
        if self.deformation.mesh is not self.mesh:
            raise ValueError("the deformation must be built on the problem's mesh.")

    def wake_for(self, nodes: np.ndarray) -> Wake | None:
        return None if self.wake_builder is None else self.wake_builder(nodes)
