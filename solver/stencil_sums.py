"""The stencil's gradient sum g_i = Σ_k W[i, k] (f[nbr_ik] − f_i) as a compiled loop.

NumPy's version (:func:`solver.surface.surface_gradient`) gathers the (F, N, K) differences
and contracts them with an einsum: on the 1768-panel keel 9-16 ms per call, and each analysis
calls it twice (the velocity, then ∇Cp), a tenth of a slider move's server time. The loop
reads each weight once and needs no temporary: well under a millisecond. Real values only; the
complex step keeps the NumPy path.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def _gradient_sums(f, weights, nbr_idx, out):
    """out (F, N, 3) = Σ_k W[i, k] (f[:, nbr_ik] − f[:, i]); padding (nbr < 0) is skipped."""
    n_f, n = f.shape
    n_k = nbr_idx.shape[1]
    for c in range(n_f):
        for i in range(n):
            fi = f[c, i]
            g0 = 0.0
            g1 = 0.0
            g2 = 0.0
            for k in range(n_k):
                j = nbr_idx[i, k]
                if j < 0:
                    continue
                d = f[c, j] - fi
                g0 += weights[i, k, 0] * d
                g1 += weights[i, k, 1] * d
                g2 += weights[i, k, 2] * d
            out[c, i, 0] = g0
            out[c, i, 1] = g1
            out[c, i, 2] = g2
    return out


def gradient_sums(values: np.ndarray, weights: np.ndarray, neighbour_idx: np.ndarray) -> np.ndarray:
    """(..., N, 3) for real ``values`` (..., N), ``weights`` (N, K, 3), ``neighbour_idx``
    (N, K) with −1 on padding."""
    lead = values.shape[:-1]
    n = values.shape[-1]
    f = np.ascontiguousarray(values.reshape(-1, n), dtype=float)
    out = np.empty((f.shape[0], n, 3))
    _gradient_sums(
        f,
        np.ascontiguousarray(weights, dtype=float),
        np.ascontiguousarray(neighbour_idx, dtype=np.int64),
        out,
    )
    return out.reshape(lead + (n, 3))
