"""What the workbench draws, as plain numpy: the full body, outlines, control points, arrows.

The solver works on the half (or quarter) body on one side of its symmetry planes
(docs/theory.md section 3); the user wants to see the whole body. Each symmetry image is the
mirror image of the computed half, ``x -> x * s`` for every sign pattern ``s`` of
:func:`solver.mesh.reflection_signs`, with the corner order reversed so that normals still
point into the fluid. A flow whose freestream lies in the symmetry planes (the only kind
:func:`solver.flow.solve_flow` accepts) is mirror-symmetric, so every scalar panel field
(μ, Cp, |∇Cp|, G) takes the same value on an image panel as on its source panel.

Nothing here imports viser: the scene view turns these arrays into scene nodes.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Literal

import numpy as np

from solver.deformation import Deformation
from solver.mesh import PanelMesh, normalise_symmetry, reflection_signs
from solver.wake import Wake

# Reversing the corner order of a mirrored panel keeps its normal pointing into the fluid.
# A triangle stores its 3rd corner twice (c0, c1, c2, c2); reversed it is (c0, c2, c1, c1).
_QUAD_REVERSED = np.array([0, 3, 2, 1])
_TRIANGLE_REVERSED = np.array([0, 2, 1, 1])


@dataclass(frozen=True, eq=False)
class DisplaySurface:
    """Panels to draw, with one value each.

    Attributes
    ----------
    corners : (n_panels, 4, 3) float [m], counter-clockwise seen from the fluid
    is_triangle : (n_panels,) bool
    values : (n_panels,) float, the field on each drawn panel (units of the field)
    source_idx : (n_panels,) int, the computed panel each drawn panel shows
    image_idx : (n_panels,) int, 0 for the computed panels, i for the i-th image
    """

    corners: np.ndarray
    is_triangle: np.ndarray
    values: np.ndarray
    source_idx: np.ndarray
    image_idx: np.ndarray

    @property
    def n_panels(self) -> int:
        return len(self.corners)


def _sign_patterns(symmetry, images: bool) -> np.ndarray:
    """(n_copies, 3): identity first, then the image sign patterns (if ``images``)."""
    planes = normalise_symmetry(symmetry)
    signs = [np.ones((1, 3))]
    if images and planes:
        signs.append(reflection_signs(planes))
    return np.vstack(signs)


def _mirrored_corners(corners: np.ndarray, is_triangle: np.ndarray, sign: np.ndarray) -> np.ndarray:
    """Corners of the mirror image ``x * sign``; order reversed if the mirror flips handedness."""
    out = corners * sign
    if np.prod(sign) < 0:
        order = np.where(is_triangle[:, None], _TRIANGLE_REVERSED, _QUAD_REVERSED)
        out = np.take_along_axis(out, order[:, :, None], axis=1)
    return out


def unfolded_surface(mesh: PanelMesh, values, symmetry=(), images: bool = True) -> DisplaySurface:
    """The body for display: the computed panels plus their symmetry images.

    Parameters
    ----------
    mesh : PanelMesh, the computed (half) body
    values : (n_panels,) float, one value per computed panel
    symmetry : planes, e.g. ``"y"`` or ``("y", "z")``
    images : bool, append the images (False draws only the computed part)

    Returns
    -------
    DisplaySurface with ``mesh.n_panels * (1 + n_images)`` panels, computed panels first.
    """
    values = np.asarray(values, dtype=float).reshape(-1)
    if values.shape != (mesh.n_panels,):
        raise ValueError(
            f"values must have one entry per panel ({mesh.n_panels}); got {values.size}: "
            "pass a per-panel field (e.g. Cp at the collocation points)."
        )
    signs = _sign_patterns(symmetry, images)
    corners = np.concatenate([_mirrored_corners(mesh.corners, mesh.is_triangle, s) for s in signs], axis=0)
    n = mesh.n_panels
    source_idx = np.tile(np.arange(n), len(signs))
    return DisplaySurface(
        corners=corners,
        is_triangle=np.tile(mesh.is_triangle, len(signs)),
        values=values[source_idx],
        source_idx=source_idx,
        image_idx=np.repeat(np.arange(len(signs)), n),
    )


def mirrored_points(points, symmetry=(), images: bool = True) -> np.ndarray:
    """(n_copies * n, 3): points followed by their images (copy by copy)."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    return np.concatenate([p * s for s in _sign_patterns(symmetry, images)], axis=0)


def mirrored_segments(segments, symmetry=(), images: bool = True) -> np.ndarray:
    """(n_copies * n, 2, 3): line segments or arrows (start, end) and their images."""
    s = np.asarray(segments, dtype=float).reshape(-1, 2, 3)
    return np.concatenate([s * sign for sign in _sign_patterns(symmetry, images)], axis=0)


def triangle_mesh(corners, is_triangle) -> tuple[np.ndarray, np.ndarray]:
    """Shared-vertex triangles of panels, for single-colour meshes (ghost, wake).

    Returns
    -------
    vertices : (4 n_panels, 3) float [m] (a triangle's 4th vertex is unused)
    faces : (n_faces, 3) int, (0, 1, 2) and, for quads, (0, 2, 3)
    """
    c = np.asarray(corners, dtype=float).reshape(-1, 4, 3)
    is_triangle = np.asarray(is_triangle, dtype=bool).reshape(-1)
    base = 4 * np.arange(len(c))
    first = base[:, None] + np.array([0, 1, 2])
    second = base[~is_triangle, None] + np.array([0, 2, 3])
    return c.reshape(-1, 3), np.concatenate([first, second], axis=0)


def boundary_segments(mesh: PanelMesh, panel_idx) -> np.ndarray:
    """(n_segments, 2, 3) float [m]: the edges around a set of panels.

    An edge is on the boundary when exactly one panel of the set uses it; the result is
    the outline of the region (holes included), as line segments between node positions.
    """
    return mesh.nodes[_boundary_edges(mesh, panel_idx)]


def _boundary_edges(mesh: PanelMesh, panel_idx) -> np.ndarray:
    """(n_segments, 2) int: the node pairs of :func:`boundary_segments`."""
    panel_idx = np.unique(np.asarray(panel_idx, dtype=np.int64).reshape(-1))
    if len(panel_idx) and (panel_idx.min() < 0 or panel_idx.max() >= mesh.n_panels):
        raise ValueError(f"panel_idx must lie in 0..{mesh.n_panels - 1}.")
    in_set = np.zeros(mesh.n_panels, dtype=bool)
    in_set[panel_idx] = True
    # An edge's two first panels (PanelMesh.edge_panels); a manifold mesh has no more.
    ep = mesh.edge_panels
    count = np.where(ep >= 0, in_set[np.maximum(ep, 0)], False).sum(axis=1)
    return mesh.edges[count == 1]


def deformable_panel_idx(mesh: PanelMesh, node_idx, vectors=None) -> np.ndarray:
    """(r,) int: panels with a corner among ``node_idx`` (with a non-zero vector, if given).

    These are the panels whose shape a patch can change; their outline is the patch
    outline shown to the user.
    """
    node_idx = np.asarray(node_idx, dtype=np.int64).reshape(-1)
    if vectors is not None:
        vectors = np.asarray(vectors, dtype=float).reshape(-1, 3)
        if len(vectors) != len(node_idx):
            raise ValueError(f"vectors must have one row per node ({len(node_idx)}); got {len(vectors)}.")
        node_idx = node_idx[np.linalg.norm(vectors, axis=1) > 0]
    if len(node_idx) and (node_idx.min() < 0 or node_idx.max() >= mesh.n_nodes):
        raise ValueError(f"node_idx must lie in 0..{mesh.n_nodes - 1}.")
    moving = np.zeros(mesh.n_nodes, dtype=bool)
    moving[node_idx] = True
    return np.nonzero(moving[mesh.corner_idx].any(axis=1))[0]


def _off_planes(segments: np.ndarray, symmetry, tol: float) -> np.ndarray:
    """(n,) bool: the segments not lying in a symmetry plane (there the image continues the
    surface)."""
    keep = np.ones(len(segments), dtype=bool)
    for plane in normalise_symmetry(symmetry):
        axis = 1 if plane == "y" else 2
        keep &= ~np.all(np.abs(segments[:, :, axis]) <= tol, axis=1)
    return keep


def patch_outlines(deformation: Deformation, k=None, symmetry=(), images: bool = True) -> np.ndarray:
    """(n_segments, 2, 3) float [m]: the outline of every patch, on the deformed shape.

    With ``images`` the edges on a symmetry plane are left out: the patch continues
    across the plane into its image there.
    """
    edges = _outline_edges(deformation, normalise_symmetry(symmetry), images)
    nodes = deformation.mesh.nodes if k is None else deformation.deformed_nodes(k)
    return mirrored_segments(nodes[edges], symmetry, images)


@functools.lru_cache(maxsize=16)
def _outline_edges(deformation: Deformation, symmetry: tuple[str, ...], images: bool) -> np.ndarray:
    """(n_segments, 2) int: the node pairs of :func:`patch_outlines`, found once per deformation
    on its original mesh (the outline's topology does not change with k, and nodes on a
    symmetry plane stay on it); a draw then only reads the deformed nodes (finding the edges
    of each deformed mesh afresh took 30 ms of a keel slider move's drawing)."""
    mesh = deformation.mesh
    tol = 1e-9 * max(mesh.size, 1.0)
    parts = []
    for patch in deformation.patches:
        panels = deformable_panel_idx(mesh, patch.node_idx, patch.vectors)
        edges = _boundary_edges(mesh, panels)
        if images:
            edges = edges[_off_planes(mesh.nodes[edges], symmetry, tol)]
        parts.append(edges)
    return np.concatenate(parts, axis=0) if parts else np.zeros((0, 2), dtype=np.int64)


def control_point_positions(deformation: Deformation, k=None, symmetry=(), images: bool = True) -> np.ndarray:
    """(n_points, 3) float [m]: one marker per control point, in design-vector order.

    Each point is the patch node nearest to the control point's Greville abscissa
    (:meth:`solver.deformation.Patch.control_point_positions`), moved with the shape.
    Images follow, copy by copy, so point ``i`` of every copy is design variable ``i``.
    """
    k = None if k is None else deformation.check_design(k)
    per_patch = []
    for patch in deformation.patches:
        kp = None if k is None else k[deformation.slices[patch.name]]
        per_patch.append(patch.control_point_positions(deformation.mesh, kp).reshape(-1, 3))
    pts = np.concatenate(per_patch, axis=0) if per_patch else np.zeros((0, 3))
    return mirrored_points(pts, symmetry, images)


def deformation_arrows(
    deformation: Deformation,
    k=None,
    symmetry=(),
    images: bool = True,
    length: float | None = None,
    max_arrows: int = 2000,
    at=None,
) -> np.ndarray:
    """(n_arrows, 2, 3) float [m]: arrows (start, end) at the patch nodes.

    Parameters
    ----------
    deformation : Deformation
    k : (n_design,) or None
        None: the deformation vectors d_i (per unit of k), scaled so the longest arrow is
        ``length``. Given: the actual displacements h(u_i, v_i) d_i at design k, true
        scale, from the original node to the deformed one.
    symmetry, images : as in :func:`unfolded_surface`
    length : float [m] or None, longest arrow for ``k=None``; default 5 % of the body size
    max_arrows : int, keep every n-th node so that at most this many arrows per copy remain
    at : (n_nodes, 3) float [m] or None, where the arrows of ``k=None`` start (e.g. the
        nodes of the current, deformed shape); default the undeformed nodes

    Returns
    -------
    (n_arrows, 2, 3) float [m]; nodes with a zero vector are left out.
    """
    if max_arrows < 1:
        raise ValueError(f"max_arrows must be at least 1; got {max_arrows}.")
    mesh = deformation.mesh
    if k is None:
        j = deformation.jacobian
        # Column sums give sum_i d_i B_i = d at every node for a unit k (partition of unity).
        vec = np.asarray(j.sum(axis=1)).reshape(-1, 3)
        start = mesh.nodes if at is None else np.asarray(at, dtype=float)
        if start.shape != mesh.nodes.shape:
            raise ValueError(f"at must have shape {mesh.nodes.shape}; got {start.shape}.")
        scale_len = 0.05 * mesh.size if length is None else float(length)
        longest = np.linalg.norm(vec, axis=1).max(initial=0.0)
        vec = vec * (scale_len / longest if longest > 0 else 0.0)
    else:
        vec = deformation.displacements(k)
        start = mesh.nodes
    nodes = np.nonzero(np.linalg.norm(vec, axis=1) > 0)[0]
    stride = max(1, int(np.ceil(len(nodes) / max_arrows)))
    nodes = nodes[::stride]
    arrows = np.stack([start[nodes], start[nodes] + vec[nodes]], axis=1)
    return mirrored_segments(arrows, symmetry, images)


def wake_corners(wake: Wake, symmetry=(), images: bool = True) -> np.ndarray:
    """(n_copies * n_wake, 4, 3) float [m]: the wake panels and their images."""
    is_tri = np.zeros(wake.n_panels, dtype=bool)
    return np.concatenate(
        [_mirrored_corners(wake.corners, is_tri, s) for s in _sign_patterns(symmetry, images)],
        axis=0,
    )


@dataclass(frozen=True)
class Marker:
    """A labelled point (the Cp minimum, the largest Stratford G).

    Attributes
    ----------
    text : str, the label as shown
    position : (3,) float [m], just outside the panel
    panel_idx : int, the computed panel
    value : float
    anchor : where the label sits relative to its point (viser ``add_label`` anchor)
    """

    text: str
    position: tuple[float, float, float]
    panel_idx: int
    value: float
    anchor: str = "bottom-center"


def extremum_marker(
    mesh: PanelMesh,
    values,
    kind: Literal["min", "max"],
    label: str,
    fmt: str = "{:.3g}",
    offset: float = 0.02,
) -> Marker:
    """A marker at the panel where ``values`` is smallest (``kind="min"``) or largest.

    Parameters
    ----------
    mesh : PanelMesh
    values : (n_panels,) float, a per-panel field; non-finite entries are ignored
    kind : "min" or "max"
    label : str, e.g. ``"Cp,min"``; the text is ``"<label> = <value>"``
    fmt : str, format of the value
    offset : float, distance off the surface along the normal, as a fraction of the body size
    """
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.shape != (mesh.n_panels,):
        raise ValueError(f"values must have one entry per panel ({mesh.n_panels}); got {v.size}.")
    if kind not in ("min", "max"):
        raise ValueError(f"kind must be 'min' or 'max'; got {kind!r}.")
    if not np.any(np.isfinite(v)):
        raise ValueError("values has no finite entry to mark.")
    i = int(np.nanargmin(np.where(np.isfinite(v), v, np.nan)) if kind == "min"
            else np.nanargmax(np.where(np.isfinite(v), v, np.nan)))  # fmt: skip
    x, y, z = (float(c) for c in mesh.centroids[i] + offset * mesh.size * mesh.normals[i])
    return Marker(f"{label} = {fmt.format(v[i])}", (x, y, z), i, float(v[i]))
