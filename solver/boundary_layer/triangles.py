"""The flow-independent part of the strips' triangulation, computed once per mesh
(docs/boundary_layer.md section 12.1).

The strips' tracer (:mod:`.tracing`) works on the panels split into triangles (a quad along
its 0–2 diagonal). Everything it needs that does not depend on the flow is here: the
triangles, their one-rings, the weights that average a triangle field to each corner (the
stencil rule: over the triangles at that node whose panel normal is within 60° of the
corner triangle's), the in-plane gradients of the barycentric coordinates (for div_S V),
the panel widths, and a bounding sphere per triangle (which lets the projection onto a
one-ring skip triangles that cannot hold the closest point).

Building this costs about as much as the rest of a flow's triangulation; the viscous
estimate of a case with two design angles used to build it twice per shape. Connectivity
(triangles, rings, the node–triangle pairs of the corner means) depends only on the panels,
so it is shared by every shape with the same panels (an optimiser's iterates, the viewer's
slider moves: ``PanelMesh.with_nodes``); the geometry is kept per mesh object and dropped
with it.
"""

from __future__ import annotations

import hashlib
import threading
import weakref
from collections import OrderedDict
from dataclasses import dataclass

import numba
import numpy as np
import scipy.sparse

from ..mesh import PanelMesh

#: connectivity entries kept (distinct panel lists: one per case in use)
TOPOLOGY_CACHE_SIZE = 8
#: a bounding sphere is widened by this fraction of its radius (plus a tiny absolute amount)
#: so that rounding can never make it skip the closest triangle
SPHERE_MARGIN = 1e-6


@dataclass(frozen=True, eq=False)
class TriangleTopology:
    """Connectivity of the triangles of one panel list.

    tris : (T, 3) int, node indices; tri_panel : (T,) int, each triangle's panel (the first
        N triangles are the panels' 0-1-2 halves, in panel order)
    ring_ptr, ring_idx : CSR of the triangles sharing a node with each triangle (sorted)
    pair_corner, pair_tri : (P,) int, every (corner, triangle at that corner's node) pair,
        corner c = 3 t + k, grouped by corner and in triangle order within a corner
        (so already the CSR order of a (3T, T) matrix with rows ``pair_corner``)
    pair_ptr : (3T + 1,) int, where each corner's pairs start
    panel_neighbours : (N, 4) int, ``PanelMesh.panel_neighbours`` (also topology only)
    """

    tris: np.ndarray
    tri_panel: np.ndarray
    ring_ptr: np.ndarray
    ring_idx: np.ndarray
    pair_corner: np.ndarray
    pair_tri: np.ndarray
    pair_ptr: np.ndarray
    panel_neighbours: np.ndarray

    @property
    def n_triangles(self) -> int:
        return len(self.tris)


@dataclass(frozen=True, eq=False)
class TriangleGeometry:
    """The flow-independent triangulation of one mesh (module docstring).

    topology : TriangleTopology
    corners : (T, 3, 3) float [m]; normals : (T, 3) float (zero-area triangles: the raw cross
        product, and ``has_area`` False); twice_area : (T,) float [m²]
    grad_lambda : (T, 3, 3) float [1/m], ∇λ_k of each corner k in the triangle's plane
    corner_mean : (3T, T) sparse, the area weights of the corner means; corner_weight : (3T,)
        their sums (a corner's mean is ``corner_mean @ values / corner_weight``)
    panel_widths : (N,) float [m], :func:`panel_widths`
    centres : (T, 3) float [m]; radii : (T,) float [m], bounding spheres (with margin)
    """

    topology: TriangleTopology
    corners: np.ndarray
    normals: np.ndarray
    twice_area: np.ndarray
    has_area: np.ndarray
    grad_lambda: np.ndarray
    corner_mean: scipy.sparse.csr_matrix
    corner_weight: np.ndarray
    panel_widths: np.ndarray
    centres: np.ndarray
    radii: np.ndarray

    def corner_means(self, values: np.ndarray) -> np.ndarray:
        """(T, 3, ...): the corner means of a per-triangle field ``values`` (T, ...)."""
        t = self.topology.n_triangles
        flat = values.reshape(t, -1)
        acc = self.corner_mean @ flat
        out = acc / np.where(self.corner_weight > 0, self.corner_weight, 1.0)[:, None]
        return out.reshape((t, 3) + values.shape[1:])


def panel_widths(mesh: PanelMesh) -> np.ndarray:
    """(N,) [m]: the smaller of a panel's diameter and its width 2 S / diameter.

    Steps and smoothing windows scale with this, not with the diameter: a step across a long
    narrow panel must not leave the one-ring it is projected onto (a cylinder panelled 2°
    around by 0.5 m along), and a window along a wing's chord must not span its spanwise
    panel length.
    """
    d = mesh.diameters
    return np.minimum(d, 2.0 * mesh.areas / np.where(d > 0, d, 1.0))


_topologies: OrderedDict[bytes, TriangleTopology] = OrderedDict()
_geometries: weakref.WeakKeyDictionary[PanelMesh, TriangleGeometry] = weakref.WeakKeyDictionary()
_lock = threading.Lock()  # the service traces flows from several threads


def mesh_triangles(mesh: PanelMesh) -> TriangleGeometry:
    """The cached :class:`TriangleGeometry` of ``mesh`` (built on first use)."""
    with _lock:
        geometry = _geometries.get(mesh)
    if geometry is None:
        geometry = _build_geometry(mesh, _topology_of(mesh))
        with _lock:
            _geometries[mesh] = geometry
    return geometry


def _topology_of(mesh: PanelMesh) -> TriangleTopology:
    key = hashlib.blake2b(mesh.panels.tobytes(), digest_size=16).digest() + mesh.n_nodes.to_bytes(8, "little")
    with _lock:
        topology = _topologies.get(key)
        if topology is not None:
            _topologies.move_to_end(key)
            return topology
    topology = _build_topology(mesh)
    with _lock:
        _topologies[key] = topology
        while len(_topologies) > TOPOLOGY_CACHE_SIZE:
            _topologies.popitem(last=False)
    return topology


def _build_topology(mesh: PanelMesh) -> TriangleTopology:
    ci = mesh.corner_idx
    quad = ~mesh.is_triangle
    tris = np.ascontiguousarray(np.vstack([ci[:, [0, 1, 2]], ci[quad][:, [0, 2, 3]]]), dtype=np.int64)
    tri_panel = np.concatenate([np.arange(mesh.n_panels), np.nonzero(quad)[0]]).astype(np.int64)
    # one-ring: triangles sharing at least one node (incidence times its transpose)
    rows = np.repeat(np.arange(len(tris)), 3)
    inc = scipy.sparse.csr_matrix((np.ones(rows.size), (rows, tris.ravel())), shape=(len(tris), mesh.n_nodes))
    ring = (inc @ inc.T).tocsr()
    ring.sort_indices()
    # (corner, triangle at its node) pairs, node by node in triangle order
    n_nodes = int(tris.max()) + 1
    flat = tris.ravel()
    order = np.argsort(flat, kind="stable")
    start = np.searchsorted(flat[order], np.arange(n_nodes + 1))
    at_node = order // 3
    count = np.diff(start)[flat]
    pair_corner = np.repeat(np.arange(3 * len(tris)), count)
    first = np.repeat(start[flat], count)
    offset = np.arange(len(pair_corner)) - np.repeat(np.cumsum(count) - count, count)
    return TriangleTopology(  # shared by every flow and shape: read-only
        *_read_only(
            tris,
            tri_panel,
            ring.indptr.astype(np.int64),
            ring.indices.astype(np.int64),
            pair_corner,
            at_node[first + offset],
            np.concatenate([[0], np.cumsum(count)]),
            mesh.panel_neighbours.copy(),
        )
    )


def _build_geometry(mesh: PanelMesh, topology: TriangleTopology) -> TriangleGeometry:
    tris, tri_panel = topology.tris, topology.tri_panel
    corners = np.ascontiguousarray(mesh.nodes[tris])
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    twice_area = np.linalg.norm(cross, axis=1)
    ok = twice_area > 0
    safe_twice_area = np.where(ok, twice_area, 1.0)[:, None]
    normals = cross / safe_twice_area
    # ∇λ_k = n × (edge opposite k) / (2A): the gradient of a linear field in the triangle's plane
    grad_lambda = np.empty_like(corners)
    for k in range(3):
        edge = corners[:, (k + 2) % 3] - corners[:, (k + 1) % 3]
        grad_lambda[:, k] = np.cross(normals, edge) / safe_twice_area
    panel_normals = mesh.normals
    other = topology.pair_tri
    weight = np.empty(len(other))
    _pair_weights(topology.pair_corner, other, tri_panel, panel_normals, twice_area, weight)
    n_corners = 3 * len(tris)
    corner_mean = scipy.sparse.csr_matrix((weight, other, topology.pair_ptr), shape=(n_corners, len(tris)))
    corner_weight = np.bincount(topology.pair_corner, weights=weight, minlength=n_corners)
    centres = corners.mean(axis=1)
    radii = np.linalg.norm(corners - centres[:, None], axis=2).max(axis=1)
    radii = radii * (1.0 + SPHERE_MARGIN) + SPHERE_MARGIN * 1e-3 * max(mesh.size, 1e-300)
    corners, normals, twice_area, ok, grad_lambda, corner_weight, widths, centres, radii = _read_only(
        corners,
        np.ascontiguousarray(normals),
        twice_area,
        ok,
        grad_lambda,
        corner_weight,
        panel_widths(mesh),
        np.ascontiguousarray(centres),
        radii,
    )
    return TriangleGeometry(
        topology=topology,
        corners=corners,
        normals=normals,
        twice_area=twice_area,
        has_area=ok,
        grad_lambda=grad_lambda,
        corner_mean=corner_mean,
        corner_weight=corner_weight,
        panel_widths=widths,
        centres=centres,
        radii=radii,
    )


def _read_only(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    """The arrays, made read-only: they are shared by every later flow on the mesh."""
    for a in arrays:
        a.flags.writeable = False
    return arrays


@numba.njit(cache=True)
def _pair_weights(pair_corner, pair_tri, tri_panel, panel_normals, twice_area, out):
    """The area of the pair's triangle where its panel normal is within 60° of the corner's
    triangle's panel normal (cos ≥ 0.5), else 0."""
    for i in range(len(pair_tri)):
        a = tri_panel[pair_corner[i] // 3]
        b = tri_panel[pair_tri[i]]
        cos = (
            panel_normals[a, 0] * panel_normals[b, 0]
            + panel_normals[a, 1] * panel_normals[b, 1]
            + panel_normals[a, 2] * panel_normals[b, 2]
        )
        out[i] = 0.5 * twice_area[pair_tri[i]] if cos >= 0.5 else 0.0
