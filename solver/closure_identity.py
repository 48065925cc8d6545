"""The closure diagonal of a closed body from its winding number, instead of from its row sums.

The Dirichlet system's diagonal is d_j = 1 − Σ_{i≠j} A_ji (:mod:`solver.influence`): the own
panel's share of the identity "a point just inside a closed surface sees it under 4π". The
dense path sums the row; the fast path (:mod:`solver.fast_solve`) would need one more far-field
sum at the accurate FMM precision for it, a sum of N terms of either sign whose result is
O(1/2), so FMM3D's absolute error shows fully (14 s of a 40 000-panel wing's 119 s).

On a closed body the sum is known without summing. The solid angles of all panels and their
images at a point x add up to 4π W(x), W the winding number: 1 inside the body (together with
its images), 0 outside. Every term but the own panel's is continuous where x crosses panel j,
so, with ω_j = Ω(x_j; P_j)/4π the own panel at its collocation point and ι_j = Σ_images
Ω(s ∘ x_j; P_j)/4π its images there (the dense closure absorbs both),

    Σ_{i≠j} A_ji = W(x_j) − ω_j − ι_j,      d_j = 1 − W(x_j) + ω_j + ι_j.

The kernel cannot give ω_j on a flat panel: there x_j lies in the panel's plane, where Ω jumps
between ±2π, and at the centre of a parallelogram x_j even lies on the diagonal that splits it
into its two triangles, where the formula is 0/0. Two cases:

- a flat panel (every triangle; a quad whose warp h, the distance between the midpoints of its
  diagonals along the normal, is below ``FLAT_WARP`` of its diameter): the inside limit
  applies, ω → 1/2 and W = 1, so d_j = 1/2 + ι_j;
- a warped quad: its centroid lies off its two triangles, by about h/2, just inside (ω_j close
  to +1/2, W = 1, d_j = ω_j + ι_j) or just outside (ω_j close to −1/2, W = 0, d_j = 1 + ω_j + ι_j).
  Both read d_j = ι_j + (ω_j mod 1). On the concave side of the fold Ω exceeds 2π and the
  kernel's combined atan2 returns Ω − 4π (:mod:`solver.influence`): ω_j − 1, the same modulo 1.

A flat panel taken as flat errs by O(h/d) (a fold of angle ~h/d moves Ω by about twice that
angle), and the kernel's rounding on a warped one is about 1e-16 d/h; ``FLAT_WARP`` = 1e-8
keeps both near 1e-8, the accuracy of the far-field sum this replaces.

This holds when every component is closed (with its images across the declared planes),
its normals point out, and no component lies inside another; :func:`closed_body_diagonal`
checks the first two exactly and the last by disjoint bounding boxes, and returns None (sum
the rows) otherwise. A self-intersecting body (W = 2 somewhere) breaks it too; the optimiser
refuses such shapes and an analysis of one is meaningless either way. On the built-in meshes
it equals the dense closure to rounding (tests/test_closure_identity.py).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .influence import image_signs, panel_half_solid_angle
from .mesh import PanelMesh
from .mesh_checks import component_labels, signed_volumes

#: Warp over diameter below which a quad counts as flat (module docstring).
FLAT_WARP = 1e-8


@numba.njit(cache=True, parallel=True, nogil=True)
def _own_panel_shares(targets, cx, cy, cz, tri_pad, signs):
    """(ω, ι) (N,) each: the own panel j at x_j, and its images there, in units of 4π."""
    n = targets.shape[0]
    own = np.empty(n)
    images = np.zeros(n)
    scale = 2.0 / (4.0 * math.pi)
    for j in numba.prange(n):
        for s in range(signs.shape[0]):
            x = targets[j, 0] * signs[s, 0]
            y = targets[j, 1] * signs[s, 1]
            z = targets[j, 2] * signs[s, 2]
            share = scale * panel_half_solid_angle(x, y, z, cx, cy, cz, tri_pad, j)
            if s == 0:
                own[j] = share
            else:
                images[j] += share
    return own, images


def winding_closure_holds(mesh: PanelMesh, symmetry: tuple[str, ...]) -> bool:
    """True when every component is closed with its images, faces out, and none can lie inside
    another (their bounding boxes are disjoint)."""
    volumes = signed_volumes(mesh, symmetry)
    if not len(volumes) or not np.all(np.isfinite(volumes)) or np.any(volumes <= 0.0):
        return False
    if len(volumes) == 1:
        return True
    labels = component_labels(mesh)
    corners = mesh.corners
    lo = np.array([corners[labels == c].reshape(-1, 3).min(axis=0) for c in range(len(volumes))])
    hi = np.array([corners[labels == c].reshape(-1, 3).max(axis=0) for c in range(len(volumes))])
    for a in range(len(volumes)):
        overlap = np.all((lo[a] <= hi) & (lo <= hi[a]), axis=1)
        overlap[a] = False
        if np.any(overlap):
            return False
    return True


def closed_body_diagonal(mesh: PanelMesh, symmetry: tuple[str, ...]) -> np.ndarray | None:
    """d (N,), d_j = 1 − Σ_{i≠j} A_ji from the winding number (module docstring), or None
    where the identity cannot be trusted (then the rows must be summed)."""
    if not winding_closure_holds(mesh, symmetry):
        return None
    corners = np.ascontiguousarray(mesh.corners, dtype=float)
    own, images = _own_panel_shares(
        np.ascontiguousarray(mesh.centroids, dtype=float),
        np.ascontiguousarray(corners[:, :, 0].T),
        np.ascontiguousarray(corners[:, :, 1].T),
        np.ascontiguousarray(corners[:, :, 2].T),
        mesh.is_triangle.astype(float),
        np.ascontiguousarray(image_signs(symmetry), dtype=float),
    )
    c = mesh.corners
    warp = np.einsum("ij,ij->i", 0.5 * (c[:, 1] + c[:, 3] - c[:, 0] - c[:, 2]), mesh.normals)
    flat = mesh.is_triangle | (np.abs(warp) < FLAT_WARP * mesh.diameters)
    return np.where(flat, 0.5, np.mod(own, 1.0)) + images
