"""The exact gradient of the drag estimate along frozen strips (solver/drag_gradient.py,
solver/boundary_layer/drag_vjp.py, layer_vjp.py; issue 11 item 7).

Reference: central finite differences of the same function, the estimate with the strips'
paths held (solver.boundary_layer.frozen_paths.estimate_on_paths), at two steps: where the
two agree (the function is smooth there) the reverse mode must agree with them. Three
levels, each a place a wrong sign or a dropped term would show:
- one strip's march (Thwaites, the located transition, Head, the separation): the bars on
  its inputs Ue, dUe/ds, div_S V against differences of march_layer along a random direction;
- one flow's CD_total, CD_friction and laminar fraction against differences of the panel
  velocity along random fields and along V itself (CD scales with it);
- dCD/dk through the adjoint of the flow solution against differences over the control
  points, each shape analysed anew and its estimate taken along the base shape's strips.
"""

import numpy as np
import pytest

from solver.analysis import Evaluator
from solver.boundary_layer import ViscousSettings, estimate_viscous_drag, layers_of_evaluation
from solver.boundary_layer.drag_vjp import drag_bars
from solver.boundary_layer.frozen_paths import estimate_on_paths
from solver.boundary_layer.layer_vjp import march_vjp
from solver.boundary_layer.march import MODE_EN, MODE_MICHEL, TRANSITION_FIELDS, march_layer
from solver.drag_gradient import drag_gradient
from solver.drag_objective import DragTerm
from static_cases import build_case

COARSE = {"n_streamwise": 24, "n_girth": 10, "n_control_u": 4, "n_control_v": 3}


@pytest.fixture(scope="module")
def fairing():
    case = build_case("hpv_fairing", COARSE)
    evaluator = Evaluator(case.problem)
    evaluation = evaluator.evaluate(np.zeros(evaluator.n_design))
    return case, evaluator, evaluation


def _estimate(case, evaluation, settings):
    sol = evaluation.solution
    return estimate_viscous_drag(
        evaluation.mesh,
        evaluation.fields.velocity[0],
        sol.v_inf[0],
        settings,
        s_ref_m2=case.s_ref_m2,
        symmetry=sol.symmetry,
        body_symmetry=case.body_symmetry,
    )


def _march(strip, settings, mode, ue, due, div):
    n = strip.n_samples
    out = [np.zeros(n) for _ in range(4)]
    state = np.zeros(n, dtype=np.int8)
    at_tr, at_sep, tape = np.empty(len(TRANSITION_FIELDS)), np.empty(1), np.empty((n, 5))
    idx = march_layer(
        strip.arc_length, ue, due, div, strip.streamwise, strip.widths, settings.nu_m2_s,
        strip.start_reason == "stagnation", mode, settings.n_crit, np.inf, np.inf,
        settings.lambda_separation, settings.h_separation, out[0], out[1], out[2], state, out[3], at_tr,
        at_sep, tape,
    )  # fmt: skip
    return out[0], out[1], out[2], out[3], state, at_tr, tape, idx


@pytest.mark.parametrize("transition", ["michel", "en"])
def test_the_march_reverse_sweep_matches_its_differences(fairing, transition):
    case, _, evaluation = fairing
    settings = ViscousSettings(nu_m2_s=case.problem.flow.nu_m2_s, transition=transition)
    mode = MODE_EN if transition == "en" else MODE_MICHEL
    result = _estimate(case, evaluation, settings)
    rng = np.random.default_rng(7)
    checked = 0
    for layer in result.layers[::3]:
        st = layer.strip
        n = st.n_samples
        ue, due, div = st.speeds, st.speed_slopes, st.divergence
        theta, shape, cf, amp, state, at_tr, tape, (i_tr, _, i_sep, _) = _march(
            st, settings, mode, ue, due, div
        )
        theta_bar = rng.normal(size=n) / theta.max()
        shape_bar = rng.normal(size=n)
        cf_bar = np.where(state == 3, 0.0, rng.normal(size=n) / cf.max())
        at_bar = np.zeros(6)
        if np.all(np.isfinite(at_tr)):
            at_bar = rng.normal(size=6) / np.maximum(np.abs(at_tr), 1e-300) * [1, 0, 1, 1, 1, 1]

        def q(inputs, st=st, bars=(theta_bar, shape_bar, cf_bar, at_bar)):
            t, h, c, _, _, a, _, _ = _march(st, settings, mode, *inputs)
            return bars[0] @ t + bars[1] @ h + bars[2] @ c + bars[3] @ np.nan_to_num(a)

        bars = [np.zeros(n) for _ in range(3)]
        march_vjp(
            st.arc_length, ue, due, div, settings.nu_m2_s, st.start_reason == "stagnation",
            settings.lambda_separation, float(settings.n_crit), theta, amp, tape, state, i_tr, i_sep,
            theta_bar, shape_bar, cf_bar, at_bar, 0.0, *bars,
        )  # fmt: skip
        d = (
            rng.normal(size=(3, n))
            * 1e-3
            * np.array([ue.max(), np.abs(due).max(), np.abs(div).max()])[:, None]
        )
        exact = sum(b @ di for b, di in zip(bars, d))
        x0 = np.array([ue, due, div])
        fd = [(q(x0 + eps * d) - q(x0 - eps * d)) / (2 * eps) for eps in (1e-4, 1e-5)]
        if abs(fd[0] - fd[1]) < 1e-4 * abs(fd[1]):  # smooth here (no sub-step count or branch flipped)
            assert exact == pytest.approx(fd[1], rel=1e-5)
            checked += 1
    assert checked >= 5


@pytest.mark.parametrize("quantity", ["cd_total", "cd_friction", "laminar_fraction"])
def test_the_drag_bars_on_the_surface_velocity_match_differences(fairing, quantity):
    case, _, evaluation = fairing
    settings = ViscousSettings(nu_m2_s=case.problem.flow.nu_m2_s)
    sol = evaluation.solution
    v = evaluation.fields.velocity[0]
    kw = {"s_ref_m2": case.s_ref_m2, "symmetry": sol.symmetry, "body_symmetry": case.body_symmetry}
    result = _estimate(case, evaluation, settings)
    v_bar, _, _ = drag_bars(
        evaluation.mesh, result, v, sol.v_inf[0], settings, symmetry=sol.symmetry,
        body_symmetry=case.body_symmetry, quantity=quantity,
    )  # fmt: skip
    rng = np.random.default_rng(11)
    directions = [rng.normal(size=v.shape) * np.linalg.norm(v, axis=1, keepdims=True) for _ in range(2)]
    if quantity != "laminar_fraction":
        directions.append(v)  # along V itself
    for d in directions:
        eps = 1e-7  # the differences' truncation is 1.5e-5 at 1e-6, 1.4e-7 here
        plus = getattr(
            estimate_on_paths(evaluation.mesh, v + eps * d, sol.v_inf[0], settings, result, **kw), quantity
        )
        minus = getattr(
            estimate_on_paths(evaluation.mesh, v - eps * d, sol.v_inf[0], settings, result, **kw), quantity
        )
        assert float(np.sum(v_bar * d)) == pytest.approx((plus - minus) / (2 * eps), rel=1e-5)


def test_the_frozen_paths_reproduce_the_estimate(fairing):
    case, _, evaluation = fairing
    settings = ViscousSettings(nu_m2_s=case.problem.flow.nu_m2_s)
    sol = evaluation.solution
    result = _estimate(case, evaluation, settings)
    again = estimate_on_paths(
        evaluation.mesh, evaluation.fields.velocity[0], sol.v_inf[0], settings, result,
        s_ref_m2=case.s_ref_m2, symmetry=sol.symmetry, body_symmetry=case.body_symmetry,
    )  # fmt: skip
    assert again.cd_total == result.cd_total and again.laminar_fraction == result.laminar_fraction


def test_the_drag_gradient_over_the_control_points_matches_differences(fairing):
    """dCD/dk (adjoint) against central differences of the frozen-path estimate, 1 mm steps,
    on every control point of the coarse fairing. Measured: at most 1.4e-3 relative (the
    differences' own truncation: 2.3e-5 to 5.5e-4 for most points)."""
    case, evaluator, evaluation = fairing
    settings = ViscousSettings(nu_m2_s=case.problem.flow.nu_m2_s)
    _, base = layers_of_evaluation(evaluation, settings.nu_m2_s, case.s_ref_m2, case.body_symmetry, settings)
    value, grad = drag_gradient(
        evaluator,
        evaluation,
        settings,
        s_ref_m2=case.s_ref_m2,
        body_symmetry=case.body_symmetry,
        results=base,
    )
    assert value == base[0].cd_total

    def frozen(k):
        e = evaluator.evaluate(k)
        return estimate_on_paths(
            e.mesh, e.fields.velocity[0], e.solution.v_inf[0], settings, base[0],
            s_ref_m2=case.s_ref_m2, symmetry=e.solution.symmetry, body_symmetry=case.body_symmetry,
        ).cd_total  # fmt: skip

    h = 1e-3
    k0 = np.zeros(evaluator.n_design)
    for i in (0, 3, 5, 9):
        e_i = np.zeros_like(k0)
        e_i[i] = h
        fd = (frozen(k0 + e_i) - frozen(k0 - e_i)) / (2 * h)
        assert grad[i] == pytest.approx(fd, rel=3e-3), i
    term = DragTerm(case.s_ref_m2, settings, weight=1.0, body_symmetry=case.body_symmetry)
    assert np.array_equal(term.gradient(evaluator, evaluation), grad)
    assert term.gradient_analyses(evaluator.n_design) == 0
    assert DragTerm(case.s_ref_m2, weight=1.0, gradient_method="fd").gradient_analyses(12) == 24


def test_a_bad_gradient_method_is_refused():
    with pytest.raises(ValueError, match="gradient_method"):
        DragTerm(s_ref_m2=1.0, weight=1.0, gradient_method="complex")  # type: ignore[arg-type]


def test_a_drag_weighted_run_lowers_the_estimate(fairing):
    """F/F0 + CD/CD0 with the exact gradient, its strips held per SLSQP run: 20 iterations
    lower the estimate traced anew at the last shape (measured −1.2 %; the full run, 274
    iterations, ends at −3.3 % where minimising F alone gives −0.5 %: docs/boundary_layer.md)."""
    from solver.optimise import optimise

    case, evaluator, evaluation = fairing
    settings = ViscousSettings(nu_m2_s=case.problem.flow.nu_m2_s)
    term = DragTerm(case.s_ref_m2, settings, weight=1.0, body_symmetry=case.body_symmetry)
    result = optimise(case.problem, max_iter=20, drag=term)
    assert result.n_iter >= 5
    start = term.value(evaluation)
    end = term.value(evaluator.evaluate(result.k))
    assert end < 0.995 * start


def test_the_geometry_bars_match_differences_of_moved_nodes(fairing):
    """The nodes' bars (the triangulation's ∇λ, normals and corner weights at fixed V) and the
    areas' bars against differences over random node moves (symmetry-plane nodes kept on
    their plane), with a trip at 30 % of the length: its station is held with the paths."""
    case, _, evaluation = fairing
    settings = ViscousSettings(nu_m2_s=case.problem.flow.nu_m2_s, trip_x_over_l=0.3)
    sol, mesh = evaluation.solution, evaluation.mesh
    v = evaluation.fields.velocity[0]
    kw = {"s_ref_m2": case.s_ref_m2, "symmetry": sol.symmetry, "body_symmetry": case.body_symmetry}
    result = estimate_viscous_drag(mesh, v, sol.v_inf[0], settings, **kw)
    rng = np.random.default_rng(3)
    for quantity in ("cd_total", "laminar_fraction"):
        _, area_bar, node_bar = drag_bars(
            mesh, result, v, sol.v_inf[0], settings, symmetry=sol.symmetry,
            body_symmetry=case.body_symmetry, quantity=quantity,
        )  # fmt: skip
        move = rng.normal(size=mesh.nodes.shape) * 1e-3 * mesh.size
        for plane in sol.symmetry:
            axis = "xyz".index(plane)
            move[np.abs(mesh.nodes[:, axis]) <= 1e-9 * mesh.size, axis] = 0.0
        eps = 1e-5
        plus, minus = mesh.with_nodes(mesh.nodes + eps * move), mesh.with_nodes(mesh.nodes - eps * move)
        fd = (
            getattr(estimate_on_paths(plus, v, sol.v_inf[0], settings, result, **kw), quantity)
            - getattr(estimate_on_paths(minus, v, sol.v_inf[0], settings, result, **kw), quantity)
        ) / (2 * eps)
        exact = float(np.sum(node_bar * move) + area_bar @ ((plus.areas - minus.areas) / (2 * eps)))
        assert exact == pytest.approx(fd, rel=1e-5)


def test_the_bars_reach_through_the_fill_of_uncrossed_panels(fairing):
    """With 6 strips, 112 of the 240 panels are crossed by none and take their neighbours'
    means: the bars pass back through that fill (measured 4e-8 against the differences)."""
    case, _, evaluation = fairing
    settings = ViscousSettings(nu_m2_s=case.problem.flow.nu_m2_s, max_strips=6)
    sol, v = evaluation.solution, evaluation.fields.velocity[0]
    kw = {"s_ref_m2": case.s_ref_m2, "symmetry": sol.symmetry, "body_symmetry": case.body_symmetry}
    result = estimate_viscous_drag(evaluation.mesh, v, sol.v_inf[0], settings, **kw)
    assert (~result.panels.is_crossed).sum() > 50
    d = np.random.default_rng(1).normal(size=v.shape) * np.linalg.norm(v, axis=1, keepdims=True)
    for quantity in ("cd_total", "laminar_fraction"):
        v_bar, _, _ = drag_bars(
            evaluation.mesh, result, v, sol.v_inf[0], settings, symmetry=sol.symmetry,
            body_symmetry=case.body_symmetry, quantity=quantity,
        )  # fmt: skip
        eps = 1e-7
        plus = estimate_on_paths(evaluation.mesh, v + eps * d, sol.v_inf[0], settings, result, **kw)
        minus = estimate_on_paths(evaluation.mesh, v - eps * d, sol.v_inf[0], settings, result, **kw)
        fd = (getattr(plus, quantity) - getattr(minus, quantity)) / (2 * eps)
        assert float(np.sum(v_bar * d)) == pytest.approx(fd, rel=1e-5)


def test_the_laminar_fraction_gradient_over_the_control_points(fairing):
    """d(laminar fraction)/dk against differences of the frozen-path estimate (measured
    2e-8 … 8e-4 over the coarse fairing's 12 control points)."""
    case, evaluator, evaluation = fairing
    settings = ViscousSettings(nu_m2_s=case.problem.flow.nu_m2_s)
    _, base = layers_of_evaluation(evaluation, settings.nu_m2_s, case.s_ref_m2, case.body_symmetry, settings)
    _, grad = drag_gradient(
        evaluator, evaluation, settings, s_ref_m2=case.s_ref_m2, body_symmetry=case.body_symmetry,
        quantity="laminar_fraction", results=base,
    )  # fmt: skip
    term = DragTerm(
        case.s_ref_m2, settings, quantity="laminar_fraction", weight=1.0, body_symmetry=case.body_symmetry
    )
    h = 1e-3
    for i in (0, 4):
        k = np.zeros(evaluator.n_design)
        k[i] = h
        fd = (
            term.value(evaluator.evaluate(k), paths=base) - term.value(evaluator.evaluate(-k), paths=base)
        ) / (2 * h)
        assert grad[i] == pytest.approx(fd, rel=3e-3), i


def test_the_reverse_of_heuns_substeps_matches_differences():
    """head_integrate_vjp (Heun's sub-steps of Head's equations, by hand) against central
    differences of head_integrate, the sub-step count held: 200 random turbulent states
    (θ 3e-5 … 3e-3 m, H 1.3 … 2.3, Ue', div_S V of either sign). Measured: 1.1e-6."""
    from solver.boundary_layer.layer_vjp import head_integrate_vjp
    from solver.boundary_layer.turbulent import head_h1, head_integrate, head_substeps

    rng = np.random.default_rng(0)
    nu = 1.5e-5
    for _ in range(200):
        th = 10 ** rng.uniform(-4.5, -2.5)
        x = np.array(
            [
                th,
                th * head_h1(rng.uniform(1.3, 2.3)),
                *rng.uniform(5, 30, 2),
                *rng.normal(0, 20, 2),
                *rng.normal(0, 3, 2),
            ]
        )
        ds = 10 ** rng.uniform(-3, -1.3)
        n_sub = head_substeps(*x, ds)
        bar = rng.normal(size=2)
        bars, ds_bar = head_integrate_vjp(*x, ds, nu, n_sub, *bar)
        fd = np.empty(9)
        for j in range(9):
            step = 1e-6 * (abs(x[j]) if j < 8 else ds) + (1e-6 * x[2] if j in (4, 5) else 0.0)
            plus, minus = np.append(x, ds), np.append(x, ds)
            plus[j] += step
            minus[j] -= step
            fd[j] = (
                bar
                @ (np.array(head_integrate(*plus, nu, n_sub)) - np.array(head_integrate(*minus, nu, n_sub)))
                / (2 * step)
            )
        assert np.allclose(np.append(bars, ds_bar), fd, rtol=1e-4, atol=1e-5 * np.abs(fd).max())
