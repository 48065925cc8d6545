"""Thwaites' laminar boundary layer along a spreading streamline (docs/boundary_layer.md section 12.2).

Thwaites' integral (Thwaites 1949) with the streamline metric h of the strip (the distance
between neighbouring streamlines; Rott & Crabtree's axisymmetric form with the body radius
r replaced by h, which is Mangler's transformation applied along a streamline):

    θ² Ue⁶ h² = 0.45 ν ∫ Ue⁵ h² ds          λ = θ² (dUe/ds) / ν

It is integrated in its differential form,

    d(θ²)/ds = 0.45 ν / Ue − θ² (4 Ue'/Ue + 2 D),      D = d ln(h Ue)/ds = div_S V / Ue,

step by step with the exact solution for a frozen ratio a/b of the source a = 0.45 ν/Ue to
the rate b = 4 Ue'/Ue + 2 D, whose step integrals are exact for Ue linear in s:
∫ b ds = 4 ln(Ue₁/Ue₀) + 2 ∫ D ds and ∫ ds/Ue = Δs ln(Ue₁/Ue₀)/(Ue₁ − Ue₀). Near an
attachment point this relaxes to its equilibrium θ² = 0.45 ν / (4 Ue' + 2 div_S V):
0.075 ν/Ue' at a plane (Hiemenz) stagnation line and 0.05625 ν/Ue' at an axisymmetric
stagnation point, the two values Thwaites' method gives there; on a flat plate it is
exactly θ² = 0.45 ν x / U.

Shape factor and shear from λ by the fits of Cebeci & Bradshaw (Momentum Transfer in
Boundary Layers, 1977, Eq. 10.5) to Thwaites' table:

    0 ≤ λ ≤ 0.1:   l = 0.22 + 1.57 λ − 1.8 λ²,           H = 2.61 − 3.75 λ + 5.24 λ²
    −0.1 ≤ λ < 0:  l = 0.22 + 1.402 λ + 0.018 λ/(λ + 0.107),  H = 2.088 + 0.0731/(λ + 0.14)

Cf = 2 ν l / (Ue θ). Laminar separation where λ falls below −0.09 (Thwaites' value).
"""

from __future__ import annotations

import numba
import numpy as np

#: Thwaites' constants of θ² Ue⁶ = a ν ∫ Ue^b ds
THWAITES_A = 0.45
#: λ at laminar separation (Thwaites 1949)
LAMBDA_SEPARATION = -0.09


@numba.njit(cache=True)
def thwaites_shear(lam):
    """l(λ) = τ_w θ / (μ Ue), Cebeci–Bradshaw fit (λ clipped to [−0.1, 0.1]), at least 0.

    The fit crosses zero at λ = −0.0895, just before Thwaites' separation value −0.09, and is
    −0.0013 there: an attached layer's wall shear is not negative, and a negative one would
    let the shear-weighted panel means of the form factor divide by a near-cancelled sum.
    """
    lam = min(max(lam, -0.1), 0.1)
    if lam >= 0.0:
        return 0.22 + 1.57 * lam - 1.8 * lam * lam
    return max(0.0, 0.22 + 1.402 * lam + 0.018 * lam / (lam + 0.107))


@numba.njit(cache=True)
def thwaites_shape_factor(lam):
    """H(λ) = δ*/θ, Cebeci–Bradshaw fit (λ clipped to [−0.1, 0.1])."""
    lam = min(max(lam, -0.1), 0.1)
    if lam >= 0.0:
        return 2.61 - 3.75 * lam + 5.24 * lam * lam
    return 2.088 + 0.0731 / (lam + 0.14)


@numba.njit(cache=True)
def inverse_speed_integral(ue0, ue1, ds):
    """∫ ds / Ue over a step with Ue linear from ue0 to ue1 (both > 0) [s]."""
    if abs(ue1 - ue0) <= 1e-9 * (ue0 + ue1):
        return 2.0 * ds / (ue0 + ue1)
    return ds * (np.log(ue1) - np.log(ue0)) / (ue1 - ue0)


@numba.njit(cache=True)
def thwaites_step(theta2, ue0, ue1, div0, div1, ds, nu):
    """θ² at the end of a step of length ds [m] from θ² = theta2 [m²].

    ue0, ue1 [m/s] > 0: edge speed at both ends; div0, div1 [1/s]: div_S V at both ends.
    """
    inv = inverse_speed_integral(ue0, ue1, ds)
    a_int = THWAITES_A * nu * inv
    b_int = 4.0 * (np.log(ue1) - np.log(ue0)) + (div0 + div1) * inv  # 2 ∫ D ds, D = div/Ue
    if abs(b_int) < 1e-8:
        return theta2 + a_int * (1.0 - 0.5 * b_int) - theta2 * b_int
    decay = np.exp(-b_int)
    return theta2 * decay + a_int * (1.0 - decay) / b_int


@numba.njit(cache=True)
def stagnation_theta2(due_ds, div, nu):
    """θ² [m²] at an attachment point: 0.45 ν / (4 Ue' + 2 div_S V); 0 when not positive."""
    den = 4.0 * due_ds + 2.0 * div
    if den <= 0.0:
        return 0.0
    return THWAITES_A * nu / den
