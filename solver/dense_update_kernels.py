"""Compiled loops of the dense update (:mod:`solver.dense_update`) and the Kutta fold.

NumPy's fancy-indexed column writes into a C-ordered N × N matrix and ``np.add.at`` were most
of a slider move's bookkeeping outside the kernel evaluations (keel, 1768 panels, 254 moved:
about 40 ms of column gathers, scatters and copies per move, measured with line_profiler). These
loops do the same arithmetic in one pass over the rows each.
"""

from __future__ import annotations

import numba


@numba.njit(cache=True, nogil=True)
def fold_rows(a, aw, upper, lower):
    """a[:, upper[s]] += aw[:, s], a[:, lower[s]] −= aw[:, s] for every wake strip s (in place;
    repeated indices add)."""
    for r in range(a.shape[0]):
        for s in range(upper.shape[0]):
            a[r, upper[s]] += aw[r, s]
            a[r, lower[s]] -= aw[r, s]


@numba.njit(cache=True, nogil=True)
def write_moved_columns(body, kept, moved, at, new_columns, sums):
    """For the moved panels p = moved[q] kept at column at[q] of ``kept`` (the body's columns D):
    sums[i] += new − old (the closure's off-diagonal row sums), body[i, p] = new, kept[i, at[q]]
    = new, with new = new_columns[i, q] and old = kept[i, at[q]]."""
    for i in range(body.shape[0]):
        change = 0.0
        for q in range(moved.shape[0]):
            v = new_columns[i, q]
            change += v - kept[i, at[q]]
            body[i, moved[q]] = v
            kept[i, at[q]] = v
        sums[i] += change


@numba.njit(cache=True, nogil=True)
def fold_kept_columns(block, aw, upper, lower, position):
    """block[:, position[upper[s]]] += aw[:, s], block[:, position[lower[s]]] −= aw[:, s] for
    every wake strip s whose panel is kept (position ≥ 0): the fold on the columns D."""
    for r in range(block.shape[0]):
        for s in range(upper.shape[0]):
            pu = position[upper[s]]
            if pu >= 0:
                block[r, pu] += aw[r, s]
            pl = position[lower[s]]
            if pl >= 0:
                block[r, pl] -= aw[r, s]
