"""Second-order least-squares surface gradients: a cubic or quadratic polynomial per panel
(docs/theory.md section 5; the measurements behind every choice: docs/mesh_convergence.md).

The first-order fit of :mod:`solver.surface` (Eq. 3.23) fits a plane to the neighbours'
values at their centroids. Its error is first order where the stencil is one-sided or
irregular (pole fans, edges, irregular vertices), and on a curved body the centroids lie
inside the surface, so the offsets between them are short by the sagitta. This fit:

1. **Places the values near the surface**, at ``s = c + β η n``: η is the height of the
   surface above the centroid from a local quadratic reconstruction through the mesh nodes
   (:mod:`solver.surface_reconstruction`) and β = ``POSITION_DEPTH_FRACTION`` = ½. A constant-
   doublet panel's μ is the potential of the flow past the polyhedron, whose surface lies
   between the centroids and the body; measured on the verification meshes
   (benchmarks/surface_accuracy.py), the depth at which μ equals the exact surface potential
   is 0.35–1.0 of η and varies smoothly over a body and between mesh kinds, and β = ½ gives
   the smallest errors of 0, ½ and 1 on every sphere mesh (Cp rms on the 960-panel
   latitude–longitude sphere 0.0081, 0.0031, 0.0061). Any β is consistent: η = O(h²), so it
   changes the tangential offsets by O(h³).
2. **Fits a polynomial in each panel's tangent frame.** With x, y the offsets d = s_k − s_i
   on the frame (e1, e2) of panel i,

       f_k − f_i ≈ g_x x + g_y y + (x², xy, y² terms) [+ (x³, x²y, xy², y³ terms)],

   weights w = 1/|d| (``WEIGHT_POWER``), and the gradient is g = g_x e1 + g_y e2 (tangential to
   n_i). In the tangent-plane (Monge) coordinates of a surface a smooth surface function is a
   smooth function of (x, y) whose gradient at the origin is the surface gradient, so the fit
   is second order wherever it is well posed, one-sided stencils included. ``degree`` 3
   (``gradient="cubic"``, the default) or 2 (``"quadratic"``). The quadratic is the more
   accurate on spheres, but on a slender body's nose the curvature changes across the stencil
   and the potential has large cubic terms in (x, y) (the 6:1 spheroid: max |ΔCp| 0.101
   quadratic, 0.017 cubic). Choosing the order by the local shape was tried and rejected: the
   fit's O(h²) bias then jumps between neighbouring panels and integrated forces stop
   converging (the d'Alembert residual on an egg, 4.7e-4 → 2.9e-4 from 578 to 2048 panels,
   against 1.3e-4 → 4.7e-5 with the cubic everywhere).
3. **On a stencil that can carry it.** Two rings of vertex neighbours (the panels sharing a
   node with the panel or with one of its vertex neighbours) within 60° of n_i, on the full
   body with the images across the symmetry planes, wake attachment lines kept as barriers
   (the rules of :func:`solver.surface.build_linear_stencil`). One ring (8 neighbours on a
   regular quad mesh) is one-sided or irregular at pole fans, vertices of valence 3 or 5+,
   triangles beside quads and next to a symmetry plane, and the panel method's μ carries
   panel-scale noise of O(h²) on irregular meshes that the wider stencil averages out
   (measured: Cp rms on the mixed quad/triangle sphere 0.0121 with one ring of a quadratic,
   0.0042 with two). At most ``MAX_NEIGHBOURS`` nearest neighbours are kept (every tie at the
   cut-off too: mirror-invariant), which only trims pole fans. Where the fit is not well
   conditioned the stencil is widened ring by ring up to ``MAX_RINGS``; then the order drops
   (cubic → quadratic → plane); a panel with no well-conditioned plane even then takes twice
   ``MAX_NEIGHBOURS`` where that makes it well-conditioned (a fan of many slivers), and where
   even that fails (isolated panels) the gradient is the damped minimum-norm one of the
   first-order fit.
4. **Without amplifying noise.** Where a panel's noise gain √S Σ_k |W_k| (:func:`noise_gains`)
   exceeds ``MAX_NOISE_GAIN`` its order drops by one (repeatedly): one-sided cubic fits at the
   concave corners of graded meshes extrapolate wildly (gain 64 on the keel's hull–fin O-ring
   triangles, cost density 300 /m against 45 /m with the first-order fit), while on every
   verification mesh the cubic's largest gain is 4.4 and nothing changes.

The stencil, the fit order of every panel, the frames' reference tangents and the length
scales are fixed on the original mesh (like the stencil itself they never change with the
design vector, and the result does not depend on the tangents or scales, so nothing about them
needs differentiating). :func:`polynomial_weights` returns the same ``W (N, K, 3)`` as
:func:`solver.surface.gradient_weights`, ``g_i = Σ_k W[i, k] (f[nbr_ik] − f_i)``; it is
complex-step safe in the nodes, centroids and normals (real inputs take the same fit in a numba
loop, :mod:`solver.polynomial_fit_kernels`; tests/test_polynomial_fit.py checks they agree).
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse

from .influence import image_signs
from .mesh import PanelMesh, normalise_symmetry
from .polynomial_fit_kernels import fit_weights_kernel
from .surface import (
    COS_MAX_NORMAL_ANGLE,
    ILL_CONDITIONED_DAMPING,
    Stencil,
    _wake_barrier,
    warn_ill_conditioned,
)
from .surface_reconstruction import SurfaceRings, build_surface_rings, surface_heights, tangent_frames

logger = logging.getLogger(__name__)

#: values sit at c + β η n (see the module docstring, item 1)
POSITION_DEPTH_FRACTION = 0.5
#: w = (ρ/|d|)^p
WEIGHT_POWER = 1
#: rings of vertex neighbours in the stencil, and how far it may be widened
FIT_RINGS, MAX_RINGS = 2, 4
#: nearest neighbours kept (a pole fan's two rings can hold a hundred panels)
MAX_NEIGHBOURS = 48
#: a panel's fit drops an order where its noise gain (:func:`noise_gains`) exceeds this: on
#: the verification meshes the cubic fit's largest gain is 4.4 (a pole fan), at the concave
#: hull–fin corner of the keel's graded O-ring triangles up to 64
MAX_NOISE_GAIN = 6.0
#: λ_min/λ_max of the scaled normal matrix a fit of order 1, 2, 3 needs
MIN_CONDITIONING = {1: 1e-2, 2: 1e-4, 3: 1e-6}
#: a stencil whose RMS extent across its principal direction is below this fraction of the
#: panel's own width there does not resolve that direction (see :func:`_choose_orders`)
MIN_SPAN_ACROSS = 0.5
#: relative Tikhonov term of the 9×9 solve (never NaN, far below any accuracy target)
REGULARISATION = 1e-15
N_BASIS = 9
#: unknowns of a fit of order 1, 2, 3: (gx, gy), + (xx, xy, yy), + (xxx, xxy, xyy, yyy)
BASIS_SIZE = {1: 2, 2: 5, 3: 9}


@dataclass(frozen=True, eq=False)
class PolynomialFit:
    """What the second-order fit keeps from the original mesh (besides the neighbours).

    Attributes
    ----------
    orders : (N,) int, 1, 2 or 3: the polynomial order of each panel's fit
    rings : (N,) int, rings of vertex neighbours its stencil took
    length_scales : (N, 2) float [m], the stencil's RMS extents along and across its principal
        direction on the original mesh (scale x and y)
    reference_tangents : (N, 3) float, that principal direction (projected on the current plane
        it is the frame's e1)
    damping : (N, 2) float, Tikhonov terms on the two gradient unknowns (non-zero only where even
        a plane is ill-conditioned or too loud: :func:`_plane_damping`)
    surface : SurfaceRings, the nodes of each panel's surface reconstruction
    """

    orders: np.ndarray
    rings: np.ndarray
    length_scales: np.ndarray
    reference_tangents: np.ndarray
    damping: np.ndarray
    surface: SurfaceRings

    def __post_init__(self) -> None:
        for name in ("orders", "rings", "length_scales", "reference_tangents", "damping"):
            arr = np.array(getattr(self, name))
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    def kernel_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(reference tangents, length scales, basis mask, damping) as the compiled fit takes them."""
        return (
            np.ascontiguousarray(self.reference_tangents, dtype=float),
            np.ascontiguousarray(self.length_scales, dtype=float),
            np.ascontiguousarray(self.basis_mask),
            np.ascontiguousarray(self.damping, dtype=float),
        )

    @property
    def basis_mask(self) -> np.ndarray:
        """(N, 9) float: 1 on the monomials each panel's fit uses."""
        sizes = np.array([BASIS_SIZE[int(o)] for o in self.orders])
        return (np.arange(N_BASIS)[None, :] < sizes[:, None]).astype(float)


# --- the fit (pure, complex-step safe) ----------------------------------------------------------
def basis(x, y):
    """(..., 9): x, y, x², xy, y², x³, x²y, xy², y³."""
    return np.stack([x, y, x * x, x * y, y * y, x * x * x, x * x * y, x * y * y, y * y * y], axis=-1)


def fit_heights(nodes, centroids, normals, stencil: Stencil):
    """(N,) η [m]: the reconstructed surface's height above each centroid along n."""
    q = _polynomial(stencil)
    return surface_heights(nodes, np.asarray(centroids), np.asarray(normals), q.surface)


def fit_points(nodes, centroids, normals, stencil: Stencil, heights=None):
    """(N, 3) [m]: where each panel's value sits, c + β η n (the module docstring, item 1);
    ``heights``: η already computed on this geometry (:func:`fit_heights`)."""
    c, nrm = np.asarray(centroids), np.asarray(normals)
    eta = fit_heights(nodes, c, nrm, stencil) if heights is None else np.asarray(heights)
    return c + POSITION_DEPTH_FRACTION * eta[:, None] * nrm


def weights_at_points(points, normals, stencil: Stencil, rows=None, out=None) -> np.ndarray:
    """W (N, K, 3) of the fit with the values at ``points`` (see :func:`polynomial_weights`).

    ``rows``, ``out``: real inputs only: recompute the fits of the panels ``rows`` alone, in
    ``out`` (N, K, 3) (the other rows kept: :mod:`solver.fit_update`)."""
    q = _polynomial(stencil)
    s, nrm = np.asarray(points), np.asarray(normals)
    if not (np.iscomplexobj(s) or np.iscomplexobj(nrm)):  # the same fit in a numba loop
        out = np.zeros(stencil.neighbour_idx.shape + (3,)) if out is None else out
        fit_weights_kernel(
            np.ascontiguousarray(s, dtype=float),
            np.ascontiguousarray(nrm, dtype=float),
            *q.kernel_arrays(),
            stencil.neighbour_idx,
            stencil.neighbour_signs,
            float(REGULARISATION),
            float(WEIGHT_POWER),
            np.arange(stencil.n_panels) if rows is None else np.asarray(rows, dtype=np.int64),
            out,
        )
        return out
    if rows is not None or out is not None:
        raise ValueError("weights_at_points recomputes chosen rows for real inputs only.")
    dtype = np.result_type(s.dtype, nrm.dtype, float)
    s, nrm = s.astype(dtype, copy=False), nrm.astype(dtype, copy=False)
    n = stencil.n_panels
    mask = stencil.is_neighbour
    safe = np.where(mask, stencil.neighbour_idx, np.arange(n)[:, None])
    d = stencil.neighbour_signs * s[safe] - s[:, None, :]
    e1, e2 = tangent_frames(nrm, q.reference_tangents)
    rho_x, rho_y = q.length_scales[:, 0:1], q.length_scales[:, 1:2]
    x = np.einsum("nka,na->nk", d, e1) / rho_x
    y = np.einsum("nka,na->nk", d, e2) / rho_y
    d2 = np.sum(d * d, axis=-1)
    w = np.where(mask, (rho_x * rho_x / np.where(mask, d2, 1.0)) ** (0.5 * WEIGHT_POWER), 0.0)
    bmask = q.basis_mask
    phi = basis(x, y) * bmask[:, None, :]
    m = np.matmul(np.swapaxes(phi * w[..., None], 1, 2), phi)
    diag = (1.0 - bmask) + REGULARISATION
    diag[:, :2] += q.damping
    m = m + diag[:, :, None] * np.eye(N_BASIS)
    unit = np.zeros((n, N_BASIS, 2))
    unit[:, 0, 0] = unit[:, 1, 1] = 1.0
    a = np.linalg.solve(m, unit)  # (N, 9, 2): rows 0 and 1 of M⁻¹ (M symmetric)
    cx = w * np.einsum("nkb,nb->nk", phi, a[..., 0])
    cy = w * np.einsum("nkb,nb->nk", phi, a[..., 1])
    along = cx[..., None] * e1[:, None, :] / rho_x[..., None]
    return along + cy[..., None] * e2[:, None, :] / rho_y[..., None]


def polynomial_weights(nodes, centroids, normals, stencil: Stencil, heights=None) -> np.ndarray:
    """Weights W (N, K, 3) of the second-order fit, ``g_i = Σ_k W[i, k] (f[nbr_ik] − f_i)``.

    Parameters
    ----------
    nodes : (n_nodes, 3) float or complex [m], the mesh's (moved) nodes
    centroids, normals : (N, 3) float or complex, :func:`solver.surface.panel_geometry` of them
    stencil : Stencil from :func:`build_polynomial_stencil` on the same mesh

    Returns
    -------
    (N, K, 3) [1/m], tangential (W·n = 0), zero on padding.
    """
    c, nrm = np.asarray(centroids), np.asarray(normals)
    n = stencil.n_panels
    if c.shape != (n, 3) or nrm.shape != (n, 3):
        raise ValueError(
            f"centroids and normals must have shape ({n}, 3) for this stencil; got {c.shape} "
            f"and {nrm.shape}: build the stencil from the same mesh."
        )
    return weights_at_points(fit_points(nodes, c, nrm, stencil, heights), nrm, stencil)


def _polynomial(stencil: Stencil) -> PolynomialFit:
    q = stencil.polynomial
    if not isinstance(q, PolynomialFit):
        raise ValueError(
            "this stencil is for the first-order fit: build one with "
            "build_stencil(mesh, symmetry, gradient='cubic')."
        )
    return q


# --- the stencil (topology and the original geometry, once) ---------------------------------------
def _adjacency(full: PanelMesh) -> scipy.sparse.csr_matrix:
    """(P, P) 0/1: panels of the full body sharing at least one node (diagonal included)."""
    rows = np.repeat(np.arange(full.n_panels), 4)
    inc = scipy.sparse.csr_matrix(
        (np.ones(rows.size), (rows, full.corner_idx.ravel())), shape=(full.n_panels, full.n_nodes)
    )
    inc.data[:] = 1.0
    adj = (inc @ inc.T).tocsr()
    adj.data[:] = 1.0
    return adj


def _within_angle(mat: scipy.sparse.csr_matrix, normals: np.ndarray, rows_normals: np.ndarray):
    """``mat`` with the entries (i, j) whose n_j·n_i < cos 60° removed (n_i = rows_normals[i])."""
    coo = mat.tocoo()
    keep = np.sum(rows_normals[coo.row] * normals[coo.col], axis=1) >= COS_MAX_NORMAL_ANGLE
    return scipy.sparse.csr_matrix((np.ones(keep.sum()), (coo.row[keep], coo.col[keep])), shape=mat.shape)


def _barrier_pairs(adj: scipy.sparse.csr_matrix, across) -> scipy.sparse.csr_matrix:
    """(P, P) 0/1, symmetric: the panels sharing a node that lie on opposite sides of a wake
    attachment line (the wake-line rule of :func:`solver.surface.build_stencil`)."""
    coo = scipy.sparse.triu(adj, k=1).tocoo()
    cut = np.array([across(int(i), int(j)) for i, j in zip(coo.row, coo.col)], dtype=bool)
    rows, cols = coo.row[cut], coo.col[cut]
    return scipy.sparse.csr_matrix(
        (np.ones(2 * len(rows)), (np.r_[rows, cols], np.r_[cols, rows])), shape=adj.shape
    )


def _without(mat: scipy.sparse.csr_matrix, pairs: scipy.sparse.csr_matrix) -> scipy.sparse.csr_matrix:
    """The entries of ``mat`` that are not in ``pairs`` (same shape; 0/1 matrices)."""
    if pairs.nnz == 0:
        return mat
    out = (mat - mat.multiply(pairs)).tocsr()
    out.eliminate_zeros()
    return out


def _rings(adj, full_normals, start: scipy.sparse.csr_matrix, n_rings: int):
    """Rows of ``start`` grown by vertex adjacency ``n_rings`` times, kept within 60° of the row's
    own panel (row i is panel i of the full body)."""
    n = start.shape[0]
    out = start
    for _ in range(n_rings):
        grown = (out @ adj).tocsr()
        grown.data[:] = 1.0
        out = _within_angle(grown, full_normals, full_normals[:n])
    return out


def _member_lists(
    rows: scipy.sparse.csr_matrix, panels: np.ndarray, centres, f_centres, tol, cap: int = MAX_NEIGHBOURS
) -> list:
    """Neighbour lists of ``panels`` from their rows of candidate full-body panels: not the
    panel itself, not coincident, nearest first (ties by index), at most ``cap`` (all ties at
    the cut-off distance kept). One sort for all panels, not a loop over them."""
    sub = rows[panels]
    counts = np.diff(sub.indptr)
    row = np.repeat(np.arange(len(panels)), counts)
    cand = sub.indices.astype(np.int64)
    own = panels[row]
    d = np.sqrt(np.sum((f_centres[cand] - centres[own]) ** 2, axis=1))
    keep = (cand != own) & (d > tol)
    row, cand, d = row[keep], cand[keep], d[keep]
    order = np.lexsort((cand, d, row))
    row, cand, d = row[order], cand[order], d[order]
    start = np.searchsorted(row, np.arange(len(panels)))
    size = np.diff(np.append(start, len(row)))
    # rows with more candidates than the cap keep those within the cut-off distance
    long_rows = size > cap
    cut = np.full(len(panels), np.inf)
    cut[long_rows] = d[start[long_rows] + cap - 1] * (1.0 + 1e-9) + tol
    kept = d <= cut[row]
    return np.split(cand[kept], np.cumsum(np.bincount(row[kept], minlength=len(panels)))[:-1])


def _frames_and_scales(mesh: PanelMesh, positions: np.ndarray, mask: np.ndarray):
    """Reference tangents (N, 3), length scales (N, 2), scaled (x, y) (N, K) and weights (N, K).

    The tangent is the stencil's principal direction in the panel plane and the two scales its
    RMS extents along and across it, so that x and y are O(1) also on stretched stencils (a
    wing's panels of aspect ratio 20: with one scale the cubic's normal matrix has λ_min/λ_max
    ~1e-14 there and the fit fails). The fit itself does not depend on this choice (a complete
    polynomial space is invariant under a linear change of (x, y), and the weights see |d|
    only); its conditioning does.
    """
    d = positions - mesh.centroids[:, None, :]
    f1, f2 = mesh.frames[:, 0], mesh.frames[:, 1]
    d2 = np.where(mask, np.sum(d * d, axis=-1), 0.0)
    count = np.maximum(mask.sum(axis=1), 1)
    rho = np.sqrt(np.sum(d2, axis=1) / count)
    rho = np.where(rho > 0, rho, 1.0)
    u = np.where(mask, np.einsum("nka,na->nk", d, f1), 0.0)
    v = np.where(mask, np.einsum("nka,na->nk", d, f2), 0.0)
    uu, uv, vv = (np.sum(a * b, axis=1) / count for a, b in ((u, u), (u, v), (v, v)))
    second = np.stack([np.stack([uu, uv], -1), np.stack([uv, vv], -1)], -2)
    lam, vec = np.linalg.eigh(second)  # ascending: the major axis last
    major = vec[:, :, 1]
    e1 = major[:, 0:1] * f1 + major[:, 1:2] * f2
    e2 = np.cross(mesh.normals, e1)
    floor = 1e-6 * rho * rho  # a stencil on one line: its scale across is the panel's own
    scales = np.sqrt(np.maximum(lam[:, ::-1], floor[:, None]))
    x = np.einsum("nka,na->nk", d, e1) / scales[:, 0:1]
    y = np.einsum("nka,na->nk", d, e2) / scales[:, 1:2]
    w = np.where(mask, (rho[:, None] ** 2 / np.where(mask, d2, 1.0)) ** (0.5 * WEIGHT_POWER), 0.0)
    return e1, scales, x, y, w, rho


def _conditioning(x, y, w, size: int) -> np.ndarray:
    """(N,) λ_min/λ_max of the scaled normal matrix of the first ``size`` monomials."""
    phi = basis(x, y)[..., :size]
    m = np.matmul(np.swapaxes(phi * w[..., None], 1, 2), phi)  # Σ_k w φ φᵀ (matmul: 10× einsum)
    eig = np.linalg.eigvalsh(m)
    return np.where(eig[:, -1] > 0, eig[:, 0] / np.where(eig[:, -1] > 0, eig[:, -1], 1.0), 0.0)


def build_polynomial_stencil(mesh: PanelMesh, symmetry=(), wake=None, degree: int = 3) -> Stencil:
    """The stencil, fit orders and surface rings of the second-order fit (module docstring).

    Same arguments and wake-line rule as :func:`solver.surface.build_stencil`; ``degree`` is
    the polynomial's: 3 (cubic) or 2 (quadratic). Where the stencil cannot carry it even after
    widening, a panel's fit drops to the highest order its stencil carries.
    """
    if degree not in (2, 3):
        raise ValueError(f"degree must be 2 (quadratic) or 3 (cubic); got {degree!r}.")
    if not isinstance(mesh, PanelMesh):
        raise ValueError(f"mesh must be a PanelMesh; got {type(mesh).__name__}.")
    planes = normalise_symmetry(symmetry)
    n = mesh.n_panels
    if n == 0:
        raise ValueError("the mesh has no panels: a stencil needs at least one panel.")
    signs = image_signs(planes)
    full = mesh.unfolded(planes) if planes else mesh
    n_img = len(signs)
    owner = np.tile(np.arange(n), n_img)
    owner_signs = np.repeat(signs, n, axis=0)
    tol = 1e-9 * max(1.0, mesh.size)
    if full.n_panels != n * n_img or not np.allclose(
        full.centroids, owner_signs * mesh.centroids[owner], rtol=0.0, atol=tol
    ):
        raise RuntimeError("PanelMesh.unfolded no longer orders images as image_signs does.")
    across = _wake_barrier(mesh, full, signs, wake, tol)
    f_normals = full.normals
    adj = _adjacency(full)
    eye = scipy.sparse.identity(full.n_panels, format="csr")[:n]
    geometry_ring = _rings(adj, f_normals, eye, 1)  # surface reconstruction: no barrier
    # a stencil grows only through panels on the same side of a wake line, and never takes a
    # panel across one at a node it shares with the panel itself
    cut = scipy.sparse.csr_matrix(adj.shape) if wake is None else _barrier_pairs(adj, across)
    barred = _without(adj, cut)
    cut_rows = cut[:n]

    rings_of = np.full(n, FIT_RINGS)
    stencil_rows = _without(_rings(barred, f_normals, eye, FIT_RINGS), cut_rows)
    member_lists = _member_lists(stencil_rows, np.arange(n), mesh.centroids, full.centroids, tol)
    orders, well, plane_damping, k_max = _choose_orders(mesh, full, member_lists, degree)
    ill = np.zeros(0, dtype=np.int64)
    for extra in range(FIT_RINGS + 1, MAX_RINGS + 1):
        weak = np.nonzero(orders < degree)[0]
        if weak.size == 0:
            break
        wider = _without(_rings(barred, f_normals, eye, extra), cut_rows)
        for panel, members in zip(
            weak.tolist(), _member_lists(wider, weak, mesh.centroids, full.centroids, tol)
        ):
            member_lists[panel] = members
        rings_of[weak] = extra
        orders, well, plane_damping, k_max = _choose_orders(mesh, full, member_lists, degree)
        ill = np.nonzero(~well)[0]
    if ill.size and _more_neighbours_where_ill(mesh, full, member_lists, ill, wider, tol, degree):
        orders, well, plane_damping, k_max = _choose_orders(mesh, full, member_lists, degree)
    damping = np.where(well[:, None], 0.0, plane_damping)

    idx = -np.ones((n, k_max), dtype=np.int64)
    sgn = np.ones((n, k_max, 3))
    for i, m in enumerate(member_lists):
        idx[i, : len(m)] = owner[m]
        sgn[i, : len(m)] = owner_signs[m]
    warn_ill_conditioned(well, f"{MAX_RINGS} rings of neighbours", "damped minimum-norm fit", logger)
    positions = np.zeros((n, k_max, 3))
    mask = idx >= 0
    positions[mask] = sgn[mask] * mesh.centroids[idx[mask]]
    tangents, scales, _, _, _, _ = _frames_and_scales(mesh, positions, mask)
    surface = build_surface_rings(
        mesh,
        full,
        signs,
        [geometry_ring.indices[geometry_ring.indptr[i] : geometry_ring.indptr[i + 1]] for i in range(n)],
    )
    name = "cubic" if degree == 3 else "quadratic"
    fit = PolynomialFit(orders, rings_of, scales, tangents, damping, surface)
    for _ in range(degree):  # lower the order where the fit would amplify value errors
        stencil = Stencil(idx, sgn, rings_of, well, planes, fit=name, polynomial=fit)
        gain = noise_gains(mesh, stencil)
        loud = (gain > MAX_NOISE_GAIN) & (fit.orders > 1)
        if not loud.any():
            break
        fit = dataclasses.replace(fit, orders=np.where(loud, fit.orders - 1, fit.orders))
    return Stencil(idx, sgn, rings_of, well, planes, fit=name, polynomial=fit)


def _more_neighbours_where_ill(mesh, full, member_lists, ill, rows, tol, degree: int) -> bool:
    """Twice MAX_NEIGHBOURS nearest neighbours (from ``rows``) for the ill-conditioned panels
    ``ill``, kept in ``member_lists`` only where they make the fit well-conditioned; True if any
    was kept. A fan of many slivers (a lat-long pole with 64 of them) can have its nearest
    MAX_NEIGHBOURS all on one side however many rings are taken (3:2:1 ellipsoid, 4096 panels:
    max |ΔCp| at the poles 0.109 with them, 0.0085 with this)."""
    trial = list(member_lists)
    wider = _member_lists(rows, ill, mesh.centroids, full.centroids, tol, 2 * MAX_NEIGHBOURS)
    for panel, members in zip(ill.tolist(), wider):
        trial[panel] = members
    fixed = ill[_choose_orders(mesh, full, trial, degree)[1][ill]]
    for panel in fixed.tolist():
        member_lists[panel] = trial[panel]
    return bool(fixed.size)


def noise_gains(mesh: PanelMesh, stencil: Stencil) -> np.ndarray:
    """(N,) √S_i Σ_k |W_ik| on the mesh: how much the fit can amplify errors of the values
    into the gradient, in units of the value error per panel size (a symmetric stencil gives
    about 1 for the quadratic, 2 for the linear and 3 for the cubic fit)."""
    w = polynomial_weights(mesh.nodes, mesh.centroids, mesh.normals, stencil)
    return np.sqrt(mesh.areas) * np.sum(np.sqrt(np.sum(w * w, axis=-1)), axis=1)


def _choose_orders(mesh: PanelMesh, full: PanelMesh, member_lists, degree: int):
    """Fit order (N,), well-conditioned (N,), the damping of a plane fit (N, 2) (applied where it
    is not well-conditioned or too loud) and the padded width of the lists."""
    n = mesh.n_panels
    k_max = max(1, max(len(m) for m in member_lists))
    pos = np.zeros((n, k_max, 3))
    mask = np.zeros((n, k_max), dtype=bool)
    for i, m in enumerate(member_lists):
        pos[i, : len(m)] = full.centroids[m]
        mask[i, : len(m)] = True
    e1, scales, x, y, w, rho = _frames_and_scales(mesh, pos, mask)
    count = mask.sum(axis=1)
    # the stencil must reach across the panel: a row of slivers (a wing-tip cap) has neighbours
    # on one line only, and the scaling would hide that (tip: ρ₂/width 0.04–0.11; the thinnest
    # well-posed stencils, a wing's leading-edge panels of aspect ratio 160: 1.4–1.8)
    across = np.ptp(
        np.einsum("nka,na->nk", mesh.corners - mesh.centroids[:, None], np.cross(mesh.normals, e1)), 1
    )
    spans = scales[:, 1] >= MIN_SPAN_ACROSS * across
    good = {
        o: spans & (count > BASIS_SIZE[o]) & (_conditioning(x, y, w, BASIS_SIZE[o]) >= MIN_CONDITIONING[o])
        for o in (1, 2, 3)
    }
    orders = np.where(good[3] & (degree == 3), 3, np.where(good[2], 2, 1))
    well = good[1] | good[2]
    return orders, well, _plane_damping(x, y, w, scales, rho), k_max


def _plane_damping(x, y, w, scales, rho) -> np.ndarray:
    """(N, 2): the Tikhonov terms of the two gradient unknowns that damp a plane fit as the
    linear fit does (0.1 × the mean eigenvalue of its normal matrix), isotropic in physical
    units: with unknowns g_x ρ₁, g_y ρ₂ that is δ (ρ/ρ₁)², δ (ρ/ρ₂)² for δ of the isotropic ρ,
    so the direction a stencil barely spans is damped even where the scaling resolves it."""
    rx = scales[:, 0:1] / rho[:, None]
    ry = scales[:, 1:2] / rho[:, None]
    trace = np.sum(w * ((x * rx) ** 2 + (y * ry) ** 2), axis=1)  # of the isotropic offsets d/ρ
    delta = ILL_CONDITIONED_DAMPING * 0.5 * trace
    return np.stack([delta / rx[:, 0] ** 2, delta / ry[:, 0] ** 2], axis=1)
