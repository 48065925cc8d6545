"""Compiled surface-streamline marching for the boundary-layer strips (docs/boundary_layer.md section 12).

The marching rule is that of :mod:`solver.streamlines` (second-order predictor–corrector on
the surface, projection onto the one-ring of the current triangle), compiled with numba
because the strips need hundreds of streamlines per flow: the pure-Python tracer costs
~0.4 ms a step, this one ~1 µs. The field is linear over the triangles of each panel and
projected into the triangle's plane, as there, but its corner values are area-weighted means
over the panels at the corner's node whose normal lies within 60° of the panel's own (the
stencil rule of docs/theory.md section 5), not over all of them: across a sharp trailing edge
or a fin–hull corner the upper and lower (fin and hull) flows stay apart instead of being
averaged into a spurious convergence there.

Symmetry planes: a trial point on the far side of a plane is reflected back, onto the side the
mesh lies on (the keel's hull lies below its waterline plane z = 0, the fairing above its road).

Besides the path, every sample carries the surface divergence of the interpolated velocity,
div_S V, averaged to the nodes and interpolated like V; d ln(h Ue)/ds = div_S V / Ue gives the
streamline spreading h (module :mod:`solver.boundary_layer.strips`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from ..mesh import PanelMesh, normalise_symmetry
from .triangles import mesh_triangles

_PLANE_AXIS = {"y": 1, "z": 2}

#: why a march stopped (codes returned by the kernel, names in :data:`END_REASONS`)
STAGNATION, BLOCKED, MAX_STEPS, MAX_LENGTH, LOOP = 0, 1, 2, 3, 4
END_REASONS = ("stagnation", "blocked", "max_steps", "max_length", "closed loop")


@dataclass(frozen=True, eq=False)
class SurfaceTriangulation:
    """A panel mesh split into triangles with the velocity field of one flow on its nodes.

    Attributes
    ----------
    tris : (T, 3) int, node indices (a quad is split along its 0–2 diagonal)
    tri_panel : (T,) int, the panel of each triangle
    corners : (T, 3, 3) float [m]
    tri_normals : (T, 3) float
    corner_velocity : (T, 3, 3) float [m/s], the field at each triangle's corners
    corner_divergence : (T, 3) float [1/s], div_S V at the corners (means of the triangles'
        own divergences, by the same rule)
    ring_ptr, ring_idx : CSR of the triangles sharing a node with each triangle
    steps : (T,) float [m], march step on each triangle
    plane_axes, plane_sides : the symmetry planes (axis 1 or 2) and the side (+1, −1) the mesh is on
    panel_widths : (N,) float [m], :func:`.triangles.panel_widths`
    centres, radii : (T, 3), (T,) float [m], the triangles' bounding spheres (for :func:`_project`)
    """

    tris: np.ndarray
    tri_panel: np.ndarray
    corners: np.ndarray
    tri_normals: np.ndarray
    corner_velocity: np.ndarray
    corner_divergence: np.ndarray
    ring_ptr: np.ndarray
    ring_idx: np.ndarray
    steps: np.ndarray
    plane_axes: np.ndarray
    plane_sides: np.ndarray
    panel_widths: np.ndarray
    centres: np.ndarray
    radii: np.ndarray

    @property
    def n_triangles(self) -> int:
        return len(self.tris)


def triangulate_flow(
    mesh: PanelMesh, velocity, symmetry=(), step_fraction: float = 0.3
) -> SurfaceTriangulation:
    """The triangles, their one-rings and the node fields of one per-panel velocity (N, 3) [m/s].

    The flow-independent part comes from :func:`.triangles.mesh_triangles` (cached per mesh).
    """
    if not 0 < step_fraction <= 0.5:
        raise ValueError(f"step_fraction must lie in (0, 0.5]; got {step_fraction}.")
    planes = normalise_symmetry(symmetry)
    velocity = np.real(np.asarray(velocity, dtype=float))
    if velocity.shape != (mesh.n_panels, 3) or not np.all(np.isfinite(velocity)):
        raise ValueError(f"velocity must be finite with shape ({mesh.n_panels}, 3); got {velocity.shape}.")
    geo = mesh_triangles(mesh)
    top = geo.topology
    corners = geo.corners
    corner_v = geo.corner_means(velocity[top.tri_panel])
    tol = 1e-9 * max(mesh.size, 1.0)
    for plane in planes:
        axis = _PLANE_AXIS[plane]
        on_plane = np.abs(corners[:, :, axis]) <= tol
        corner_v[..., axis] = np.where(on_plane, 0.0, corner_v[..., axis])  # the images cancel it
    # div_T V = Σ_k V_k · ∇λ_k: the divergence of the linear field in the triangle's plane
    # (its normal part has no in-plane gradient).
    div = np.zeros(top.n_triangles)
    for k in range(3):
        div += np.sum(corner_v[:, k] * geo.grad_lambda[:, k], axis=1)
    div[~geo.has_area] = 0.0
    corner_div = geo.corner_means(div)
    side = []
    for plane in planes:
        coord = mesh.nodes[:, _PLANE_AXIS[plane]]
        side.append(-1.0 if np.sum(coord) < 0 else 1.0)
    return SurfaceTriangulation(
        tris=top.tris,
        tri_panel=top.tri_panel,
        corners=corners,
        tri_normals=geo.normals,
        corner_velocity=np.ascontiguousarray(corner_v),
        corner_divergence=np.ascontiguousarray(corner_div),
        ring_ptr=top.ring_ptr,
        ring_idx=top.ring_idx,
        steps=step_fraction * geo.panel_widths[top.tri_panel],
        plane_axes=np.array([_PLANE_AXIS[p] for p in planes], dtype=np.int64),
        plane_sides=np.array(side, dtype=float),
        panel_widths=geo.panel_widths,
        centres=geo.centres,
        radii=geo.radii,
    )


# --- kernels ---------------------------------------------------------------------------------
@numba.njit(cache=True)
def _closest_on_triangle(p, a, b, c):
    """Closest point of p on triangle abc (Ericson, Real-Time Collision Detection §5.1.5).

    Returns (squared distance, u, v, w), u v w the point's barycentric coordinates.
    """
    ab0, ab1, ab2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    ac0, ac1, ac2 = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    ap0, ap1, ap2 = p[0] - a[0], p[1] - a[1], p[2] - a[2]
    d1 = ab0 * ap0 + ab1 * ap1 + ab2 * ap2
    d2 = ac0 * ap0 + ac1 * ap1 + ac2 * ap2
    u, v, w = 1.0, 0.0, 0.0
    if d1 <= 0.0 and d2 <= 0.0:
        u, v, w = 1.0, 0.0, 0.0
    else:
        bp0, bp1, bp2 = p[0] - b[0], p[1] - b[1], p[2] - b[2]
        d3 = ab0 * bp0 + ab1 * bp1 + ab2 * bp2
        d4 = ac0 * bp0 + ac1 * bp1 + ac2 * bp2
        cp0, cp1, cp2 = p[0] - c[0], p[1] - c[1], p[2] - c[2]
        d5 = ab0 * cp0 + ab1 * cp1 + ab2 * cp2
        d6 = ac0 * cp0 + ac1 * cp1 + ac2 * cp2
        vc = d1 * d4 - d3 * d2
        vb = d5 * d2 - d1 * d6
        va = d3 * d6 - d5 * d4
        if d3 >= 0.0 and d4 <= d3:
            u, v, w = 0.0, 1.0, 0.0
        elif d6 >= 0.0 and d5 <= d6:
            u, v, w = 0.0, 0.0, 1.0
        elif vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
            t = d1 / (d1 - d3)
            u, v, w = 1.0 - t, t, 0.0
        elif vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
            t = d2 / (d2 - d6)
            u, v, w = 1.0 - t, 0.0, t
        elif va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
            t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
            u, v, w = 0.0, 1.0 - t, t
        else:
            den = va + vb + vc
            if den <= 0.0:  # degenerate triangle: its first corner
                u, v, w = 1.0, 0.0, 0.0
            else:
                v = vb / den
                w = vc / den
                u = 1.0 - v - w
    dist2 = 0.0
    for j in range(3):
        q = u * a[j] + v * b[j] + w * c[j]
        dist2 += (q - p[j]) ** 2
    return dist2, u, v, w


@numba.njit(cache=True)
def _project(q, hint, first, last, ring_idx, corners, normals, centres, radii, bary_out, point_out):
    """Closest point of q on the triangles ring_idx[first:last]; returns the triangle.

    The first triangle in ring order at the least distance, as a search of every one would
    give. ``hint``, a triangle of the ring (the current one), bounds that distance; a
    triangle lies within the disc of radius ``radii`` about ``centres`` in its plane, so its
    distance is at least √(h² + (r − radius)²₊) (h, r: q's offsets from the centre normal to
    and in that plane), and where that exceeds the bound its (costlier) closest-point test is
    skipped: it cannot hold the closest point. The radii carry a margin that keeps rounding
    from ever skipping the closest one (:data:`.triangles.SPHERE_MARGIN`).
    """
    hint_d2, hu, hv, hw = _closest_on_triangle(q, corners[hint, 0], corners[hint, 1], corners[hint, 2])
    bound2 = hint_d2
    bound = np.sqrt(bound2)
    best, best_d2 = -1, np.inf
    for r in range(first, last):
        t = ring_idx[r]
        if t == hint:  # already tested
            if hint_d2 < best_d2:
                best_d2, best = hint_d2, t
                bary_out[0], bary_out[1], bary_out[2] = hu, hv, hw
            continue
        rho = radii[t]
        dx, dy, dz = q[0] - centres[t, 0], q[1] - centres[t, 1], q[2] - centres[t, 2]
        dc2 = dx * dx + dy * dy + dz * dz
        reach = bound + rho
        if dc2 > reach * reach:
            continue  # beyond the bounding sphere
        h = dx * normals[t, 0] + dy * normals[t, 1] + dz * normals[t, 2]
        low2 = h * h
        r2 = dc2 - low2
        if r2 > rho * rho:
            gap = np.sqrt(r2) - rho
            low2 += gap * gap
        reach = bound + 1e-6 * rho
        if low2 > reach * reach:
            continue  # beyond the disc
        d2, u, v, w = _closest_on_triangle(q, corners[t, 0], corners[t, 1], corners[t, 2])
        if d2 < best_d2:
            best_d2, best = d2, t
            bary_out[0], bary_out[1], bary_out[2] = u, v, w
            if d2 < bound2:
                bound2, bound = d2, np.sqrt(d2)
    for j in range(3):
        point_out[j] = (
            bary_out[0] * corners[best, 0, j]
            + bary_out[1] * corners[best, 1, j]
            + bary_out[2] * corners[best, 2, j]
        )
    return best


@numba.njit(cache=True)
def _field(t, bary, corner_velocity, tri_normals, out):
    """Interpolated velocity projected into triangle t's plane (written to out); returns |V|."""
    for j in range(3):
        out[j] = (
            bary[0] * corner_velocity[t, 0, j]
            + bary[1] * corner_velocity[t, 1, j]
            + bary[2] * corner_velocity[t, 2, j]
        )
    vn = out[0] * tri_normals[t, 0] + out[1] * tri_normals[t, 1] + out[2] * tri_normals[t, 2]
    for j in range(3):
        out[j] -= vn * tri_normals[t, j]
    return np.sqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2)


@numba.njit(cache=True)
def _fold(q, plane_axes, plane_sides):
    for i in range(len(plane_axes)):
        a = plane_axes[i]
        if q[a] * plane_sides[i] < 0.0:
            q[a] = -q[a]


@numba.njit(cache=True)
def march(
    tri0,
    p0,
    bary0,
    sign,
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
    out_tri,
    out_points,
    out_bary,
):
    """March from (tri0, p0, bary0) along sign × V; fills the out arrays (excluding the start).

    Returns (number of points written, reason code). The rule is that of
    :meth:`solver.streamlines.StreamlineTracer._march`, and a march that steps back to
    within half a step of where it was two steps before (to and fro across a critical point
    the flip test misses, e.g. one on a symmetry plane) stops there as at a stagnation point.
    """
    t, p, b = tri0, p0.copy(), bary0.copy()
    v1 = np.empty(3)
    v2 = np.empty(3)
    d_prev = np.zeros(3)
    have_prev = False
    q = np.empty(3)
    bm = np.empty(3)
    pm = np.empty(3)
    bn = np.empty(3)
    pn = np.empty(3)
    back2 = p0.copy()  # the point two steps ago
    back1 = p0.copy()
    length = 0.0
    far = 0.0  # the largest squared distance from the start so far
    n = 0
    reason = MAX_STEPS
    for _ in range(max_steps):
        s1 = _field(t, b, corner_velocity, tri_normals, v1)
        if s1 < v_stop:
            reason = STAGNATION
            break
        if have_prev and sign * (v1[0] * d_prev[0] + v1[1] * d_prev[1] + v1[2] * d_prev[2]) < 0.0:
            reason = STAGNATION  # the direction flipped: a critical point was crossed
            break
        h = steps[t]
        first, last = ring_ptr[t], ring_ptr[t + 1]
        for j in range(3):
            q[j] = p[j] + 0.5 * h * sign * v1[j] / s1
        _fold(q, plane_axes, plane_sides)
        tm = _project(q, t, first, last, ring_idx, corners, tri_normals, centres, radii, bm, pm)
        s2 = _field(tm, bm, corner_velocity, tri_normals, v2)
        if s2 < v_stop or (v1[0] * v2[0] + v1[1] * v2[1] + v1[2] * v2[2]) < 0.0:
            reason = STAGNATION  # the critical point lies within half a step
            break
        for j in range(3):
            q[j] = p[j] + h * sign * v2[j] / s2
        _fold(q, plane_axes, plane_sides)
        tn = _project(q, t, first, last, ring_idx, corners, tri_normals, centres, radii, bn, pn)
        step = np.sqrt((pn[0] - p[0]) ** 2 + (pn[1] - p[1]) ** 2 + (pn[2] - p[2]) ** 2)
        if step < 0.1 * h:
            reason = BLOCKED
            for i in range(len(plane_axes)):  # held at a symmetry plane: a stagnation line in it
                if abs(pn[plane_axes[i]]) < h:
                    reason = STAGNATION
            break
        if (
            n >= 1
            and (pn[0] - back2[0]) ** 2 + (pn[1] - back2[1]) ** 2 + (pn[2] - back2[2]) ** 2 < 0.25 * h * h
        ):
            reason = STAGNATION  # stepping to and fro across a critical point (e.g. folded at a plane)
            break
        out_tri[n] = tn
        for j in range(3):
            out_points[n, j] = pn[j]
            out_bary[n, j] = bn[j]
            d_prev[j] = sign * v2[j] / s2
        have_prev = True
        back2[:] = back1
        back1[:] = pn
        n += 1
        length += step
        t = tn
        p[:] = pn
        b[:] = bn
        if length > max_length:
            reason = MAX_LENGTH
            break
        d0 = (pn[0] - p0[0]) ** 2 + (pn[1] - p0[1]) ** 2 + (pn[2] - p0[2]) ** 2
        far = max(far, d0)
        if far > 16.0 * h * h and d0 < h * h:
            reason = LOOP  # back at the start after going away from it: a closed streamline
            break
    return n, reason


@numba.njit(cache=True)
def sample_fields(tri, bary, corner_velocity, corner_divergence, tri_normals, speeds, divergence):
    """|V| and div_S V at every sample (tri (n,), bary (n, 3)) into speeds, divergence (n,)."""
    v = np.empty(3)
    for i in range(len(tri)):
        t = tri[i]
        speeds[i] = _field(t, bary[i], corner_velocity, tri_normals, v)
        divergence[i] = (
            bary[i, 0] * corner_divergence[t, 0]
            + bary[i, 1] * corner_divergence[t, 1]
            + bary[i, 2] * corner_divergence[t, 2]
        )
