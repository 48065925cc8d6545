"""Closed-form potential flow past an ellipsoid in a uniform stream (verification reference).

For the ellipsoid (x/a₁)² + (y/a₂)² + (z/a₃)² = 1 in the stream V∞ (Lamb, Hydrodynamics, 6th ed.
1932, §114), with

    α_i = a₁a₂a₃ ∫₀^∞ dλ / ((a_i² + λ) Δ(λ)),   Δ(λ) = sqrt((a₁² + λ)(a₂² + λ)(a₃² + λ)),

(α₁ + α₂ + α₃ = 2; 2/3 each on the sphere) the added-mass coefficients are k_i = α_i/(2 − α_i),
and the total potential on the surface is linear in the position:

    Φ = G·x,   G_i = V∞_i / (1 − α_i/2) = (1 + k_i) V∞_i,

so the surface velocity is the tangential part of the constant vector G, V = G − (G·ν) ν (ν the
outward unit normal), and Cp = 1 − |V|²/U² (docs/theory.md section 10; on the sphere
G = 1.5 V∞, the dissertation's Eqs. 4.1–4.2). The integrals are Carlson's symmetric elliptic
integral R_D: ∫₀^∞ dλ/((a₁² + λ)Δ) = (2/3) R_D(a₂², a₃², a₁²).

The steady moment on the body (Munk) is M = (A V∞) × V∞ with the added-mass tensor
A = ρ Vol diag(k₁, k₂, k₃), i.e. M/q = 2 Vol (K û) × û for the unit stream direction û (for a
prolate spheroid at incidence α: M_y/q = Vol (k₂ − k₁) sin 2α, nose up).
"""

from __future__ import annotations

import numpy as np
from scipy.special import elliprd


def _axes(axes) -> np.ndarray:
    a = np.asarray(axes, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ValueError(f"axes must be three positive semi-axes (a1, a2, a3) [m]; got {axes!r}.")
    return a


def lamb_alphas(axes) -> np.ndarray:
    """(3,) α_i of the ellipsoid with semi-axes ``axes`` (Lamb §114); they sum to 2."""
    a = _axes(axes)
    sq = a * a
    prod = np.prod(a)
    return np.array([prod * (2.0 / 3.0) * elliprd(sq[(i + 1) % 3], sq[(i + 2) % 3], sq[i]) for i in range(3)])


def added_mass_coefficients(axes) -> np.ndarray:
    """(3,) Lamb's added-mass coefficients k_i = α_i/(2 − α_i) along the three axes."""
    alpha = lamb_alphas(axes)
    return alpha / (2.0 - alpha)


def surface_potential_gradient(axes, v_inf) -> np.ndarray:
    """(3,) G with Φ = G·x on the surface: G_i = (1 + k_i) V∞_i [m/s]."""
    v = np.asarray(v_inf, dtype=float).reshape(3)
    return (1.0 + added_mass_coefficients(axes)) * v


def project_onto_ellipsoid(points, directions, axes) -> np.ndarray:
    """(M, 3): the point p + t d on the ellipsoid with the smallest |t| (d need not be unit).

    Used to put a panel's collocation point on the exact surface along its normal.
    """
    a = _axes(axes)
    p = np.asarray(points, dtype=float).reshape(-1, 3) / a
    d = np.asarray(directions, dtype=float).reshape(-1, 3) / a
    qa = np.sum(d * d, axis=1)
    qb = 2.0 * np.sum(p * d, axis=1)
    qc = np.sum(p * p, axis=1) - 1.0
    disc2 = qb * qb - 4.0 * qa * qc
    if np.any(disc2 < 0) or np.any(qa <= 0):
        raise ValueError("a line p + t d misses the ellipsoid: pass points near it and directions across it.")
    disc = np.sqrt(disc2)
    roots = np.stack([(-qb + disc) / (2 * qa), (-qb - disc) / (2 * qa)], axis=1)
    t = roots[np.arange(len(p)), np.argmin(np.abs(roots), axis=1)]
    return (p + t[:, None] * d) * a


def ellipsoid_surface_flow(points, axes, v_inf):
    """Exact Φ (M,), V (M, 3) and Cp (M,) at points on the ellipsoid's surface.

    Parameters
    ----------
    points : (M, 3) float [m], on the surface (see :func:`project_onto_ellipsoid`)
    axes : (3,) semi-axes [m]
    v_inf : (3,) freestream [m/s], non-zero
    """
    a = _axes(axes)
    v = np.asarray(v_inf, dtype=float).reshape(3)
    u2 = float(v @ v)
    if not u2 > 0:
        raise ValueError("v_inf must be a non-zero velocity.")
    x = np.asarray(points, dtype=float).reshape(-1, 3)
    g = surface_potential_gradient(a, v)
    nu = x / (a * a)
    nu /= np.linalg.norm(nu, axis=1)[:, None]
    vel = g[None, :] - (nu @ g)[:, None] * nu
    return x @ g, vel, 1.0 - np.sum(vel * vel, axis=1) / u2


def munk_moment_over_q(axes, v_inf) -> np.ndarray:
    """(3,) M/q [m³] about the centre: 2 Vol (K û) × û (see the module docstring)."""
    a = _axes(axes)
    v = np.asarray(v_inf, dtype=float).reshape(3)
    u_hat = v / np.linalg.norm(v)
    vol = 4.0 / 3.0 * np.pi * np.prod(a)
    return 2.0 * vol * np.cross(added_mass_coefficients(a) * u_hat, u_hat)
