"""The boundary-layer drag as a design quantity (solver/drag_objective.py; issue 11 item 7):
its place in SLSQP's objective and constraint, on a coarse fairing (240 panels, 4 × 3 control
points).

Reference: central finite differences of the scaled objective F/F_ref + w q/q_ref along the
unit vector of its assembled gradient (the adjoint's dF/dk plus the drag term's) give that
gradient's norm. The drag term is replaced here by a smooth stand-in (q = 1 + |k|² / m²,
exact gradient), so that this test checks the optimiser's assembly alone; the drag
estimate's own exact gradient along frozen strips is checked against its differences in
tests/test_drag_gradient.py."""

import numpy as np
import pytest

from solver.analysis import Evaluator
from solver.drag_objective import DragTerm
from solver.optimise import _CachedProblem, _ScaledProblem, _scaling
from static_cases import build_case


class SmoothTerm(DragTerm):
    """q = 1 + |k|² (k in m): a drag term with a known gradient."""

    def paths_of(self, evaluation):
        return None  # nothing to hold

    def value_and_seeds(self, evaluation, seeds=None):
        return 1.0 + float(np.sum(np.asarray(evaluation.k) ** 2)), ()

    def gradient(self, evaluator, evaluation, params=None, paths=None):
        return 2.0 * np.asarray(evaluation.k, dtype=float)


def test_scaled_objective_and_drag_constraint_with_their_gradients():
    case = build_case("hpv_fairing", {"n_streamwise": 24, "n_girth": 10, "n_control_u": 4, "n_control_v": 3})
    evaluator = Evaluator(case.problem)
    k = np.clip(
        0.05 * np.random.default_rng(3).standard_normal(evaluator.n_design), *evaluator.deformation.bounds()
    )
    term = SmoothTerm(s_ref_m2=case.s_ref_m2, weight=2.0, limit=1.5)
    scaling = _scaling(case.problem, evaluator, None)
    cached = _CachedProblem(evaluator, evaluator.evaluate(k).stratford_params, drag=term)
    x = k / scaling.scale
    f_ref, q_ref = abs(cached.evaluation(k).F), cached.drag_value(k)
    scaled = _ScaledProblem(cached, scaling, f_ref, q_ref)
    assert scaled.objective(x) == pytest.approx(cached.evaluation(k).F / f_ref + 2.0)
    grad = scaled.objective_gradient(x)
    norm = float(np.linalg.norm(grad))
    unit = grad / norm
    h = 0.05
    along = (scaled.objective(x + h * unit) - scaled.objective(x - h * unit)) / (2 * h)
    assert along == pytest.approx(norm, rel=0.02)
    con = scaled.drag_constraint()
    assert con["fun"](x) == pytest.approx((1.5 - q_ref) / 1.5)
    along = (con["fun"](x + h * unit) - con["fun"](x - h * unit)) / (2 * h)
    assert along == pytest.approx(float(con["jac"](x) @ unit), rel=1e-6)


def test_laminar_fraction_counts_the_other_way():
    assert DragTerm(s_ref_m2=1.0, weight=1.0).sign == 1.0
    assert DragTerm(s_ref_m2=1.0, weight=1.0, quantity="laminar_fraction").sign == -1.0


def test_bad_drag_terms_are_refused():
    for kwargs, word in (({"weight": -1.0}, "weight"), ({"limit": 0.0}, "limit"), ({}, "weight > 0")):
        with pytest.raises(ValueError, match=word):
            DragTerm(s_ref_m2=1.0, **kwargs)


def test_a_drag_limit_is_listed_with_the_iterates_constraints():
    """The limit's row follows the Stratford and geometric rows of every iterate, under its
    name, with the value SLSQP sees (1 − q/limit for CD), and counts in the iterate's
    feasibility: with q = 1 at k = 0 and a limit of 0.9 the start point violates it by 1/9."""
    from solver.optimise import optimise

    case = build_case("hpv_fairing", {"n_streamwise": 24, "n_girth": 10, "n_control_u": 4, "n_control_v": 3})
    loose = SmoothTerm(s_ref_m2=case.s_ref_m2, weight=1.0, limit=1.5)
    result = optimise(case.problem, max_iter=2, drag=loose)
    for it in result.iterates:
        assert it.constraint_names[-1] == "mean CD_total <= 1.5 (as 1 - CD_total/limit)"
        assert len(it.constraints) == len(it.constraint_names)
        q = 1.0 + float(np.sum(it.k**2))
        assert it.constraints[-1] == pytest.approx((1.5 - q) / 1.5, rel=1e-9)
    tight = SmoothTerm(s_ref_m2=case.s_ref_m2, weight=1.0, limit=0.9)
    start = optimise(case.problem, max_iter=0, drag=tight).iterates[0]
    assert start.constraints[-1] == pytest.approx(-1.0 / 9.0)
    assert start.max_violation == pytest.approx(1.0 / 9.0) and not start.is_feasible
