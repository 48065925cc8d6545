"""The drag estimate moves continuously with the shape (docs/boundary_layer.md, "Continuity").

Transition and the layer's end are located inside the step of strip samples where they
happen (the criterion's quantity, H, or the entry into the last panel interpolated along the
step), and the panel sums split that step there. Two properties that fail without it:

- Along a line in the design space the laminar fraction and the friction follow a smooth
  curve: before, a transition moving by one sample, or a panel's laminar/turbulent vote
  flipping, made the laminar fraction jump by 1.2 % and the friction by 0.8 % between shapes
  1 mm apart (residuals from a quartic fit 5.7e-3 and 5.1e-3 of the mean).
- The estimate converges in the sample spacing: with the transition at its sample, CD_total
  of the fairing rose by 2.2 % as the spacing went from 0.3 to 0.075 panel diameters (a
  first-order lag of the transition); interpolated it changes by 0.5 % (bound 1 %).
"""

import dataclasses

import numpy as np
import pytest

from solver.analysis import Evaluator
from solver.boundary_layer import ViscousSettings, layers_of_evaluation
from solver.boundary_layer.drag import panel_entry_fraction
from solver.mesh import PanelMesh
from static_cases import build_case

COARSE = {"n_streamwise": 24, "n_girth": 10, "n_control_u": 4, "n_control_v": 3}


def _mean(drag, quantity: str) -> float:
    return float(np.mean([getattr(d, quantity) for d in drag]))


def test_laminar_fraction_and_friction_are_smooth_along_a_line_in_k():
    case = build_case("hpv_fairing", COARSE)
    evaluator = Evaluator(case.problem)
    direction = np.random.default_rng(7).standard_normal(evaluator.n_design)
    direction /= np.linalg.norm(direction)
    settings = ViscousSettings()
    base = evaluator.evaluate(np.zeros(evaluator.n_design))
    _, results = layers_of_evaluation(base, settings.nu_m2_s, case.s_ref_m2, None, settings, None)
    seeds = tuple(r.seeds for r in results)
    ts = np.linspace(-0.02, 0.02, 21)
    rows = []
    for t in ts:
        e = evaluator.evaluate(t * direction, base.stratford_params)
        drag, _ = layers_of_evaluation(e, settings.nu_m2_s, case.s_ref_m2, None, settings, seeds)
        rows.append((_mean(drag, "laminar_fraction"), _mean(drag, "cd_friction")))
    rows = np.array(rows)
    for column, bound in ((0, 1e-3), (1, 2e-3)):
        y = rows[:, column]
        residual = y - np.polyval(np.polyfit(ts, y, 4), ts)
        assert np.abs(residual).max() / abs(y.mean()) < bound


def test_the_estimate_converges_in_the_sample_spacing():
    case = build_case("hpv_fairing", {})
    evaluator = Evaluator(case.problem)
    e = evaluator.evaluate(np.zeros(evaluator.n_design))
    totals = []
    for refine in (1.0, 4.0):
        base = ViscousSettings()
        settings = dataclasses.replace(base, step_fraction=base.step_fraction / refine)
        drag, _ = layers_of_evaluation(e, settings.nu_m2_s, case.s_ref_m2, None, settings, None)
        totals.append(_mean(drag, "cd_total"))
    assert totals[0] == pytest.approx(totals[1], rel=1e-2)


def test_a_step_enters_a_panel_where_it_crosses_its_outline():
    square = PanelMesh(
        nodes=np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]), panels=np.array([[0, 1, 2, 3]])
    )
    assert panel_entry_fraction(
        square, 0, np.array([-0.5, 0.5, 0]), np.array([0.5, 0.5, 0])
    ) == pytest.approx(0.5)
    assert panel_entry_fraction(
        square, 0, np.array([-1.0, 0.2, 0]), np.array([0.5, 0.8, 0])
    ) == pytest.approx(2 / 3)
    assert panel_entry_fraction(square, 0, np.array([0.2, 0.5, 0]), np.array([0.6, 0.5, 0])) == 0.0


@pytest.mark.parametrize("name", ["hpv_fairing", "wing_fuselage", "bulb_keel"])
def test_form_drag_of_the_built_in_originals_is_a_share_of_their_friction(name):
    """Streamlined bodies have form factors of 1.05-1.4 (Hoerner, Fluid-Dynamic Drag, ch. 6), so
    the form drag is below half the friction at every design angle. It guards the located end
    of a layer: Head's θ at a sample past a sharp separation (the keel at 4° leeway) is ten
    orders of magnitude off, and interpolating towards it once made the keel's CD_form 1009."""
    case = build_case(name, {})
    evaluator = Evaluator(case.problem)
    e = evaluator.evaluate(np.zeros(evaluator.n_design))
    settings = ViscousSettings(nu_m2_s=case.problem.flow.nu_m2_s)
    drag, _ = layers_of_evaluation(e, settings.nu_m2_s, case.s_ref_m2, case.body_symmetry, settings, None)
    for d in drag:
        assert np.isfinite(d.cd_total)
        assert 0.0 <= d.cd_form < 0.5 * d.cd_friction


def test_a_trip_at_the_start_of_a_strip_without_a_layer_starts_it_at_the_first_step():
    """A strip that starts blocked (θ = 0 at its first sample) and is tripped at once: the
    transition cannot be placed inside the first step (no layer reaches its start), so it is
    at the second sample, as before the located transition, and θ stays finite (a turbulent
    layer started from θ = 0 divided by zero)."""
    from solver.boundary_layer import Strip
    from solver.boundary_layer.march import solve_strip_layer

    n = 12
    s = np.linspace(0.0, 1.0, n)
    strip = Strip(
        points=np.stack([s, np.zeros(n), np.zeros(n)], axis=1),
        panel_idx=np.arange(n) // 3,
        arc_length=s,
        speeds=np.full(n, 10.0),
        speed_slopes=np.zeros(n),
        divergence=np.zeros(n),
        streamwise=s,
        widths=np.full(n, 0.3),
        start_reason="blocked",
        end_reason="blocked",
        seed_panel=0,
        seed_index=0,
    )
    layer = solve_strip_layer(strip, ViscousSettings(), trip_x=-1.0)
    assert layer.transition_index == 1 and layer.transition_fraction == 1.0
    assert np.all(np.isfinite(layer.theta)) and layer.theta[-1] > 0.0
