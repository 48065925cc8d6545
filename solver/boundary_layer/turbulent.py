"""Head's entrainment method for the turbulent layer along a spreading streamline
(docs/boundary_layer.md section 12.4).

Momentum and entrainment along a strip of metric h (Head 1958, ARC R&M 3152; in the
axisymmetric form with r → h), with D = d ln(h Ue)/ds = div_S V / Ue:

    dθ/ds = Cf/2 − (H + 1) θ Ue'/Ue − θ D
    d(θ H1)/ds = F(H1) − θ H1 D,               F(H1) = 0.0306 (H1 − 3)^−0.6169

    H1(H) = 3.3 + 0.8234 (H − 1.1)^−1.287     (H ≤ 1.5847)
          = 3.3 + 1.5501 (H − 0.6778)^−3.064   (H > 1.5847)  (Cebeci & Bradshaw 1977, Eq. 10.44)

(their switch at H = 1.6 moved to H = 1.5847, where the two fits meet, so that H(H1) is
continuous) and Ludwieg & Tillmann's skin friction Cf = 0.246 · 10^(−0.678 H) Re_θ^−0.268. Turbulent
separation where H exceeds ``H_SEPARATION`` = 2.4 (Head's method puts it between 1.8 and
2.4; Cebeci & Bradshaw 1977, §10.3). Integrated by Heun's method with sub-steps no longer
than half the shortest linear relaxation length: θ/|F'(H1)| of the entrainment equation,
1/|D| of the spreading and Ue/((H + 1)|Ue'|) of the acceleration (explicit steps through a
strongly diverging attachment line would otherwise overshoot).
"""

from __future__ import annotations

import numba
import numpy as np

#: H where the turbulent layer separates
H_SEPARATION = 2.4
#: H of the turbulent layer just after transition (θ is continuous)
H_AFTER_TRANSITION = 1.4
_H1_FLOOR = 3.3 + 1e-6  # H1 → 3.3 as H → ∞


#: where the two fits of H1(H) meet (Cebeci & Bradshaw switch at H = 1.6, where they differ by
#: 0.022 in H1: H(H1) jumped by 0.004 there, and a derivative taken across it was noise)
H_BRANCH = 1.5846701460602628
H1_BRANCH = 5.391421237242685


@numba.njit(cache=True)
def head_h1(h):
    """Head's mass-flow shape factor H1 = (δ − δ*)/θ of H."""
    if h <= H_BRANCH:
        return 3.3 + 0.8234 * max(h - 1.1, 1e-6) ** -1.287
    return 3.3 + 1.5501 * (h - 0.6778) ** -3.064


@numba.njit(cache=True)
def head_h_of_h1(h1):
    """H of H1 (the inverse of :func:`head_h1`, continuous)."""
    h1 = max(h1, _H1_FLOOR)
    if h1 >= H1_BRANCH:
        return 1.1 + ((h1 - 3.3) / 0.8234) ** (-1.0 / 1.287)
    return 0.6778 + ((h1 - 3.3) / 1.5501) ** (-1.0 / 3.064)


@numba.njit(cache=True)
def entrainment(h1):
    """F(H1) = (1/Ue) d(Ue θ H1)/ds on a flat plate: Head's entrainment function."""
    return 0.0306 * max(h1 - 3.0, 1e-6) ** -0.6169


@numba.njit(cache=True)
def ludwieg_tillmann(h, re_theta):
    """Cf = 0.246 · 10^(−0.678 H) Re_θ^−0.268."""
    return 0.246 * 10.0 ** (-0.678 * h) * max(re_theta, 1.0) ** -0.268


@numba.njit(cache=True)
def _rates(theta, y, ue, due, d, nu):
    """(dθ/ds, d(θH1)/ds) at θ [m], y = θ H1 [m], Ue, Ue' [1/s], D [1/m]."""
    h1 = y / theta
    h = head_h_of_h1(h1)
    cf = ludwieg_tillmann(h, ue * theta / nu)
    return 0.5 * cf - (h + 1.0) * theta * due / ue - theta * d, entrainment(h1) - y * d


@numba.njit(cache=True)
def head_substeps(theta, y, ue0, ue1, due0, due1, d0, d1, ds):
    """The number of Heun sub-steps of :func:`head_step` (module docstring)."""
    h1 = max(y / theta, _H1_FLOOR)
    slope = 0.0306 * 0.6169 * max(h1 - 3.0, 1e-6) ** -1.6169  # |dF/dH1|
    # the fastest linear rate of the pair: entrainment relaxation, spreading, acceleration
    rate = slope / theta + max(abs(d0), abs(d1)) + 3.0 * max(abs(due0) / ue0, abs(due1) / ue1)
    return int(min(max(np.ceil(ds * rate / 0.5), 1.0), 1000.0))


@numba.njit(cache=True)
def head_step(theta, y, ue0, ue1, due0, due1, d0, d1, ds, nu):
    """(θ, θ H1) at the end of a step of length ds, coefficients linear along it."""
    n_sub = head_substeps(theta, y, ue0, ue1, due0, due1, d0, d1, ds)
    return head_integrate(theta, y, ue0, ue1, due0, due1, d0, d1, ds, nu, n_sub)


@numba.njit(cache=True)
def head_integrate(theta, y, ue0, ue1, due0, due1, d0, d1, ds, nu, n_sub):
    """:func:`head_step` with ``n_sub`` Heun sub-steps (a smooth function of the rest, which
    the drag gradient differentiates with the count held)."""
    h = ds / n_sub
    for k in range(n_sub):
        f0 = k / n_sub
        f1 = (k + 1) / n_sub
        ua, ub = ue0 + f0 * (ue1 - ue0), ue0 + f1 * (ue1 - ue0)
        ga, gb = due0 + f0 * (due1 - due0), due0 + f1 * (due1 - due0)
        da, db = d0 + f0 * (d1 - d0), d0 + f1 * (d1 - d0)
        r1t, r1y = _rates(theta, y, ua, ga, da, nu)
        tp = max(theta + h * r1t, 1e-12)
        yp = max(y + h * r1y, _H1_FLOOR * tp)
        r2t, r2y = _rates(tp, yp, ub, gb, db, nu)
        theta = max(theta + 0.5 * h * (r1t + r2t), 1e-12)
        y = max(y + 0.5 * h * (r1y + r2y), _H1_FLOOR * theta)
    return theta, y
