"""One strip's samples from its seed panel, compiled (docs/boundary_layer.md section 12.1).

From the seed panel's centroid projected onto the surface, the streamline is marched
upstream to its attachment end and downstream to its end (:func:`.tracing.march`); the
samples, ordered from the upstream end, then carry the arc length s, the edge speed Ue = |V|
(at least 10⁻⁶ of its largest value on the strip), div_S V, the streamwise coordinate, the
width of their panel and a smoothed dUe/ds (least-squares slope over ± one panel width). A
sample repeating the one before it (a step that only slid along an edge) is dropped.

All of it in one compiled call per strip: done step by step in Python it cost several times
the march itself (a few hundred array operations per strip, hundreds of strips per flow).
"""

from __future__ import annotations

import numba
import numpy as np

from .tracing import _project, march, sample_fields


class StripBuffers:
    """Work arrays of :func:`trace_seed` for strips of up to ``max_steps`` steps each way."""

    def __init__(self, max_steps: int) -> None:
        n = 2 * max_steps + 1
        self.max_steps = max_steps
        self.march_tri = np.empty(max_steps, dtype=np.int64)
        self.march_points = np.empty((max_steps, 3))
        self.march_bary = np.empty((max_steps, 3))
        self.tri = np.empty(n, dtype=np.int64)
        self.bary = np.empty((n, 3))
        self.points = np.empty((n, 3))
        self.panel = np.empty(n, dtype=np.int64)
        self.arc_length = np.empty(n)
        self.speed = np.empty(n)
        self.slope = np.empty(n)
        self.divergence = np.empty(n)
        self.streamwise = np.empty(n)
        self.width = np.empty(n)

    def outputs(self) -> tuple:
        return (
            self.march_tri,
            self.march_points,
            self.march_bary,
            self.tri,
            self.bary,
            self.points,
            self.panel,
            self.arc_length,
            self.speed,
            self.slope,
            self.divergence,
            self.streamwise,
            self.width,
        )


@numba.njit(cache=True)
def slope_windows(s, half_width):
    """(lo, hi) (n,) int: the samples lo[i]..hi[i] within ± half_width[i] of s[i] (s ascending),
    the windows of :func:`smoothed_slopes` and of its transpose."""
    n = len(s)
    lo = np.zeros(n, dtype=np.int64)
    hi = np.zeros(n, dtype=np.int64)
    a = 0
    b = 0
    for i in range(n):
        while s[i] - s[a] > half_width[i]:
            a += 1
        while b + 1 < n and s[b + 1] - s[i] <= half_width[i]:
            b += 1
        lo[i] = a
        hi[i] = b
    return lo, hi


@numba.njit(cache=True)
def window_centre(s, lo, hi):
    """(s̄, Σ (s_j − s̄)²) over the window lo..hi: a least-squares slope is Σ (s_j − s̄) f_j / that."""
    sm = 0.0
    for j in range(lo, hi + 1):
        sm += s[j]
    sm /= hi - lo + 1
    den = 0.0
    for j in range(lo, hi + 1):
        den += (s[j] - sm) ** 2
    return sm, den


@numba.njit(cache=True)
def smoothed_slopes(s, f, half_width, out):
    """Least-squares slope of f(s) over the samples within ± half_width[i] of s[i]."""
    lo, hi = slope_windows(s, half_width)
    for i in range(len(s)):
        if hi[i] == lo[i]:
            out[i] = 0.0
            continue
        sm, den = window_centre(s, lo[i], hi[i])
        fm = 0.0
        for j in range(lo[i], hi[i] + 1):
            fm += f[j]
        fm /= hi[i] - lo[i] + 1
        num = 0.0
        for j in range(lo[i], hi[i] + 1):
            num += (s[j] - sm) * (f[j] - fm)
        out[i] = num / den if den > 0.0 else 0.0


@numba.njit(cache=True)
def trace_seed(
    seed,
    centroid,
    axis,
    corners,
    tri_normals,
    corner_velocity,
    corner_divergence,
    ring_ptr,
    ring_idx,
    steps,
    plane_axes,
    plane_sides,
    centres,
    radii,
    tri_panel,
    panel_widths,
    v_stop,
    max_steps,
    max_length,
    march_tri,
    march_points,
    march_bary,
    tri,
    bary,
    points,
    panel,
    arc_length,
    speed,
    slope,
    divergence,
    streamwise,
    width,
):
    """The strip through panel ``seed`` (module docstring) into the arrays from ``points`` on.

    Returns (n_raw, start_reason, end_reason, n, seed_index): the samples marched (with the
    seed's), why each march stopped (:data:`.tracing.END_REASONS`), the samples kept (the
    first n of each output array) and the seed's index among them.
    """
    p0 = np.empty(3)
    b0 = np.empty(3)
    t0 = _project(
        centroid,
        seed,  # the panel's first triangle, in its own one-ring
        ring_ptr[seed],
        ring_ptr[seed + 1],
        ring_idx,
        corners,
        tri_normals,
        centres,
        radii,
        b0,
        p0,
    )
    args = (
        corners,
        tri_normals,
        corner_velocity,
        ring_ptr,
        ring_idx,
        steps,
        plane_axes,
        plane_sides,
        centres,
        radii,
        v_stop,
        max_steps,
        max_length,
    )
    nb, why_start = march(t0, p0, b0, -1.0, *args, march_tri, march_points, march_bary)
    for i in range(nb):  # upstream samples, reversed: the strip starts at its attachment end
        k = nb - 1 - i
        tri[i] = march_tri[k]
        points[i] = march_points[k]
        bary[i] = march_bary[k]
    tri[nb] = t0
    points[nb] = p0
    bary[nb] = b0
    nf, why_end = march(t0, p0, b0, 1.0, *args, march_tri, march_points, march_bary)
    for i in range(nf):
        tri[nb + 1 + i] = march_tri[i]
        points[nb + 1 + i] = march_points[i]
        bary[nb + 1 + i] = march_bary[i]
    n_raw = nb + 1 + nf
    fields = (corner_velocity, corner_divergence, tri_normals)
    sample_fields(tri[:n_raw], bary[:n_raw], *fields, speed, divergence)
    arc_length[0] = 0.0
    for i in range(1, n_raw):
        d = np.sqrt(
            (points[i, 0] - points[i - 1, 0]) ** 2
            + (points[i, 1] - points[i - 1, 1]) ** 2
            + (points[i, 2] - points[i - 1, 2]) ** 2
        )
        arc_length[i] = arc_length[i - 1] + d
    # drop a repeated point (a step that only slid along an edge): a zero-length step
    tiny = 1e-12 * max(arc_length[n_raw - 1], 1e-300)
    n = 0
    seed_index = 0
    s_prev = 0.0
    for i in range(n_raw):
        s_i = arc_length[i]
        if i > 0 and not (s_i - s_prev > tiny):
            s_prev = s_i
            continue
        s_prev = s_i
        arc_length[n] = s_i
        points[n] = points[i]
        tri[n] = tri[i]
        bary[n] = bary[i]
        speed[n] = speed[i]
        divergence[n] = divergence[i]
        if i <= nb:
            seed_index = n
        n += 1
    fastest = 0.0
    for i in range(n):
        fastest = max(fastest, speed[i])
    floor = 1e-6 * max(fastest, 1e-300)
    for i in range(n):
        speed[i] = max(speed[i], floor)
        panel[i] = tri_panel[tri[i]]
        width[i] = panel_widths[panel[i]]
        streamwise[i] = points[i, 0] * axis[0] + points[i, 1] * axis[1] + points[i, 2] * axis[2]
    smoothed_slopes(arc_length[:n], speed[:n], width[:n], slope[:n])
    return n_raw, why_start, why_end, n, seed_index
