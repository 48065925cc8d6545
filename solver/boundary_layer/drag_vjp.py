"""Reverse mode of one flow's drag estimate along its frozen strips (docs/boundary_layer.md section 12.6).

:func:`drag_bars` returns the derivative of CD_total, CD_friction or the laminar fraction of
a :class:`.drag.ViscousResult` with respect to the panel method's surface velocity V (N, 3)
and the panel areas, with the strips' paths held (:mod:`.frozen_paths`: every sample keeps its
triangle, barycentric coordinates and arc length). The adjoint of the flow solution then
carries the velocity's bars to the control points (:mod:`solver.drag_gradient`).

Backwards through what the estimate does forwards:

    V → the triangulation's corner field → Ue, div_S V at the samples → smoothed dUe/ds
      → the march (:mod:`.layer_vjp`) and the spreading h → the tube form factors R and the
      located ends → the panel sums and the fill of uncrossed panels → CD

Held as the forward pass took them: the strips, which panels are crossed and their states
(the vote of laminar, turbulent and separated samples), the tubes, the clips (R ≥ 1, the
speed floor 1e-6 max Ue), every decision of the march; and, as the frozen paths hold them,
the samples' arc lengths, a trip's station and the entry fraction of a rear-stagnation end
(:mod:`.frozen_paths`; where the rule applies on a moved shape but did not on the paths, the
entry found on the new mesh is a discrete switch, not differentiated). Differentiated
besides V: the panel areas (``area_bar``) and the triangulation's geometry at fixed V (its
∇λ, normals and corner weights: the nodes' bars).
"""

from __future__ import annotations

from typing import Literal

import numba
import numpy as np

from ..mesh import PanelMesh, normalise_symmetry
from .drag import LAMINAR, SEPARATED, TURBULENT, ViscousResult, _tube_deficit, fill_sweeps, sample_rows
from .laminar import inverse_speed_integral
from .layer_vjp import crossing_partials, ludwieg_tillmann_partials, march_vjp
from .march import END_THETA_GROWTH, StripLayer, ends_at_rear_stagnation, last_panel_start
from .settings import ViscousSettings
from .strip_samples import slope_windows, window_centre
from .strips import Strip
from .tracing import _PLANE_AXIS, SurfaceTriangulation, triangulate_flow
from .triangles import mesh_triangles
from .turbulent import ludwieg_tillmann

Quantity = Literal["cd_total", "cd_friction", "laminar_fraction"]


def drag_bars(
    mesh: PanelMesh,
    result: ViscousResult,
    velocity,
    v_inf,
    settings: ViscousSettings,
    *,
    symmetry=(),
    body_symmetry=None,
    quantity: Quantity = "cd_total",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(∂q/∂V (N, 3), ∂q/∂S (N,), ∂q/∂(mesh nodes) (n_nodes, 3)) of the quantity q of
    ``result`` (module docstring): the nodes' bars are those of the triangulation (its ∇λ,
    normals and corner weights) at fixed V and S.

    ``result`` is the estimate of ``velocity`` (N, 3) on ``mesh`` with freestream ``v_inf``
    (:func:`.drag.estimate_viscous_drag` or :func:`.frozen_paths.estimate_on_paths`);
    ``symmetry``, ``body_symmetry`` as there.
    """
    if quantity not in ("cd_total", "cd_friction", "laminar_fraction"):
        raise ValueError(f"quantity must be cd_total, cd_friction or laminar_fraction; got {quantity!r}.")
    velocity = np.real(np.asarray(velocity, dtype=float))
    v_inf = np.real(np.asarray(v_inf, dtype=float))
    speed = float(np.linalg.norm(v_inf))
    axis = v_inf / speed
    planes = normalise_symmetry(symmetry)
    body = planes if body_symmetry is None else normalise_symmetry(body_symmetry)
    n = mesh.n_panels
    v_bar = np.zeros((n, 3))
    area_bar = np.zeros(n)
    layers = result.layers
    if not layers:
        return v_bar, area_bar, np.zeros((mesh.n_nodes, 3))
    rows = sample_rows(layers, speed)
    p, w = rows.panel, rows.weight
    s0 = np.bincount(p, weights=w, minlength=n)
    s4 = np.bincount(p, weights=w * rows.shear, minlength=n)
    s5 = np.bincount(p, weights=w * (rows.state == LAMINAR), minlength=n)
    shr = np.bincount(p, weights=w * rows.shear * rows.form, minlength=n)
    has = s0 > 0
    safe = np.where(has, s0, 1.0)
    sweeps = fill_sweeps(mesh, has)
    means = np.vstack(
        [np.where(has, s4 / safe, 0.0), np.where(has, shr / safe, 0.0), np.where(has, s5 / safe, 0.0)]
    )
    filled = _fill(means, sweeps)
    state = result.panels.state
    live = (state == LAMINAR) | (state == TURBULENT)
    norms = np.linalg.norm(velocity, axis=1)
    unit = velocity / np.where(norms > 0, norms, 1.0)[:, None]
    along = unit @ axis
    area = mesh.areas
    scale = 2 ** len(body) / (speed**2 * result.s_ref_m2)
    bar = np.zeros_like(filled)  # bars of the filled (shear, shear R, laminar share)
    if quantity == "laminar_fraction":
        wetted = float(area.sum())
        bar[2] = area / wetted
        area_bar += filled[2] / wetted - result.laminar_fraction / wetted
    else:
        tau, tau_r = filled[0], filled[1]
        # the panel's ½ Cf Ue² R with R = max(R, 1): max(shear R, shear) where the shear is > 0
        if quantity == "cd_total":
            takes_r = (tau > 0) & (tau_r >= tau)
            value = np.where(takes_r, tau_r, tau)
        else:
            takes_r = np.zeros(n, dtype=bool)
            value = tau
        weight = np.where(live, 2.0 * scale, 0.0)
        bar[1] = np.where(takes_r, weight * area * along, 0.0)
        bar[0] = np.where(takes_r, 0.0, weight * area * along)
        area_bar += weight * along * value
        along_bar = weight * area * value
        v_bar += (
            along_bar[:, None]
            * (axis[None, :] - along[:, None] * unit)
            / np.where(norms > 0, norms, 1.0)[:, None]
        )
    bar = _unfill(bar, sweeps)
    bar[:, ~has] = 0.0
    s4_bar = bar[0] / safe
    shr_bar = bar[1] / safe
    s5_bar = bar[2] / safe
    s0_bar = -(bar[0] * means[0] + bar[1] * means[1] + bar[2] * means[2]) / safe
    # --- the rows ---------------------------------------------------------------------------
    w_bar = (
        s0_bar[p]
        + rows.shear * s4_bar[p]
        + rows.shear * rows.form * shr_bar[p]
        + (rows.state == LAMINAR) * s5_bar[p]
    )
    shear_bar_rows = w * (s4_bar[p] + rows.form * shr_bar[p])
    form_bar_rows = w * rows.shear * shr_bar[p]
    n_layers, n_joined = len(layers), rows.n_samples
    shear_bar = np.bincount(rows.shear_source, weights=shear_bar_rows, minlength=n_joined + 3 * n_layers)
    form_bar = np.bincount(rows.form_source, weights=form_bar_rows, minlength=n_joined)
    moved = rows.place_source >= 0
    place_bar = np.bincount(
        rows.place_source[moved], weights=w_bar[moved] * rows.weight_slope[moved], minlength=2 * n_layers
    )
    # --- every strip, back to its samples' Ue and div_S V -------------------------------------
    geometry = mesh_triangles(mesh)
    tri = triangulate_flow(mesh, velocity, planes, settings.step_fraction)
    corner_v_bar = np.zeros_like(tri.corner_velocity)
    corner_div_bar = np.zeros_like(tri.corner_divergence)
    normal_bar = np.zeros_like(tri.tri_normals)
    for k, (layer, start) in enumerate(zip(layers, rows.starts)):
        m = layer.strip.n_samples
        ue_bar, div_bar = _strip_vjp(
            layer,
            settings,
            speed,
            shear_bar[start : start + m],
            form_bar[start : start + m],
            tau_bars=(
                shear_bar[n_joined + k],
                shear_bar[n_joined + n_layers + k],
                shear_bar[n_joined + 2 * n_layers + k],
            ),
            place_bars=(place_bar[k], place_bar[n_layers + k]),
        )
        _sample_fields_vjp(layer.strip, tri, ue_bar, div_bar, corner_v_bar, corner_div_bar, normal_bar)
    field_bar, node_bar = _corner_fields_vjp(
        mesh, geometry, tri, velocity, planes, corner_v_bar, corner_div_bar, normal_bar
    )
    return v_bar + field_bar, area_bar, node_bar


def _fill(values: np.ndarray, sweeps) -> np.ndarray:
    values = values.copy()
    for todo, nbr, ok, count in sweeps:
        values[:, todo] = np.einsum("kpj,pj->kp", values[:, nbr], ok) / count
    return values


def _unfill(bar: np.ndarray, sweeps) -> np.ndarray:
    """The transpose of :func:`_fill`: a filled panel's bar goes to the neighbours it averaged."""
    bar = bar.copy()
    for todo, nbr, ok, count in reversed(sweeps):
        share = bar[:, todo] / count  # (k_rows, n_todo)
        bar[:, todo] = 0.0
        for j in range(nbr.shape[1]):
            np.add.at(bar.T, nbr[:, j], (share * ok[:, j]).T)  # bar.T: a view, added in place
    return bar


def _strip_vjp(
    layer: StripLayer,
    settings: ViscousSettings,
    speed: float,
    shear_bar: np.ndarray,
    form_bar: np.ndarray,
    tau_bars: tuple[float, float, float],
    place_bars: tuple[float, float],
) -> tuple[np.ndarray, np.ndarray]:
    """Bars on one strip's Ue and div_S V from those on its samples' ½ Cf Ue², their tube
    form factors, the transition's and the end's ½ Cf Ue² and the two points' s."""
    st = layer.strip
    rec = layer.record
    if rec is None:
        raise ValueError("this layer carries no march record: solve it with solve_strip_layer.")
    n = st.n_samples
    ue, s = st.speeds, st.arc_length
    nu = settings.nu_m2_s
    cf_final = layer.cf
    attached = layer.state != SEPARATED
    theta_bar, shape_bar, cf_bar, h_bar, ue_bar = (np.zeros(n) for _ in range(5))
    at_tr_bar, at_end_bar = np.zeros(6), np.zeros(7)
    # ½ Cf Ue² of the samples (Cf is 0, a constant, where the layer is separated)
    cf_bar += np.where(attached, 0.5 * ue * ue * shear_bar, 0.0)
    ue_bar += np.where(attached, cf_final * ue * shear_bar, 0.0)
    at_tr_bar[4] += tau_bars[0]
    at_tr_bar[5] += tau_bars[1]
    at_end_bar[4] += tau_bars[2]
    at_tr_bar[1] += place_bars[0]
    at_end_bar[1] += place_bars[1]
    _tube_vjp(layer, speed, form_bar, theta_bar, shape_bar, cf_bar, ue_bar, h_bar, at_tr_bar, at_end_bar)
    cf_bar = np.where(attached, cf_bar, 0.0)
    separation_shape_bar = _end_vjp(
        layer, settings, rec, at_end_bar, theta_bar, shape_bar, cf_bar, ue_bar, h_bar
    )
    div_bar = np.zeros(n)
    _spreading_vjp(st, h_bar, ue_bar, div_bar)
    due_bar = np.zeros(n)
    if not np.all(np.isfinite(layer.at_transition)):
        at_tr_bar[:] = 0.0
    march_vjp(
        s,
        ue,
        st.speed_slopes,
        st.divergence,
        nu,
        st.start_reason == "stagnation",
        settings.lambda_separation,
        float(settings.n_crit),
        layer.theta,
        layer.amplification,
        rec.tape,
        rec.state,
        layer.transition_index,
        rec.separation_index,
        theta_bar,
        shape_bar,
        cf_bar,
        at_tr_bar,
        separation_shape_bar,
        ue_bar,
        due_bar,
        div_bar,
    )
    smoothed_slopes_vjp(s, st.widths, due_bar, ue_bar)
    floor = ue <= ue.max() * 1e-6 * (1.0 + 1e-12)  # the speed floor holds Ue there
    ue_bar[floor] = 0.0
    return ue_bar, div_bar


def _deficit_partials(
    theta: float, ue: float, shape: float, h: float, speed: float
) -> tuple[float, float, float, float]:
    """∂(U² θ∞ h)/∂(θ, Ue, H, h) of :func:`.drag._tube_deficit`."""
    power = (ue / speed) ** (0.5 * (shape + 1.0))
    d = theta * ue * ue * power * h
    return (
        ue * ue * power * h,
        theta * h * power * ue * (2.0 + 0.5 * (shape + 1.0)),
        0.5 * d * np.log(ue / speed),
        theta * ue * ue * power,
    )


def _tube_vjp(
    layer, speed, form_bar, theta_bar, shape_bar, cf_bar, ue_bar, h_bar, at_tr_bar, at_end_bar
) -> None:
    """Reverse of :func:`.drag._tube_form_factors` (the same tubes, ends and clips)."""
    st = layer.strip
    s, ue, h, cf = st.arc_length, st.speeds, st.spreading, layer.cf
    theta, shape, state = layer.theta, layer.shape_factor, layer.state
    n = st.n_samples
    i_tr, at_tr, at_end = layer.transition_index, layer.at_transition, layer.at_end
    f_tr = at_tr[0]
    sep, end_index = layer.separation_index, layer.end_index
    sh = 0.5 * cf * ue * ue * h
    steps = np.zeros(n)  # the friction of each step into sample i
    steps[1:] = 0.5 * (sh[1:] + sh[:-1]) * np.diff(s)
    has_tr = i_tr >= 1 and np.isfinite(f_tr)
    if has_tr:
        i = i_tr
        h_tr = h[i - 1] + f_tr * (h[i] - h[i - 1])
        ds = s[i] - s[i - 1]
        steps[i] = (
            0.5 * (sh[i - 1] + at_tr[4] * h_tr) * f_tr * ds
            + 0.5 * (at_tr[5] * h_tr + sh[i]) * (1.0 - f_tr) * ds
        )
    friction = np.cumsum(steps)
    sh_bar = np.zeros(n)
    a = 0
    while a < n:
        b = a + 1
        while b < n and not (state[b] == LAMINAR and state[b - 1] != LAMINAR):
            b += 1
        live = np.nonzero(state[a:b] != SEPARATED)[0]
        if len(live):
            e = a + int(live[-1])
            holds_end = a <= sep < b
            if holds_end:
                e = min(e, end_index)
            end_friction = friction[e]
            located = np.isfinite(at_end[0]) and e + 1 == sep != i_tr
            if holds_end and located:
                th_c, h_c, shear_c, ue_c, spread_c = at_end[2], at_end[3], at_end[4], at_end[5], at_end[6]
                shear_e = sh[e]
                end_friction += 0.5 * (shear_e + shear_c * spread_c) * (at_end[1] - s[e])
                end_deficit = _tube_deficit(th_c, ue_c, h_c, spread_c, speed)
            else:
                end_deficit = _tube_deficit(theta[e], ue[e], shape[e], h[e], speed)
            start_deficit = _tube_deficit(theta[a], ue[a], shape[a], h[a], speed)
            tube_friction = end_friction - friction[a]
            r_bar = float(form_bar[a:b].sum())
            if tube_friction > 0.0 and r_bar != 0.0:
                r = (end_deficit - start_deficit) / tube_friction
                if r > 1.0:
                    end_bar = r_bar / tube_friction
                    fr_bar = -r_bar * r / tube_friction
                    gt, gu, gh, gs = _deficit_partials(theta[a], ue[a], shape[a], h[a], speed)
                    theta_bar[a] -= end_bar * gt
                    ue_bar[a] -= end_bar * gu
                    shape_bar[a] -= end_bar * gh
                    h_bar[a] -= end_bar * gs
                    if holds_end and located:
                        gt, gu, gh, gs = _deficit_partials(th_c, ue_c, h_c, spread_c, speed)
                        at_end_bar[2] += end_bar * gt
                        at_end_bar[5] += end_bar * gu
                        at_end_bar[3] += end_bar * gh
                        at_end_bar[6] += end_bar * gs
                        stretch = at_end[1] - s[e]
                        sh_bar[e] += 0.5 * fr_bar * stretch
                        at_end_bar[4] += 0.5 * fr_bar * spread_c * stretch
                        at_end_bar[6] += 0.5 * fr_bar * shear_c * stretch
                        at_end_bar[1] += 0.5 * fr_bar * (shear_e + shear_c * spread_c)
                    else:
                        gt, gu, gh, gs = _deficit_partials(theta[e], ue[e], shape[e], h[e], speed)
                        theta_bar[e] += end_bar * gt
                        ue_bar[e] += end_bar * gu
                        shape_bar[e] += end_bar * gh
                        h_bar[e] += end_bar * gs
                    # the steps a+1 … e of the friction integral
                    for i in range(a + 1, e + 1):
                        ds = s[i] - s[i - 1]
                        if has_tr and i == i_tr:
                            f = f_tr
                            h_tr = h[i - 1] + f * (h[i] - h[i - 1])
                            sh_bar[i - 1] += 0.5 * f * ds * fr_bar
                            sh_bar[i] += 0.5 * (1.0 - f) * ds * fr_bar
                            at_tr_bar[4] += 0.5 * h_tr * f * ds * fr_bar
                            at_tr_bar[5] += 0.5 * h_tr * (1.0 - f) * ds * fr_bar
                            htr_bar = 0.5 * (at_tr[4] * f + at_tr[5] * (1.0 - f)) * ds * fr_bar
                            h_bar[i - 1] += (1.0 - f) * htr_bar
                            h_bar[i] += f * htr_bar
                            at_tr_bar[0] += fr_bar * (
                                0.5 * (sh[i - 1] + at_tr[4] * h_tr) * ds
                                - 0.5 * (at_tr[5] * h_tr + sh[i]) * ds
                                + 0.5 * (at_tr[4] * f + at_tr[5] * (1.0 - f)) * ds * (h[i] - h[i - 1])
                            )
                        else:
                            sh_bar[i - 1] += 0.5 * ds * fr_bar
                            sh_bar[i] += 0.5 * ds * fr_bar
        a = b
    cf_bar += sh_bar * 0.5 * ue * ue * h
    ue_bar += sh_bar * cf * ue * h
    h_bar += sh_bar * 0.5 * cf * ue * ue


def _end_vjp(layer, settings, rec, at_end_bar, theta_bar, shape_bar, cf_bar, ue_bar, h_bar) -> float:
    """Reverse of where :func:`.march.solve_strip_layer` locates the layer's end (``at_end``);
    returns the bar on H at the march's turbulent separation before the clip."""
    st = layer.strip
    if not np.isfinite(layer.at_end[0]) or not np.any(at_end_bar):
        return 0.0
    theta, shape, ue, h, s = layer.theta, layer.shape_factor, st.speeds, st.spreading, st.arc_length
    stagnation = ends_at_rear_stagnation(st, rec.separation_index)
    i = last_panel_start(st) if stagnation else layer.separation_index
    f = float(layer.at_end[0])
    ds = s[i] - s[i - 1]
    th_bar, h_c_bar, shear_c_bar, ue_c_bar, spread_bar = (
        at_end_bar[2],
        at_end_bar[3],
        at_end_bar[4],
        at_end_bar[5],
        at_end_bar[6],
    )
    capped = not (theta[i] < END_THETA_GROWTH * theta[i - 1])  # as min(G θ[i−1], θ[i]) picks (NaN: the cap)
    f_bar = at_end_bar[0] + at_end_bar[1] * ds
    if stagnation:
        # ½ Cf Ue² interpolated between the march's values at i − 1 and i (f is geometry)
        cf = rec.cf
        for j, share in ((i - 1, 1.0 - f), (i, f)):
            cf_bar[j] += shear_c_bar * share * 0.5 * ue[j] ** 2
            ue_bar[j] += shear_c_bar * share * cf[j] * ue[j]
        shape_bar[i - 1] += (1.0 - f) * h_c_bar
        shape_bar[i] += f * h_c_bar
    else:
        # ½ Cf(h_sep, Re_θ) Ue² at the point; H there is h_sep
        nu = settings.nu_m2_s
        th_c, ue_c = layer.at_end[2], layer.at_end[5]
        re = ue_c * th_c / nu
        c_h, c_re = ludwieg_tillmann_partials(settings.h_separation, re)
        cf_c = ludwieg_tillmann(settings.h_separation, re)
        ue_c_bar += shear_c_bar * (0.5 * c_re * th_c / nu * ue_c**2 + cf_c * ue_c)
        th_bar += shear_c_bar * 0.5 * c_re * ue_c / nu * ue_c**2
    if capped:
        theta_bar[i - 1] += (1.0 + f * (END_THETA_GROWTH - 1.0)) * th_bar
        f_bar += th_bar * (END_THETA_GROWTH - 1.0) * theta[i - 1]
    else:
        theta_bar[i - 1] += (1.0 - f) * th_bar
        theta_bar[i] += f * th_bar
        f_bar += th_bar * (theta[i] - theta[i - 1])
    for values, bar_, out in ((ue, ue_c_bar, ue_bar), (h, spread_bar, h_bar)):
        out[i - 1] += (1.0 - f) * bar_
        out[i] += f * bar_
        f_bar += bar_ * (values[i] - values[i - 1])
    if stagnation:
        return 0.0
    pb, pa = crossing_partials(shape[i - 1], rec.separation_shape, settings.h_separation)
    shape_bar[i - 1] += f_bar * pb
    return float(f_bar * pa)


def _spreading_vjp(strip: Strip, h_bar: np.ndarray, ue_bar: np.ndarray, div_bar: np.ndarray) -> None:
    """Reverse of :func:`.strips.relative_spreading` (h/h(seed) of Ue and div_S V)."""
    _spreading_kernel(
        strip.arc_length,
        strip.speeds,
        strip.divergence,
        strip.spreading,
        strip.seed_index,
        h_bar,
        ue_bar,
        div_bar,
    )


@numba.njit(cache=True)
def _spreading_kernel(s, ue, div, hh, seed_index, h_bar, ue_bar, div_bar):
    # ln h_i = Λ_i − ln Ue_i − (the same at the seed), Λ_{i+1} = Λ_i + ½ (div_i + div_{i+1}) inv_i
    n = len(s)
    log_bar = h_bar * hh  # ∂/∂(ln h_i − ln h_seed)
    log_bar[seed_index] -= np.sum(log_bar)
    for i in range(n):
        ue_bar[i] -= log_bar[i] / ue[i]
    acc = 0.0  # Σ_{j > i} log_bar_j: the bar of Λ_{i+1}
    for i in range(n - 2, -1, -1):
        acc += log_bar[i + 1]
        if acc == 0.0:
            continue
        ds = s[i + 1] - s[i]
        u0, u1 = ue[i], ue[i + 1]
        inv = inverse_speed_integral(u0, u1, ds)
        div_bar[i] += 0.5 * inv * acc
        div_bar[i + 1] += 0.5 * inv * acc
        inv_bar = 0.5 * (div[i] + div[i + 1]) * acc
        if abs(u1 - u0) <= 1e-9 * (u0 + u1):
            d = -2.0 * ds / (u0 + u1) ** 2
            ue_bar[i] += inv_bar * d
            ue_bar[i + 1] += inv_bar * d
        else:
            log_ratio = np.log(u1) - np.log(u0)
            ue_bar[i] += inv_bar * ds * (-(u1 - u0) / u0 + log_ratio) / (u1 - u0) ** 2
            ue_bar[i + 1] += inv_bar * ds * ((u1 - u0) / u1 - log_ratio) / (u1 - u0) ** 2


@numba.njit(cache=True)
def smoothed_slopes_vjp(s, half_width, out_bar, f_bar):
    """Transpose of :func:`.strip_samples.smoothed_slopes` (linear in f): adds to f_bar."""
    lo, hi = slope_windows(s, half_width)
    for i in range(len(s)):
        if hi[i] == lo[i] or out_bar[i] == 0.0:
            continue
        sm, den = window_centre(s, lo[i], hi[i])
        if den <= 0.0:
            continue
        for j in range(lo[i], hi[i] + 1):
            f_bar[j] += out_bar[i] * (s[j] - sm) / den


def _sample_fields_vjp(
    strip: Strip, tri: SurfaceTriangulation, ue_bar, div_bar, corner_v_bar, corner_div_bar, normal_bar
) -> None:
    """Reverse of :func:`.tracing.sample_fields` onto the corner fields and the triangles'
    normals (in place)."""
    t, bary = strip.triangles, strip.barycentric
    if t is None or bary is None:
        raise ValueError("this strip carries no sample positions: trace it with trace_strips.")
    raw = np.einsum("ik,ikj->ij", bary, tri.corner_velocity[t])
    nrm = tri.tri_normals[t]
    normal_part = np.sum(raw * nrm, axis=1)
    v = raw - normal_part[:, None] * nrm
    size = np.linalg.norm(v, axis=1)
    inv = 1.0 / np.where(size > 0, size, 1.0)
    u = v * inv[:, None]  # ∂|P v|/∂v = P v / |P v|
    # ∂|P v|/∂n = −(v·n) v / |P v| (its part along n drops out in _corner_fields_vjp)
    np.add.at(normal_bar, t, -(ue_bar * normal_part * inv)[:, None] * raw)
    for k in range(3):
        np.add.at(corner_v_bar[:, k], t, (bary[:, k] * ue_bar)[:, None] * u)  # views: in place
        np.add.at(corner_div_bar[:, k], t, bary[:, k] * div_bar)


def _corner_fields_vjp(
    mesh, geometry, tri: SurfaceTriangulation, velocity, planes, corner_v_bar, corner_div_bar, normal_bar
) -> tuple[np.ndarray, np.ndarray]:
    """Reverse of :func:`.tracing.triangulate_flow`'s corner fields: the bars on the panel
    velocity (N, 3) and on the mesh nodes (n_nodes, 3), through the triangles' ∇λ, normals
    and the area weights of the corner means."""
    top = geometry.topology
    n_t = top.n_triangles
    csr = geometry.corner_mean
    weight = np.where(geometry.corner_weight > 0, geometry.corner_weight, 1.0)
    ok = geometry.has_area
    div_tri_bar = csr.T @ (corner_div_bar.reshape(-1) / weight)
    div_tri_bar[~ok] = 0.0
    cv_bar = corner_v_bar.copy()
    for k in range(3):
        cv_bar[:, k] += div_tri_bar[:, None] * geometry.grad_lambda[:, k]
    tol = 1e-9 * max(mesh.size, 1.0)
    for plane in planes:
        axis = _PLANE_AXIS[plane]
        on_plane = np.abs(geometry.corners[:, :, axis]) <= tol
        cv_bar[..., axis] = np.where(on_plane, 0.0, cv_bar[..., axis])
    flat_bar = cv_bar.reshape(3 * n_t, 3)
    per_tri = csr.T @ (flat_bar / weight[:, None])  # (T, 3)
    v_bar = np.zeros((mesh.n_panels, 3))
    np.add.at(v_bar, top.tri_panel, per_tri)
    # --- the geometry: ∇λ_k = (X × e_k) / |X|², n = X / |X|, X = (c1 − c0) × (c2 − c0) --------
    corners = geometry.corners
    x_vec = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    x2 = np.where(ok, np.sum(x_vec * x_vec, axis=1), 1.0)
    x_norm = np.sqrt(x2)
    x_bar = np.zeros((n_t, 3))
    corner_bar = np.zeros((n_t, 3, 3))
    cv = tri.corner_velocity
    for k in range(3):
        g = geometry.grad_lambda[:, k]
        g_bar = np.where(ok, div_tri_bar, 0.0)[:, None] * cv[:, k]  # div = Σ_k cv_k · ∇λ_k
        e = corners[:, (k + 2) % 3] - corners[:, (k + 1) % 3]
        e_bar = np.cross(g_bar, x_vec) / x2[:, None]
        x_bar += (
            np.cross(e, g_bar) / x2[:, None] - 2.0 * x_vec * np.sum(g_bar * g, axis=1)[:, None] / x2[:, None]
        )
        corner_bar[:, (k + 2) % 3] += e_bar
        corner_bar[:, (k + 1) % 3] -= e_bar
    nrm = geometry.normals
    n_bar = np.where(ok[:, None], normal_bar, 0.0)
    x_bar += (n_bar - nrm * np.sum(nrm * n_bar, axis=1)[:, None]) / x_norm[:, None]
    # the corner means' weights: half the area of each neighbouring triangle (held where 0)
    rows = np.repeat(np.arange(3 * n_t), np.diff(csr.indptr))
    cols = csr.indices
    values = np.concatenate([velocity[top.tri_panel], _divergence(geometry, cv)[:, None]], axis=1)  # (T, 4)
    means = np.concatenate([cv.reshape(3 * n_t, 3), tri.corner_divergence.reshape(3 * n_t, 1)], axis=1)
    bars = np.concatenate([flat_bar, corner_div_bar.reshape(3 * n_t, 1)], axis=1)
    w_bar = np.sum(bars[rows] * (values[cols] - means[rows]), axis=1) / weight[rows]
    w_bar = np.where(csr.data > 0, w_bar, 0.0)
    area_bar = 0.5 * np.bincount(cols, weights=w_bar, minlength=n_t)  # of |X| = twice the area
    x_bar += np.where(ok, area_bar, 0.0)[:, None] * x_vec / x_norm[:, None]
    a, b = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    a_bar, b_bar = np.cross(b, x_bar), np.cross(x_bar, a)
    corner_bar[:, 1] += a_bar
    corner_bar[:, 2] += b_bar
    corner_bar[:, 0] -= a_bar + b_bar
    node_bar = np.zeros((mesh.n_nodes, 3))
    np.add.at(node_bar, top.tris.reshape(-1), corner_bar.reshape(-1, 3))
    return v_bar, node_bar


def _divergence(geometry, cv: np.ndarray) -> np.ndarray:
    """div_T V of every triangle from its corner velocities (as :func:`.tracing.triangulate_flow`)."""
    div = np.zeros(len(cv))
    for k in range(3):
        div += np.sum(cv[:, k] * geometry.grad_lambda[:, k], axis=1)
    div[~geometry.has_area] = 0.0
    return div
