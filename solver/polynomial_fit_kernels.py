"""Numba kernels of the second-order surface fit, shared by the forward pass
(:func:`solver.polynomial_fit.polynomial_weights` for real inputs) and its reverse mode
(:mod:`solver.polynomial_fit_derivatives`): one fit's assembly and solve, and one surface
reconstruction's, for panel i; the drivers loop over the panels.

The formulas are those of :mod:`solver.polynomial_fit` and :mod:`solver.surface_reconstruction`
(docs/theory.md section 5); the numpy versions there serve complex inputs (the complex-step
checks) and are the reference these kernels are tested against.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def cholesky(m, factor):
    """factor = the lower Cholesky factor of the symmetric positive definite m."""
    n = m.shape[0]
    for i in range(n):
        for j in range(i + 1):
            acc = m[i, j]
            for k in range(j):
                acc -= factor[i, k] * factor[j, k]
            if i == j:
                factor[i, i] = np.sqrt(acc) if acc > 0.0 else 1e-300
            else:
                factor[i, j] = acc / factor[j, j]
        for j in range(i + 1, n):
            factor[i, j] = 0.0


@numba.njit(cache=True, nogil=True)
def cholesky_solve(factor, rhs, out):
    """out = m⁻¹ rhs for the factor of :func:`cholesky` (forward, then back substitution)."""
    n = factor.shape[0]
    for i in range(n):
        acc = rhs[i]
        for k in range(i):
            acc -= factor[i, k] * out[k]
        out[i] = acc / factor[i, i]
    for i in range(n - 1, -1, -1):
        acc = out[i]
        for k in range(i + 1, n):
            acc -= factor[k, i] * out[k]
        out[i] = acc / factor[i, i]


@numba.njit(cache=True, nogil=True)
def tangent_frame(n, t, e1, e2):
    """e1 = P_n t / |P_n t|, e2 = n × e1; returns (t·n, |P_n t|)."""
    tn = t[0] * n[0] + t[1] * n[1] + t[2] * n[2]
    for a in range(3):
        e1[a] = t[a] - tn * n[a]
    lu = np.sqrt(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2])
    for a in range(3):
        e1[a] /= lu
    e2[0] = n[1] * e1[2] - n[2] * e1[1]
    e2[1] = n[2] * e1[0] - n[0] * e1[2]
    e2[2] = n[0] * e1[1] - n[1] * e1[0]
    return tn, lu


@numba.njit(cache=True, nogil=True)
def basis_into(x, y, bmask, i, phi, k):
    """phi[k] = the masked basis x, y, x², xy, y², x³, x²y, xy², y³ of panel i's fit."""
    xx, xy, yy = x * x, x * y, y * y
    phi[k, 0] = x * bmask[i, 0]
    phi[k, 1] = y * bmask[i, 1]
    phi[k, 2] = xx * bmask[i, 2]
    phi[k, 3] = xy * bmask[i, 3]
    phi[k, 4] = yy * bmask[i, 4]
    phi[k, 5] = xx * x * bmask[i, 5]
    phi[k, 6] = xx * y * bmask[i, 6]
    phi[k, 7] = yy * x * bmask[i, 7]
    phi[k, 8] = yy * y * bmask[i, 8]


@numba.njit(cache=True, nogil=True)
def fit_forward(i, s, nrm, tref, rho, bmask, damping, nbr_idx, nbr_signs, reg, wpow, wk):
    """One fit's forward pass into the work arrays ``wk``; returns (t·n, |P_n t|)."""
    d, dd, xs, ys, w, phi, c0, c1, m, factor, a1, a2, e1, e2, u1, u2 = wk
    tn, lu = tangent_frame(nrm[i], tref[i], e1, e2)
    rh = rho[i, 0]  # the scales along e1 and e2 (the weights use the first: a constant factor)
    rh2 = rho[i, 1]
    nb = m.shape[0]
    for a in range(nb):
        for b in range(nb):
            m[a, b] = 0.0
        m[a, a] = 1.0 - bmask[i, a] + reg
    m[0, 0] += damping[i, 0]
    m[1, 1] += damping[i, 1]
    for k in range(nbr_idx.shape[1]):
        j = nbr_idx[i, k]
        w[k] = 0.0
        if j < 0:
            continue
        for a in range(3):
            d[k, a] = nbr_signs[i, k, a] * s[j, a] - s[i, a]
        dd[k] = d[k, 0] * d[k, 0] + d[k, 1] * d[k, 1] + d[k, 2] * d[k, 2]
        xs[k] = (d[k, 0] * e1[0] + d[k, 1] * e1[1] + d[k, 2] * e1[2]) / rh
        ys[k] = (d[k, 0] * e2[0] + d[k, 1] * e2[1] + d[k, 2] * e2[2]) / rh2
        w[k] = rh / np.sqrt(dd[k]) if wpow == 1.0 else (rh * rh / dd[k]) ** (0.5 * wpow)
        basis_into(xs[k], ys[k], bmask, i, phi, k)
        for a in range(nb):
            wa = w[k] * phi[k, a]
            if wa != 0.0:
                for b in range(a, nb):
                    m[a, b] += wa * phi[k, b]
    for a in range(nb):  # symmetric: the lower triangle from the upper
        for b in range(a):
            m[a, b] = m[b, a]
    cholesky(m, factor)  # a1, a2 = M⁻¹ ê1, M⁻¹ ê2
    u1[:] = 0.0
    u2[:] = 0.0
    u1[0] = 1.0
    u2[1] = 1.0
    cholesky_solve(factor, u1, a1)
    cholesky_solve(factor, u2, a2)
    for k in range(nbr_idx.shape[1]):
        c0[k] = 0.0
        c1[k] = 0.0
        if nbr_idx[i, k] < 0:
            continue
        for a in range(nb):
            c0[k] += a1[a] * phi[k, a]
            c1[k] += a2[a] * phi[k, a]
    return tn, lu


@numba.njit(cache=True, nogil=True)
def height_forward(k, nodes, c, nrm, tref, rho, node_idx, node_signs, reg, hk):
    """One reconstruction's forward pass into ``hk``; returns (t·n, |P_n t|)."""
    r, rr, us, vs, zs, om, psi, p, factor, rhs, sol, av, e1, e2, unit = hk
    nk = nrm[k]
    tn, lu = tangent_frame(nk, tref[k], e1, e2)
    rh = rho[k]
    nc = p.shape[0]
    for a in range(nc):
        rhs[a] = 0.0
        for b in range(nc):
            p[a, b] = 0.0
        p[a, a] = reg
    for j in range(node_idx.shape[1]):
        node = node_idx[k, j]
        if node < 0:
            continue
        for a in range(3):
            r[j, a] = node_signs[k, j, a] * nodes[node, a] - c[k, a]
        rr[j] = r[j, 0] * r[j, 0] + r[j, 1] * r[j, 1] + r[j, 2] * r[j, 2]
        us[j] = (r[j, 0] * e1[0] + r[j, 1] * e1[1] + r[j, 2] * e1[2]) / rh
        vs[j] = (r[j, 0] * e2[0] + r[j, 1] * e2[1] + r[j, 2] * e2[2]) / rh
        zs[j] = r[j, 0] * nk[0] + r[j, 1] * nk[1] + r[j, 2] * nk[2]
        om[j] = rh * rh / rr[j]
        u, v = us[j], vs[j]
        psi[j, 0], psi[j, 1], psi[j, 2] = 1.0, u, v
        psi[j, 3], psi[j, 4], psi[j, 5] = u * u, u * v, v * v
        for a in range(nc):
            rhs[a] += om[j] * psi[j, a] * zs[j]
            for b in range(nc):
                p[a, b] += om[j] * psi[j, a] * psi[j, b]
    cholesky(p, factor)  # sol = P⁻¹ rhs, av = P⁻¹ ê1
    cholesky_solve(factor, rhs, sol)
    unit[:] = 0.0
    unit[0] = 1.0
    cholesky_solve(factor, unit, av)
    return tn, lu


@numba.njit(cache=True, nogil=True)
def fit_work(n_k, nb):
    """Work arrays of one fit (see :func:`fit_forward` for their order)."""
    return (
        np.zeros((n_k, 3)),
        np.ones(n_k),
        np.zeros(n_k),
        np.zeros(n_k),
        np.zeros(n_k),
        np.zeros((n_k, nb)),
        np.zeros(n_k),
        np.zeros(n_k),
        np.zeros((nb, nb)),
        np.zeros((nb, nb)),
        np.zeros(nb),
        np.zeros(nb),
        np.zeros(3),
        np.zeros(3),
        np.zeros(nb),
        np.zeros(nb),
    )


@numba.njit(cache=True, nogil=True)
def height_work(n_j):
    """Work arrays of one surface reconstruction (see :func:`height_forward`)."""
    nc = 6
    return (
        np.zeros((n_j, 3)),
        np.ones(n_j),
        np.zeros(n_j),
        np.zeros(n_j),
        np.zeros(n_j),
        np.zeros(n_j),
        np.zeros((n_j, nc)),
        np.zeros((nc, nc)),
        np.zeros((nc, nc)),
        np.zeros(nc),
        np.zeros(nc),
        np.zeros(nc),
        np.zeros(3),
        np.zeros(3),
        np.zeros(nc),
    )


@numba.njit(cache=True, nogil=True)
def fit_weights_kernel(s, nrm, tref, rho, bmask, damping, nbr_idx, nbr_signs, reg, wpow, rows, out):
    """out[i] (K, 3) = W of the fit of every panel i in ``rows`` (zero on padding), for real
    positions s and normals; other rows of ``out`` are left as they are.

    Serial: on two cores a parallel loop was 5× slower on 720 panels (thread start-up against
    the BLAS threads that the flow solve leaves spinning)."""
    n_k = nbr_idx.shape[1]
    wk = fit_work(n_k, bmask.shape[1])
    w, c0, c1, e1, e2 = wk[4], wk[6], wk[7], wk[12], wk[13]
    for i in rows:
        fit_forward(i, s, nrm, tref, rho, bmask, damping, nbr_idx, nbr_signs, reg, wpow, wk)
        for k in range(n_k):
            if nbr_idx[i, k] < 0:
                for a in range(3):
                    out[i, k, a] = 0.0
                continue
            f0 = w[k] * c0[k] / rho[i, 0]
            f1 = w[k] * c1[k] / rho[i, 1]
            for a in range(3):
                out[i, k, a] = f0 * e1[a] + f1 * e2[a]


@numba.njit(cache=True, nogil=True)
def heights_kernel(nodes, c, nrm, tref, rho, fitted, node_idx, node_signs, reg, rows, out):
    """out[k] = η of the reconstruction of every panel k in ``rows`` (0 where not fitted), for
    real inputs; other entries of ``out`` are left as they are."""
    hk = height_work(node_idx.shape[1])
    sol = hk[10]
    for k in rows:
        out[k] = 0.0
        if fitted[k]:
            height_forward(k, nodes, c, nrm, tref, rho, node_idx, node_signs, reg, hk)
            out[k] = sol[0]
