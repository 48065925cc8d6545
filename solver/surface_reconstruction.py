"""Local quadratic reconstruction of the body surface through the mesh nodes.

A flat panel's centroid lies inside a convex body: the nodes are on the surface, the panel
plane cuts below it. The second-order surface gradient (:mod:`solver.polynomial_fit`)
measures the offsets between panels on the surface, so it needs, for every panel, how far
the surface lies above its centroid (docs/theory.md section 5). Here, in each panel's frame
(origin at the centroid c, tangents e1, e2, normal n):

    z(u, v) = β0 + β1 u + β2 v + β3 u² + β4 u v + β5 v²

is fitted by weighted least squares (weights 1/|r|², r = node − c) to the heights z = r·n of
the nodes of the panel and of its vertex neighbours within 60° (the 60° rule of
:func:`solver.surface.build_stencil`: the surface is smooth there), on the full body with the
images across the symmetry planes. The height of the surface above the centroid is
η = β0 = z(0, 0) [m], positive where the surface lies on the fluid side (convex bodies).

For a panel of size h on a surface of curvature κ, η ≈ κ h²/8 and the fit recovers it to
O(h⁴) on a sphere (the heights are an even function there) and O(h³) in general.

Complex-step safe in the nodes, centroids and normals (only + − × /, sqrt of sums of
squares and a linear solve, which is analytic; real inputs take the same fit in a numba loop,
:mod:`solver.polynomial_fit_kernels`); the frame's reference tangent and the length
scale are constants fixed on the original mesh, and η does not depend on either (the fit is
invariant under rotations of (e1, e2) in the panel plane and under scaling of u, v).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse
from scipy.spatial import cKDTree

from .mesh import PanelMesh
from .polynomial_fit_kernels import heights_kernel

#: the reconstruction is trusted when the scaled 6×6 normal matrix has λ_min/λ_max at least this
MIN_CONDITIONING = 1e-4
#: relative Tikhonov term of the 6×6 solve (far below any accuracy target; never NaN)
REGULARISATION = 1e-15
N_COEFFS = 6
#: Nodes of a reconstruction ring kept, the nearest to the panel (see build_surface_rings).
MAX_RING_NODES = 64


@dataclass(frozen=True, eq=False)
class SurfaceRings:
    """The nodes each panel's surface reconstruction is fitted to (fixed on the original mesh).

    Attributes
    ----------
    node_idx : (N, J) int
        Node of the (half) mesh; ``-1`` pads.
    node_signs : (N, J, 3) float
        Coordinate signs: the node used is ``node_signs * nodes[node_idx]`` (an image across a
        symmetry plane for a sign pattern other than all ones); ones on padding.
    length_scales : (N,) float [m]
        RMS distance of the ring's nodes from the centroid on the original mesh (scales u, v
        so that the normal matrix is O(1); the result does not depend on it).
    reference_tangents : (N, 3) float
        Unit tangent of the original mesh's panel frame; the frame used is its projection on
        the current panel plane (the result does not depend on it either).
    is_fitted : (N,) bool
        The ring carries a quadratic (at least 6 nodes, well-conditioned); elsewhere η = 0.
    """

    node_idx: np.ndarray
    node_signs: np.ndarray
    length_scales: np.ndarray
    reference_tangents: np.ndarray
    is_fitted: np.ndarray

    def __post_init__(self) -> None:
        for name in ("node_idx", "node_signs", "length_scales", "reference_tangents", "is_fitted"):
            arr = np.array(getattr(self, name))
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)


def node_owners(mesh: PanelMesh, full: PanelMesh, signs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For every node of the unfolded body ``full``: the node of ``mesh`` it is the image of
    (n_full,) and the sign pattern (n_full, 3) with ``full.nodes == signs * mesh.nodes[owner]``."""
    tol = 1e-9 * max(1.0, mesh.size)
    tree = cKDTree(mesh.nodes)
    owner = -np.ones(full.n_nodes, dtype=np.int64)
    owner_signs = np.ones((full.n_nodes, 3))
    for s in signs:
        dist, idx = tree.query(full.nodes * s)
        hit = (dist <= tol) & (owner < 0)
        owner[hit] = idx[hit]
        owner_signs[hit] = s
    if np.any(owner < 0):
        raise RuntimeError("a node of the unfolded body has no counterpart on the half body.")
    return owner, owner_signs


def tangent_frames(normals, reference_tangents):
    """e1, e2 (N, 3): the reference tangent projected on the plane of n and normalised, n × e1.

    Complex-step safe (sqrt of a sum of squares, no conjugation).
    """
    t = np.asarray(reference_tangents)
    u = t - np.sum(t * normals, axis=-1)[..., None] * normals
    e1 = u / np.sqrt(np.sum(u * u, axis=-1))[..., None]
    return e1, np.cross(normals, e1)


def _height_system(nodes, centroids, normals, rings: SurfaceRings):
    """Weights ω (N, J), basis ψ (N, J, 6), heights z (N, J) and P = Σ ω ψ ψᵀ + (1 − fitted) I + εI."""
    mask = rings.node_idx >= 0
    safe = np.where(mask, rings.node_idx, 0)
    r = rings.node_signs * nodes[safe] - centroids[:, None, :]
    e1, e2 = tangent_frames(normals, rings.reference_tangents)
    rho = rings.length_scales[:, None]
    u = np.einsum("njk,nk->nj", r, e1) / rho
    v = np.einsum("njk,nk->nj", r, e2) / rho
    z = np.einsum("njk,nk->nj", r, normals)
    r2 = np.sum(r * r, axis=-1)
    use = mask & rings.is_fitted[:, None]
    omega = np.where(use, rho * rho / np.where(use, r2, 1.0), 0.0)
    psi = np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], axis=-1)
    p = np.einsum("nj,nja,njb->nab", omega, psi, psi)
    p = p + (np.where(rings.is_fitted, 0.0, 1.0)[:, None, None] + REGULARISATION) * np.eye(N_COEFFS)
    return omega, psi, z, p


def surface_heights(nodes, centroids, normals, rings: SurfaceRings, rows=None, out=None) -> np.ndarray:
    """(N,) η [m]: the height of the reconstructed surface above each centroid along n.

    Parameters
    ----------
    nodes : (n_nodes, 3) float or complex [m], the (half) mesh's nodes
    centroids, normals : (N, 3) float or complex, from :func:`solver.surface.panel_geometry`
    rings : SurfaceRings from :func:`build_surface_rings` on the same mesh
    rows, out : real inputs only: recompute η at the panels ``rows`` alone, in ``out`` (N,)
        (the other entries kept: :mod:`solver.fit_update`)
    """
    x, c, n = np.asarray(nodes), np.asarray(centroids), np.asarray(normals)
    if not any(np.iscomplexobj(a) for a in (x, c, n)):  # the same fit in a numba loop
        out = np.zeros(len(c)) if out is None else out
        heights_kernel(
            np.ascontiguousarray(x, dtype=float),
            np.ascontiguousarray(c, dtype=float),
            np.ascontiguousarray(n, dtype=float),
            np.ascontiguousarray(rings.reference_tangents, dtype=float),
            np.ascontiguousarray(rings.length_scales, dtype=float),
            np.ascontiguousarray(rings.is_fitted),
            rings.node_idx,
            rings.node_signs,
            float(REGULARISATION),
            np.arange(len(c)) if rows is None else np.asarray(rows, dtype=np.int64),
            out,
        )
        return out
    if rows is not None or out is not None:
        raise ValueError("surface_heights recomputes chosen rows for real inputs only.")
    omega, psi, z, p = _height_system(x, c, n, rings)
    rhs = np.einsum("nj,nja,nj->na", omega, psi, z)
    return np.linalg.solve(p, rhs[..., None])[:, 0, 0]


def build_surface_rings(
    mesh: PanelMesh,
    full: PanelMesh,
    signs: np.ndarray,
    neighbour_panels: list[list[int]],
) -> SurfaceRings:
    """The reconstruction rings of every panel of ``mesh``.

    Parameters
    ----------
    mesh : PanelMesh, the (half) body
    full : PanelMesh, ``mesh.unfolded(symmetry)`` (panel ``img * N + p`` is image ``img`` of p)
    signs : (n_img, 3) the image sign patterns, identity first
    neighbour_panels : for each panel of ``mesh``, the panels of ``full`` whose nodes enter
        (its vertex neighbours within 60°)
    """
    n = mesh.n_panels
    owner, owner_signs = node_owners(mesh, full, signs)
    # ring i: the nodes of panel i and of its neighbours, sorted (one sparse product for all)
    counts = np.array([len(p) for p in neighbour_panels], dtype=np.int64)
    rows = np.concatenate([np.repeat(np.arange(n), counts), np.arange(n)])
    cols = np.concatenate(
        [
            np.concatenate(
                [np.asarray(p, dtype=np.int64) for p in neighbour_panels] + [np.zeros(0, np.int64)]
            ),
            np.arange(n),
        ]
    )
    panels = scipy.sparse.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, full.n_panels))
    corners = full.corner_idx
    incidence = scipy.sparse.csr_matrix(
        (np.ones(corners.size), (np.repeat(np.arange(full.n_panels), 4), corners.ravel())),
        shape=(full.n_panels, full.n_nodes),
    )
    ring_nodes = (panels @ incidence).tocsr()
    ring_nodes.sort_indices()
    sizes = np.diff(ring_nodes.indptr)
    row = np.repeat(np.arange(n), sizes)
    r = ring_nodes.indices.astype(np.int64)
    # A fan of panels round one node (a sphere's pole, a cylinder's cap) puts hundreds of nodes
    # into its panels' rings, and the arrays below are (panels × the longest ring): a 200 704-
    # panel lat-long sphere's pole rings of ~600 nodes took 15 GB. The nearest MAX_RING_NODES
    # of a ring fit its height surface as well; rings of ordinary meshes are far shorter.
    if sizes.max() > MAX_RING_NODES:
        dist = np.sum((full.nodes[r] - mesh.centroids[row]) ** 2, axis=1)
        order = np.lexsort((r, dist, row))  # by panel (as stored), then nearest first
        rank = np.arange(len(row)) - np.repeat(ring_nodes.indptr[:-1], sizes)  # in that order
        keep = np.sort(order[rank < MAX_RING_NODES])
        row, r = row[keep], r[keep]
        sizes = np.bincount(row, minlength=n)
    j_max = int(sizes.max())
    col = np.arange(len(row)) - np.repeat(np.concatenate([[0], np.cumsum(sizes)[:-1]]), sizes)
    idx = -np.ones((n, j_max), dtype=np.int64)
    sgn = np.ones((n, j_max, 3))
    idx[row, col] = owner[r]
    sgn[row, col] = owner_signs[r]
    d = full.nodes[r] - mesh.centroids[row]
    d2 = np.zeros((n, j_max))
    d2[row, col] = np.sum(d * d, axis=1)
    scales = np.maximum(np.sqrt(np.sum(d2, axis=1) / sizes), 1e-300)
    tangents = mesh.frames[:, 0].copy()
    trial = SurfaceRings(idx, sgn, scales, tangents, np.ones(n, dtype=bool))
    _, _, _, p = _height_system(mesh.nodes, mesh.centroids, mesh.normals, trial)
    eig = np.linalg.eigvalsh(p)
    ratio = eig[:, 0] / np.maximum(eig[:, -1], 1e-300)
    fitted = (np.sum(idx >= 0, axis=1) >= N_COEFFS) & (ratio >= MIN_CONDITIONING)
    return SurfaceRings(idx, sgn, scales, tangents, fitted)
