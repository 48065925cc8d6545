"""Laminar–turbulent transition criteria (docs/boundary_layer.md section 12.3).

Michel's criterion, in the form of Cebeci & Smith (Analysis of Turbulent Boundary Layers,
1974, Eq. 9.6.2), with Re_x = Ue s / ν along the strip from its attachment point:

    Re_θ,tr = 1.174 (1 + 22400 / Re_x) Re_x^0.46

The e^N envelope method of Drela & Giles (AIAA J. 25(10), 1987, Eqs. 23–26): the amplitude
ratio ñ of the most amplified Tollmien–Schlichting wave grows, once Re_θ exceeds its
critical value Re_θ0(H), at

    dñ/dRe_θ = 0.01 {[2.4 H − 3.7 + 2.5 tanh(1.5 H − 4.65)]² + 0.25}^½
    log10 Re_θ0 = (1.415/(H − 1) − 0.489) tanh(20/(H − 1) − 12.9) + 3.295/(H − 1) + 0.44
    dñ/ds = dñ/dRe_θ · (m + 1)/2 · l / θ,
    m(H) = (0.058 (H − 4)²/(H − 1) − 0.068) / l(H),   l(H) = (6.54 H − 14.07) / H²

with H Thwaites' shape factor; transition where ñ reaches N_crit (9 for a quiet stream).
"""

from __future__ import annotations

import numba
import numpy as np

TRANSITION_MODES = ("michel", "en")


@numba.njit(cache=True)
def michel_re_theta(re_x):
    """Re_θ at transition by Michel's criterion (Cebeci–Smith form) at Re_x > 0."""
    return 1.174 * (1.0 + 22400.0 / re_x) * re_x**0.46


@numba.njit(cache=True)
def critical_re_theta(h):
    """Re_θ0(H): below it no wave grows (Drela–Giles Eq. 24); H > 1."""
    hm1 = h - 1.0
    log_re = (1.415 / hm1 - 0.489) * np.tanh(20.0 / hm1 - 12.9) + 3.295 / hm1 + 0.44
    return 10.0**log_re


@numba.njit(cache=True)
def envelope_growth(h):
    """θ dñ/ds of the Drela–Giles envelope above Re_θ0 (a function of H alone)."""
    dn_dre = 0.01 * np.sqrt((2.4 * h - 3.7 + 2.5 * np.tanh(1.5 * h - 4.65)) ** 2 + 0.25)
    l_h = (6.54 * h - 14.07) / (h * h)
    m_h = (0.058 * (h - 4.0) ** 2 / (h - 1.0) - 0.068) / l_h
    return dn_dre * 0.5 * (m_h + 1.0) * l_h


@numba.njit(cache=True)
def amplification_rate(h, theta, re_theta):
    """dñ/ds [1/m] of the Drela–Giles envelope at shape factor h, θ [m] and Re_θ; 0 below Re_θ0."""
    if re_theta <= critical_re_theta(h):
        return 0.0
    return envelope_growth(h) / theta
