"""Form drag of the built-in cases (docs/boundary_layer.md section 12.5): never negative, and on the
fairing the change the dissertation's OpenFOAM runs show (Section 4.2: after the optimisation
at b = −0.2 the pressure drag falls by 10–25 %, the friction by 7 %, the total by more than
10 %). The optimised design vector is the one `workbench optimise hpv_fairing --bias -0.2`
converged to (tests/data/hpv_fairing_bias-0.2_k.json, with the command)."""

import json
from pathlib import Path

import numpy as np
import pytest

from solver.analysis import Evaluator
from solver.boundary_layer import drag_of_evaluation
from static_cases import build_case

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def fairing_drag():
    case = build_case("hpv_fairing")
    evaluator = Evaluator(case.problem)
    k = np.array(json.loads((DATA / "hpv_fairing_bias-0.2_k.json").read_text())["k"])
    nu = case.problem.flow.nu_m2_s
    return tuple(
        drag_of_evaluation(evaluator.evaluate(kk), nu, case.s_ref_m2, case.body_symmetry)[0]
        for kk in (np.zeros_like(k), k)
    )


def test_fairing_drag_falls_after_the_optimisation_as_in_the_dissertations_cfd(fairing_drag):
    """Measured: friction −6.2 % (CFD −7 %), form −39 % (CFD pressure drag −10 … −25 %),
    total −9.4 % (CFD: more than −10 %). Asserted: friction falls by 3–12 %, the form drag
    falls, the total falls by more than 5 %; neither estimate is a lower bound (the layers
    that separate do so in the closing stretch before the tail)."""
    before, after = fairing_drag
    assert -12.0 < 100 * (after.cd_friction / before.cd_friction - 1) < -3.0
    assert after.cd_form < before.cd_form
    assert 100 * (after.cd_total / before.cd_total - 1) < -5.0
    assert not before.is_lower_bound and not after.is_lower_bound


def test_form_drag_is_never_negative(fairing_drag):
    """Wing–fuselage at 0° gave a negative form drag with the end-line flux of session 2;
    each stream tube's Squire–Young drag is now at least its friction."""
    case = build_case("wing_fuselage")
    ev = Evaluator(case.problem).evaluate(np.zeros(case.problem.deformation.n_design))
    drag = drag_of_evaluation(ev, case.problem.flow.nu_m2_s, case.s_ref_m2, case.body_symmetry)
    for d in (*drag, *fairing_drag):
        assert d.cd_form >= 0.0
        assert d.cd_total >= d.cd_friction
    assert drag[0].cd_form > 0.05 * drag[0].cd_friction  # a fuselage and a 12 % wing have form drag
