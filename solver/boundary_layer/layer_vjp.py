"""Reverse sweep of one strip's boundary-layer march (docs/boundary_layer.md section 12.6).

Given the bars (derivatives of the drag estimate) on what :func:`.march.march_layer` put out
at every sample (θ, H, Cf), on the transition point's fields and on H at the turbulent
separation, :func:`march_vjp` returns the bars on its inputs, the edge speed Ue, its smoothed
slope dUe/ds and div_S V at every sample. The sweep retraces the march backwards from its
record (:class:`.march.MarchRecord`): the laminar θ² and the turbulent (θ, θ H1) at every
sample, where fresh layers start, the located transitions (their fraction and criterion).

Every discrete decision is held as the march took it: the sample where a transition or a
separation fires, the criterion, the count of Heun sub-steps, the clips. Inside those the
estimate is smooth, and its derivative is the one computed here. The closed-form relations
(Thwaites' fits, Ludwieg–Tillmann, Head's H1(H), the interpolation to the transition point,
Michel's criterion, Heun's sub-steps of Head's equations with their count held) are
differentiated by hand; one Thwaites step and the e^N envelope's growth in H by central
differences of the compiled functions themselves (relative step 1e-6: a relative error near
1e-9, far below what the gradient is used for).
"""

from __future__ import annotations

import numba
import numpy as np

from .laminar import THWAITES_A, thwaites_shape_factor, thwaites_shear, thwaites_step
from .march import (
    BY_EN,
    BY_LAMINAR_SEPARATION,
    BY_MICHEL,
    LAMINAR,
    SEPARATED,
    TURBULENT,
)
from .transition import amplification_rate, envelope_growth, michel_re_theta
from .turbulent import (
    _H1_FLOOR,
    H1_BRANCH,
    H_AFTER_TRANSITION,
    _rates,
    head_h1,
    head_h_of_h1,
    head_substeps,
    ludwieg_tillmann,
)

#: relative step of the central differences of the step functions
FD_STEP = 1e-6


@numba.njit(cache=True)
def shape_factor_slope(lam):
    """dH/dλ of :func:`.laminar.thwaites_shape_factor` (0 where λ is clipped)."""
    if lam < -0.1 or lam > 0.1:
        return 0.0
    if lam >= 0.0:
        return -3.75 + 10.48 * lam
    return -0.0731 / (lam + 0.14) ** 2


@numba.njit(cache=True)
def shear_slope(lam):
    """dl/dλ of :func:`.laminar.thwaites_shear` (0 where λ or l is clipped)."""
    if lam < -0.1 or lam > 0.1:
        return 0.0
    if lam >= 0.0:
        return 1.57 - 3.6 * lam
    if thwaites_shear(lam) <= 0.0:
        return 0.0
    return 1.402 + 0.018 * 0.107 / (lam + 0.107) ** 2


@numba.njit(cache=True)
def ludwieg_tillmann_partials(h, re_theta):
    """(∂Cf/∂H, ∂Cf/∂Re_θ) of :func:`.turbulent.ludwieg_tillmann`."""
    cf = ludwieg_tillmann(h, re_theta)
    return -0.678 * np.log(10.0) * cf, (-0.268 * cf / re_theta if re_theta > 1.0 else 0.0)


@numba.njit(cache=True)
def shape_of_h1_slope(h1):
    """dH/dH1 of :func:`.turbulent.head_h_of_h1` (0 below its floor)."""
    if h1 < _H1_FLOOR:
        return 0.0
    h = head_h_of_h1(h1)
    if h1 >= H1_BRANCH:  # the branch head_h_of_h1 took
        d = 0.8234 * -1.287 * max(h - 1.1, 1e-6) ** -2.287
    else:
        d = 1.5501 * -3.064 * (h - 0.6778) ** -4.064
    return 1.0 / d


@numba.njit(cache=True)
def michel_slope(re_x):
    """d Re_θ,tr / d Re_x of :func:`.transition.michel_re_theta`."""
    return 1.174 * (-22400.0 / re_x**2 * re_x**0.46 + (1.0 + 22400.0 / re_x) * 0.46 * re_x**-0.54)


@numba.njit(cache=True)
def crossing_partials(before, after, level):
    """(∂f/∂before, ∂f/∂after) of :func:`.march._crossing` (0 where f is clipped or fixed)."""
    if not np.isfinite(before) or before == after:
        return 0.0, 0.0
    f = (level - before) / (after - before)
    if f <= 0.0 or f >= 1.0:
        return 0.0, 0.0
    d = (after - before) ** 2
    return (level - after) / d, -(level - before) / d


@numba.njit(cache=True)
def _step(x, scale):
    return FD_STEP * (abs(x) + scale)


@numba.njit(cache=True)
def thwaites_step_partials(theta2, ue0, ue1, div0, div1, ds, nu, rate_scale, out):
    """∂θ²₁/∂(θ²₀, ue0, ue1, div0, div1) of one :func:`.laminar.thwaites_step` into out (5,)."""
    x = np.array([theta2, ue0, ue1, div0, div1])
    scales = np.array([nu / rate_scale, ue0, ue1, rate_scale, rate_scale])
    for j in range(5):
        h = _step(x[j], scales[j])
        xp = x.copy()
        xm = x.copy()
        xp[j] += h
        xm[j] -= h
        fp = thwaites_step(xp[0], xp[1], xp[2], xp[3], xp[4], ds, nu)
        fm = thwaites_step(xm[0], xm[1], xm[2], xm[3], xm[4], ds, nu)
        out[j] = (fp - fm) / (2.0 * h)


@numba.njit(cache=True)
def _rates_vjp(theta, y, ue, due, d, nu, bt, by):
    """Bars on (θ, y, Ue, Ue', D) of :func:`.turbulent._rates` from those (bt, by) on its two
    rates (dθ/ds, d(θH1)/ds), the clips held."""
    h1 = y / theta
    h = head_h_of_h1(h1)
    dh = shape_of_h1_slope(h1)
    re = ue * theta / nu
    c_h, c_re = ludwieg_tillmann_partials(h, re)
    e_slope = 0.0306 * -0.6169 * (h1 - 3.0) ** -1.6169 if h1 - 3.0 > 1e-6 else 0.0
    dh1_dtheta, dh1_dy = -y / (theta * theta), 1.0 / theta
    rt_h = 0.5 * c_h - theta * due / ue
    b_theta = bt * (0.5 * c_re * ue / nu - (h + 1.0) * due / ue - d + rt_h * dh * dh1_dtheta)
    b_theta += by * e_slope * dh1_dtheta
    b_y = bt * rt_h * dh * dh1_dy + by * (e_slope * dh1_dy - d)
    b_ue = bt * (0.5 * c_re * theta / nu + (h + 1.0) * theta * due / (ue * ue))
    b_due = -bt * (h + 1.0) * theta / ue
    b_d = -bt * theta - by * y
    return b_theta, b_y, b_ue, b_due, b_d


@numba.njit(cache=True)
def head_integrate_vjp(theta, y, ue0, ue1, due0, due1, d0, d1, ds, nu, n_sub, b_theta, b_y):
    """Reverse of :func:`.turbulent.head_integrate` (Heun's sub-steps, the clips held): the bars
    (8,) on (θ, y, Ue0, Ue1, Ue'0, Ue'1, D0, D1) and on ds, from (b_theta, b_y) on its end."""
    h = ds / n_sub
    states = np.empty((n_sub + 1, 2))
    states[0, 0], states[0, 1] = theta, y
    for k in range(n_sub):  # the forward sub-steps again, their starts kept
        f0, f1 = k / n_sub, (k + 1) / n_sub
        th, yy = states[k, 0], states[k, 1]
        r1t, r1y = _rates(th, yy, ue0 + f0 * (ue1 - ue0), due0 + f0 * (due1 - due0), d0 + f0 * (d1 - d0), nu)
        tp = max(th + h * r1t, 1e-12)
        yp = max(yy + h * r1y, _H1_FLOOR * tp)
        r2t, r2y = _rates(tp, yp, ue0 + f1 * (ue1 - ue0), due0 + f1 * (due1 - due0), d0 + f1 * (d1 - d0), nu)
        states[k + 1, 0] = max(th + 0.5 * h * (r1t + r2t), 1e-12)
        states[k + 1, 1] = max(yy + 0.5 * h * (r1y + r2y), _H1_FLOOR * states[k + 1, 0])
    out = np.zeros(8)
    b_h = 0.0
    bt, byy = b_theta, b_y
    for k in range(n_sub - 1, -1, -1):
        f0, f1 = k / n_sub, (k + 1) / n_sub
        th, yy = states[k, 0], states[k, 1]
        ua, ga, da = ue0 + f0 * (ue1 - ue0), due0 + f0 * (due1 - due0), d0 + f0 * (d1 - d0)
        ub, gb, db = ue0 + f1 * (ue1 - ue0), due0 + f1 * (due1 - due0), d0 + f1 * (d1 - d0)
        r1t, r1y = _rates(th, yy, ua, ga, da, nu)
        tp_raw = th + h * r1t
        tp = max(tp_raw, 1e-12)
        yp_raw = yy + h * r1y
        yp = max(yp_raw, _H1_FLOOR * tp)
        r2t, r2y = _rates(tp, yp, ub, gb, db, nu)
        theta_raw = th + 0.5 * h * (r1t + r2t)
        theta_new = max(theta_raw, 1e-12)
        y_raw = yy + 0.5 * h * (r1y + r2y)
        # the end's clips
        if y_raw < _H1_FLOOR * theta_new:
            bt += _H1_FLOOR * byy
            byy = 0.0
        if theta_raw < 1e-12:
            bt = 0.0
        b_th, b_yy = bt, byy  # to the sub-step's start, through its identity part
        b_r1t = b_r2t = 0.5 * h * bt
        b_r1y = b_r2y = 0.5 * h * byy
        b_h += 0.5 * (r1t + r2t) * bt + 0.5 * (r1y + r2y) * byy
        b_tp, b_yp, b_ub, b_gb, b_db = _rates_vjp(tp, yp, ub, gb, db, nu, b_r2t, b_r2y)
        if yp_raw < _H1_FLOOR * tp:
            b_tp += _H1_FLOOR * b_yp
        else:
            b_yy += b_yp
            b_r1y += h * b_yp
            b_h += r1y * b_yp
        if tp_raw >= 1e-12:
            b_th += b_tp
            b_r1t += h * b_tp
            b_h += r1t * b_tp
        a_t, a_y, b_ua, b_ga, b_da = _rates_vjp(th, yy, ua, ga, da, nu, b_r1t, b_r1y)
        b_th += a_t
        b_yy += a_y
        for j, (bar_a, bar_b) in enumerate(((b_ua, b_ub), (b_ga, b_gb), (b_da, b_db))):
            out[2 + 2 * j] += (1.0 - f0) * bar_a + (1.0 - f1) * bar_b
            out[3 + 2 * j] += f0 * bar_a + f1 * bar_b
        bt, byy = b_th, b_yy
    out[0], out[1] = bt, byy
    return out, b_h / n_sub


@numba.njit(cache=True)
def rate_partials(theta2, due, ue, nu, out):
    """∂(dñ/ds)/∂(θ², dUe/ds, Ue) of a laminar sample into out (3,): dñ/ds = g(H(λ)) / θ
    above Re_θ0 (the onset itself held); g' by central differences in H."""
    th = np.sqrt(max(theta2, 0.0))
    lam = theta2 * due / nu
    h = thwaites_shape_factor(lam)
    out[:] = 0.0
    if th <= 0.0 or amplification_rate(h, th, ue * th / nu) == 0.0:
        return
    step = FD_STEP * h
    slope = (envelope_growth(h + step) - envelope_growth(h - step)) / (2.0 * step)
    dh = shape_factor_slope(lam)
    out[0] = slope * dh * due / nu / th - envelope_growth(h) / th / (2.0 * theta2)
    out[1] = slope * dh * theta2 / nu / th


#: rows of the reverse sweep's work array: bars of the laminar θ² (tape[:, 0]), the turbulent
#: θ and θ H1, the e^N amplitude ñ and the amplification rate at every sample
T2, TH, Y, AMP, RATE = 0, 1, 2, 3, 4
#: rows of the input bars: Ue, dUe/ds, div_S V
UE, DUE, DIV = 0, 1, 2


@numba.njit(cache=True)
def march_vjp(
    s,
    ue,
    due,
    div,
    nu,
    from_stagnation,
    lambda_sep,
    n_crit,
    theta,
    amplification,
    tape,
    mstate,
    last_transition,
    last_separation,
    theta_bar,
    shape_bar,
    cf_bar,
    at_transition_bar,
    separation_shape_bar,
    ue_bar,
    due_bar,
    div_bar,
):
    """Bars on (ue, due, div) (n,) each, added to ``ue_bar``, ``due_bar``, ``div_bar``, from the
    bars on the march's outputs (module docstring).

    theta, amplification : the march's outputs; tape, mstate : its record (MarchRecord);
    last_transition : the last layer's transition sample (−1: none), whose TRANSITION_FIELDS
    get ``at_transition_bar``; last_separation : the last layer's turbulent separation sample
    (−1: none), whose H before the clip gets ``separation_shape_bar``; theta_bar, shape_bar,
    cf_bar (n,) : bars on θ, H and Cf as the march set them (Cf at samples the march left
    separated has none); at_transition_bar (6,) : bars on the last layer's TRANSITION_FIELDS
    (the fraction, s, θ, laminar H, the laminar and the turbulent ½ Cf Ue²).
    """
    n = len(s)
    rate_scale = max(np.max(ue), 1e-300) / max(s[n - 1] - s[0], 1e-300)
    b = np.zeros((5, n))
    g = np.zeros((3, n))
    cf_bar = cf_bar.copy()
    if n > 1 and mstate[0] == LAMINAR:  # cf[0] copies cf[1] where the march found no shear there
        if tape[0, 0] <= 0.0 or thwaites_shear(tape[0, 0] * due[0] / nu) <= 0.0:
            cf_bar[1] += cf_bar[0]
            cf_bar[0] = 0.0
    for i in range(n - 1, -1, -1):
        laminar_here = np.isfinite(tape[i, 0])
        turbulent_here = np.isfinite(tape[i, 1])
        if mstate[i] == LAMINAR:
            _laminar_outputs_vjp(i, tape[i, 0], ue, due, nu, theta_bar, shape_bar, cf_bar, b, g)
        elif turbulent_here:
            extra = separation_shape_bar if i == last_separation else 0.0
            _turbulent_outputs_vjp(
                i, theta[i], tape[i, 1], mstate[i], ue, nu, theta_bar, shape_bar, cf_bar, extra, b, g
            )
        elif mstate[i] == SEPARATED and i > 0:
            b[TH, i - 1] += theta_bar[i] + b[TH, i]  # θ held from the separation on
            continue
        if turbulent_here and laminar_here:
            ab = at_transition_bar if i == last_transition else np.zeros(6)
            _transition_vjp(i, s, ue, due, div, nu, tape, amplification, lambda_sep, n_crit, ab, b, g)
        elif turbulent_here and i > 0:
            _head_step_vjp(i, s, ue, due, div, nu, theta, tape, b, g)
        if laminar_here:
            _laminar_step_vjp(i, s, ue, due, div, nu, tape, from_stagnation, rate_scale, b, g)
    ue_bar += g[UE]
    due_bar += g[DUE]
    div_bar += g[DIV]


@numba.njit(cache=True)
def _laminar_outputs_vjp(i, t2, ue, due, nu, theta_bar, shape_bar, cf_bar, b, g):
    """θ = √θ², H(λ), Cf = 2 ν l(λ) / (Ue θ) with λ = θ² Ue'/ν at a laminar sample."""
    th = np.sqrt(max(t2, 0.0))
    lam = t2 * due[i] / nu
    dh = shape_factor_slope(lam)
    b[T2, i] += shape_bar[i] * dh * due[i] / nu
    g[DUE, i] += shape_bar[i] * dh * t2 / nu
    if th <= 0.0:
        return
    b[T2, i] += theta_bar[i] / (2.0 * th)
    cf = 2.0 * nu * thwaites_shear(lam) / (ue[i] * th)
    dl = shear_slope(lam)
    b[T2, i] += cf_bar[i] * (2.0 * dl * due[i] / (ue[i] * th) - cf / (2.0 * t2))
    g[DUE, i] += cf_bar[i] * 2.0 * dl * t2 / (ue[i] * th)
    g[UE, i] -= cf_bar[i] * cf / ue[i]


@numba.njit(cache=True)
def _turbulent_outputs_vjp(i, th, y, state, ue, nu, theta_bar, shape_bar, cf_bar, extra_shape_bar, b, g):
    """H = H(H1), H1 = y/θ, Cf = Ludwieg–Tillmann(H, Ue θ/ν) at a turbulent sample (at the
    separation sample only θ and the unclipped H, which gets ``extra_shape_bar``)."""
    h1 = y / th
    dh = shape_of_h1_slope(h1)
    b[TH, i] += theta_bar[i]
    sb = extra_shape_bar
    if state == TURBULENT:
        re = ue[i] * th / nu
        c_h, c_re = ludwieg_tillmann_partials(head_h_of_h1(h1), re)
        sb += shape_bar[i] + cf_bar[i] * c_h
        b[TH, i] += cf_bar[i] * c_re * ue[i] / nu
        g[UE, i] += cf_bar[i] * c_re * th / nu
    b[Y, i] += sb * dh / th
    b[TH, i] -= sb * dh * y / (th * th)


@numba.njit(cache=True)
def _head_bars(b_th, b_y, th, y, ue0, ue1, due0, due1, div0, div1, ds, nu):
    """The bars (8,) on (θ, y, Ue0, Ue1, Ue'0, Ue'1, D0, D1) of one Head step from those on its
    end (b_th, b_y), the sub-step count held, and the bar on ds (div0, div1: div_S V, D = div/Ue)."""
    d0, d1 = div0 / ue0, div1 / ue1
    n_sub = head_substeps(th, y, ue0, ue1, due0, due1, d0, d1, ds)
    return head_integrate_vjp(th, y, ue0, ue1, due0, due1, d0, d1, ds, nu, n_sub, b_th, b_y)


@numba.njit(cache=True)
def _head_step_vjp(i, s, ue, due, div, nu, theta, tape, b, g):
    """The turbulent step from sample i − 1 to i."""
    bars, _ = _head_bars(
        b[TH, i], b[Y, i], theta[i - 1], tape[i - 1, 1], ue[i - 1], ue[i], due[i - 1], due[i], div[i - 1],
        div[i], s[i] - s[i - 1], nu,
    )  # fmt: skip
    b[TH, i - 1] += bars[0]
    b[Y, i - 1] += bars[1]
    g[UE, i - 1] += bars[2] - bars[6] * div[i - 1] / ue[i - 1] ** 2
    g[UE, i] += bars[3] - bars[7] * div[i] / ue[i] ** 2
    g[DUE, i - 1] += bars[4]
    g[DUE, i] += bars[5]
    g[DIV, i - 1] += bars[6] / ue[i - 1]
    g[DIV, i] += bars[7] / ue[i]


@numba.njit(cache=True)
def _transition_vjp(i, s, ue, due, div, nu, tape, amplification, lambda_sep, n_crit, ab, b, g):
    """The transition inside the step before sample i: the laminar layer interpolated to the
    point at the fraction f (θ, λ, Ue, Ue', div), Head's layer from there with H = 1.4, the
    TRANSITION_FIELDS there (bars ``ab``), and f itself from the criterion's quantity."""
    f = tape[i, 3]
    ds = s[i] - s[i - 1]
    t2 = tape[i, 0]
    th_lam = np.sqrt(max(t2, 0.0))
    lam = t2 * due[i] / nu
    has_prev = np.isfinite(tape[i - 1, 0]) and tape[i, 2] == 0.0
    t2p = tape[i - 1, 0] if has_prev else 0.0
    th_prev = np.sqrt(max(t2p, 0.0))
    lam_prev = t2p * due[i - 1] / nu
    th_tr = th_prev + f * (th_lam - th_prev) if has_prev else th_lam
    lam_tr = lam_prev + f * (lam - lam_prev) if has_prev else lam
    ue_tr = ue[i - 1] + f * (ue[i] - ue[i - 1])
    due_tr = due[i - 1] + f * (due[i] - due[i - 1])
    div_tr = div[i - 1] + f * (div[i] - div[i - 1])
    h1_start = head_h1(H_AFTER_TRANSITION)
    bars, d_rest = _head_bars(
        b[TH, i], b[Y, i], th_tr, th_tr * h1_start, ue_tr, ue[i], due_tr, due[i], div_tr, div[i],
        (1.0 - f) * ds, nu,
    )  # fmt: skip
    b_f = -ds * d_rest
    b_thtr = bars[0] + bars[1] * h1_start
    b_uetr = bars[2] - bars[6] * div_tr / ue_tr**2
    b_duetr = bars[4]
    b_divtr = bars[6] / ue_tr
    g[UE, i] += bars[3] - bars[7] * div[i] / ue[i] ** 2
    g[DIV, i] += bars[7] / ue[i]
    g[DUE, i] += bars[5]
    # the TRANSITION_FIELDS: (f, s = s₀ + f ds, θ, laminar H, ν l(λ) Ue / θ, ½ Cf(1.4) Ue²)
    b_f += ab[0] + ab[1] * ds
    b_thtr += ab[2]
    b_lamtr = ab[3] * shape_factor_slope(lam_tr)
    if th_tr > 0.0:
        l_v = thwaites_shear(lam_tr)
        b_lamtr += ab[4] * nu * shear_slope(lam_tr) * ue_tr / th_tr
        b_uetr += ab[4] * nu * l_v / th_tr
        b_thtr -= ab[4] * nu * l_v * ue_tr / th_tr**2
    re = ue_tr * th_tr / nu
    _, c_re = ludwieg_tillmann_partials(H_AFTER_TRANSITION, re)
    b_uetr += ab[5] * (0.5 * c_re * th_tr / nu * ue_tr**2 + ludwieg_tillmann(H_AFTER_TRANSITION, re) * ue_tr)
    b_thtr += ab[5] * 0.5 * c_re * ue_tr / nu * ue_tr**2
    # the interpolation to the point
    b_f += b_uetr * (ue[i] - ue[i - 1]) + b_duetr * (due[i] - due[i - 1]) + b_divtr * (div[i] - div[i - 1])
    for row, bar_ in ((UE, b_uetr), (DUE, b_duetr), (DIV, b_divtr)):
        g[row, i - 1] += bar_ * (1.0 - f)
        g[row, i] += bar_ * f
    if has_prev:
        b_f += b_thtr * (th_lam - th_prev) + b_lamtr * (lam - lam_prev)
        b_thprev, b_thlam = b_thtr * (1.0 - f), b_thtr * f
        b_lamprev, b_lam = b_lamtr * (1.0 - f), b_lamtr * f
        if th_prev > 0.0:
            b_thprev, b_lamprev, b_thlam, b_lam = _fraction_vjp(
                i, int(tape[i, 4]), b_f, s, ue, th_prev, th_lam, lam_prev, lam, amplification, lambda_sep,
                n_crit, nu, b_thprev, b_lamprev, b_thlam, b_lam, b, g,
            )  # fmt: skip
            b[T2, i - 1] += b_thprev / (2.0 * th_prev)
        b[T2, i - 1] += b_lamprev * due[i - 1] / nu
        g[DUE, i - 1] += b_lamprev * t2p / nu
    else:
        b_thlam, b_lam = b_thtr, b_lamtr
    if th_lam > 0.0:
        b[T2, i] += b_thlam / (2.0 * th_lam)
    b[T2, i] += b_lam * due[i] / nu
    g[DUE, i] += b_lam * t2 / nu


@numba.njit(cache=True)
def _fraction_vjp(
    i, reason, b_f, s, ue, th_prev, th_lam, lam_prev, lam, amplification, lambda_sep, n_crit, nu,
    b_thprev, b_lamprev, b_thlam, b_lam, b, g,
):  # fmt: skip
    """f = the crossing of the criterion's quantity, linear along the step, with its level
    (a trip's f is geometry): the bars of θ and λ at both ends, updated, and ñ's in ``b``."""
    if reason == BY_LAMINAR_SEPARATION:
        pb, pa = crossing_partials(lam_prev, lam, lambda_sep)
        b_lamprev += b_f * pb
        b_lam += b_f * pa
    elif reason == BY_MICHEL and i - 1 > 0 and s[i - 1] > 0.0:  # else g_prev was −inf: f = 1
        g_prev = ue[i - 1] * th_prev / nu - michel_re_theta(ue[i - 1] * s[i - 1] / nu)
        g_here = ue[i] * th_lam / nu - michel_re_theta(ue[i] * s[i] / nu)
        pb, pa = crossing_partials(g_prev, g_here, 0.0)
        b_thprev += b_f * pb * ue[i - 1] / nu
        g[UE, i - 1] += b_f * pb * (th_prev - michel_slope(ue[i - 1] * s[i - 1] / nu) * s[i - 1]) / nu
        b_thlam += b_f * pa * ue[i] / nu
        g[UE, i] += b_f * pa * (th_lam - michel_slope(ue[i] * s[i] / nu) * s[i]) / nu
    elif reason == BY_EN:
        pb, pa = crossing_partials(amplification[i - 1], amplification[i], n_crit)
        b[AMP, i - 1] += b_f * pb
        b[AMP, i] += b_f * pa
    return b_thprev, b_lamprev, b_thlam, b_lam


@numba.njit(cache=True)
def _laminar_step_vjp(i, s, ue, due, div, nu, tape, from_stagnation, rate_scale, b, g):
    """Where sample i's laminar θ² and ñ came from: ñ_i = ñ_{i−1} + ½ (rate_i + rate_prev) ds,
    and θ² by Thwaites' step from i − 1, or a fresh layer's A ν / (4 Ue' + 2 div)."""
    ds = s[i] - s[i - 1] if i > 0 else 0.0
    t2 = tape[i, 0]
    fresh = tape[i, 2] != 0.0
    continues = not fresh and i > 0 and np.isfinite(tape[i - 1, 0])
    if t2 > 0.0 and (b[AMP, i] != 0.0 or b[RATE, i] != 0.0):
        b[RATE, i] += 0.5 * ds * b[AMP, i]
        if continues and tape[i - 1, 0] > 0.0:  # the previous rate of this layer (0 at its start)
            b[RATE, i - 1] += 0.5 * ds * b[AMP, i]
        jac = np.empty(3)
        rate_partials(t2, due[i], ue[i], nu, jac)
        b[T2, i] += b[RATE, i] * jac[0]
        g[DUE, i] += b[RATE, i] * jac[1]
        g[UE, i] += b[RATE, i] * jac[2]
    if continues:
        b[AMP, i - 1] += b[AMP, i]
    if fresh:
        den = 4.0 * due[i] + 2.0 * div[i]
        if (i > 0 or from_stagnation) and den > 0.0:
            g_den = -b[T2, i] * THWAITES_A * nu / den**2  # θ² = A ν / (4 Ue' + 2 div)
            g[DUE, i] += 4.0 * g_den
            g[DIV, i] += 2.0 * g_den
        return
    if i == 0:
        return
    jac = np.empty(5)
    thwaites_step_partials(tape[i - 1, 0], ue[i - 1], ue[i], div[i - 1], div[i], ds, nu, rate_scale, jac)
    b[T2, i - 1] += b[T2, i] * jac[0]
    g[UE, i - 1] += b[T2, i] * jac[1]
    g[UE, i] += b[T2, i] * jac[2]
    g[DIV, i - 1] += b[T2, i] * jac[3]
    g[DIV, i] += b[T2, i] * jac[4]
