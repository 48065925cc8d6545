"""A matrix that differs from a factorised one in a few rows and columns, solved on the old LU.

A slider move changes the rows and columns of the panels it moves (docs/theory.md section 3):
the new folded matrix is A₁ = A₀ + ΔA with ΔA nonzero only in the rows and columns of a set D
of panels, plus a diagonal that the closure identity A_jj = 1 − Σ_{i≠j} A_ji perturbs by
rounding in the other rows. :class:`UpdatedLuSystem` keeps the LU factors of A₀ and ΔA exactly
(the rows R = ΔA[D, :], the columns C = ΔA[:, D] without the rows D, the diagonal d outside D)
and solves A₁ x = b by GMRES on the right-preconditioned operator

    T w = A₁ A₀⁻¹ w = w + ΔA (A₀⁻¹ w),        x = A₀⁻¹ w,

so that an iteration costs one LU solve (a read of the factors) and a product with ΔA
(O(N |D|)): the dense A₁ is never read. T differs from the identity by ΔA A₀⁻¹, of rank at
most 2 |D| and small for a small move, so GMRES needs a few iterations; its residual
b − T w is the true residual b − A₁ x. A solve may start from the w and x of an earlier one
on the same A₀ (the previous shape's): T w₀ = w₀ + ΔA x₀ costs no LU solve, and a slider step
changes μ little, so the iterations only reduce the step's own residual.

A direct Woodbury solve would instead apply A₀⁻¹ to 2 |D| columns (≈ 6 |D| / N of an LU in
flops: 0.9 LU for a keel patch of 252 of 1768 panels), more than these few iterations cost.
The ΔA product is a compiled single-threaded loop: a BLAS call with one or two right-hand
sides wakes OpenBLAS's worker threads, which on a machine whose cores are busy costs more
than the product (1768 × 466 by 466 × 2: 32 ms with two threads, 1.3 ms with one, measured
here under load ~20). The transposed system (adjoints) is solved the same way with Aᵀ.
Should GMRES not converge (a move far from A₀), A₁ = A₀ + ΔA is formed and factorised.
"""

from __future__ import annotations

import numba
import numpy as np
import scipy.linalg

from .stacked_gmres import stacked_gmres

#: Relative residual of the GMRES solves: x equals a fresh LU's to about κ(A₁) × RTOL, and
#: κ ≤ 1.8e3 for the built-in cases (2-norm; wing_fuselage the largest), so within 2e-10.
RTOL = 1e-13


@numba.njit(cache=True, fastmath={"reassoc", "contract", "nsz"})
def _delta_product(rows, row_delta, column_delta, diagonal, zt, trans):
    """(ΔA z)ᵀ (``trans``: (ΔAᵀ z)ᵀ) for zt = zᵀ (k, N) and
    ΔA = E_rows row_delta + column_delta E_rowsᵀ + diag(diagonal); every inner loop is contiguous."""
    k, n = zt.shape
    m = len(rows)
    out = np.empty((k, n))
    picked = np.empty((k, m))  # z at the rows D
    for c in range(k):
        for j in range(n):
            out[c, j] = diagonal[j] * zt[c, j]
        for q in range(m):
            picked[c, q] = zt[c, rows[q]]
    sums = np.zeros((k, m))
    for c in range(k):
        for q in range(m):
            if trans:  # out += row_deltaᵀ z[D]
                a = picked[c, q]
                for j in range(n):
                    out[c, j] += a * row_delta[q, j]
            else:  # out[D] += row_delta z
                acc = 0.0
                for j in range(n):
                    acc += row_delta[q, j] * zt[c, j]
                sums[c, q] = acc
        for i in range(n):
            if trans:  # out[D] += column_deltaᵀ z
                a = zt[c, i]
                for q in range(m):
                    sums[c, q] += a * column_delta[i, q]
            else:  # out += column_delta z[D]
                acc = 0.0
                for q in range(m):
                    acc += column_delta[i, q] * picked[c, q]
                out[c, i] += acc
        for q in range(m):
            out[c, rows[q]] += sums[c, q]
    return out


@numba.njit(cache=True, fastmath={"reassoc", "contract", "nsz"})
def _delta_product_pair(rows, row_delta, column_delta, diagonal, zt, trans):
    """:func:`_delta_product` for k = 2 (two freestreams): both columns in one pass over
    ``row_delta`` and ``column_delta``, which the general loop reads once per column; the
    product is memory-bound, so this halves its time (keel, |D| = 716: 7.1 -> 4.3 ms)."""
    n = zt.shape[1]
    m = len(rows)
    z0 = zt[0]
    z1 = zt[1]
    out = np.empty((2, n))
    p0 = np.empty(m)
    p1 = np.empty(m)
    for j in range(n):
        out[0, j] = diagonal[j] * z0[j]
        out[1, j] = diagonal[j] * z1[j]
    for q in range(m):
        p0[q] = z0[rows[q]]
        p1[q] = z1[rows[q]]
    s0 = np.zeros(m)
    s1 = np.zeros(m)
    for q in range(m):
        rq = row_delta[q]
        if trans:
            a0 = p0[q]
            a1 = p1[q]
            for j in range(n):
                out[0, j] += a0 * rq[j]
                out[1, j] += a1 * rq[j]
        else:
            acc0 = 0.0
            acc1 = 0.0
            for j in range(n):
                acc0 += rq[j] * z0[j]
                acc1 += rq[j] * z1[j]
            s0[q] = acc0
            s1[q] = acc1
    for i in range(n):
        ci = column_delta[i]
        if trans:
            a0 = z0[i]
            a1 = z1[i]
            for q in range(m):
                s0[q] += a0 * ci[q]
                s1[q] += a1 * ci[q]
        else:
            acc0 = 0.0
            acc1 = 0.0
            for q in range(m):
                acc0 += ci[q] * p0[q]
                acc1 += ci[q] * p1[q]
            out[0, i] += acc0
            out[1, i] += acc1
    for q in range(m):
        out[0, rows[q]] += s0[q]
        out[1, rows[q]] += s1[q]
    return out


def _last_solve(record: dict, residual: np.ndarray, dw: np.ndarray) -> np.ndarray | None:
    """A₀⁻¹ dw from GMRES's last product, which solved A₀ for dw's columns scaled to unit norm
    (:func:`solver.stacked_gmres.stacked_gmres` ends on a product of its solution, scaled as
    here): saves an LU solve; None when that product was of another vector."""
    b = residual.reshape(len(residual), -1)
    d = dw.reshape(len(dw), -1)
    cols = np.nonzero(np.any(b != 0.0, axis=0))[0]
    if "v" not in record or record["v"].shape != (len(b), len(cols)):
        return None
    scale = np.linalg.norm(b[:, cols], axis=0)
    if not np.array_equal(record["v"] * scale, d[:, cols]):
        return None
    out = np.zeros_like(d)
    out[:, cols] = record["solved"] * scale
    return out.reshape(dw.shape)


class UpdatedLuSystem:
    """A₁ = A₀ + ΔA with A₀ (``base``, not modified), its LU factors and ΔA in ``rows``.

    ``row_delta`` (|D|, N) = ΔA[D, :]; ``column_delta`` (N, |D|) = ΔA[:, D] with the rows D
    zeroed (they are in ``row_delta``); ``diagonal_delta`` (N,) = ΔA_jj outside D, zero on D.
    ``solve(rhs (N, k), trans)`` like :meth:`solver.fast_solve.FastSystem.solve`.
    """

    def __init__(
        self,
        base: np.ndarray,
        lu: tuple,
        rows: np.ndarray,
        row_delta: np.ndarray,
        column_delta: np.ndarray,
        diagonal_delta: np.ndarray,
    ):
        self.base = base
        self.lu = lu
        self.rows = np.asarray(rows, dtype=np.int64)
        self.row_delta = np.ascontiguousarray(row_delta)
        self.column_delta = np.ascontiguousarray(column_delta)
        self.diagonal_delta = np.ascontiguousarray(diagonal_delta)
        self.iterations: list[int] = []
        #: (w, x) of the last forward solve: a start for the next shape's on the same A₀
        self.last: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def exact(self) -> bool:
        """True when the factors are those of A₁ itself (then a solve is one LU solve)."""
        return not len(self.rows) and not np.any(self.diagonal_delta)

    def delta_product(self, z: np.ndarray, trans: bool = False) -> np.ndarray:
        """ΔA z (or ΔAᵀ z) for z (N,) or (N, k), in O(N |D| k)."""
        zt = np.ascontiguousarray(np.asarray(z, dtype=float).reshape(z.shape[0], -1).T)
        args = (self.rows, self.row_delta, self.column_delta, self.diagonal_delta)
        parts = [np.zeros((0, zt.shape[1]))]
        for c in range(0, len(zt), 2):  # pairs of columns share a read of ΔA
            pair = zt[c : c + 2]
            kernel = _delta_product_pair if len(pair) == 2 else _delta_product
            parts.append(kernel(*args, pair, trans))
        return np.concatenate(parts, axis=0).T.reshape(z.shape)

    def solve(
        self, rhs: np.ndarray, trans: bool = False, start: tuple[np.ndarray, np.ndarray] | None = None
    ) -> np.ndarray:
        """x with A₁ x = rhs (Aᵀ with ``trans``); ``start``: (w₀, x₀ = A₀⁻¹ w₀) of an earlier
        forward solve on the same factors, for a forward solve."""
        rhs = np.asarray(rhs, dtype=float)
        t = int(trans)

        def old_solve(v):
            return scipy.linalg.lu_solve(self.lu, v, trans=t, check_finite=False)

        if self.exact:
            x = old_solve(rhs)
            if not trans:
                self.last = (rhs.copy(), x)
            return x
        w0, x0 = np.zeros_like(rhs), np.zeros_like(rhs)
        residual = rhs
        if start is not None and not trans and start[0].shape == rhs.shape:
            w0, x0 = start
            residual = rhs - (w0 + self.delta_product(x0))
        # GMRES on the correction, to the tolerance relative to the full right-hand side
        size = np.linalg.norm(rhs.reshape(len(rhs), -1), axis=0)
        left = np.linalg.norm(residual.reshape(len(rhs), -1), axis=0)
        used = (left > 0) & (size > 0)
        if not np.any(left > 0):
            return old_solve(w0)
        rtol = min(1.0, RTOL * float(np.min(size[used] / left[used]))) if np.any(used) else RTOL
        record: dict = {}

        def apply(v):
            record["v"], record["solved"] = v, old_solve(v)
            return v + self.delta_product(record["solved"], trans)

        dw, iterations, _ = stacked_gmres(apply, lambda v: v, residual, rtol)
        self.iterations.append(iterations)
        if iterations < 0:  # far from A₀: factorise A₁ itself, for this and later solves
            self._factorise_updated()
            return self.solve(rhs, trans)
        w = w0 + dw
        solved = _last_solve(record, residual, dw)
        x = old_solve(w) if solved is None else x0 + solved
        if not trans:
            self.last = (w, x)
        return x

    def matrix(self) -> np.ndarray:
        """A₁ = A₀ + ΔA, formed (N²)."""
        a = self.base.copy()
        a[self.rows] += self.row_delta
        a[:, self.rows] += self.column_delta
        a.flat[:: len(a) + 1] += self.diagonal_delta
        return a

    def _factorise_updated(self) -> None:
        self.base = self.matrix()
        self.lu = scipy.linalg.lu_factor(self.base, check_finite=False)
        self.rows = self.rows[:0]
        self.diagonal_delta = np.zeros_like(self.diagonal_delta)
        self.last = None
