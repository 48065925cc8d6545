"""Solve the Dirichlet doublet problem for one mesh and several freestreams (docs/theory.md 2–4).

One matrix, one LU factorisation, one right-hand side per freestream:

    Σ_i A_ji μ_i = −V∞ · x_j        (total potential zero inside the body)

with the wake columns folded onto the trailing-edge panels (Kutta condition).

Large meshes take the fast path instead (:mod:`solver.fast_solve`: GMRES with an FMM far field
and an exact near field, the same system): ``solver="auto"`` picks dense LU below
``FMM_CROSSOVER_PANELS`` and the fast path above, or when the dense matrix would not fit in
memory. Either path's peak memory is estimated before anything is assembled
(:mod:`solver.memory_estimate`); one that does not fit is refused with the estimate and a remedy.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import scipy.linalg

from .dense_update_kernels import fold_rows
from .fast_solve import FastOperator, FastSystem, solve_tolerance
from .influence import assemble_influence, assemble_panel_influence
from .memory_estimate import (
    InsufficientMemory,
    MemoryEstimate,
    available_memory_bytes,
    estimate_dense,
    estimate_fast,
    refusal_message,
)
from .mesh import PanelMesh, normalise_symmetry
from .wake import Wake

SOLVERS = ("auto", "dense", "fmm")


class LinearSystem(Protocol):
    """What an adjoint needs of a solved system: more solves, transposed ones too."""

    def solve(self, rhs: np.ndarray, trans: bool = False) -> np.ndarray: ...


#: Panel count from which the fast path beats one dense LU on this project's 2-core machine
#: (measured by benchmarks/bench_solver.py, docs/bench_solver.json: "crossover").
FMM_CROSSOVER_PANELS = 12000


def freestream_vector(alpha_deg: float, beta_deg: float = 0.0, speed: float = 1.0) -> np.ndarray:
    """V∞ = U (cos α cos β, sin β, sin α cos β)  [m/s]  (docs/theory.md section 1)."""
    a, b = np.radians(alpha_deg), np.radians(beta_deg)
    return speed * np.array([np.cos(a) * np.cos(b), np.sin(b), np.sin(a) * np.cos(b)])


def check_freestream_in_planes(v_inf: np.ndarray, symmetry: tuple[str, ...], speed: float) -> None:
    """Refuse a freestream that crosses a symmetry plane: the images would be wrong."""
    for plane in symmetry:
        axis = 1 if plane == "y" else 2
        if abs(v_inf[axis]) > 1e-12 * max(speed, 1e-300):
            angle = "sideslip β" if plane == "y" else "incidence α"
            raise ValueError(
                f"the freestream must lie in the symmetry plane {plane} = 0, but its {plane} "
                f"component is {v_inf[axis]:.3g} m/s: set {angle} to 0, or model the full body "
                f"without the {plane} plane."
            )


@dataclass(frozen=True, eq=False)
class FlowSolution:
    """Doublet strengths for several freestreams on one mesh.

    Attributes
    ----------
    mesh : PanelMesh
    symmetry : tuple of str, the image planes used
    wake : Wake or None
    v_inf : (F, 3) float [m/s], one freestream per row
    alphas_deg, betas_deg : (F,) float [deg]
    speed : float [m/s]
    mu : (F, N) float [m²/s], body doublet strengths (μ = −Φ on the surface)
    mu_wake : (F, W) float [m²/s], wake doublet strengths μ_upper − μ_lower
    lu : the LU factorisation of the folded matrix (dense path; None on the fast path)
    timings_s : dict of stage timings, with the path taken (``solver``) and, on the fast path,
        the GMRES iterations and relative residuals per right-hand side
    system : the solved system when it is not ``lu`` alone (the fast path's
        :class:`solver.fast_solve.FastSystem`, or :mod:`solver.dense_update`'s), else None
    """

    mesh: PanelMesh
    symmetry: tuple[str, ...]
    wake: Wake | None
    v_inf: np.ndarray
    alphas_deg: np.ndarray
    betas_deg: np.ndarray
    speed: float
    mu: np.ndarray
    mu_wake: np.ndarray
    lu: tuple | None = field(repr=False)
    timings_s: dict = field(default_factory=dict)
    system: LinearSystem | None = field(default=None, repr=False)

    @property
    def n_freestreams(self) -> int:
        return len(self.v_inf)

    @property
    def potential(self) -> np.ndarray:
        """(F, N) float [m²/s]: total potential just outside each collocation point, Φ = −μ."""
        return -self.mu

    def solve_transposed(self, rhs: np.ndarray) -> np.ndarray:
        """Aᵀ λ = rhs for (N, k) right-hand sides, on whichever path solved A μ = b (adjoints)."""
        if self.system is not None:
            return self.system.solve(rhs, trans=True)
        return scipy.linalg.lu_solve(self.lu, rhs, trans=1, check_finite=False)


def assemble_system(mesh: PanelMesh, symmetry=(), wake: Wake | None = None) -> np.ndarray:
    """The folded influence matrix: body columns plus ±wake columns on the TE panels."""
    symmetry = normalise_symmetry(symmetry)
    a = assemble_influence(mesh, symmetry)
    if wake is not None and wake.n_panels:
        aw = assemble_panel_influence(mesh.centroids, wake.corners, wake.is_triangle, symmetry)
        fold_wake_columns(a, aw, wake)
    return a


def fold_wake_columns(a: np.ndarray, aw: np.ndarray, wake: Wake) -> None:
    """a[:, upper] += aw, a[:, lower] -= aw, strip by strip (in place; repeated indices add)."""
    if a.flags.c_contiguous and a.dtype == np.float64 and aw.dtype == np.float64:
        upper, lower = wake.upper_idx.astype(np.int64), wake.lower_idx.astype(np.int64)
        fold_rows(a, np.ascontiguousarray(aw), upper, lower)
        return
    np.add.at(a.T, wake.upper_idx, aw.T)
    np.subtract.at(a.T, wake.lower_idx, aw.T)


def choose_solver(
    mesh: PanelMesh,
    symmetry: tuple[str, ...],
    wake: Wake | None,
    solver: str = "auto",
    memory_limit_bytes: float | None = None,
) -> tuple[str, MemoryEstimate]:
    """The path to take and its memory estimate; refuses (:class:`InsufficientMemory`) one that
    would not fit in ``memory_limit_bytes`` (default: the memory available now)."""
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {', '.join(SOLVERS)}; got {solver!r}.")
    limit = available_memory_bytes() if memory_limit_bytes is None else float(memory_limit_bytes)
    n_wake = 0 if wake is None else wake.n_panels
    dense = estimate_dense(mesh.n_panels, n_wake)
    choice = solver
    if solver == "auto":
        choice = (
            "dense" if mesh.n_panels < FMM_CROSSOVER_PANELS and dense.allocation_bytes <= limit else "fmm"
        )
    if choice == "dense":
        if dense.allocation_bytes > limit:
            raise InsufficientMemory(refusal_message(dense, limit, _fast_estimate(mesh, symmetry, wake)))
        return choice, dense
    fast = _fast_estimate(mesh, symmetry, wake)
    if fast.allocation_bytes > limit:
        raise InsufficientMemory(refusal_message(fast, limit, None))
    return choice, fast


def _fast_estimate(mesh: PanelMesh, symmetry, wake: Wake | None) -> MemoryEstimate:
    groups = 0
    if wake is not None and wake.n_panels:
        groups = len(np.unique(np.stack([wake.upper_idx, wake.lower_idx], axis=1), axis=0))
    return estimate_fast(mesh, symmetry, groups)


def solve_flow(
    mesh: PanelMesh,
    alphas_deg=(0.0,),
    betas_deg=0.0,
    speed: float = 1.0,
    symmetry=(),
    wake: Wake | None = None,
    solver: str = "auto",
    memory_limit_bytes: float | None = None,
    dense_updater=None,
) -> FlowSolution:
    """Doublet strengths μ for every (α, β) pair, from one factorisation (or one fast operator).

    ``alphas_deg`` and ``betas_deg`` broadcast against each other. ``solver``: "dense", "fmm"
    or "auto" (see the module docstring); ``memory_limit_bytes`` the memory the solve may use
    (default: what is available now). ``dense_updater``: a :class:`solver.dense_update.DenseUpdater`
    that keeps the last shape's matrices, for a dense solve of a slightly moved shape.
    """
    symmetry = normalise_symmetry(symmetry)
    if not np.isfinite(speed) or speed <= 0:
        raise ValueError(f"the speed must be a positive number of m/s; got {speed}.")
    alphas, betas = np.broadcast_arrays(
        np.atleast_1d(np.asarray(alphas_deg, float)), np.atleast_1d(np.asarray(betas_deg, float))
    )
    if not (np.all(np.isfinite(alphas)) and np.all(np.isfinite(betas))):
        raise ValueError("the angles α and β must be finite numbers of degrees.")
    v_inf = np.array([freestream_vector(a, b, speed) for a, b in zip(alphas, betas)])
    for v in v_inf:
        check_freestream_in_planes(v, symmetry, speed)
    choice, estimate = choose_solver(mesh, symmetry, wake, solver, memory_limit_bytes)

    timings: dict = {"solver": choice}
    t0 = time.perf_counter()
    lu, system = None, None
    rhs = -(mesh.centroids @ v_inf.T)  # (N, F)
    if choice == "dense" and dense_updater is not None:
        mu, system, updated = dense_updater.solve(mesh, symmetry, wake, rhs)
        mu = mu.T
        timings.update(updated)
        t1 = t0 + updated["assembly_s"]
        t2 = t1 + updated["factor_s"]
    elif choice == "dense":
        a = assemble_system(mesh, symmetry, wake)
        t1 = time.perf_counter()
        lu = scipy.linalg.lu_factor(a, overwrite_a=True, check_finite=False)
        t2 = time.perf_counter()
        mu = scipy.linalg.lu_solve(lu, rhs, check_finite=False).T
    else:
        operator = FastOperator(mesh, symmetry, wake)
        t1 = time.perf_counter()
        system = FastSystem(operator, solve_tolerance(mesh))
        t2 = time.perf_counter()
        mu = _solve_fast(system, mesh, v_inf)
        timings.update(system.timings_s)
        timings.update(
            iterations=list(system.stats.iterations),
            residual=max(system.stats.residuals, default=0.0),
            rtol=system.rtol,
            fmm_sources=operator.far.n_sources,
            near_pairs=operator.near.n_pairs,
            closure=operator.closure,
        )
    t3 = time.perf_counter()
    if not np.all(np.isfinite(mu)):
        raise ValueError(
            "the panel system is singular: check the mesh for duplicate or overlapping panels "
            "and for a wake that crosses the body."
        )
    if wake is not None and wake.n_panels:
        mu_wake = mu[:, wake.upper_idx] - mu[:, wake.lower_idx]
    else:
        mu_wake = np.zeros((len(v_inf), 0))
    timings.update(
        assembly_s=t1 - t0, factor_s=t2 - t1, solve_s=t3 - t2, memory_estimate_gb=round(estimate.gb, 3)
    )
    return FlowSolution(
        mesh=mesh,
        symmetry=symmetry,
        wake=wake,
        v_inf=v_inf,
        alphas_deg=alphas,
        betas_deg=betas,
        speed=float(speed),
        mu=mu,
        mu_wake=mu_wake,
        lu=lu,
        timings_s=timings,
        system=system,
    )


def _solve_fast(system: FastSystem, mesh: PanelMesh, v_inf: np.ndarray) -> np.ndarray:
    """μ (F, N): one GMRES per freestream, or per axis when there are more freestreams than
    axes they use (b = −X V∞ is linear in V∞, so μ = Σ_a V∞,a μ_a)."""
    axes = np.nonzero(np.any(v_inf != 0.0, axis=0))[0]
    if len(v_inf) <= len(axes):
        return system.solve(-(mesh.centroids @ v_inf.T)).T
    basis = system.solve(-mesh.centroids[:, axes])  # (N, n_axes)
    return (basis @ v_inf[:, axes].T).T
