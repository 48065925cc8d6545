"""Reverse-mode derivatives of the post-processing with respect to the panel geometry.

With the doublet strengths μ held fixed, an output o (F_w or a G_M) depends on the geometry
through (docs/theory.md sections 5, 7, 8):

    corners → centroids c, normals n, areas S               (:func:`solver.surface.panel_geometry`)
    (c, n)  → least-squares weights W                     (:func:`solver.surface.gradient_weights`)
    W       → V = Σ_k W (Φ_nbr − Φ_i),  Cp,  ∇Cp = Σ_k W (Cp_nbr − Cp_i)
    (∇Cp, V, Cp; c, n, S) → o                              (Eqs. 3.32–3.40)

This module differentiates that chain backwards, for several outputs at once (a leading batch
axis B), so that ∂o/∂(corners) costs a few vectorised passes over the stencil instead of one
complex-step evaluation of the whole post-processing per design variable:

- :func:`surface_gradient_vjp`: ḡ → f̄ = Gᵀ ḡ, reverse through the least-squares gradient in
  its values (the path μ → Φ, Cp → V, ∇Cp that the adjoint right-hand side needs);
- :func:`weights_vjp`: W̄ → (c̄, n̄), the vector–Jacobian product of the weights (a serial
  numba loop over the fits: it scatters into the neighbours);
  :func:`fit_weights_vjp` dispatches on the stencil's fit (the second-order fit's weights also
  depend on the nodes of its surface reconstruction: :mod:`solver.polynomial_fit_derivatives`);
- :func:`panel_geometry_vjp`: (c̄, n̄, S̄) → corner bars;
- :func:`cost_geometry_partials` and :func:`stratford_geometry_partials`: the explicit partials
  of F (Eqs. 3.32/3.34) and G_M (Eqs. 3.35–3.40) with respect to c, n, S at fixed fields,
  optionally on a subset of panels (only the moving panels' own geometry changes).

The fields enter only through W̄ = Σ_f (V̄_f ⊗ ΔΦ_f + ḡ_f ⊗ ΔCp_f), with V̄ and ḡ the adjoints of
the velocity and of ∇Cp (the caller forms them from the field partials; see
:mod:`solver.adjoint`).

Branches (the stagnation fallback of the flow direction, the recovery-region gate, Gmax) are
piecewise constant and carry no derivative, as in the forward functions. Where the flow
direction falls back to the projected freestream (|V| below the stagnation fraction of U),
s depends on n; its Jacobian is taken by a complex step of
:func:`solver.streamwise_frame.streamwise_frame` on those (few) panels only.
"""

from __future__ import annotations

import numba
import numpy as np

from .panel_fields import region_indices, region_mask
from .stratford import (
    StratfordParameters,
    StratfordResult,
    stratford_number_and_partials,
    unit_streamwise_axis,
)
from .streamwise_frame import STAGNATION_FRACTION, streamwise_frame
from .surface import REGULARISATION, Stencil

_COMPLEX_STEP = 1e-30


# --- the least-squares weights (Eq. 3.23) -----------------------------------------------------
@numba.njit(cache=True, nogil=True)
def _weights_vjp_kernel(c, nrm, nbr_idx, nbr_signs, rows, wbar, reg, c_bar, n_bar):
    """Serial loop over the fits of ``rows`` (scatters to neighbours: no parallel writes).

    wbar (B, R, K, 3); c_bar, n_bar (B, N, 3) accumulated.
    """
    n_k = nbr_idx.shape[1]
    d = np.zeros((n_k, 3))
    dp = np.zeros((n_k, 3))
    w = np.zeros(n_k)
    dn = np.zeros(n_k)
    W = np.zeros((n_k, 3))
    z = np.zeros((n_k, 3))
    m = np.zeros((3, 3))
    inv = np.zeros((3, 3))
    mbar = np.zeros((3, 3))
    for r in range(rows.shape[0]):
        i = rows[r]
        _fit_forward(i, c, nrm, nbr_idx, nbr_signs, reg, d, dp, w, dn, m, inv, W)
        for bb in range(wbar.shape[0]):  # reverse, per batch entry
            _fit_matrix_bar(i, r, bb, nbr_idx, inv, W, wbar, z, mbar)
            _fit_scatter(i, nrm, nbr_idx, nbr_signs, d, dp, w, dn, z, mbar, c_bar, n_bar, bb)


@numba.njit(cache=True, nogil=True, inline="always")
def _fit_forward(i, c, nrm, nbr_idx, nbr_signs, reg, d, dp, w, dn, m, inv, W):
    """Panel i's fit into the work arrays: offsets d, weights w, d·n, projected offsets d',
    M = Σ w d' d'ᵀ + n nᵀ + εI, its inverse and W = M⁻¹ w d' (Eq. 3.23; padding: zeros)."""
    for a in range(3):
        for b in range(3):
            m[a, b] = nrm[i, a] * nrm[i, b] + (reg if a == b else 0.0)
    for k in range(nbr_idx.shape[1]):
        j = nbr_idx[i, k]
        if j < 0:
            w[k] = 0.0
            dn[k] = 0.0
            for a in range(3):
                d[k, a] = 0.0
                dp[k, a] = 0.0
            continue
        for a in range(3):
            d[k, a] = nbr_signs[i, k, a] * c[j, a] - c[i, a]
        w[k] = 1.0 / (d[k, 0] * d[k, 0] + d[k, 1] * d[k, 1] + d[k, 2] * d[k, 2])
        dn[k] = d[k, 0] * nrm[i, 0] + d[k, 1] * nrm[i, 1] + d[k, 2] * nrm[i, 2]
        for a in range(3):
            dp[k, a] = d[k, a] - dn[k] * nrm[i, a]
        for a in range(3):
            for b in range(3):
                m[a, b] += w[k] * dp[k, a] * dp[k, b]
    _invert3(m, inv)
    for k in range(nbr_idx.shape[1]):
        for a in range(3):
            W[k, a] = w[k] * (inv[a, 0] * dp[k, 0] + inv[a, 1] * dp[k, 1] + inv[a, 2] * dp[k, 2])


@numba.njit(cache=True, nogil=True, inline="always")
def _invert3(m, inv):
    """inv = m⁻¹ by cross products of the columns (rows of the adjugate), as gradient_weights."""
    inv[0, 0] = m[1, 1] * m[2, 2] - m[2, 1] * m[1, 2]
    inv[0, 1] = m[2, 1] * m[0, 2] - m[0, 1] * m[2, 2]
    inv[0, 2] = m[0, 1] * m[1, 2] - m[1, 1] * m[0, 2]
    inv[1, 0] = m[1, 2] * m[2, 0] - m[2, 2] * m[1, 0]
    inv[1, 1] = m[2, 2] * m[0, 0] - m[0, 2] * m[2, 0]
    inv[1, 2] = m[0, 2] * m[1, 0] - m[1, 2] * m[0, 0]
    inv[2, 0] = m[1, 0] * m[2, 1] - m[2, 0] * m[1, 1]
    inv[2, 1] = m[2, 0] * m[0, 1] - m[0, 0] * m[2, 1]
    inv[2, 2] = m[0, 0] * m[1, 1] - m[1, 0] * m[0, 1]
    det = m[0, 0] * inv[0, 0] + m[1, 0] * inv[0, 1] + m[2, 0] * inv[0, 2]
    for a in range(3):
        for b in range(3):
            inv[a, b] /= det


@numba.njit(cache=True, nogil=True, inline="always")
def _fit_matrix_bar(i, r, bb, nbr_idx, inv, W, wbar, z, mbar):
    """z_k = M⁻ᵀ W̄_k (zero on padding) and M̄ = −Σ_k z_k W_kᵀ for the bar W̄ = wbar[bb, r]."""
    for a in range(3):
        for b in range(3):
            mbar[a, b] = 0.0
    for k in range(nbr_idx.shape[1]):
        for a in range(3):
            z[k, a] = (
                (
                    inv[0, a] * wbar[bb, r, k, 0]
                    + inv[1, a] * wbar[bb, r, k, 1]
                    + inv[2, a] * wbar[bb, r, k, 2]
                )
                if nbr_idx[i, k] >= 0
                else 0.0
            )
        for a in range(3):
            for b in range(3):
                mbar[a, b] -= z[k, a] * W[k, b]


@numba.njit(cache=True, nogil=True, inline="always")
def _fit_scatter(i, nrm, nbr_idx, nbr_signs, d, dp, w, dn, z, mbar, c_bar, n_bar, bb):
    """Add panel i's fit to c̄ and n̄ (B, N, 3) of batch entry bb (see weights_vjp)."""
    n0, n1, n2 = nrm[i, 0], nrm[i, 1], nrm[i, 2]
    nb0, nb1, nb2 = 0.0, 0.0, 0.0
    for k in range(nbr_idx.shape[1]):
        j = nbr_idx[i, k]
        if j < 0:
            continue
        md0 = mbar[0, 0] * dp[k, 0] + mbar[0, 1] * dp[k, 1] + mbar[0, 2] * dp[k, 2]
        md1 = mbar[1, 0] * dp[k, 0] + mbar[1, 1] * dp[k, 1] + mbar[1, 2] * dp[k, 2]
        md2 = mbar[2, 0] * dp[k, 0] + mbar[2, 1] * dp[k, 1] + mbar[2, 2] * dp[k, 2]
        mt0 = mbar[0, 0] * dp[k, 0] + mbar[1, 0] * dp[k, 1] + mbar[2, 0] * dp[k, 2]
        mt1 = mbar[0, 1] * dp[k, 0] + mbar[1, 1] * dp[k, 1] + mbar[2, 1] * dp[k, 2]
        mt2 = mbar[0, 2] * dp[k, 0] + mbar[1, 2] * dp[k, 1] + mbar[2, 2] * dp[k, 2]
        w_bar = dp[k, 0] * (md0 + z[k, 0]) + dp[k, 1] * (md1 + z[k, 1]) + dp[k, 2] * (md2 + z[k, 2])
        q0 = w[k] * (md0 + mt0 + z[k, 0])
        q1 = w[k] * (md1 + mt1 + z[k, 1])
        q2 = w[k] * (md2 + mt2 + z[k, 2])
        pn = q0 * n0 + q1 * n1 + q2 * n2
        nb0 -= pn * d[k, 0] + dn[k] * q0
        nb1 -= pn * d[k, 1] + dn[k] * q1
        nb2 -= pn * d[k, 2] + dn[k] * q2
        f = 2.0 * w_bar * w[k] * w[k]
        e0 = q0 - pn * n0 - f * d[k, 0]
        e1 = q1 - pn * n1 - f * d[k, 1]
        e2 = q2 - pn * n2 - f * d[k, 2]
        c_bar[bb, j, 0] += nbr_signs[i, k, 0] * e0
        c_bar[bb, j, 1] += nbr_signs[i, k, 1] * e1
        c_bar[bb, j, 2] += nbr_signs[i, k, 2] * e2
        c_bar[bb, i, 0] -= e0
        c_bar[bb, i, 1] -= e1
        c_bar[bb, i, 2] -= e2
    # the n nᵀ term of M: n̄ += (M̄ + M̄ᵀ) n
    for a in range(3):
        n_bar[bb, i, a] += (
            (mbar[a, 0] + mbar[0, a]) * n0 + (mbar[a, 1] + mbar[1, a]) * n1 + (mbar[a, 2] + mbar[2, a]) * n2
        )
    n_bar[bb, i, 0] += nb0
    n_bar[bb, i, 1] += nb1
    n_bar[bb, i, 2] += nb2


def checked_vjp_arguments(stencil: Stencil, centroids, normals, rows, weights_bar):
    """(c, n, rows, W̄) of a weights VJP as contiguous arrays, checked against the stencil."""
    n = stencil.n_panels
    c = np.ascontiguousarray(centroids, dtype=float)
    nrm = np.ascontiguousarray(normals, dtype=float)
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    wbar = np.ascontiguousarray(weights_bar, dtype=float)
    if c.shape != (n, 3) or nrm.shape != (n, 3):
        raise ValueError(f"centroids and normals must be ({n}, 3) for this stencil.")
    if rows.ndim != 1 or (rows.size and (rows.min() < 0 or rows.max() >= n)):
        raise ValueError(f"rows must be a 1-D array of panel indices 0..{n - 1}.")
    if len(np.unique(rows)) != len(rows):
        raise ValueError("rows lists a panel twice; pass each fit once.")
    if wbar.ndim != 4 or wbar.shape[1:] != (len(rows), stencil.max_neighbours, 3):
        raise ValueError(
            f"weights_bar must be (B, {len(rows)}, {stencil.max_neighbours}, 3); got {wbar.shape}."
        )
    return c, nrm, rows, wbar


def weights_vjp(
    centroids: np.ndarray,
    normals: np.ndarray,
    stencil: Stencil,
    rows: np.ndarray,
    weights_bar: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Reverse mode of :func:`solver.surface.gradient_weights` over a subset of panels' fits.

    With d_k = s_k ∘ c[nbr_k] − c_i, w_k = 1/|d_k|², d'_k = d_k − (d_k·n_i) n_i,
    M = Σ_k w_k d'_k d'_kᵀ + n_i n_iᵀ + εI and W_k = M⁻¹ w_k d'_k:

        z_k = M⁻ᵀ W̄_k,   M̄ = −Σ_k z_k W_kᵀ,   M̄ₛ = M̄ + M̄ᵀ,
        w̄_k = d'_kᵀ M̄ d'_k + z_k·d'_k,   d̄'_k = w_k (M̄ₛ d'_k + z_k),
        n̄_i = M̄ₛ n_i − Σ_k [(d̄'_k·n_i) d_k + (d_k·n_i) d̄'_k],
        d̄_k = d̄'_k − (d̄'_k·n_i) n_i − 2 w̄_k w_k² d_k,
        c̄[nbr_k] += s_k ∘ d̄_k,   c̄_i −= Σ_k d̄_k.

    Parameters
    ----------
    centroids, normals : (N, 3) float [m], unit
    stencil : Stencil
    rows : (R,) int, distinct panels i whose weights carry a weight bar
    weights_bar : (B, R, K, 3) float, ∂o_b/∂W[rows] [units of o × m]; ignored on padding

    Returns
    -------
    centroids_bar : (B, N, 3), normals_bar : (B, N, 3): ∂o_b/∂c, ∂o_b/∂n through W.
    """
    if not isinstance(stencil, Stencil):
        raise ValueError(f"stencil must be a Stencil; got {type(stencil).__name__}.")
    n = stencil.n_panels
    c, nrm, rows, wbar = checked_vjp_arguments(stencil, centroids, normals, rows, weights_bar)
    c_bar = np.zeros((wbar.shape[0], n, 3))
    n_bar = np.zeros((wbar.shape[0], n, 3))
    _weights_vjp_kernel(
        c,
        nrm,
        stencil.neighbour_idx,
        stencil.neighbour_signs,
        rows,
        wbar,
        float(REGULARISATION),
        c_bar,
        n_bar,
    )
    return c_bar, n_bar


def fit_weights_vjp(
    nodes: np.ndarray,
    centroids: np.ndarray,
    normals: np.ndarray,
    stencil: Stencil,
    rows: np.ndarray,
    weights_bar: np.ndarray,
    height_panels: np.ndarray | None = None,
    heights: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Reverse mode of :func:`solver.surface.fit_weights` over the fits ``rows``; ``heights``:
    the forward pass's surface heights on this geometry (``SurfaceFields.heights``), if kept.

    Returns (c̄, n̄) (B, N, 3) and the node bar (B, n_nodes, 3) of the polynomial fit's surface
    reconstruction (None for the linear fit, whose weights see the nodes only through c and
    n). ``height_panels``: see :func:`solver.polynomial_fit_derivatives.fit_geometry_vjp`.
    """
    if not isinstance(stencil, Stencil):
        raise ValueError(f"stencil must be a Stencil; got {type(stencil).__name__}.")
    if stencil.fit == "linear":
        c_bar, n_bar = weights_vjp(centroids, normals, stencil, rows, weights_bar)
        return c_bar, n_bar, None
    from .polynomial_fit_derivatives import fit_geometry_vjp

    return fit_geometry_vjp(nodes, centroids, normals, stencil, rows, weights_bar, height_panels, heights)


@numba.njit(cache=True, nogil=True)
def _weight_bars_kernel(rows, safe, phi, cp, v_bar, g_bar, out):
    n_out, n_f = v_bar.shape[0], v_bar.shape[1]
    for r in range(len(rows)):
        i = rows[r]
        for j in range(safe.shape[1]):
            s = safe[r, j]
            for f in range(n_f):
                d_phi = phi[f, s] - phi[f, i]
                d_cp = cp[f, s] - cp[f, i]
                for o in range(n_out):
                    for a in range(3):
                        out[o, r, j, a] += v_bar[o, f, i, a] * d_phi + g_bar[o, f, i, a] * d_cp


def weight_bars(rows, neighbour_idx, phi, cp, v_bar, g_bar) -> np.ndarray:
    """W̄ (n_out, R, K, 3) of the fit weights of panels ``rows``: Σ_f V̄_f ⊗ ΔΦ_f + ḡ_f ⊗ ΔCp_f,
    the differences to each stencil neighbour (``neighbour_idx`` (R, K), −1 for none, which
    gets zero). One compiled pass: the (n_out, R, K, 3) products of the broadcast form were the
    largest numpy cost of the cubic fit's reverse mode."""
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    idx = np.asarray(neighbour_idx)
    safe = np.ascontiguousarray(np.where(idx >= 0, idx, rows[:, None]), dtype=np.int64)
    out = np.zeros((v_bar.shape[0], len(rows), idx.shape[1], 3))
    _weight_bars_kernel(
        rows,
        safe,
        np.ascontiguousarray(phi, dtype=float),
        np.ascontiguousarray(cp, dtype=float),
        np.ascontiguousarray(v_bar, dtype=float),
        np.ascontiguousarray(g_bar, dtype=float),
        out,
    )
    return out


@numba.njit(cache=True, nogil=True)
def _gradient_transpose_kernel(weights, nbr_idx, values_bar, out):
    n_b = values_bar.shape[0]
    for i in range(nbr_idx.shape[0]):
        for k in range(nbr_idx.shape[1]):
            j = nbr_idx[i, k]
            if j < 0:
                continue
            for b in range(n_b):
                t = (
                    weights[i, k, 0] * values_bar[b, i, 0]
                    + weights[i, k, 1] * values_bar[b, i, 1]
                    + weights[i, k, 2] * values_bar[b, i, 2]
                )
                out[b, j] += t
                out[b, i] -= t


def surface_gradient_vjp(weights: np.ndarray, stencil: Stencil, gradient_bar: np.ndarray) -> np.ndarray:
    """Reverse mode of :func:`solver.surface.surface_gradient` in the values (Gᵀ ḡ).

    For g_i = Σ_k W[i,k] (f[nbr_ik] − f_i):
    f̄_j = Σ_{(i,k): nbr_ik = j} W[i,k]·ḡ_i − Σ_k W[j,k]·ḡ_j,
    the same as ``gradient_operator(weights, stencil, N).T @ ḡ.ravel()`` for each batch entry.

    Parameters
    ----------
    weights : (N, K, 3) from :func:`solver.surface.gradient_weights`
    stencil : Stencil
    gradient_bar : (B, N, 3) float

    Returns
    -------
    (B, N) float
    """
    if not isinstance(stencil, Stencil):
        raise ValueError(f"stencil must be a Stencil; got {type(stencil).__name__}.")
    w = np.ascontiguousarray(weights, dtype=float)
    gb = np.ascontiguousarray(gradient_bar, dtype=float)
    n = stencil.n_panels
    if w.shape != stencil.neighbour_idx.shape + (3,):
        raise ValueError(f"weights must be {stencil.neighbour_idx.shape + (3,)}; got {w.shape}.")
    if gb.ndim != 3 or gb.shape[1:] != (n, 3):
        raise ValueError(f"gradient_bar must be (B, {n}, 3); got {gb.shape}.")
    out = np.zeros((gb.shape[0], n))
    _gradient_transpose_kernel(w, stencil.neighbour_idx, gb, out)
    return out


# --- corners → centroids, normals, areas ------------------------------------------------------
def panel_geometry_vjp(
    corners: np.ndarray,
    is_triangle: np.ndarray,
    centroids_bar: np.ndarray,
    normals_bar: np.ndarray,
    areas_bar: np.ndarray,
) -> np.ndarray:
    """Reverse mode of :func:`solver.surface.panel_geometry` (batched over a leading axis).

    a = ½ (p3 − p1) × (p4 − p2) = ½ e × f, S = |a|, n = a/S, c = mean of the distinct corners:

        ā = S̄ n + (n̄ − (n̄·n) n)/S,   ē = ½ f × ā,   f̄ = ½ ā × e,
        p̄3 += ē, p̄1 −= ē, p̄4 += f̄, p̄2 −= f̄,   p̄_k += c̄/4 (quad) or c̄/3 (triangle, k ≤ 3).

    A triangle's f̄ is returned in slot 4 (its p4 is p3: ``mesh.corner_idx`` maps slot 4 to the
    node of slot 3, so a scatter through ``corner_idx`` adds it there).

    Parameters
    ----------
    corners : (P, 4, 3) float [m]
    is_triangle : (P,) bool
    centroids_bar, normals_bar : (B, P, 3); areas_bar : (B, P)

    Returns
    -------
    (B, P, 4, 3) float: ∂o_b/∂(corner k of panel p).
    """
    c = np.asarray(corners, dtype=float)
    tri = np.asarray(is_triangle, dtype=bool)
    p4 = np.where(tri[:, None], c[:, 2], c[:, 3])
    e = c[:, 2] - c[:, 0]
    f = p4 - c[:, 1]
    a = 0.5 * np.cross(e, f)
    area = np.sqrt(np.sum(a * a, axis=1))
    safe = np.where(area > 0, area, 1.0)
    nrm = a / safe[:, None]
    nb = np.asarray(normals_bar, dtype=float)
    a_bar = (
        np.asarray(areas_bar, dtype=float)[..., None] * nrm
        + (nb - np.sum(nb * nrm, axis=-1)[..., None] * nrm) / safe[:, None]
    )
    e_bar = 0.5 * np.cross(f, a_bar)
    f_bar = 0.5 * np.cross(a_bar, e)
    out = np.zeros(a_bar.shape[:2] + (4, 3))
    out[:, :, 0] -= e_bar
    out[:, :, 2] += e_bar
    out[:, :, 1] -= f_bar
    out[:, :, 3] += f_bar
    share = np.where(tri, 1.0 / 3.0, 0.25)[:, None] * np.asarray(centroids_bar, dtype=float)
    out[:, :, :3] += share[:, :, None, :]
    out[:, ~tri, 3] += share[:, ~tri]
    return out


# --- flow direction: ∂s/∂n where s falls back to the projected freestream ---------------------
def _stagnation_direction_vjp(velocity, normals, freestream, stagnation_fraction, is_moving, s_bar):
    """n̄ (P, 3) = (∂s/∂n)ᵀ s̄ on the stagnation panels (s = V/|V| elsewhere: no n)."""
    n_bar = np.zeros(np.shape(normals))
    st = np.nonzero(~is_moving)[0]
    if st.size == 0:
        return n_bar
    h = _COMPLEX_STEP
    for a in range(3):
        nc = normals[st].astype(complex)
        nc[:, a] += 1j * h
        s = streamwise_frame(velocity[st], nc, freestream, stagnation_fraction).s
        n_bar[st, a] = np.sum(np.imag(s) / h * s_bar[st], axis=1)
    return n_bar


def _subset(panel_idx, n_panels):
    if panel_idx is None:
        return np.arange(n_panels)
    idx = np.asarray(panel_idx)
    if idx.ndim != 1 or (
        idx.size and (not np.issubdtype(idx.dtype, np.integer) or idx.min() < 0 or idx.max() >= n_panels)
    ):
        raise ValueError(f"panel_idx must be a 1-D array of panel indices 0..{n_panels - 1}.")
    return idx.astype(np.int64)


# --- explicit partials of the functionals at fixed fields -------------------------------------
def cost_geometry_partials(
    grad_cp,
    *,
    areas,
    velocity=None,
    normals=None,
    freestream=None,
    bias: float = 0.0,
    epsilon: float = 1e-3,
    region_idx=None,
    stagnation_fraction: float = STAGNATION_FRACTION,
    panel_idx=None,
) -> tuple[np.ndarray, np.ndarray]:
    """∂F/∂n and ∂F/∂S of F (Eq. 3.32) or F_b (Eq. 3.34) at fixed ∇Cp and V.

    Same arguments as :func:`solver.functionals.pressure_functional_and_partials`, plus
    ``panel_idx`` (P,): the panels where the partials are wanted (default all; F is a sum of
    per-panel terms, so the others need not be evaluated). With a = g·s − b,
    c = g·t = n·(s × g), f = sqrt(a² + c² + ε²) and F = Σ_R f_i S_i:

        ∂F/∂S_i = f_i,   ∂F/∂n_i = S_i [(c/f)(s × g) + (∂s/∂n)ᵀ (a g + c (g × n))/f]

    on the region (the second term only at stagnation panels, where s depends on n); for b = 0,
    f = sqrt(|g|² + ε²) does not depend on n.

    Returns
    -------
    normals_bar : (P, 3) [m], areas_bar : (P,) [1/m]
    """
    g_all = np.asarray(grad_cp, dtype=float)
    S_all = np.asarray(areas, dtype=float)
    n_panels = len(g_all)
    if g_all.shape != (n_panels, 3) or S_all.shape != (n_panels,):
        raise ValueError(f"grad_cp must be (N, 3) and areas (N,); got {g_all.shape}, {S_all.shape}.")
    if not (np.isfinite(epsilon) and epsilon > 0):
        raise ValueError(f"epsilon must be positive; got {epsilon}.")
    sub = _subset(panel_idx, n_panels)
    in_region = region_mask(region_indices(region_idx, n_panels), n_panels)[sub]
    g, S = g_all[sub], S_all[sub]
    bias = float(bias)
    if bias == 0.0:
        f = np.sqrt(np.sum(g * g, axis=1) + epsilon * epsilon)
        return np.zeros((len(sub), 3)), np.where(in_region, f, 0.0)
    if velocity is None or normals is None or freestream is None:
        raise ValueError("a non-zero bias needs velocity, normals and freestream.")
    V = np.asarray(velocity, dtype=float)[sub]
    nrm = np.asarray(normals, dtype=float)[sub]
    s, t, is_moving, _ = streamwise_frame(V, nrm, freestream, stagnation_fraction)
    a = np.sum(g * s, axis=1) - bias
    c = np.sum(g * t, axis=1)
    f = np.sqrt(a * a + c * c + epsilon * epsilon)
    scale = np.where(in_region, S / f, 0.0)
    n_bar = (scale * c)[:, None] * np.cross(s, g)
    if not np.all(is_moving):
        s_bar = scale[:, None] * (a[:, None] * g + c[:, None] * np.cross(g, nrm))
        n_bar += _stagnation_direction_vjp(V, nrm, freestream, stagnation_fraction, is_moving, s_bar)
    return n_bar, np.where(in_region, f, 0.0)


def stratford_geometry_partials(
    result: StratfordResult,
    cp,
    grad_cp,
    velocity,
    *,
    centroids,
    areas,
    normals,
    freestream,
    params: StratfordParameters,
    settings,
    nu: float,
    stagnation_fraction: float = STAGNATION_FRACTION,
    panel_idx=None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """∂G_M/∂c, ∂G_M/∂n, ∂G_M/∂S at fixed fields and frozen parameters (Eqs. 3.35–3.40).

    ``result`` is :func:`solver.stratford.stratford_constraint_and_partials` (or
    :func:`~solver.stratford.stratford_constraint`) of the same arguments; ``panel_idx`` (P,)
    the panels where the partials are wanted (default all). With e_i = exp(a0 (G_i − Gmax)),
    w_i = e_i S_i, D = Σ_R w_i (Eq. 3.39):

        ∂G_M/∂G_i = γ_i = (w_i/D)(1 + a0 (G_i − G_M)),   ∂G_M/∂S_i = e_i (G_i − G_M)/D,
        ∂G_M/∂c_i = γ_i h_i (∂G/∂x')_i a          (x' = L_lam + c·a − x_m, Eq. 3.36),
        ∂G_M/∂n_i = (∂s/∂n)ᵀ γ_i h_i (∂G/∂(dC'p/dx))_i g_i/(1 − Cp,min)   (stagnation panels),

    with h_i the Heaviside weight (G_i/G_i,unweighted) and a the streamwise axis. The per-panel
    chain C'p, dC'p/dx, x' and the recovery gate are those of :mod:`solver.stratford`.

    Returns
    -------
    centroids_bar : (P, 3) [1/m], normals_bar : (P, 3), areas_bar : (P,) [1/m²]
    """
    cp_all = np.asarray(cp, dtype=float)
    n_panels = len(cp_all)
    arrays = {}
    for name, arr, width in (
        ("grad_cp", grad_cp, 3),
        ("velocity", velocity, 3),
        ("centroids", centroids, 3),
        ("areas", areas, None),
        ("normals", normals, 3),
    ):
        a = np.asarray(arr, dtype=float)
        shape = (n_panels,) if width is None else (n_panels, width)
        if a.shape != shape:
            raise ValueError(f"{name} must have shape {shape}; got {a.shape}.")
        arrays[name] = a
    if not isinstance(result, StratfordResult) or len(result.g_panels) != n_panels:
        raise ValueError("result must be the StratfordResult of these fields.")
    if not isinstance(params, StratfordParameters):
        raise ValueError("params must be StratfordParameters.")
    idx = region_indices(settings.region_idx, n_panels)
    axis = unit_streamwise_axis(settings.streamwise_axis)
    a0 = float(settings.a0)
    S_all = arrays["areas"]
    G_all = np.real(np.asarray(result.g_panels))
    g_m = float(np.real(result.g_m))
    # soft maximum (Eq. 3.39): every region panel enters D
    e_all = np.zeros(n_panels)
    e_all[idx] = np.exp(a0 * (G_all[idx] - result.g_max))
    D = np.sum(e_all[idx] * S_all[idx])
    sub = _subset(panel_idx, n_panels)
    G, e, S = G_all[sub], e_all[sub], S_all[sub]
    gamma = e * S / D * (1.0 + a0 * (G - g_m))
    s_bar_area = e * (G - g_m) / D
    # the per-panel chain of Eqs. 3.36–3.38 on the subset
    g, V, nrm = arrays["grad_cp"][sub], arrays["velocity"][sub], arrays["normals"][sub]
    s, _, is_moving, _ = streamwise_frame(V, nrm, freestream, stagnation_fraction)
    cp_min, x_m, v_max, l_lam = (a[sub] for a in params.per_panel(n_panels))
    denom = 1.0 - cp_min
    g_par = np.sum(g * s, axis=1)
    cpc = (cp_all[sub] - cp_min) / denom
    x = arrays["centroids"][sub] @ axis
    x_eff = l_lam + (x - x_m)
    gate = region_mask(idx, n_panels)[sub] & (x > x_m)
    _, _, dg_dd, dg_dx, _ = stratford_number_and_partials(
        np.where(gate, cpc, 0.0), g_par / denom, x_eff, v_max, float(nu)
    )
    g_raw = np.real(np.asarray(result.g_unweighted))[sub]
    h = np.where(g_raw != 0.0, G / np.where(g_raw != 0.0, g_raw, 1.0), 0.0)
    c_bar = (gamma * h * dg_dx)[:, None] * axis[None, :]
    n_bar = np.zeros((len(sub), 3))
    if not np.all(is_moving):
        s_bar = (gamma * h * dg_dd / denom)[:, None] * g
        n_bar += _stagnation_direction_vjp(V, nrm, freestream, stagnation_fraction, is_moving, s_bar)
    return c_bar, n_bar, s_bar_area
