"""One strip's boundary layer from its attachment point to separation or its end.

docs/boundary_layer.md sections 12.1–12.4.

Laminar (Thwaites, :mod:`.laminar`) until the first of: the trip, laminar separation
(λ < λ_sep: a separation bubble forces transition), or the transition criterion (Michel's,
or the e^N envelope reaching N_crit, :mod:`.transition`); then turbulent (Head,
:mod:`.turbulent`) with θ continuous and H = 1.4, until H exceeds H_sep (turbulent
separation) or the strip ends. The transition is located inside the step of samples where
it fires (the criterion's quantity interpolated linearly along the step) and the turbulent
layer starts there; the separation likewise (``at_end``). Placed at the sample instead, it
lags by up to a step: the drag then jumps as it moves by a sample, and the fairing's total
came out 2.2 % low at the default spacing (docs/boundary_layer.md, "Continuity").
Samples after a turbulent separation are marked separated,
and so are the samples in the last panel of a strip that ends at a rear stagnation point
with its layer still attached: no layer reaches that point attached, and the momentum
deficit is counted where the separated panel begins (:mod:`.drag`). A separation inside the
last panel of a strip (the inviscid trailing edge's deceleration), or, on a strip that ends at
a rear stagnation point, within its closing stretch (the last ``tail_fraction`` of its
streamwise extent, where the potential flow falls towards that point while the real one,
displaced by the thick layer and its wake, does not), is the layer reaching the body's end,
not an early separation.

Attachment lines: a strip that runs into a junction (the hull's keel line meeting the fin's
leading edge) goes on along the attachment line of the part it meets, where the flow
spreads fast. There a new layer starts, whatever came before (the old one leaves the surface
as the junction's horseshoe vortex): where the strip spreads by more than e over a panel
(div_S V · width > Ue) and the laminar attachment-line value θ² = 0.45 ν / (4 Ue' + 2 div_S V)
is below a quarter of the current θ², the march restarts laminar from it. On an ordinary
stretch of surface the spreading is far weaker, and a laminar layer is never restarted.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np

from .laminar import THWAITES_A, stagnation_theta2, thwaites_shape_factor, thwaites_shear, thwaites_step
from .settings import ViscousSettings
from .strips import Strip
from .transition import amplification_rate, michel_re_theta
from .turbulent import H_AFTER_TRANSITION, head_h1, head_h_of_h1, head_step, ludwieg_tillmann

#: per-sample states
UNKNOWN, LAMINAR, TURBULENT, SEPARATED = 0, 1, 2, 3
STATE_NAMES = ("unknown", "laminar", "turbulent", "separated")
#: why the layer became turbulent
NO_TRANSITION, BY_MICHEL, BY_EN, BY_TRIP, BY_LAMINAR_SEPARATION = 0, 1, 2, 3, 4
TRANSITION_REASONS = ("none", "michel", "e^N", "trip", "laminar separation")
#: transition modes of :func:`march_layer`
MODE_MICHEL, MODE_EN = 0, 1
#: a fresh layer starts where div_S V · width / Ue exceeds this ...
ATTACHMENT_SPREADING = 1.0
#: ... and the attachment-line θ is below this fraction of the current θ
ATTACHMENT_THINNING = 0.5


@numba.njit(cache=True)
def _transition_here(i, s, ue, theta, re_x, n_amp, x, mode, n_crit, trip_s, trip_x, lam, lambda_sep, nu):
    if s[i] >= trip_s or x[i] >= trip_x:
        return BY_TRIP
    if lam < lambda_sep:
        return BY_LAMINAR_SEPARATION
    if mode == MODE_MICHEL:
        if re_x > 0.0 and ue[i] * theta / nu >= michel_re_theta(re_x):
            return BY_MICHEL
    elif n_amp >= n_crit:
        return BY_EN
    return NO_TRANSITION


@numba.njit(cache=True)
def _michel_margin(ue, theta, s, nu):
    """Re_θ − Re_θ,tr(Re_x) of Michel's criterion (≥ 0: transition), −inf before any run."""
    re_x = ue * s / nu
    if re_x <= 0.0 or theta <= 0.0:
        return -np.inf
    return ue * theta / nu - michel_re_theta(re_x)


@numba.njit(cache=True)
def _crossing(before, after, level):
    """Where in [0, 1] a quantity linear from ``before`` to ``after`` crosses ``level``
    (clipped; 1 when it does not change or was not finite before)."""
    if not np.isfinite(before) or before == after:
        return 1.0
    return min(max((level - before) / (after - before), 0.0), 1.0)


@numba.njit(cache=True)
def _transition_fraction(
    why, i, s, x, trip_s, trip_x, lam_prev, lam, lambda_sep, g_prev, g, amp_prev, amp, n_crit
):
    """The laminar share f of the step from sample i − 1 to i, by the criterion that fired:
    the criterion's quantity interpolated linearly along the step (module docstring)."""
    if why == BY_TRIP:
        f = 1.0
        if s[i] >= trip_s:
            f = min(f, _crossing(s[i - 1], s[i], trip_s))
        if x[i] >= trip_x:
            f = min(f, _crossing(x[i - 1], x[i], trip_x))
        return f
    if why == BY_LAMINAR_SEPARATION:
        return _crossing(lam_prev, lam, lambda_sep)
    if why == BY_MICHEL:
        return _crossing(g_prev, g, 0.0)
    return _crossing(amp_prev, amp, n_crit)


@numba.njit(cache=True)
def _restarts_here(th, ue, due, div, width, nu):
    """θ² of a fresh layer where the strip crosses an attachment line, or −1 (module docstring)."""
    rate = 4.0 * due + 2.0 * div
    if rate <= 0.0 or div * width < ATTACHMENT_SPREADING * ue:
        return -1.0
    theta2 = THWAITES_A * nu / rate
    return theta2 if theta2 < (ATTACHMENT_THINNING * th) ** 2 else -1.0


#: what :func:`march_layer` records at the transition point (``at_transition``)
TRANSITION_FIELDS = ("fraction", "arc_length", "theta", "shape_laminar", "shear_laminar", "shear_turbulent")

#: what :func:`solve_strip_layer` records where the layer leaves the surface (``at_end``)
END_FIELDS = ("fraction", "arc_length", "theta", "shape", "shear", "speed", "spreading")


#: θ at the end of a separating step is taken no larger than this multiple of θ before it
END_THETA_GROWTH = 2.0


def _layer_between(strip: Strip, theta, shape, i: int, f: float, shear: float) -> tuple:
    """END_FIELDS at the fraction f of the step from sample i − 1 to i (linear in each field).

    θ at sample i is no layer's where the flow separates within the step: Head's equations
    are integrated through H = h_sep there, and in a sharp deceleration (the keel's junction
    at 4° leeway: Ue 4.2 → 1.9 m/s over one step) θ grows by ten orders of magnitude. It is
    capped at END_THETA_GROWTH times θ at sample i − 1 (a step is a third of a panel).
    """

    def at(values) -> float:
        return float(values[i - 1] + f * (values[i] - values[i - 1]))

    th = theta[i - 1] + f * (min(END_THETA_GROWTH * theta[i - 1], theta[i]) - theta[i - 1])  # NaN: the cap
    return (f, at(strip.arc_length), float(th), at(shape), shear, at(strip.speeds), at(strip.spreading))


@numba.njit(cache=True)
def _turbulent_from(f, i, th_prev, th, lam_prev, lam, s, ue, due, div, nu, at_transition):
    """(θ, θ H1) at sample i of a turbulent layer that started at the fraction f of the step
    from sample i − 1 (the laminar layer interpolated to that point: θ continuous, H = 1.4),
    and the layer at that point in ``at_transition`` (TRANSITION_FIELDS)."""
    ds = s[i] - s[i - 1]
    th_tr = th_prev + f * (th - th_prev) if np.isfinite(lam_prev) else th
    lam_tr = lam_prev + f * (lam - lam_prev) if np.isfinite(lam_prev) else lam
    ue_tr = ue[i - 1] + f * (ue[i] - ue[i - 1])
    due_tr = due[i - 1] + f * (due[i] - due[i - 1])
    div_tr = div[i - 1] + f * (div[i] - div[i - 1])
    at_transition[0] = f
    at_transition[1] = s[i - 1] + f * ds
    at_transition[2] = th_tr
    at_transition[3] = thwaites_shape_factor(lam_tr)
    at_transition[4] = nu * thwaites_shear(lam_tr) * ue_tr / th_tr if th_tr > 0.0 else 0.0  # ½ Cf Ue²
    at_transition[5] = 0.5 * ludwieg_tillmann(H_AFTER_TRANSITION, ue_tr * th_tr / nu) * ue_tr * ue_tr
    return head_step(
        th_tr,
        th_tr * head_h1(H_AFTER_TRANSITION),
        ue_tr,
        ue[i],
        due_tr,
        due[i],
        div_tr / ue_tr,
        div[i] / ue[i],
        (1.0 - f) * ds,
        nu,
    )


@numba.njit(cache=True)
def march_layer(
    s,
    ue,
    due,
    div,
    x,
    width,
    nu,
    from_stagnation,
    mode,
    n_crit,
    trip_s,
    trip_x,
    lambda_sep,
    h_sep,
    theta,
    shape,
    cf,
    state,
    amplification,
    at_transition,
    at_separation,
    tape,
):
    """Integrate the layer along one strip.

    Parameters
    ----------
    s (n,) [m] arc length from the attachment end; ue (n,) [m/s] edge speed (> 0);
    due (n,) [1/s] smoothed dUe/ds; div (n,) [1/s] div_S V; x (n,) [m] streamwise coordinate;
    width (n,) [m] the local panel size; nu [m²/s]; from_stagnation: the strip starts at an
    attachment point; mode MODE_MICHEL or MODE_EN; n_crit; trip_s [m] and trip_x [m]
    (inf: none); lambda_sep; h_sep.
    theta, shape, cf, amplification (n,) float and state (n,) int8: filled.
    at_transition (TRANSITION_FIELDS,) float: filled with the layer at its transition point
    (``TRANSITION_FIELDS``; NaN without a transition); at_separation (1,) float: filled
    with H at the first separated sample before it is clipped to h_sep (NaN: none).
    tape (n, 5) float: filled with what the drag gradient's reverse sweep needs
    (:mod:`.layer_vjp`): the laminar θ² marched to each sample (NaN where the layer is not
    laminar there; at the transition sample the laminar value before the turbulent start),
    θ H1 of the turbulent layer (NaN where none), 1 where a fresh laminar layer starts (at
    the strip's start and at an attachment line) else 0, and at each transition sample the
    laminar share of its step and the criterion that fired (NaN elsewhere).

    Returns
    -------
    (i_transition, transition_reason, i_separation, n_restarts): the sample indices of the
    last layer (−1: none) and how often a fresh layer started at an attachment line.
    """
    n = len(s)
    now = LAMINAR
    theta2 = stagnation_theta2(due[0], div[0], nu) if from_stagnation else 0.0
    th, y = np.sqrt(theta2), 0.0
    i_tr, reason, i_sep, restarts = -1, NO_TRANSITION, -1, 0
    rate_prev, n_amp = 0.0, 0.0
    lam_prev, g_prev, amp_prev, th_prev = np.nan, -np.inf, 0.0, 0.0
    at_transition[:] = np.nan
    at_separation[:] = np.nan
    tape[:] = np.nan
    tape[:, 2] = 0.0
    tape[0, 2] = 1.0
    for i in range(n):
        ds = s[i] - s[i - 1] if i > 0 else 0.0
        if i > 0 and now == LAMINAR:
            theta2 = thwaites_step(theta2, ue[i - 1], ue[i], div[i - 1], div[i], ds, nu)
            th = np.sqrt(max(theta2, 0.0))
        elif i > 0 and now == TURBULENT:
            th, y = head_step(
                th, y, ue[i - 1], ue[i], due[i - 1], due[i], div[i - 1] / ue[i - 1], div[i] / ue[i], ds, nu
            )
        if now != LAMINAR:
            fresh = _restarts_here(th, ue[i], due[i], div[i], width[i], nu)
            if fresh > 0.0:
                now, theta2, th, n_amp, rate_prev = LAMINAR, fresh, np.sqrt(fresh), 0.0, 0.0
                i_tr, reason, i_sep = -1, NO_TRANSITION, -1
                lam_prev, g_prev, amp_prev = np.nan, -np.inf, 0.0
                at_transition[:] = np.nan
                at_separation[:] = np.nan
                restarts += 1
                tape[i, 2] = 1.0
        if now == LAMINAR:
            tape[i, 0] = theta2
            lam = theta2 * due[i] / nu
            h = thwaites_shape_factor(lam)
            theta[i], shape[i], state[i] = th, h, LAMINAR
            cf[i] = 2.0 * nu * thwaites_shear(lam) / (ue[i] * th) if th > 0.0 else 0.0
            if mode == MODE_EN and th > 0.0:
                rate = amplification_rate(h, th, ue[i] * th / nu)
                n_amp += 0.5 * (rate + rate_prev) * ds
                rate_prev = rate
            amplification[i] = n_amp
            if i > 0 and th > 0.0:
                why = _transition_here(
                    i,
                    s,
                    ue,
                    th,
                    ue[i] * s[i] / nu,
                    n_amp,
                    x,
                    mode,
                    n_crit,
                    trip_s,
                    trip_x,
                    lam,
                    lambda_sep,
                    nu,
                )
                g = _michel_margin(ue[i], th, s[i], nu)
                if why != NO_TRANSITION:
                    # located inside the step only where a layer reaches its start (θ > 0 there)
                    f = 1.0
                    if th_prev > 0.0 and np.isfinite(lam_prev):
                        f = _transition_fraction(
                            why,
                            i,
                            s,
                            x,
                            trip_s,
                            trip_x,
                            lam_prev,
                            lam,
                            lambda_sep,
                            g_prev,
                            g,
                            amp_prev,
                            n_amp,
                            n_crit,
                        )
                    now, i_tr, reason = TURBULENT, i, why
                    tape[i, 3], tape[i, 4] = f, why
                    th, y = _turbulent_from(
                        f, i, th_prev, th, lam_prev, lam, s, ue, due, div, nu, at_transition
                    )
                    h = head_h_of_h1(y / th)
                    theta[i], shape[i], state[i] = th, h, TURBULENT
                    cf[i] = ludwieg_tillmann(h, ue[i] * th / nu)
                    tape[i, 1] = y
                    continue
                lam_prev, g_prev, amp_prev, th_prev = lam, g, n_amp, th
            else:
                lam_prev, th_prev = lam, th
            continue
        amplification[i] = n_amp
        theta[i] = th
        if now == TURBULENT:
            tape[i, 1] = y
            h = head_h_of_h1(y / th)
            if h >= h_sep:
                now, i_sep = SEPARATED, i
                at_separation[0] = h
            else:
                shape[i], cf[i], state[i] = h, ludwieg_tillmann(h, ue[i] * th / nu), TURBULENT
        if now == SEPARATED:
            shape[i], cf[i], state[i] = h_sep, 0.0, SEPARATED
    if n > 1 and cf[0] == 0.0 and state[0] == LAMINAR:
        cf[0] = cf[1]
    return i_tr, reason, i_sep, restarts


@dataclass(frozen=True, eq=False)
class MarchRecord:
    """What :func:`march_layer` did on one strip, before :func:`solve_strip_layer` applies the
    rear-stagnation rule: its tape, its states and Cf, its transition (sample, reason code,
    the TRANSITION_FIELDS) and its turbulent separation (sample, H there before the clip)."""

    tape: np.ndarray
    state: np.ndarray
    cf: np.ndarray
    transition_index: int
    transition_reason: int
    at_transition: np.ndarray
    separation_index: int
    separation_shape: float


@dataclass(frozen=True, eq=False)
class StripLayer:
    """The boundary layer along one strip.

    Attributes
    ----------
    strip : Strip
    theta : (n,) float [m], momentum thickness θ
    shape_factor : (n,) float, H = δ*/θ
    cf : (n,) float, skin-friction coefficient τ_w / (½ ρ Ue²) (0 where separated)
    state : (n,) int8, LAMINAR, TURBULENT or SEPARATED
    amplification : (n,) float, ñ of the e^N envelope (0 with Michel's criterion)
    transition_index : int, first turbulent sample, or −1
    transition_reason : str, one of TRANSITION_REASONS
    separation_index : int, first separated sample (turbulent separation), or −1
    n_restarts : int, fresh layers started at attachment lines (module docstring); the
        indices above belong to the last one
    record : MarchRecord, the march as it ran, before the rear-stagnation rule (what the
        drag gradient's reverse sweep retraces, :mod:`.layer_vjp`)
    at_end : (len(END_FIELDS),) float, the layer where it leaves the surface inside the step
        before ``separation_index`` (NaN where it does not): the attached share of that step,
        s, θ, H, ½ Cf Ue², Ue and the spreading h there (:func:`solve_strip_layer`)
    at_transition : (len(TRANSITION_FIELDS),) float, the layer at the transition point inside
        the step before ``transition_index`` (NaN without one): the laminar share of that
        step, s, θ, the laminar H and the wall shear over density ½ Cf Ue² of the laminar and
        of the turbulent layer there
    separates_at_end : the separation lies in the strip's last panel or in the closing stretch
        before its rear stagnation point (module docstring: the body's end, not an early one)
    """

    strip: Strip
    theta: np.ndarray
    shape_factor: np.ndarray
    cf: np.ndarray
    state: np.ndarray
    amplification: np.ndarray
    transition_index: int
    transition_reason: str
    separation_index: int
    n_restarts: int = 0
    separates_at_end: bool = False
    at_transition: np.ndarray = field(default_factory=lambda: np.full(len(TRANSITION_FIELDS), np.nan))
    at_end: np.ndarray = field(default_factory=lambda: np.full(len(END_FIELDS), np.nan))
    record: MarchRecord | None = field(default=None, repr=False)

    @property
    def end_index(self) -> int:
        """The last attached sample."""
        return self.separation_index - 1 if self.separation_index > 0 else self.strip.n_samples - 1

    @property
    def separates_early(self) -> bool:
        """The layer separates before the strip ends (its drag share is then a lower bound)."""
        return self.separation_index >= 0 and not self.separates_at_end

    @property
    def transition_fraction(self) -> float:
        """The laminar share of the step that ends at ``transition_index`` (NaN: none)."""
        return float(self.at_transition[0])

    @property
    def transition_point(self) -> np.ndarray | None:
        """(3,) [m]: where the layer becomes turbulent, inside the step before
        ``transition_index`` (None without a transition)."""
        return _point_in_step(self.strip.points, self.transition_index, self.transition_fraction)

    @property
    def separation_point(self) -> np.ndarray | None:
        """(3,) [m]: where the layer leaves the surface, inside the step before
        ``separation_index`` where it was located (``at_end``), else at that sample (None: it
        does not)."""
        return _point_in_step(self.strip.points, self.separation_index, float(self.at_end[0]))


def _point_in_step(points: np.ndarray, i: int, f: float) -> np.ndarray | None:
    """The point at the fraction f of the step from sample i − 1 to i (sample i where f is NaN;
    None where i < 0: no such point)."""
    if i < 0:
        return None
    return points[i] if i == 0 or not np.isfinite(f) else points[i - 1] + f * (points[i] - points[i - 1])


def last_panel_start(strip: Strip) -> int:
    """The first sample of the strip's last panel (at least 1)."""
    last = strip.panel_idx
    k = strip.n_samples - 1
    while k > 1 and last[k - 1] == last[-1]:
        k -= 1
    return k


def ends_at_rear_stagnation(strip: Strip, march_separation: int) -> bool:
    """The rear-stagnation rule applies (:func:`solve_strip_layer`): the strip ends at a rear
    stagnation point and the march did not separate before its last panel."""
    k = last_panel_start(strip)
    return (
        strip.end_reason == "stagnation"
        and (march_separation < 0 or march_separation >= k)
        and strip.n_samples > 2
    )


def solve_strip_layer(
    strip: Strip, settings: ViscousSettings, trip_x: float = np.inf, entry_fraction=None
) -> StripLayer:
    """The layer along ``strip`` (``trip_x`` [m]: the streamwise coordinate of a trip).

    ``entry_fraction(strip, k)``: where in [0, 1] along the step from sample k − 1 to k the
    strip enters the panel of its sample k (None: at k). Where the layer leaves the surface
    inside a step, the point is located there and the layer interpolated to it (``at_end``),
    so the drag moves continuously with it: a turbulent separation where H, linear along
    the step, reaches h_sep; the rear-stagnation rule's separation where the strip enters the
    last panel.
    """
    n = strip.n_samples
    theta, shape, cf, amp = (np.zeros(n) for _ in range(4))
    state = np.zeros(n, dtype=np.int8)
    at_transition = np.empty(len(TRANSITION_FIELDS))
    at_separation = np.empty(1)
    tape = np.empty((n, 5))
    trip_s = np.inf if settings.trip_arc_length_m is None else settings.trip_arc_length_m
    mode = MODE_EN if settings.transition == "en" else MODE_MICHEL
    i_tr, reason, i_sep, restarts = march_layer(
        strip.arc_length,
        strip.speeds,
        strip.speed_slopes,
        strip.divergence,
        strip.streamwise,
        strip.widths,
        settings.nu_m2_s,
        strip.start_reason == "stagnation",
        mode,
        float(settings.n_crit),
        float(trip_s),
        float(trip_x),
        settings.lambda_separation,
        settings.h_separation,
        theta,
        shape,
        cf,
        state,
        amp,
        at_transition,
        at_separation,
        tape,
    )
    record = MarchRecord(
        tape,
        state.copy(),
        cf.copy(),
        int(i_tr),
        int(reason),
        at_transition.copy(),
        int(i_sep),
        float(at_separation[0]),
    )
    k = last_panel_start(strip)
    at_end = np.full(len(END_FIELDS), np.nan)
    if ends_at_rear_stagnation(strip, i_sep):
        # No layer reaches a rear stagnation point attached: it separates where the strip
        # enters the last panel (a separation inside that panel comes too late to count).
        f = 1.0 if entry_fraction is None else float(entry_fraction(strip, k))
        shear = 0.5 * cf[k - 1 : k + 1] * strip.speeds[k - 1 : k + 1] ** 2
        at_end[:] = _layer_between(strip, theta, shape, k, f, shear[0] + f * (shear[1] - shear[0]))
        state[k:], cf[k:], i_sep = SEPARATED, 0.0, k
        if i_tr >= k:
            # a transition at or past the entry lies in the separated panel: there is none on
            # the attached surface (the last layer stays laminar up to the entry)
            i_tr, reason = -1, NO_TRANSITION
            at_transition[:] = np.nan
    elif i_sep > 0 and np.isfinite(at_separation[0]):
        f = _crossing(shape[i_sep - 1], at_separation[0], settings.h_separation)
        at_end[:] = _layer_between(strip, theta, shape, i_sep, f, 0.0)
        at_end[3] = settings.h_separation
        ue, th = at_end[5], at_end[2]
        at_end[4] = 0.5 * ludwieg_tillmann(settings.h_separation, ue * th / settings.nu_m2_s) * ue * ue
    x = strip.streamwise
    closing = x[-1] - settings.tail_fraction * (x[-1] - x[0])
    ends_there = n > 2 and (
        i_sep >= k or (strip.end_reason == "stagnation" and i_sep >= 0 and x[i_sep] >= closing)
    )
    return StripLayer(
        strip,
        theta,
        shape,
        cf,
        state,
        amp,
        int(i_tr),
        TRANSITION_REASONS[reason],
        int(i_sep),
        int(restarts),
        ends_there,
        at_transition,
        at_end,
        record,
    )
