"""The fit redone only where the shape moved (solver.fit_update) equals a fresh fit, bit for bit.

Reference: :func:`solver.surface.fit_weights_and_heights` on the same geometry. The updater
skips the rows whose inputs did not change; any input it forgot would show as a difference.
"""

from __future__ import annotations

import numpy as np
import pytest

from solver.analysis import Evaluator
from solver.surface import fit_weights_and_heights


def _incremental_at_original(case: str) -> tuple[Evaluator, np.ndarray]:
    """An evaluator with incremental solves that has evaluated the original shape, and k = 0."""
    from static_cases import build_case

    evaluator = Evaluator(build_case(case).problem)
    evaluator.use_incremental_solves()
    assert evaluator.fit_updater is not None
    k = np.zeros(evaluator.n_design)
    evaluator.evaluate(k)
    return evaluator, k


@pytest.mark.parametrize("case", ["bulb_keel", "hpv_fairing"])
def test_incremental_fit_equals_a_fresh_fit(case):
    evaluator, k = _incremental_at_original(case)
    n = evaluator.n_design
    rng = np.random.default_rng(7)
    for _ in range(4):
        k[rng.integers(n)] = rng.uniform(-0.01, 0.01)  # one slider at a time, as a user moves
        ev = evaluator.evaluate(k.copy())
        m = ev.mesh
        weights, heights = fit_weights_and_heights(m.nodes, m.centroids, m.normals, evaluator.stencil)
        assert np.array_equal(ev.fields.weights, weights)
        assert np.array_equal(ev.fields.heights, heights)


def test_a_keel_control_point_redoes_a_minority_of_the_fits():
    """The point of the updater: one keel control point moves a fraction of the panels."""
    evaluator, k = _incremental_at_original("bulb_keel")
    k[0] = 0.005
    evaluator.evaluate(k)
    eta_rows, w_rows = evaluator.fit_updater.last_rows
    n = evaluator.problem.mesh.n_panels
    assert 0 < eta_rows <= w_rows < 0.5 * n


def test_a_shape_that_did_not_move_redoes_nothing():
    evaluator, k = _incremental_at_original("hpv_fairing")
    evaluator.evaluate(k.copy())
    assert evaluator.fit_updater.last_rows == (0, 0)
