"""Reverse mode of the second-order surface fit with respect to the geometry.

The weights of :func:`solver.polynomial_fit.polynomial_weights` depend on the geometry through

    nodes, c, n → η (surface reconstruction, :mod:`solver.surface_reconstruction`)
    s = c + β η n                                                (the values' positions)
    (s, n) → W                                                   (the fit in each tangent frame)

and :func:`fit_geometry_vjp` takes a weight bar W̄ (B, R, K, 3) on a subset of fits back to
(c̄, n̄) on the panels and n̄odes on the mesh nodes, in two serial numba passes (they scatter
into neighbours). For one fit, with the frame e1 = P_n t/|P_n t|, e2 = n × e1 (t fixed), the
scaled offsets x = d·e1/ρ₁, y = d·e2/ρ₂ of d = σ∘s_k − s_i (ρ₁, ρ₂ fixed scales), w = (ρ₁/|d|)^p,
the basis φ(x, y) (masked to the panel's order) and M = Σ w φ φᵀ + D (D constant):

    W_k = w_k [(a₁·φ_k) e1/ρ₁ + (a₂·φ_k) e2/ρ₂],   a₁ = M⁻¹ ê₁,  a₂ = M⁻¹ ê₂,

so with α_k = W̄_k·e1/ρ₁, γ_k = W̄_k·e2/ρ₂:

    w̄_k = α_k a₁·φ_k + γ_k a₂·φ_k + φ_kᵀ M̄ φ_k,   φ̄_k = w_k (α_k a₁ + γ_k a₂) + w_k (M̄ + M̄ᵀ) φ_k,
    M̄ = −M⁻¹ā₁ a₁ᵀ − M⁻¹ā₂ a₂ᵀ,   ā₁ = Σ α_k w_k φ_k,  ā₂ = Σ γ_k w_k φ_k,

then through φ(x, y), x, y, w(d) and the frame to s̄ and n̄. The reconstruction is the same
pattern with one output, η = ê₁ᵀ P⁻¹ Σ ω ψ z (:func:`_heights_vjp_kernel`).

Both are checked against the complex step of the forward functions in
tests/test_polynomial_fit.py.
"""

from __future__ import annotations

import numba
import numpy as np

from .polynomial_fit import N_BASIS, POSITION_DEPTH_FRACTION, REGULARISATION, WEIGHT_POWER, PolynomialFit
from .polynomial_fit_kernels import cholesky_solve, fit_forward, fit_work, height_forward, height_work
from .postprocess_derivatives import checked_vjp_arguments
from .surface import Stencil
from .surface_reconstruction import N_COEFFS, surface_heights
from .surface_reconstruction import REGULARISATION as HEIGHT_REGULARISATION


@numba.njit(cache=True, nogil=True)
def _frame_vjp(n, t, e1, e2, tn, lu, e1_bar, e2_bar, n_bar):
    """Adds (∂(e1, e2)/∂n)ᵀ (ē1, ē2) to n_bar (e1_bar is overwritten)."""
    # e2 = n × e1: n̄ += e1 × ē2, ē1 += ē2 × n
    n_bar[0] += e1[1] * e2_bar[2] - e1[2] * e2_bar[1]
    n_bar[1] += e1[2] * e2_bar[0] - e1[0] * e2_bar[2]
    n_bar[2] += e1[0] * e2_bar[1] - e1[1] * e2_bar[0]
    c0 = e2_bar[1] * n[2] - e2_bar[2] * n[1]
    c1 = e2_bar[2] * n[0] - e2_bar[0] * n[2]
    c2 = e2_bar[0] * n[1] - e2_bar[1] * n[0]
    e1_bar[0] += c0
    e1_bar[1] += c1
    e1_bar[2] += c2
    # e1 = u/|u|, u = t − (t·n) n
    proj = e1_bar[0] * e1[0] + e1_bar[1] * e1[1] + e1_bar[2] * e1[2]
    u0 = (e1_bar[0] - proj * e1[0]) / lu
    u1 = (e1_bar[1] - proj * e1[1]) / lu
    u2 = (e1_bar[2] - proj * e1[2]) / lu
    un = u0 * n[0] + u1 * n[1] + u2 * n[2]
    n_bar[0] -= un * t[0] + tn * u0
    n_bar[1] -= un * t[1] + tn * u1
    n_bar[2] -= un * t[2] + tn * u2


@numba.njit(cache=True, nogil=True)
def _fit_reverse_coefficients(wbar_rk, valid, rh, rh2, wk, rk):
    """W̄ → w̄, φ̄ (first part), ē1, ē2 and M̄ of one fit and one batch entry (into ``rk``)."""
    d, dd, xs, ys, w, phi, c0, c1, m, factor, a1, a2, e1, e2, u1, u2 = wk
    wb_k, phib, mbar, a1b, a2b, e1b, e2b = rk
    nb = m.shape[0]
    e1b[:] = 0.0
    e2b[:] = 0.0
    a1b[:] = 0.0
    a2b[:] = 0.0
    for k in range(valid.shape[0]):
        if not valid[k]:
            continue
        wb0, wb1, wb2 = wbar_rk[k, 0], wbar_rk[k, 1], wbar_rk[k, 2]
        al = (wb0 * e1[0] + wb1 * e1[1] + wb2 * e1[2]) / rh
        ga = (wb0 * e2[0] + wb1 * e2[1] + wb2 * e2[2]) / rh2
        f0 = w[k] * c0[k] / rh
        f1 = w[k] * c1[k] / rh2
        e1b[0] += f0 * wb0
        e1b[1] += f0 * wb1
        e1b[2] += f0 * wb2
        e2b[0] += f1 * wb0
        e2b[1] += f1 * wb1
        e2b[2] += f1 * wb2
        wb_k[k] = al * c0[k] + ga * c1[k]
        for a in range(nb):
            phib[k, a] = w[k] * (al * a1[a] + ga * a2[a])
            a1b[a] += al * w[k] * phi[k, a]
            a2b[a] += ga * w[k] * phi[k, a]
    # a1 = M⁻¹ ê1, a2 = M⁻¹ ê2: M̄ = −(M⁻¹ ā1) a1ᵀ − (M⁻¹ ā2) a2ᵀ (u1, u2: scratch)
    cholesky_solve(factor, a1b, u1)
    cholesky_solve(factor, a2b, u2)
    for a in range(nb):
        for b in range(nb):
            mbar[a, b] = -(u1[a] * a1[b] + u2[a] * a2[b])


@numba.njit(cache=True, nogil=True)
def _fit_reverse_offsets(bb, i, nbr_idx, nbr_signs, mask_i, rh, rh2, wpow, wk, rk, s_bar):
    """w̄, φ̄ → d̄ of every neighbour, scattered into s_bar; adds d·x̄, d·ȳ to ē1, ē2."""
    d, dd, xs, ys, w, phi, c0, c1, m, factor, a1, a2, e1, e2, u1, u2 = wk
    wb_k, phib, mbar, a1b, a2b, e1b, e2b = rk
    nb = m.shape[0]
    for k in range(nbr_idx.shape[1]):
        j = nbr_idx[i, k]
        if j < 0:
            continue
        quad = 0.0
        for a in range(nb):
            ms = 0.0
            for b in range(nb):
                quad += phi[k, a] * mbar[a, b] * phi[k, b]
                ms += (mbar[a, b] + mbar[b, a]) * phi[k, b]
            phib[k, a] = (phib[k, a] + w[k] * ms) * mask_i[a]
        wbk = wb_k[k] + quad
        x, y = xs[k], ys[k]
        pb = phib[k]
        xb = pb[0] + 2 * x * pb[2] + y * pb[3] + 3 * x * x * pb[5] + 2 * x * y * pb[6] + y * y * pb[7]
        yb = pb[1] + x * pb[3] + 2 * y * pb[4] + x * x * pb[6] + 2 * x * y * pb[7] + 3 * y * y * pb[8]
        g = wpow * wbk * w[k] / dd[k]
        for a in range(3):
            db = xb * e1[a] / rh + yb * e2[a] / rh2 - g * d[k, a]
            e1b[a] += xb * d[k, a] / rh
            e2b[a] += yb * d[k, a] / rh2
            s_bar[bb, j, a] += nbr_signs[i, k, a] * db
            s_bar[bb, i, a] -= db


@numba.njit(cache=True, nogil=True)
def _weights_vjp_kernel(
    s, nrm, tref, rho, bmask, damping, nbr_idx, nbr_signs, rows, wbar, reg, wpow, s_bar, n_bar
):
    """Serial loop over the fits of ``rows``: wbar (B, R, K, 3) → s_bar, n_bar (B, N, 3) (+=)."""
    n_k = nbr_idx.shape[1]
    nb = N_BASIS
    wk = fit_work(n_k, nb)
    rk = (
        np.zeros(n_k),
        np.zeros((n_k, nb)),
        np.zeros((nb, nb)),
        np.zeros(nb),
        np.zeros(nb),
        np.zeros(3),
        np.zeros(3),
    )
    nbar_i = np.zeros(3)
    for r in range(rows.shape[0]):
        i = rows[r]
        tn, lu = fit_forward(i, s, nrm, tref, rho, bmask, damping, nbr_idx, nbr_signs, reg, wpow, wk)
        valid = nbr_idx[i] >= 0
        for bb in range(wbar.shape[0]):
            rh, rh2 = rho[i, 0], rho[i, 1]
            _fit_reverse_coefficients(wbar[bb, r], valid, rh, rh2, wk, rk)
            _fit_reverse_offsets(bb, i, nbr_idx, nbr_signs, bmask[i], rh, rh2, wpow, wk, rk, s_bar)
            nbar_i[:] = 0.0
            _frame_vjp(nrm[i], tref[i], wk[12], wk[13], tn, lu, rk[5], rk[6], nbar_i)
            for a in range(3):
                n_bar[bb, i, a] += nbar_i[a]


@numba.njit(cache=True, nogil=True)
def _height_reverse(bb, k, eb, nrm, rho, node_idx, node_signs, hk, rkh, c_bar, node_bar):
    """η̄ of one reconstruction → node and centroid bars; ē1, ē2, n̄ (of z) into ``rkh``."""
    r, rr, us, vs, zs, om, psi, p, factor, rhs, sol, av, e1, e2, unit = hk
    pbar, psib, e1b, e2b, nbar_p = rkh
    nk = nrm[k]
    rh = rho[k]
    nc = p.shape[0]
    for a in range(nc):  # η = ê1ᵀ P⁻¹ rhs: P̄ = −η̄ (P⁻¹ê1) solᵀ, rhs̄ = η̄ P⁻¹ê1
        for b in range(nc):
            pbar[a, b] = -eb * av[a] * sol[b]
    e1b[:] = 0.0
    e2b[:] = 0.0
    nbar_p[:] = 0.0
    for j in range(node_idx.shape[1]):
        node = node_idx[k, j]
        if node < 0:
            continue
        apsi = 0.0
        quad = 0.0
        for a in range(nc):
            apsi += av[a] * psi[j, a]
            ms = 0.0
            for b in range(nc):
                quad += psi[j, a] * pbar[a, b] * psi[j, b]
                ms += (pbar[a, b] + pbar[b, a]) * psi[j, b]
            psib[a] = om[j] * ms + om[j] * zs[j] * eb * av[a]
        zb = eb * om[j] * apsi
        omb = quad + eb * apsi * zs[j]
        u, v = us[j], vs[j]
        ub = psib[1] + 2 * u * psib[3] + v * psib[4]
        vb = psib[2] + u * psib[4] + 2 * v * psib[5]
        g = 2.0 * omb * om[j] / rr[j]
        for a in range(3):
            rb = (ub * e1[a] + vb * e2[a]) / rh + zb * nk[a] - g * r[j, a]
            e1b[a] += ub * r[j, a] / rh
            e2b[a] += vb * r[j, a] / rh
            nbar_p[a] += zb * r[j, a]
            node_bar[bb, node, a] += node_signs[k, j, a] * rb
            c_bar[bb, k, a] -= rb


@numba.njit(cache=True, nogil=True)
def _heights_vjp_kernel(
    nodes, c, nrm, tref, rho, node_idx, node_signs, panels, eta_bar, reg, c_bar, n_bar, node_bar
):
    """η̄ (B, N) on ``panels`` (fitted ones) → c_bar, n_bar (B, N, 3), node_bar (B, n_nodes, 3)."""
    n_j = node_idx.shape[1]
    nc = N_COEFFS
    hk = height_work(n_j)
    rkh = (np.zeros((nc, nc)), np.zeros(nc), np.zeros(3), np.zeros(3), np.zeros(3))
    for q in range(panels.shape[0]):
        k = panels[q]
        tn, lu = height_forward(k, nodes, c, nrm, tref, rho, node_idx, node_signs, reg, hk)
        for bb in range(eta_bar.shape[0]):
            eb = eta_bar[bb, k]
            if eb == 0.0:
                continue
            _height_reverse(bb, k, eb, nrm, rho, node_idx, node_signs, hk, rkh, c_bar, node_bar)
            _frame_vjp(nrm[k], tref[k], hk[12], hk[13], tn, lu, rkh[2], rkh[3], rkh[4])
            for a in range(3):
                n_bar[bb, k, a] += rkh[4][a]


def fit_geometry_vjp(
    nodes: np.ndarray,
    centroids: np.ndarray,
    normals: np.ndarray,
    stencil: Stencil,
    rows: np.ndarray,
    weights_bar: np.ndarray,
    height_panels: np.ndarray | None = None,
    heights: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reverse mode of :func:`solver.polynomial_fit.polynomial_weights` over a subset of fits.

    Parameters
    ----------
    nodes : (n_nodes, 3) float [m]; centroids, normals : (N, 3) float
    stencil : a quadratic or cubic Stencil
    rows : (R,) int, distinct panels whose weights carry a bar
    weights_bar : (B, R, K, 3) float, ∂o_b/∂W[rows]; ignored on padding
    height_panels : (P,) int, optional
        The panels whose surface height η can change (their corners or reconstruction nodes
        move); the reverse pass through the reconstruction is skipped elsewhere (default: all).
    heights : (N,) float, optional
        η of the forward pass on this same geometry (``SurfaceFields.heights``); computed
        again when omitted.

    Returns
    -------
    centroids_bar, normals_bar : (B, N, 3); nodes_bar : (B, n_nodes, 3), the part through the
    surface reconstruction (nodes of the rings; the path through c and n is in the first two).
    """
    q = stencil.polynomial
    if not isinstance(q, PolynomialFit):
        raise ValueError(
            "fit_geometry_vjp needs a quadratic or cubic stencil (build_stencil(..., gradient='cubic'))."
        )
    n = stencil.n_panels
    x = np.ascontiguousarray(nodes, dtype=float)
    c, nrm, rows, wbar = checked_vjp_arguments(stencil, centroids, normals, rows, weights_bar)
    n_b = wbar.shape[0]
    rings = q.surface
    if heights is None:
        eta = surface_heights(x, c, nrm, rings)
    else:
        eta = np.asarray(heights, dtype=float)
        if eta.shape != (n,):
            raise ValueError(f"heights must hold one value per panel ({n}); got shape {eta.shape}.")
    s = c + POSITION_DEPTH_FRACTION * eta[:, None] * nrm
    s_bar = np.zeros((n_b, n, 3))
    n_bar = np.zeros((n_b, n, 3))
    _weights_vjp_kernel(
        s,
        nrm,
        *q.kernel_arrays(),
        stencil.neighbour_idx,
        stencil.neighbour_signs,
        rows,
        wbar,
        float(REGULARISATION),
        float(WEIGHT_POWER),
        s_bar,
        n_bar,
    )
    # s = c + β η n
    c_bar = s_bar.copy()
    n_bar += POSITION_DEPTH_FRACTION * eta[None, :, None] * s_bar
    eta_bar = POSITION_DEPTH_FRACTION * np.sum(s_bar * nrm[None], axis=-1)
    use = np.any(eta_bar != 0.0, axis=0) & rings.is_fitted
    if height_panels is not None:
        keep = np.zeros(n, dtype=bool)
        keep[np.asarray(height_panels, dtype=np.int64)] = True
        use &= keep
    node_bar = np.zeros((n_b,) + x.shape)
    _heights_vjp_kernel(
        x,
        c,
        nrm,
        np.ascontiguousarray(rings.reference_tangents, dtype=float),
        np.ascontiguousarray(rings.length_scales, dtype=float),
        rings.node_idx,
        rings.node_signs,
        np.nonzero(use)[0].astype(np.int64),
        eta_bar,
        float(HEIGHT_REGULARISATION),
        c_bar,
        n_bar,
        node_bar,
    )
    return c_bar, n_bar, node_bar
