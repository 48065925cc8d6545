"""Iterative solve of the Dirichlet doublet system with a fast far field (docs/theory.md sections 2–4).

The same folded system as :func:`solver.flow.assemble_system`,

    A μ = b,   A = A_off + diag(d) + W F,

never formed: A_off μ is the FMM sum of the quadrature dipoles of every panel and image
(:mod:`solver.far_field`) plus the sparse near-field correction C = exact − quadrature
(:mod:`solver.near_field`); d is the closure diagonal d_j = 1 − Σ_{i≠j} A_ji of
:mod:`solver.influence`, from the winding number on a closed body
(:mod:`solver.closure_identity`, exact and O(N)), else computed as 1 − A_off 1 (one more FMM
sum at the accurate precision, so that the fast operator equals the dense one up to the
far-field error); W (N, G) holds the exact wake columns, one per
distinct (upper, lower) trailing-edge pair, and F (G, N) the Kutta fold (+1 upper, −1 lower).

GMRES (scipy) solves it, left-preconditioned by ``SMOOTHING_STEPS`` + 1 steps of a Richardson
iteration on the near operator N = (exact near entries) + diag(d) + W F, each step solved
with an incomplete LU of its close part (the exact entries within ``PRECONDITIONER_RADIUS``
diameters, the diagonal, and the folded wake entries at those positions):

    y₀ = ILU⁻¹ r,    y_{m+1} = y_m + ILU⁻¹ (r − N y_m),

a fixed linear map of r (so plain GMRES applies). The incomplete LU alone misses the coupling
between panels a few diameters apart, which a thin wing has across its thickness: on a
10 000-panel wing the iterations fell from 24 to 11 with three smoothing steps and to 9 with
five (to 15 with a preconditioner radius of 4, at 4x the incomplete factors; eight steps gain
nothing over five), while a smoothing step costs a
sparse product over the near pairs (single precision) and two triangular solves, against the
FMM sum of an iteration (~1/30 of it). The transposed system (for the adjoint) is solved the
same way with Aᵀ (the FMM with sources and targets swapped), Nᵀ and the transposed incomplete
factors.

Tolerance. The surface fit turns the potential into velocities by least squares over the
neighbours at spacing h (docs/theory.md section 6), so a potential error δΦ without smoothness
gives |δV| ≈ δΦ/h and δCp ≈ 2 (|V|/U) δΦ/(U h) ≈ 4 δΦ/(U h) where |V| ≤ 2U. For δCp below
``CP_TOLERANCE`` = 1e-5 (a tenth of the 1e-4 the solve is held to against the dense one):
δΦ ≤ 1e-5 U h/4; the right-hand side is |b| ≈ U L/2 for a body of extent L, so the relative
residual must reach rtol = CP_TOLERANCE h / (2 L), with h the 5th percentile of the panel
diameters (clamped to [1e-11, 1e-6]).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse
import scipy.sparse.linalg

from .closure_identity import closed_body_diagonal
from .far_field import FMM_EPS, FMM_EPS_ACCURATE, FarField, quadrature_dipoles
from .influence import assemble_panel_influence
from .mesh import PanelMesh
from .near_field import NEAR_RADIUS, build_near_field
from .stacked_gmres import stacked_gmres
from .wake import Wake

#: Near pairs kept in the preconditioner, in panel diameters (the correction uses NEAR_RADIUS).
PRECONDITIONER_RADIUS = 2.0
#: Error in Cp the linear solve may add (see the module docstring).
CP_TOLERANCE = 1e-5
#: GMRES restart length (Krylov vectors kept: RESTART × N doubles).
RESTART = 60
MAX_ITERATIONS = 600
#: Where the iterations with the cheap far field stop (about their own accuracy).
CHEAP_RTOL = 1e-5
#: Rounds of iterative refinement with the accurate far field before giving up.
MAX_REFINEMENTS = 3
#: Incomplete LU: entries below this fraction of their column are dropped; fill kept per entry.
ILU_DROP_TOL = 1e-5
ILU_FILL_FACTOR = 4.0
#: Richardson steps on the near operator after the incomplete-LU solve (module docstring).
SMOOTHING_STEPS = 5


def solve_tolerance(mesh: PanelMesh) -> float:
    """GMRES relative residual that keeps the solve's Cp error below CP_TOLERANCE (docstring)."""
    h = float(np.percentile(mesh.diameters, 5))
    extent = float(np.ptp(mesh.nodes, axis=0).max())
    return float(np.clip(CP_TOLERANCE * h / (2.0 * max(extent, 1e-300)), 1e-11, 1e-6))


@dataclass
class SolveStats:
    """What the iterative solves did: iterations per solve call (all its right-hand sides
    together), the relative residual per right-hand side; transposed solves too."""

    iterations: list[int] = field(default_factory=list)
    residuals: list[float] = field(default_factory=list)
    matvecs: int = 0
    solve_s: float = 0.0


class FastOperator:
    """The folded influence operator A (and Aᵀ) applied without the dense matrix."""

    def __init__(
        self,
        mesh: PanelMesh,
        symmetry: tuple[str, ...],
        wake: Wake | None,
        near_radius: float = NEAR_RADIUS,
        fmm_eps: float = FMM_EPS,
    ):
        t0 = time.perf_counter()
        n = mesh.n_panels
        self.n = n
        self.far = FarField(mesh, symmetry, fmm_eps)
        self.near = build_near_field(
            mesh, symmetry, quadrature_dipoles(mesh), near_radius, PRECONDITIONER_RADIUS
        )
        self.correction = self.near.correction
        t1 = time.perf_counter()
        self.wake_columns, self.wake_fold = _wake_columns(mesh, symmetry, wake)
        t2 = time.perf_counter()
        # the closure diagonal: from the winding number on a closed body (exact, O(N)); else
        # from the row sums, a sum of N terms of either sign whose result is O(1/2), so FMM3D's
        # absolute error shows fully: taken with the accurate sums
        diagonal = closed_body_diagonal(mesh, symmetry)
        #: how the diagonal was found: "winding" (solver.closure_identity) or "row_sums"
        self.closure = "winding" if diagonal is not None else "row_sums"
        if diagonal is None:
            ones = np.ones((1, n))
            diagonal = 1.0 - (self.far.apply(ones, FMM_EPS_ACCURATE)[0] + self.correction @ ones[0])
        self.diagonal = diagonal
        t3 = time.perf_counter()
        self.timings_s = {"near_field_s": t1 - t0, "wake_columns_s": t2 - t1, "closure_s": t3 - t2}

    # --- products ----------------------------------------------------------------------------
    def apply(self, mu: np.ndarray, accurate: bool = False) -> np.ndarray:
        """A μ for μ (k, N) → (k, N); ``accurate``: far field at FMM_EPS_ACCURATE."""
        mu = np.atleast_2d(mu)
        out = self.far.apply(mu, FMM_EPS_ACCURATE if accurate else None)
        out += (self.correction @ mu.T).T
        out += self.diagonal * mu
        if self.wake_fold is not None:
            out += (self.wake_columns @ (self.wake_fold @ mu.T)).T
        return out

    def apply_transposed(self, lam: np.ndarray, accurate: bool = False) -> np.ndarray:
        """Aᵀ λ for λ (k, N) → (k, N); ``accurate``: far field at FMM_EPS_ACCURATE."""
        lam = np.atleast_2d(lam)
        out = self.far.apply_transposed(lam, FMM_EPS_ACCURATE if accurate else None)
        out += (self.correction.T @ lam.T).T
        out += self.diagonal * lam
        if self.wake_fold is not None:
            out += (self.wake_fold.T @ (self.wake_columns.T @ lam.T)).T
        return out

    def apply_near(self, y: np.ndarray, trans: bool = False) -> np.ndarray:
        """N y (or Nᵀ y) for y (N,) or (N, k): the exact near pairs (single precision), the
        diagonal and the wake; the operator the preconditioner smooths with."""
        near = self.near.near_exact.T if trans else self.near.near_exact
        out = (near @ y.astype(np.float32)).astype(float)
        out += self.diagonal[:, None] * y if y.ndim == 2 else self.diagonal * y
        if self.wake_fold is not None:
            if trans:
                out += self.wake_fold.T @ (self.wake_columns.T @ y)
            else:
                out += self.wake_columns @ (self.wake_fold @ y)
        return out

    # --- the near-field matrix for the preconditioner ---------------------------------------
    def near_matrix(self) -> scipy.sparse.csc_matrix:
        """The exact close entries, the diagonal, and the folded wake at the close positions."""
        close = self.near.close_exact
        m = close + scipy.sparse.diags(self.diagonal)
        if self.wake_fold is not None:
            coo = close.tocoo()
            fold_csc = self.wake_fold.tocsc()
            te = np.nonzero(np.diff(fold_csc.indptr))[0]  # columns the wake folds onto
            at_te = np.isin(coo.col, te)
            rows, cols = coo.row[at_te], coo.col[at_te]
            block = self.wake_columns @ fold_csc[:, te].toarray()  # (N, n_te) folded wake columns
            values = block[rows, np.searchsorted(te, cols)]
            m = m + scipy.sparse.csr_matrix((values, (rows, cols)), shape=(self.n, self.n))
        return scipy.sparse.csc_matrix(m)


def _wake_columns(mesh: PanelMesh, symmetry, wake: Wake | None):
    """(W (N, G) exact wake influence per distinct (upper, lower) pair, F (G, N) fold) or (None, None)."""
    if wake is None or not wake.n_panels:
        return None, None
    pairs, group = np.unique(np.stack([wake.upper_idx, wake.lower_idx], axis=1), axis=0, return_inverse=True)
    group = np.ravel(group)
    columns = np.zeros((mesh.n_panels, len(pairs)))
    # in row blocks: the per-panel matrix (N, n_wake) is never held whole
    step = max(1, int(2e7 // max(wake.n_panels, 1)))
    for start in range(0, mesh.n_panels, step):
        stop = min(start + step, mesh.n_panels)
        block = assemble_panel_influence(mesh.centroids[start:stop], wake.corners, wake.is_triangle, symmetry)
        np.add.at(columns[start:stop].T, group, block.T)
    g = np.arange(len(pairs))
    fold = scipy.sparse.csr_matrix(
        (
            np.concatenate([np.ones(len(pairs)), -np.ones(len(pairs))]),
            (np.concatenate([g, g]), np.concatenate([pairs[:, 0], pairs[:, 1]])),
        ),
        shape=(len(pairs), mesh.n_panels),
    )
    return columns, fold


class FastSystem:
    """A μ = b and Aᵀ λ = g solved by preconditioned GMRES (see the module docstring).

    ``solve(rhs)`` takes (N, k) right-hand sides like ``scipy.linalg.lu_solve`` and returns
    (N, k); ``trans=True`` solves the transposed system.

    Two precisions of the far field (:mod:`solver.far_field`): GMRES iterates with the cheap
    sums (FMM_EPS) down to CHEAP_RTOL, about where their own error lies; then the residual is
    taken with the accurate sums (FMM_EPS_ACCURATE), and a correction solved with the cheap
    operator again, until the accurate residual meets ``rtol`` (iterative refinement: each round
    gains the ratio of the two operators' errors, ~1e-5 here, so one round is the rule). The
    reported residual is the accurate one of the returned solution (after a correction, estimated:
    see :meth:`solve`).
    """

    def __init__(self, operator: FastOperator, rtol: float):
        t0 = time.perf_counter()
        self.operator = operator
        self.rtol = float(rtol)
        self._ilu = scipy.sparse.linalg.spilu(
            operator.near_matrix(), drop_tol=ILU_DROP_TOL, fill_factor=ILU_FILL_FACTOR
        )
        self.stats = SolveStats()
        self.timings_s = dict(operator.timings_s, preconditioner_s=time.perf_counter() - t0)

    @property
    def n(self) -> int:
        return self.operator.n

    def solve(self, rhs: np.ndarray, trans: bool = False) -> np.ndarray:
        t0 = time.perf_counter()
        rhs = np.asarray(rhs, dtype=float)
        single = rhs.ndim == 1
        b = rhs.reshape(self.n, -1)
        cols = np.nonzero(np.any(b != 0.0, axis=0))[0]
        b_norm = np.linalg.norm(b, axis=0)
        x, iterations, _ = self._gmres(b, max(self.rtol, CHEAP_RTOL), trans)
        # iterative refinement: accurate residual, cheap correction (see the class docstring).
        # After a correction the accurate residual is estimated as GMRES's own residual of the
        # correction, r − A_cheap δ: the two operators differ by ~1e-6 relative, applied to δ
        # (itself ~1e-5 of x), which leaves the estimate good to ~1e-11 of |b| and saves the
        # accurate FMM sum (2.4 cheap ones) a final check would cost.
        residual = np.zeros(b.shape[1])
        todo = cols
        for _ in range(MAX_REFINEMENTS):
            r = self._accurate_residual(b, x, todo, trans)
            residual[todo] = np.linalg.norm(r[:, todo], axis=0) / b_norm[todo]
            todo = todo[residual[todo] > self.rtol]
            if not len(todo):
                break
            wanted = np.min(self.rtol * b_norm[todo] / np.linalg.norm(r[:, todo], axis=0))
            dx, its, left = self._gmres(r[:, todo], min(0.5, wanted), trans)
            x[:, todo] += dx
            iterations += its
            residual[todo] = left / b_norm[todo]
            todo = todo[residual[todo] > self.rtol]
            if not len(todo):
                break
        if np.any(residual[cols] > 10.0 * self.rtol):
            raise ValueError(
                f"the iterative solve reached a residual of {residual.max():.1e} only (wanted "
                f"{self.rtol:.1e}): check the mesh for duplicate or overlapping panels, or use "
                f"--solver dense."
            )
        self.stats.iterations.append(int(iterations))
        self.stats.residuals.extend(float(residual[k]) for k in cols)
        self.stats.solve_s += time.perf_counter() - t0
        return x[:, 0] if single else x

    def _accurate_residual(self, b, x, cols, trans: bool) -> np.ndarray:
        """b − A x with the accurate far field, all columns in one batched FMM call."""
        r = np.zeros_like(b)
        if len(cols):
            product = self.operator.apply_transposed if trans else self.operator.apply
            r[:, cols] = b[:, cols] - product(x[:, cols].T, accurate=True).T
            self.stats.matvecs += 1
        return r

    def _gmres(self, b: np.ndarray, rtol: float, trans: bool) -> tuple[np.ndarray, int, np.ndarray]:
        """X (N, k) with |b_k − A x_k| <= rtol |b_k| (cheap far field, all columns in one stacked
        GMRES: one batched FMM call per iteration), the iterations, and |b_k − A x_k|."""
        product = self.operator.apply_transposed if trans else self.operator.apply
        precondition = "T" if trans else "N"

        def apply(v):
            self.stats.matvecs += 1
            return product(v.T).T

        def smoothed(r):
            y = self._ilu.solve(r, precondition)
            for _ in range(SMOOTHING_STEPS):
                y += self._ilu.solve(r - self.operator.apply_near(y, trans), precondition)
            return y

        x, iterations, left = stacked_gmres(
            apply,
            smoothed,
            b,
            rtol,
            restart=RESTART,
            maxiter=max(1, MAX_ITERATIONS // RESTART),
        )
        if iterations < 0 or not np.all(np.isfinite(x)):
            raise ValueError(
                f"the iterative solve did not converge in {MAX_ITERATIONS} iterations: check the "
                f"mesh for duplicate or overlapping panels, or use --solver dense."
            )
        return x, iterations, left
