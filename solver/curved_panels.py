"""Curved panels: a quadratic patch on every panel through its corner nodes, for integrating the
pressure over the body's surface instead of over the flat panels (docs/theory.md section 5.1).

Why: the mesh nodes lie on the body, the flat panels between them do not. On the 6:1 prolate
spheroid (latitude–longitude 40 × 24) the exact Cp integrated over the flat panels (at the
centroids, with the flat areas, normals and moment arms) misses Munk's moment by −0.53 %, and
a per-panel quadratic least-squares reconstruction of the surface (which does not pass through
the nodes) by −0.73 %: what is needed is a surface that interpolates the nodes and turns with
the body's normal between them.

The patch (Nagata's quadratic interpolation, Comput. Mech. 2005): every panel side from node a
to node b becomes the quadratic curve

    x(t) = x_a + (d − c) t + c t²,   d = x_b − x_a,   0 ≤ t ≤ 1,

whose tangents at both ends are perpendicular to the surface normals n_a, n_b there; with
v = (n_a + n_b)/2, Δv = (n_a − n_b)/2, Δc = n_a·Δv = (1 − n_a·n_b)/2 the two conditions give

    c = (d·Δv)/(1 − Δc) v + (d·v)/Δc Δv            (c = 0 where n_a ≈ n_b).

The curve depends only on the side's two nodes and their normals, so the two panels of a side
share it and the patches join without gaps. A quad (corners x00, x10, x11, x01 in the
panel's order, sides c1 = 0→1, c2 = 1→2, c3 = 3→2, c4 = 0→3) is the blend

    x(ξ, η) = bilinear(ξ, η) − c1 ξ(1−ξ)(1−η) − c3 ξ(1−ξ)η − c4 η(1−η)(1−ξ) − c2 η(1−η)ξ,

which reproduces the four side curves; a triangle (corners x0, x1, x2, sides c1 = 0→1,
c2 = 1→2, c3 = 0→2) is Nagata's triangular patch on 0 ≤ ζ ≤ η ≤ 1,

    x(η, ζ) = x0 (1−η) + x1 (η−ζ) + x2 ζ − c1 (1−η)(η−ζ) − c2 (η−ζ)ζ − c3 (1−η)ζ,

integrated through the collapse η = a, ζ = a b of the unit square (Jacobian a). Sides across
a crease (the neighbour's normal more than 60° from the panel's, the rule of
:func:`solver.surface.build_stencil`) or on an open boundary stay straight, so trailing edges
and junction lines keep their corners.

Node normals: at every corner, the panels around the node that lie within 60° of the panel
(its smooth side of the node), averaged with their corner angles as weights, then corrected
by a least-squares quadratic z = b u + c v + d u² + e uv + f v² through the nodes of those
panels in the frame of that average (the normal of the fitted surface at the node; second
order on smooth meshes of any kind, where the plain average is first order on irregular ones).
Symmetry planes: the patches are built on the unfolded body, so a node on a plane has the
mirror-symmetric normal and the side curves on the plane stay in it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .mesh import PanelMesh, normalise_symmetry
from .surface import COS_MAX_NORMAL_ANGLE

#: Gauss–Legendre points per direction on each patch (the integrand is a low-degree polynomial
#: in ξ, η times the smooth Cp: 3 points integrate degree 5 exactly)
GAUSS_POINTS = 3
#: the node-normal quadratic is trusted when its scaled 5×5 normal matrix has λ_min/λ_max above this
MIN_FIT_CONDITIONING = 1e-6
#: sides whose end normals agree to 1 − n_a·n_b below this stay straight (c → 0/0)
FLAT_SIDE = 1e-12


@dataclass(frozen=True, eq=False)
class CurvedPanels:
    """Quadrature on the curved patches of a mesh's panels.

    Attributes
    ----------
    points : (N, Q, 3) float [m], the quadrature points on the patches
    area_vectors : (N, Q, 3) float [m²], n dA times the quadrature weight (into the fluid)
    corner_normals : (N, 4, 3) float, the node normals used at each panel's corners
    """

    points: np.ndarray
    area_vectors: np.ndarray
    corner_normals: np.ndarray

    @property
    def areas(self) -> np.ndarray:
        """(N,) [m²], the curved area of each patch."""
        return np.sum(np.linalg.norm(self.area_vectors, axis=-1), axis=1)


def _distinct_corner_pairs(mesh: PanelMesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(panel, node, corner angle) of every distinct corner (a triangle's repeated corner once)."""
    cidx = mesh.corner_idx
    slots = [0, 1, 2, 3]
    panel, node, angle = [], [], []
    for s in slots:
        keep = np.ones(mesh.n_panels, dtype=bool) if s < 3 else ~mesh.is_triangle
        prev = np.where(mesh.is_triangle, (s - 1) % 3, (s - 1) % 4)
        nxt = np.where(mesh.is_triangle, (s + 1) % 3, (s + 1) % 4)
        rows = np.arange(mesh.n_panels)
        here = mesh.nodes[cidx[:, s]]
        a = mesh.nodes[cidx[rows, prev]] - here
        b = mesh.nodes[cidx[rows, nxt]] - here
        cos = np.sum(a * b, axis=1) / np.maximum(
            np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-300
        )
        panel.append(rows[keep])
        node.append(cidx[keep, s])
        angle.append(np.arccos(np.clip(cos[keep], -1.0, 1.0)))
    return np.concatenate(panel), np.concatenate(node), np.concatenate(angle)


def _incident_panels(mesh: PanelMesh) -> tuple[np.ndarray, np.ndarray]:
    """(n_nodes, V) the panels at each node (−1 pads) and (n_nodes, V) their corner angles."""
    panel, node, angle = _distinct_corner_pairs(mesh)
    order = np.argsort(node, kind="stable")
    panel, node, angle = panel[order], node[order], angle[order]
    counts = np.bincount(node, minlength=mesh.n_nodes)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.arange(len(node)) - starts[node]
    valence = int(counts.max()) if len(counts) else 0
    inc = -np.ones((mesh.n_nodes, valence), dtype=np.int64)
    ang = np.zeros((mesh.n_nodes, valence))
    inc[node, slot] = panel
    ang[node, slot] = angle
    return inc, ang


def _corner_normals(full: PanelMesh, n_panels: int) -> np.ndarray:
    """(n_panels, 4, 3): the normal at each corner of the first ``n_panels`` panels of ``full``
    on the panel's smooth side of the node (module docstring)."""
    inc, ang = _incident_panels(full)
    nrm = full.normals
    cidx = full.corner_idx[:n_panels]  # (N, 4)
    cand = inc[cidx]  # (N, 4, V)
    valid = cand >= 0
    safe = np.where(valid, cand, 0)
    smooth = valid & (np.einsum("npvk,nk->npv", nrm[safe], nrm[:n_panels]) >= COS_MAX_NORMAL_ANGLE)
    w = np.where(smooth, ang[cidx], 0.0)
    mean = np.einsum("npv,npvk->npk", w, nrm[safe])
    mean /= np.linalg.norm(mean, axis=-1, keepdims=True)
    return _fitted_normals(full, cidx, safe, smooth, mean)


def _fitted_normals(full: PanelMesh, cidx, group, in_group, mean) -> np.ndarray:
    """Node normals from a quadratic through the nodes of each corner's smooth group."""
    origin = full.nodes[cidx]  # (N, 4, 3)
    ring_nodes = full.corner_idx[group]  # (N, 4, V, 4)
    use = in_group[..., None] & (ring_nodes != cidx[..., None, None])
    r = full.nodes[ring_nodes] - origin[:, :, None, None, :]  # (N, 4, V, 4, 3)
    shape = r.shape[:2] + (-1,)
    r = r.reshape(shape + (3,))
    use = use.reshape(shape)
    helper = np.where(np.abs(mean[..., 0:1]) < 0.9, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    e1 = np.cross(mean, helper)
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    e2 = np.cross(mean, e1)
    r2 = np.sum(r * r, axis=-1)
    rho = np.sqrt(np.sum(np.where(use, r2, 0.0), axis=-1) / np.maximum(use.sum(axis=-1), 1))
    rho = np.maximum(rho, 1e-300)[..., None]
    u = np.einsum("npjk,npk->npj", r, e1) / rho
    v = np.einsum("npjk,npk->npj", r, e2) / rho
    z = np.einsum("npjk,npk->npj", r, mean) / rho
    omega = np.where(use, 1.0 / np.where(use, r2 / rho**2, 1.0), 0.0)
    psi = np.stack([u, v, u * u, u * v, v * v], axis=-1)
    p = np.einsum("npj,npja,npjb->npab", omega, psi, psi)
    rhs = np.einsum("npj,npja,npj->npa", omega, psi, z)
    eig = np.linalg.eigvalsh(p + 1e-300 * np.eye(5))
    good = (use.sum(axis=-1) >= 5) & (eig[..., 0] >= MIN_FIT_CONDITIONING * eig[..., -1])
    p = np.where(good[..., None, None], p, np.eye(5))
    coef = np.linalg.solve(p, np.where(good[..., None], rhs, 0.0)[..., None])[..., 0]
    fitted = mean - coef[..., 0:1] * e1 - coef[..., 1:2] * e2
    fitted /= np.linalg.norm(fitted, axis=-1, keepdims=True)
    return np.where(good[..., None], fitted, mean)


def side_curvature(xa, xb, na, nb) -> np.ndarray:
    """Nagata's coefficient c (…, 3) of the quadratic side from xa to xb with end normals na, nb."""
    d = xb - xa
    v = 0.5 * (na + nb)
    dv = 0.5 * (na - nb)
    dc = np.sum(na * dv, axis=-1)
    # straight where the normals agree (0/0) or turn by 90° or more (not a smooth side)
    flat = (dc < FLAT_SIDE) | (dc >= 0.5)
    dc_safe = np.where(flat, 0.25, dc)
    along_v = np.sum(d * dv, axis=-1) / (1.0 - dc_safe)
    along_dv = np.sum(d * v, axis=-1) / dc_safe
    c = along_v[..., None] * v + along_dv[..., None] * dv
    return np.where(flat[..., None], 0.0, c)


#: patch sides as (start corner, end corner, panel side of :attr:`PanelMesh.panel_neighbours`)
_QUAD_SIDES = ((0, 1, 0), (1, 2, 1), (3, 2, 2), (0, 3, 3))


def _side_coefficients(full: PanelMesh, n_panels: int, corner_nrm: np.ndarray) -> np.ndarray:
    """(N, 4, 3): c1..c4 of every panel; zero on creases, open sides and a triangle's 3→2."""
    corners = full.corners[:n_panels]
    tri = full.is_triangle[:n_panels]
    nbr = full.panel_neighbours[:n_panels]
    nrm = full.normals
    out = np.zeros((n_panels, 4, 3))
    for k, (a, b, side) in enumerate(_QUAD_SIDES):
        # a triangle's sides: 0→1 (side 0), 1→2 (side 1), 0→2 (side 2, the patch's 0→3)
        side_idx = np.where(tri & (side == 3), 2, side)
        other = nbr[np.arange(n_panels), side_idx]
        smooth = (other >= 0) & (
            np.sum(nrm[np.maximum(other, 0)] * nrm[:n_panels], axis=1) >= COS_MAX_NORMAL_ANGLE
        )
        if side == 2:
            smooth &= ~tri  # the collapsed side of a triangle
        c = side_curvature(corners[:, a], corners[:, b], corner_nrm[:, a], corner_nrm[:, b])
        out[:, k] = np.where(smooth[:, None], c, 0.0)
    return out


def _triangle_patches(x, coef, a, b, wq):
    """Points and area vectors (T, Q, 3) of Nagata's triangular patches (module docstring)."""
    x0, x1, x2 = (x[:, k][:, None, :] for k in range(3))
    c1, c2, c3 = (coef[:, k][:, None, :] for k in (0, 1, 3))  # sides 0→1, 1→2, 0→2

    def col(v):
        return v[None, :, None]

    eta, zeta = a, a * b
    points = (
        x0 * col(1 - eta)
        + x1 * col(eta - zeta)
        + x2 * col(zeta)
        - c1 * col((1 - eta) * (eta - zeta))
        - c2 * col((eta - zeta) * zeta)
        - c3 * col((1 - eta) * zeta)
    )
    d_eta = x1 - x0 - c1 * col(1 - 2 * eta + zeta) - c2 * col(zeta) + c3 * col(zeta)
    d_zeta = x2 - x1 + c1 * col(1 - eta) - c2 * col(eta - 2 * zeta) - c3 * col(1 - eta)
    return points, np.cross(d_eta, d_zeta) * (a * wq)[None, :, None]


def curved_panels(mesh: PanelMesh, symmetry=(), n_gauss: int = GAUSS_POINTS) -> CurvedPanels:
    """Quadrature points and area vectors of the curved patches of ``mesh``'s panels.

    Parameters
    ----------
    mesh : PanelMesh, the modelled (half) body
    symmetry : the planes it is mirrored across (the patches are built on the unfolded body)
    n_gauss : Gauss–Legendre points per direction (Q = n_gauss²)
    """
    planes = normalise_symmetry(symmetry)
    full = mesh.unfolded(planes) if planes else mesh
    n = mesh.n_panels
    corner_nrm = _corner_normals(full, n)
    coef = _side_coefficients(full, n, corner_nrm)
    g, w = np.polynomial.legendre.leggauss(int(n_gauss))
    g, w = 0.5 * (g + 1.0), 0.5 * w
    xi, eta = (a.ravel() for a in np.meshgrid(g, g, indexing="ij"))
    wq = np.outer(w, w).ravel()
    x = full.corners[:n]  # (N, 4, 3): x00, x10, x11, x01
    c1, c2, c3, c4 = (coef[:, k][:, None, :] for k in range(4))
    bil = np.stack([(1 - xi) * (1 - eta), xi * (1 - eta), xi * eta, (1 - xi) * eta], axis=1)
    bil_xi = np.stack([-(1 - eta), 1 - eta, eta, -eta], axis=1)
    bil_eta = np.stack([-(1 - xi), -xi, xi, 1 - xi], axis=1)

    def col(a):
        return a[None, :, None]

    q = xi * (1 - xi)
    r = eta * (1 - eta)
    points = np.einsum("qk,nkd->nqd", bil, x) - (
        c1 * col(q * (1 - eta)) + c3 * col(q * eta) + c4 * col(r * (1 - xi)) + c2 * col(r * xi)
    )
    dq = 1 - 2 * xi
    dr = 1 - 2 * eta
    d_xi = np.einsum("qk,nkd->nqd", bil_xi, x) - (
        c1 * col(dq * (1 - eta)) + c3 * col(dq * eta) - c4 * col(r) + c2 * col(r)
    )
    d_eta = np.einsum("qk,nkd->nqd", bil_eta, x) - (
        -c1 * col(q) + c3 * col(q) + c4 * col(dr * (1 - xi)) + c2 * col(dr * xi)
    )
    area = np.cross(d_xi, d_eta) * wq[None, :, None]
    tri = np.nonzero(mesh.is_triangle)[0]
    if tri.size:
        points[tri], area[tri] = _triangle_patches(x[tri], coef[tri], xi, eta, wq)
    # the panels' corner order may run either way round the normal: orient with the flat panel
    sign = np.sign(np.einsum("nqd,nd->n", area, mesh.normals))
    return CurvedPanels(points, area * sign[:, None, None], corner_nrm)
