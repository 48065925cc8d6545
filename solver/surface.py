"""Least-squares surface gradients: velocity, Cp and ∇Cp on the panels (docs/theory.md section 5).

This module holds the first-order fit of Eq. 3.23 (``gradient="linear"``) and what every fit
shares (the stencil type, :func:`fit_weights`, the fields); the second-order fits
(``"cubic"``, the default, and ``"quadratic"``) are :mod:`solver.polynomial_fit`.

The post-processing is split so that the adjoint can differentiate it piece by piece:

1. :func:`build_stencil` (topology, once): which panels enter each panel's fit, and with which
   reflection (an image across a symmetry plane is a sign pattern on a centroid).
2. :func:`panel_geometry` and :func:`gradient_weights` (pure functions of the geometry):
   corners → centroids, normals, areas → weights ``W (N, K, 3)`` with

       g_i = Σ_k W[i, k] (f[nbr_ik] − f_i)                       (tangential surface gradient)

   Both are complex-step safe: only ``+ − × /``, ``sqrt`` of a sum of squares, ``np.cross`` and
   explicit inverses, so complex inputs give the analytic continuation (no ``abs``, ``norm``,
   ``solve`` or conjugation on geometry data).
3. :func:`surface_gradient` / :func:`gradient_operator`: the map f → g, directly or as a sparse
   ``(3N, N)`` matrix (reverse mode through it is a transpose product).
4. :func:`surface_fields`: Φ = −μ, V = ∇Φ, Cp = 1 − |V|²/U², ∇Cp and its streamwise and
   transverse components (s, t from :mod:`solver.streamwise_frame`), for every freestream of a
   :class:`~solver.flow.FlowSolution`.

The fit (docs/theory.md section 5, Eq. 3.23): with offsets d_k = c_k − c_i, weights w_k = 1/|d_k|²
and the offsets projected into the panel plane, d'_k = d_k − (d_k·n_i) n_i, the 2×2 normal
equations in a tangent basis (e1, e2) read A g = b with A = Σ w d' d'ᵀ, b = Σ w (f_k − f_i) d'.
They are solved here in 3-D as (A + n nᵀ) g = b: n is an eigenvector of A with eigenvalue 0 and
b ⟂ n, so the added n nᵀ only makes the 3×3 matrix invertible and leaves g tangential and equal
to the 2×2 solution in any tangent basis (no e1, e2 and no branch on the geometry are needed).
A relative ``1e-14`` of the identity is added as well, so that a panel whose neighbours are all
collinear (only on degenerate meshes; :func:`build_stencil` widens stencils to avoid it) gets the
minimum-norm gradient instead of a division by zero: never NaN.

Accuracy: the fit is first order. It reproduces a linear field exactly where the stencil is
coplanar (flat parts, widened corner stencils on a face) or where the field's gradient lies in
the panel plane; on a curved mesh the normal offsets d·n ≈ κ d²/2 of the neighbours leave an
error (a·n) A⁻¹ Σ w (d·n) d' for f = a·x. Where the stencil is symmetric this is O(h²) (the
area-weighted errors fall like 1/N); where it is one-sided (pole fans, edges) the slope is that
of the stencil's mid-point, an O(h) local error (e.g. |V| on the sphere's pole triangles, where
it is small). This is the physically consistent choice for Φ, whose normal derivative vanishes
on the body (docs/theory.md section 5).

Images: Φ and Cp are symmetric under the reflection of a symmetry plane when the freestream lies
in it (docs/theory.md section 3), so an image neighbour carries the value of the panel it mirrors; only
its position is reflected.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse

from .flow import FlowSolution
from .gradient_fits import DEFAULT_GRADIENT, GRADIENT_FITS
from .influence import image_signs
from .mesh import PanelMesh, check_panel_mesh, normalise_symmetry
from .stencil_sums import gradient_sums
from .streamwise_frame import streamwise_frame

if TYPE_CHECKING:
    from .polynomial_fit import PolynomialFit

logger = logging.getLogger(__name__)


#: cos 60°: neighbours whose normal is more than 60° from n_i are on "the other side" of an edge.
COS_MAX_NORMAL_ANGLE = 0.5
#: a fit is well-conditioned with at least this many neighbours ...
MIN_NEIGHBOURS = 3
#: ... whose weighted tangent-plane normal matrix has λ_min / λ_max at least this.
MIN_EIGENVALUE_RATIO = 0.1
#: relative Tikhonov term of the fit (see the module docstring): far below any accuracy target.
REGULARISATION = 1e-14
#: tangential damping of fits without a well-conditioned stencil (see gradient_weights)
ILL_CONDITIONED_DAMPING = 0.1

#: widening levels recorded in :attr:`Stencil.levels`
LEVEL_EDGE, LEVEL_VERTEX, LEVEL_SECOND_RING, LEVEL_ANY_ANGLE = 0, 1, 2, 3


# --- stencil (topology) --------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Stencil:
    """The neighbours of every panel's least-squares fit, fixed once from the topology.

    Attributes
    ----------
    neighbour_idx : (N, K) int
        Panel whose value and (reflected) centroid neighbour k of panel i uses; ``-1`` pads.
    neighbour_signs : (N, K, 3) float
        Coordinate signs of the neighbour's centroid: the centroid used is
        ``neighbour_signs[i, k] * centroids[neighbour_idx[i, k]]``; all ones for an ordinary
        neighbour, e.g. ``(1, -1, 1)`` for an image across ``y = 0``; ones on padding.
    levels : (N,) int
        How far the stencil had to be widened (see :func:`build_stencil`): 0 edge neighbours
        within 60°, 1 plus vertex neighbours within 60°, 2 plus the second ring within 60°,
        3 plus every vertex neighbour whatever its angle. For the quadratic and cubic fits:
        the rings of vertex neighbours taken (2, or up to 4 where two cannot carry the fit).
    is_well_conditioned : (N,) bool
        The fit passed the conditioning test (false only where even level 3 failed).
    symmetry : tuple of str
        Symmetry planes the stencil was built for.
    fit : str
        "linear" (the weights are :func:`gradient_weights`), "quadratic" or "cubic"
        (:func:`solver.polynomial_fit.polynomial_weights`).
    polynomial : PolynomialFit or None
        What the quadratic and cubic fits keep from the original mesh (fit orders, frames,
        surface rings); None for the linear fit.
    """

    neighbour_idx: np.ndarray
    neighbour_signs: np.ndarray
    levels: np.ndarray
    is_well_conditioned: np.ndarray
    symmetry: tuple[str, ...] = field(default=())
    fit: str = "linear"
    polynomial: PolynomialFit | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        idx = np.ascontiguousarray(self.neighbour_idx, dtype=np.int64)
        if idx.ndim != 2:
            raise ValueError(f"neighbour_idx must have shape (N, K); got {idx.shape}.")
        signs = np.ascontiguousarray(self.neighbour_signs, dtype=float)
        if signs.shape != idx.shape + (3,):
            raise ValueError(
                f"neighbour_signs must have shape {idx.shape + (3,)} to match neighbour_idx; "
                f"got {signs.shape}."
            )
        if idx.size and (idx.min() < -1 or idx.max() >= len(idx)):
            raise ValueError("neighbour_idx must hold panel indices 0..N-1, or -1 for padding.")
        for name, arr in (("neighbour_idx", idx), ("neighbour_signs", signs)):
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)
        for name in ("levels", "is_well_conditioned"):
            arr = np.array(getattr(self, name))
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "symmetry", normalise_symmetry(self.symmetry))
        if self.fit not in GRADIENT_FITS:
            raise ValueError(f"fit must be one of {', '.join(GRADIENT_FITS)}; got {self.fit!r}.")
        if (self.fit == "linear") != (self.polynomial is None):
            raise ValueError("a quadratic or cubic stencil needs its PolynomialFit (and a linear one none).")

    @property
    def n_panels(self) -> int:
        return self.neighbour_idx.shape[0]

    @property
    def max_neighbours(self) -> int:
        """K, the padded stencil width."""
        return self.neighbour_idx.shape[1]

    @property
    def is_neighbour(self) -> np.ndarray:
        """(N, K) bool: the entry is a neighbour, not padding."""
        return self.neighbour_idx >= 0


def _fit_quality(centres, frames, positions, mask):
    """Neighbour counts (M,) and λ_min/λ_max (M,) of the weighted tangent normal matrix.

    centres (M, 3), frames (M, 3, 3) rows e1, e2, n, positions (M, K, 3), mask (M, K) bool.
    """
    d = positions - centres[:, None, :]
    d2 = np.sum(d * d, axis=-1)
    w = np.where(mask, 1.0 / np.where(mask & (d2 > 0), d2, 1.0), 0.0)
    x = np.einsum("mkj,mj->mk", d, frames[:, 0])
    y = np.einsum("mkj,mj->mk", d, frames[:, 1])
    a, b, c = np.sum(w * x * x, 1), np.sum(w * x * y, 1), np.sum(w * y * y, 1)
    mean, dev = 0.5 * (a + c), np.sqrt(0.25 * (a - c) ** 2 + b * b)
    lam_max, lam_min = mean + dev, mean - dev
    ratio = np.where(lam_max > 0, lam_min / np.where(lam_max > 0, lam_max, 1.0), 0.0)
    return mask.sum(axis=1), ratio


def build_stencil(mesh: PanelMesh, symmetry=(), wake=None, gradient: str = DEFAULT_GRADIENT) -> Stencil:
    """Neighbours of every panel for the least-squares surface gradient (docs/theory.md section 5).

    ``gradient="cubic"`` (the default) or ``"quadratic"`` builds the stencil of the
    second-order fit (:func:`solver.polynomial_fit.build_polynomial_stencil`: two rings, fit
    orders, surface rings); ``gradient="linear"`` the first-order one of
    :func:`build_linear_stencil`. The other arguments are those of :func:`build_linear_stencil`.
    """
    if gradient not in GRADIENT_FITS:
        raise ValueError(
            f"gradient must be one of {', '.join(GRADIENT_FITS)} (the surface-gradient fit); "
            f"got {gradient!r}."
        )
    if gradient != "linear":
        from .polynomial_fit import build_polynomial_stencil

        return build_polynomial_stencil(mesh, symmetry, wake, degree=3 if gradient == "cubic" else 2)
    return build_linear_stencil(mesh, symmetry, wake)


def build_linear_stencil(mesh: PanelMesh, symmetry=(), wake=None) -> Stencil:
    """Neighbours of every panel for the first-order least-squares gradient (Eq. 3.23).

    The rule, applied on the full body (the mesh and its images across the symmetry planes,
    welded at the planes), for panel i with normal n_i:

    0. Panels sharing an edge with i whose normal is within 60° of n_i (``n_i·n_j ≥ 1/2``).
       At a symmetry plane this includes the image of panel i itself.
    1. If the fit is not well-conditioned: add panels sharing a vertex with i, within 60°.
    2. If still not: add panels sharing a vertex with any member so far, within 60°.
    3. If still not: add every panel sharing a vertex with i, whatever its normal (meshes so
       coarse that nothing within 60° surrounds the panel, e.g. a cube of six panels).

    A fit is well-conditioned when it has at least ``MIN_NEIGHBOURS`` = 3 neighbours and the
    weighted normal matrix Σ w d' d'ᵀ of their projected offsets has λ_min/λ_max at least
    ``MIN_EIGENVALUE_RATIO`` = 0.1 (the offsets spread in two directions). Level 0 is the
    dissertation's stencil and covers smooth regions; levels 1–2 serve wing-tip trailing-edge
    corners, box corners and the like; if level 3 still fails (a panel with collinear or no
    neighbours) a warning is logged and :func:`gradient_weights` returns the minimum-norm
    (finite) gradient. Neighbours whose centroid coincides with c_i are never used.

    Wake lines (with ``wake``): the body edges a wake sheet leaves from (``wake.te_nodes``)
    carry a jump of the potential, Φ_upper − Φ_lower = −μ_wake (docs/theory.md section 4). At every
    level, a panel never takes a neighbour on the other side of the sheet: two panels on
    opposite sides of it (signs of (c − x)·n_wake at a shared node x of the line) that share an
    edge of the line, or a node where two of its edges meet, are not neighbours. Across a sharp
    trailing edge the 60° rule already excludes them; along a wake-B attachment line on a
    smooth body (a fuselage behind the wing root) it does not, and the fit would read the jump
    μ_wake / h as a velocity.

    Parameters
    ----------
    mesh : PanelMesh
        The half (or quarter) body when ``symmetry`` is given, its open edges on the planes.
    symmetry : str or tuple of str
        ``"y"``, ``"z"``, ``"yz"`` or ``()``, as for :func:`solver.flow.solve_flow`.
    wake : Wake, optional
        The wake of the flow solution (its ``te_nodes`` and ``normals`` are used).

    Returns
    -------
    Stencil
    """
    check_panel_mesh(mesh)
    planes = normalise_symmetry(symmetry)
    n = mesh.n_panels
    if n == 0:
        raise ValueError("the mesh has no panels: a stencil needs at least one panel.")
    body = _StencilBody(mesh, planes, wake)

    # Level 0 for every panel at once; the rare panels that fail are widened one by one.
    edge_nbrs, mask0, good0 = body.edge_level()
    members_of: list[list[int]] = []
    levels = np.zeros(n, dtype=np.int64)
    well = np.ones(n, dtype=bool)
    for i in range(n):
        members = sorted(int(j) for j in edge_nbrs[i][mask0[i]])
        if not good0[i]:
            members, levels[i], well[i] = body.widened(i, members)
        members_of.append(members)
    warn_ill_conditioned(well, "every vertex neighbour", "minimum-norm fit")
    return body.stencil(members_of, levels, well)


def warn_ill_conditioned(well: np.ndarray, widest: str, fallback: str, log: logging.Logger = logger) -> None:
    """Log (on ``log``) the panels whose least-squares stencil stayed ill-conditioned after
    widening it to ``widest``, and what their gradient is then (``fallback``); nothing when
    all are well."""
    if np.all(well):
        return
    bad = np.nonzero(~np.asarray(well, dtype=bool))[0]
    log.warning(
        "%d panel(s) (first: %s) have no well-conditioned least-squares stencil even with %s: "
        "their gradient is the %s; check the mesh for isolated or sliver panels.",
        len(bad),
        bad[:5].tolist(),
        widest,
        fallback,
    )


class _StencilBody:
    """The full body (the mesh and its images, welded at the planes) with the neighbour rules
    of :func:`build_stencil`; panel i is one of the mesh, neighbours j are panels of the full
    body (``owner[j]`` the mesh panel it images, ``owner_signs[j]`` its coordinate signs)."""

    def __init__(self, mesh: PanelMesh, planes: tuple[str, ...], wake):
        n = mesh.n_panels
        signs = image_signs(planes)  # (n_img, 3), identity first
        full = mesh.unfolded(planes) if planes else mesh
        self.planes = planes
        self.owner = np.tile(np.arange(n), len(signs))
        self.owner_signs = np.repeat(signs, n, axis=0)
        self.tol = 1e-9 * max(1.0, mesh.size)
        if full.n_panels != n * len(signs) or not np.allclose(
            full.centroids, self.owner_signs * mesh.centroids[self.owner], rtol=0.0, atol=self.tol
        ):
            raise RuntimeError("PanelMesh.unfolded no longer orders images as image_signs does.")
        self.full = full
        self.centres, self.normals, self.frames = mesh.centroids, mesh.normals, mesh.frames
        self.f_centres, self.f_normals = full.centroids, full.normals
        self.across = _wake_barrier(mesh, full, signs, wake, self.tol)
        # Vertex adjacency of the full body (panels sharing at least one node).
        rows = np.repeat(np.arange(full.n_panels), 4)
        incidence = scipy.sparse.csr_matrix(
            (np.ones(rows.size), (rows, full.corner_idx.ravel())), shape=(full.n_panels, full.n_nodes)
        )
        incidence.data[:] = 1.0  # a triangle's repeated corner counts once
        self.shares_vertex = (incidence @ incidence.T).tocsr()

    def edge_level(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Level 0 of every panel: edge neighbours (n, 4) into the full body, which of them
        are used (n, 4) bool, and whether that fit is well-conditioned (n,) bool."""
        n, tol = len(self.centres), self.tol
        edge_nbrs = self.full.panel_neighbours[:n]
        safe = np.where(edge_nbrs >= 0, edge_nbrs, 0)
        d = self.f_centres[safe] - self.centres[:, None, :]
        mask0 = (
            (edge_nbrs >= 0)
            & (np.einsum("nkj,nj->nk", self.f_normals[safe], self.normals) >= COS_MAX_NORMAL_ANGLE)
            & (np.sum(d * d, axis=-1) > tol * tol)
        )
        for i, k in zip(*np.nonzero(mask0)):
            if self.across(int(i), int(edge_nbrs[i, k])):
                mask0[i, k] = False
        count0, ratio0 = _fit_quality(self.centres, self.frames, self.f_centres[safe], mask0)
        return edge_nbrs, mask0, (count0 >= MIN_NEIGHBOURS) & (ratio0 >= MIN_EIGENVALUE_RATIO)

    def widened(self, i: int, members: list[int]) -> tuple[list[int], int, bool]:
        """Levels 1–3 for panel i, whose level-0 ``members`` failed: (members, level, is_good)."""
        members = self.usable(i, set(members) | self.vertex_neighbours([i]))
        if self.is_good(i, members):
            return members, LEVEL_VERTEX, True
        members = self.usable(i, self.vertex_neighbours([i, *members]))
        if self.is_good(i, members):
            return members, LEVEL_SECOND_RING, True
        members = self.usable(i, set(members) | self.vertex_neighbours([i]), any_angle=True)
        return members, LEVEL_ANY_ANGLE, self.is_good(i, members)

    def vertex_neighbours(self, panels) -> set[int]:
        sv = self.shares_vertex
        out: set[int] = set()
        for p in panels:
            out.update(sv.indices[sv.indptr[p] : sv.indptr[p + 1]])
        return out

    def usable(self, i: int, cands, any_angle: bool = False) -> list[int]:
        """The candidates that may enter panel i's fit: not i, not at its centroid, within
        60° (unless ``any_angle``), not across a wake line."""
        cands = np.array(sorted(set(int(c) for c in cands) - {i}), dtype=np.int64)
        if cands.size == 0:
            return []
        d = self.f_centres[cands] - self.centres[i]
        keep = np.sum(d * d, axis=1) > (self.tol * self.tol)
        if not any_angle:
            keep &= self.f_normals[cands] @ self.normals[i] >= COS_MAX_NORMAL_ANGLE
        return [int(c) for c in cands[keep] if not self.across(i, int(c))]

    def is_good(self, i: int, members: list[int]) -> bool:
        if len(members) < MIN_NEIGHBOURS:
            return False
        pos = self.f_centres[np.array(members)][None]
        _, ratio = _fit_quality(
            self.centres[i : i + 1], self.frames[i : i + 1], pos, np.ones(pos.shape[:2], dtype=bool)
        )
        return bool(ratio[0] >= MIN_EIGENVALUE_RATIO)

    def stencil(self, members_of: list[list[int]], levels: np.ndarray, well: np.ndarray) -> Stencil:
        """The Stencil of the members (full-body panels) of every panel's fit."""
        n = len(members_of)
        k_max = max(1, max(len(m) for m in members_of))
        idx = -np.ones((n, k_max), dtype=np.int64)
        sgn = np.ones((n, k_max, 3))
        for i, members in enumerate(members_of):
            if members:
                m = np.array(members)
                idx[i, : len(m)] = self.owner[m]
                sgn[i, : len(m)] = self.owner_signs[m]
        return Stencil(idx, sgn, levels, well, self.planes)


def _wake_barrier(mesh: PanelMesh, full: PanelMesh, signs: np.ndarray, wake, tol: float):
    """``across(i, j)``: panels i and j of ``full`` (its first N are those of ``mesh``) lie on
    opposite sides of a wake sheet where it leaves the body (the wake-line rule of
    :func:`build_stencil`).

    The lines and their images across the symmetry planes are mapped onto the nodes of the
    full body; an image line's normal is the reflected one, which keeps the sides of mirrored
    panels consistent ((s∘c − s∘x)·(s∘n) = (c − x)·n).
    """
    if wake is None:
        return lambda i, j: False
    te = np.asarray(wake.te_nodes).reshape(-1, 2)
    anchored = np.all(te >= 0, axis=1)
    if not np.any(anchored):
        return lambda i, j: False
    if te.max() >= mesh.n_nodes:
        raise ValueError("the wake refers to nodes the mesh does not have: pass the wake built on this mesh.")
    from scipy.spatial import cKDTree

    te, up = te[anchored], np.asarray(wake.normals)[anchored]
    tree = cKDTree(full.nodes)
    node_up = np.zeros((full.n_nodes, 3))
    edges: set[tuple[int, int]] = set()
    for s in signs:
        dist, hit = tree.query((mesh.nodes[te] * s).reshape(-1, 3))
        if np.any(dist > tol):
            raise RuntimeError("a wake node has no counterpart on the unfolded body.")
        hit = hit.reshape(-1, 2)
        for (a, b), n_up in zip(hit, up * s):
            if (min(a, b), max(a, b)) not in edges:
                edges.add((min(a, b), max(a, b)))
                node_up[a] += n_up
                node_up[b] += n_up
    n_edges_at = np.zeros(full.n_nodes, dtype=np.int64)
    for a, b in edges:
        n_edges_at[a] += 1
        n_edges_at[b] += 1
    corners = [set(row.tolist()) for row in full.corner_idx]
    line_nodes = set(np.nonzero(n_edges_at)[0].tolist())
    on_line = [c & line_nodes for c in corners]
    centres = full.centroids

    def across(i: int, j: int) -> bool:
        shared = on_line[i] & corners[j]
        if not shared:
            return False
        whole_edge = any((min(a, b), max(a, b)) in edges for a in shared for b in shared if a < b)
        for node in shared:
            if n_edges_at[node] >= 2 or whole_edge:
                x, u = full.nodes[node], node_up[node]
                if ((centres[i] - x) @ u) * ((centres[j] - x) @ u) < 0:
                    return True
        return False

    return across


# --- geometry and weights (pure, complex-step safe) ----------------------------------------
def panel_geometry(corners: np.ndarray, is_triangle: np.ndarray):
    """Centroids, unit normals and areas of panels, complex-step safe.

    The same formulas as :class:`~solver.mesh.PanelMesh` (docs/theory.md section 2): the vector area
    ``½ (p3 − p1) × (p4 − p2)`` (a triangle's p4 is its p3), the normal into the fluid, and the
    centroid as the mean of the distinct corners. The area is ``sqrt(a·a)`` rather than a norm so
    that complex corners give the analytic continuation.

    Parameters
    ----------
    corners : (N, 4, 3) float or complex [m]
        ``mesh.corners``, e.g. ``nodes[mesh.corner_idx]`` for moved (complex) nodes; a
        triangle's fourth corner is ignored.
    is_triangle : (N,) bool

    Returns
    -------
    centroids : (N, 3) [m]
    normals : (N, 3) [-]
    areas : (N,) [m²]
    """
    c = np.asarray(corners)
    c = c.astype(np.result_type(c.dtype, float), copy=False)
    if c.ndim != 3 or c.shape[1:] != (4, 3):
        raise ValueError(f"corners must have shape (N, 4, 3); got {c.shape}.")
    tri = np.asarray(is_triangle, dtype=bool)
    if tri.shape != (len(c),):
        raise ValueError(f"is_triangle must have shape ({len(c)},); got {tri.shape}.")
    p4 = np.where(tri[:, None], c[:, 2], c[:, 3])
    area_vectors = 0.5 * np.cross(c[:, 2] - c[:, 0], p4 - c[:, 1])
    areas = np.sqrt(np.sum(area_vectors * area_vectors, axis=1))
    normals = area_vectors / np.where(areas != 0, areas, 1.0)[:, None]
    quad_centre = (c[:, 0] + c[:, 1] + c[:, 2] + p4) / 4.0
    tri_centre = (c[:, 0] + c[:, 1] + c[:, 2]) / 3.0
    centroids = np.where(tri[:, None], tri_centre, quad_centre)
    return centroids, normals, areas


def gradient_weights(centroids: np.ndarray, normals: np.ndarray, stencil: Stencil) -> np.ndarray:
    """Weights W of the tangential least-squares gradient, ``g_i = Σ_k W[i,k] (f[nbr_ik] − f_i)``.

    Weighted least squares in the plane of panel i with weights 1/d² (docs/theory.md section 5,
    Eq. 3.23), solved as ``(A + n nᵀ + ε I) g = b`` (see the module docstring):

        W[i, k] = (A_i + n_i n_iᵀ + ε I)⁻¹ w_ik d'_ik,   d'_ik = d_ik − (d_ik·n_i) n_i,
        w_ik = 1/|d_ik|²,   d_ik = s_ik ∘ c[nbr_ik] − c_i,   A_i = Σ_k w_ik d'_ik d'_ikᵀ,

    with ε = ``REGULARISATION``. W[i, k]·n_i = 0: the gradient is tangential. Complex-step safe
    (explicit 3×3 inverse by cross products).

    Parameters
    ----------
    centroids : (N, 3) float or complex [m]
    normals : (N, 3) float or complex, unit
    stencil : Stencil with ``stencil.n_panels == N``

    Returns
    -------
    (N, K, 3) [1/m], zero on padding.
    """
    c = np.asarray(centroids)
    nrm = np.asarray(normals)
    dtype = np.result_type(c.dtype, nrm.dtype, float)
    c, nrm = c.astype(dtype, copy=False), nrm.astype(dtype, copy=False)
    if not isinstance(stencil, Stencil):
        raise ValueError(f"stencil must be a Stencil from build_stencil; got {type(stencil).__name__}.")
    if stencil.fit != "linear":
        raise ValueError(
            f"gradient_weights is the first-order fit: use fit_weights for this {stencil.fit} stencil."
        )
    n = stencil.n_panels
    if c.shape != (n, 3) or nrm.shape != (n, 3):
        raise ValueError(
            f"centroids and normals must have shape ({n}, 3) for this stencil; got {c.shape} "
            f"and {nrm.shape}: build the stencil from the same mesh."
        )
    mask = stencil.is_neighbour
    safe = np.where(mask, stencil.neighbour_idx, np.arange(n)[:, None])
    d = stencil.neighbour_signs * c[safe] - c[:, None, :]  # (N, K, 3)
    d2 = np.sum(d * d, axis=-1)
    w = np.where(mask, 1.0 / np.where(mask, d2, 1.0), 0.0)
    dn = np.sum(d * nrm[:, None, :], axis=-1)
    dp = d - dn[..., None] * nrm[:, None, :]  # offsets projected into the panel plane
    wdp = w[..., None] * dp
    a = np.einsum("nka,nkb->nab", wdp, dp)
    nnt = nrm[:, :, None] * nrm[:, None, :]
    # Panels whose stencil cannot resolve both tangent directions (a flat tip cap's sliver
    # between upper and lower surface, say) get a tangential Tikhonov term of
    # ILL_CONDITIONED_DAMPING × the mean eigenvalue: the unresolved component of the gradient
    # is damped towards zero instead of being amplified without bound.
    tr = a[:, 0, 0] + a[:, 1, 1] + a[:, 2, 2]
    damp = np.where(stencil.is_well_conditioned, 0.0, ILL_CONDITIONED_DAMPING) * 0.5 * tr
    m = a + nnt + damp[:, None, None] * (np.eye(3) - nnt) + REGULARISATION * np.eye(3)
    # Inverse of the symmetric 3×3 matrix with columns c0, c1, c2: rows (c1×c2, c2×c0, c0×c1)/det.
    c0, c1, c2 = m[:, :, 0], m[:, :, 1], m[:, :, 2]
    adj = np.stack([np.cross(c1, c2), np.cross(c2, c0), np.cross(c0, c1)], axis=1)
    det = np.sum(c0 * adj[:, 0], axis=1)
    inv = adj / det[:, None, None]
    return np.einsum("nab,nkb->nka", inv, wdp)


def fit_weights(nodes, centroids, normals, stencil: Stencil) -> np.ndarray:
    """W (N, K, 3) of the stencil's fit: :func:`gradient_weights` (linear; ``nodes`` unused) or
    :func:`solver.polynomial_fit.polynomial_weights` (quadratic, cubic: the nodes carry the
    surface)."""
    return fit_weights_and_heights(nodes, centroids, normals, stencil)[0]


def fit_weights_and_heights(nodes, centroids, normals, stencil: Stencil):
    """(W, η): :func:`fit_weights` and the surface heights η (N,) the polynomial fits place
    their values with (None for the linear fit), kept for the reverse mode."""
    if not isinstance(stencil, Stencil):
        raise ValueError(f"stencil must be a Stencil from build_stencil; got {type(stencil).__name__}.")
    if stencil.fit == "linear":
        return gradient_weights(centroids, normals, stencil), None
    if nodes is None:
        raise ValueError(
            f"the {stencil.fit} fit needs the mesh nodes (its surface reconstruction): pass nodes=."
        )
    from .polynomial_fit import fit_heights, polynomial_weights

    heights = fit_heights(nodes, centroids, normals, stencil)
    return polynomial_weights(nodes, centroids, normals, stencil, heights), heights


def surface_gradient(values: np.ndarray, weights: np.ndarray, stencil: Stencil) -> np.ndarray:
    """Tangential gradient of per-panel scalars: ``g[..., i, :] = Σ_k W[i,k] (f[nbr_ik] − f_i)``.

    Parameters
    ----------
    values : (..., N) float or complex
        One scalar per panel (leading axes, e.g. freestreams, broadcast).
    weights : (N, K, 3) from :func:`gradient_weights`
    stencil : Stencil

    Returns
    -------
    (..., N, 3) [values' unit per m]
    """
    f = np.asarray(values)
    n = stencil.n_panels
    if f.shape[-1:] != (n,):
        raise ValueError(f"values must have N = {n} panels in the last axis; got {f.shape}.")
    if np.shape(weights) != stencil.neighbour_idx.shape + (3,):
        raise ValueError(
            f"weights must have shape {stencil.neighbour_idx.shape + (3,)} for this stencil; "
            f"got {np.shape(weights)}."
        )
    if np.isrealobj(f) and np.isrealobj(weights):  # the same sum, compiled
        return gradient_sums(f, weights, stencil.neighbour_idx)
    safe = np.where(stencil.is_neighbour, stencil.neighbour_idx, np.arange(n)[:, None])
    diff = f[..., safe] - f[..., :, None]  # (..., N, K); padding gives 0 (and W = 0 there)
    return np.einsum("...nk,nka->...na", diff, weights)


def gradient_operator(weights: np.ndarray, stencil: Stencil, n_panels: int) -> scipy.sparse.csr_matrix:
    """The gradient as a sparse matrix G (3N, N): ``(G @ f).reshape(N, 3)`` equals
    :func:`surface_gradient` ``(f, weights, stencil)``; row ``3 i + a`` is component a of panel i.

    Reverse mode through the gradient is ``G.T @ ḡ.ravel()``.
    """
    n = int(n_panels)
    if n != stencil.n_panels:
        raise ValueError(f"n_panels = {n} does not match the stencil's {stencil.n_panels} panels.")
    w = np.asarray(weights)
    if w.shape != stencil.neighbour_idx.shape + (3,):
        raise ValueError(f"weights must have shape {stencil.neighbour_idx.shape + (3,)}; got {w.shape}.")
    i_idx, k_idx = np.nonzero(stencil.is_neighbour)
    j_idx = stencil.neighbour_idx[i_idx, k_idx]
    vals = w[i_idx, k_idx]  # (M, 3)
    rows = (3 * i_idx[:, None] + np.arange(3)).ravel()
    rows = np.concatenate([rows, rows])
    cols = np.concatenate([np.repeat(j_idx, 3), np.repeat(i_idx, 3)])
    data = np.concatenate([vals.ravel(), -vals.ravel()])
    return scipy.sparse.coo_matrix((data, (rows, cols)), shape=(3 * n, n)).tocsr()


# --- fields for a flow solution ------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SurfaceFields:
    """Velocity, Cp and ∇Cp on every panel, for every freestream (docs/theory.md section 5).

    Attributes
    ----------
    potential : (F, N) float [m²/s]
        Total potential just outside each centroid, Φ = −μ.
    velocity : (F, N, 3) float [m/s]
        Tangential least-squares gradient of Φ (Eq. 3.23).
    speed : (F, N) float [m/s]
        |V|.
    cp : (F, N) float [-]
        1 − |V|²/U² (Eq. 2.17).
    grad_cp : (F, N, 3) float [1/m]
        Tangential gradient of Cp, the same fit applied to Cp.
    streamwise : (F, N, 3) float
        s = V/|V| (projected freestream at a stagnation point).
    transverse : (F, N, 3) float
        t = n × s.
    grad_cp_streamwise : (F, N) float [1/m]
        ∇∥Cp = g·s.
    grad_cp_transverse : (F, N) float [1/m]
        ∇⊥Cp = g·t.
    v_inf : (F, 3) float [m/s]
    stencil : Stencil
    weights : (N, K, 3) float [1/m], from :func:`gradient_weights`
    heights : (N,) float [m] or None, the surface heights η the polynomial fits placed their
        values with (None for the linear fit), reused by the reverse mode
    """

    potential: np.ndarray
    velocity: np.ndarray
    speed: np.ndarray
    cp: np.ndarray
    grad_cp: np.ndarray
    streamwise: np.ndarray
    transverse: np.ndarray
    grad_cp_streamwise: np.ndarray
    grad_cp_transverse: np.ndarray
    v_inf: np.ndarray
    stencil: Stencil = field(repr=False)
    weights: np.ndarray = field(repr=False)
    heights: np.ndarray | None = field(default=None, repr=False)

    @property
    def n_freestreams(self) -> int:
        return self.cp.shape[0]


def fields_from_potential(
    potential, centroids, normals, v_inf, stencil: Stencil, nodes=None, fit=None
) -> SurfaceFields:
    """:class:`SurfaceFields` from the surface potential and the geometry (pure function).

    Complex-step safe in ``potential``, ``centroids`` and ``normals`` (the chain
    nodes → :func:`panel_geometry` → here), except at the stagnation switch of
    :func:`solver.streamwise_frame.streamwise_frame`.

    Parameters
    ----------
    potential : (F, N) [m²/s]
    centroids, normals : (N, 3)
    v_inf : (F, 3) [m/s], non-zero
    stencil : Stencil
    nodes : (n_nodes, 3) [m], the mesh nodes (needed by the quadratic and cubic fits)
    fit : (W, η) of :func:`fit_weights_and_heights` on this geometry, already computed (a
        :class:`solver.fit_update.FitUpdater`'s), or None to compute them here
    """
    phi = np.atleast_2d(np.asarray(potential))
    v_inf = np.atleast_2d(np.asarray(v_inf))
    if v_inf.shape != (phi.shape[0], 3):
        raise ValueError(
            f"v_inf must have shape ({phi.shape[0]}, 3), one row per freestream of the potential; "
            f"got {v_inf.shape}."
        )
    u2 = np.sum(v_inf * v_inf, axis=1)
    if not np.all(np.isfinite(u2)) or np.any(u2.real <= 0):
        raise ValueError("every freestream must be a finite, non-zero velocity.")
    if not np.all(np.isfinite(phi)):
        raise ValueError("the potential contains NaN or inf: the flow solve failed.")
    nrm = np.asarray(normals)
    weights, heights = fit_weights_and_heights(nodes, centroids, nrm, stencil) if fit is None else fit
    velocity = surface_gradient(phi, weights, stencil)
    speed2 = np.sum(velocity * velocity, axis=-1)
    speed = np.sqrt(speed2)
    cp = 1.0 - speed2 / u2[:, None]
    grad_cp = surface_gradient(cp, weights, stencil)
    s, t, _, _ = streamwise_frame(velocity, nrm, v_inf)
    return SurfaceFields(
        potential=phi,
        velocity=velocity,
        speed=speed,
        cp=cp,
        grad_cp=grad_cp,
        streamwise=s,
        transverse=t,
        grad_cp_streamwise=np.sum(grad_cp * s, axis=-1),
        grad_cp_transverse=np.sum(grad_cp * t, axis=-1),
        v_inf=v_inf,
        stencil=stencil,
        weights=weights,
        heights=heights,
    )


def surface_fields(
    solution: FlowSolution, stencil: Stencil | None = None, gradient: str = DEFAULT_GRADIENT, fit=None
) -> SurfaceFields:
    """Velocity, Cp, ∇Cp and its streamwise/transverse parts for every freestream of a solution.

    Parameters
    ----------
    solution : FlowSolution
        From :func:`solver.flow.solve_flow`; its mesh and symmetry planes are used.
    stencil : Stencil, optional
        From :func:`build_stencil` on the same mesh and planes; built when omitted, with the
        solution's wake lines as barriers (pass it to reuse it across shapes of the mesh it
        was built on: it stays fixed while the nodes move).
    gradient : str
        The fit of a stencil built here: "cubic" (default), "quadratic" or "linear".
    fit : (W, η) already computed on this mesh's geometry (see :func:`fields_from_potential`)

    Returns
    -------
    SurfaceFields
    """
    if not isinstance(solution, FlowSolution):
        raise ValueError(f"solution must be a FlowSolution; got {type(solution).__name__}.")
    mesh = solution.mesh
    if stencil is None:
        stencil = build_stencil(mesh, solution.symmetry, wake=solution.wake, gradient=gradient)
    if not isinstance(stencil, Stencil) or stencil.n_panels != mesh.n_panels:
        raise ValueError(
            f"the stencil must be a Stencil for this mesh's {mesh.n_panels} panels: "
            "build it with build_stencil(solution.mesh, solution.symmetry)."
        )
    if stencil.symmetry != normalise_symmetry(solution.symmetry):
        raise ValueError(
            f"the stencil was built for symmetry {stencil.symmetry} but the solution uses "
            f"{solution.symmetry}: rebuild it with build_stencil(mesh, {solution.symmetry!r})."
        )
    return fields_from_potential(
        solution.potential, mesh.centroids, mesh.normals, solution.v_inf, stencil, nodes=mesh.nodes, fit=fit
    )
