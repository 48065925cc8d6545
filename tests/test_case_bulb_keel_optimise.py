"""Bulb keel (dissertation Section 4.4): SQP lowers F on both fairings and keeps Stratford.

References
----------
- Dissertation Section 4.4.2 and docs/theory.md section 10: optimising the hull–fin and fin–bulb
  fairings with F = Σ |∇Cp| S (Eq. 3.32) weighted over leeway 0° and 4° (Eq. 4.6) under the
  Stratford constraint G_M ≤ 0.39 (a0 = 100, Eqs. 3.35–3.39) lowers F; the body is left–right
  symmetric and stays so (mirrored nodes share their control points, docs/theory.md section 6).
- solver.optimise: a run ends feasible when every constraint is violated by at most
  FEASIBILITY_TOL (5e-4 in G_M).
- static_cases.bulb_keel: every design in the box |k| <= bound_m is a valid mesh (no panel
  turns over or collapses).
"""

from __future__ import annotations

import numpy as np
import pytest

from solver.optimise import FEASIBILITY_TOL, optimise
from static_cases import bulb_keel as bk

#: Iterations of the slow run (restart protocol: about 12 in phase 1, the restart, then phase
#: 2 from the original shape): ~30 s on the 2-core machine.
MAX_ITER_TEST = 25


@pytest.mark.slow
def test_optimisation_at_w_half_lowers_f_meets_stratford_and_stays_symmetric():
    case = bk.build(bk.Params(angle_weight=0.5))
    problem = case.problem
    res = optimise(problem, max_iter=MAX_ITER_TEST)
    first = res.iterates[0]
    # the design the run hands over: its last iterate, or (a run that ends at its limit a hair
    # outside the constraint) its best feasible one of phase 2
    last = res.final if res.final.is_feasible else res.iterates[res.best_feasible or 0]
    assert res.status in ("converged", "iteration_limit"), res.message
    g_crit = problem.stratford.g_crit
    assert g_crit == 0.39
    # with G tapered next to the fin's trailing edge and junctions (static_cases.singular_edges:
    # the mesh-converged G_M, 0.259 at 4° per streamline, cubic fit) the original meets the
    # limit; it had violated it only through the panels beside the trailing-edge corner, whose
    # G grows with the mesh
    assert first.G_M.max() < g_crit - 0.05
    # the optimised shape still meets it at both angles, with a lower cost
    assert np.all(last.G_M <= g_crit + FEASIBILITY_TOL)
    assert last.is_feasible
    assert last.F < first.F - 0.05 * first.F
    assert np.all(last.F_per_angle < first.F_per_angle)  # both angles gain
    # within the bounds, still a valid mesh, and exactly left–right symmetric
    lo, hi = problem.deformation.bounds()
    assert np.all(last.k >= lo - 1e-12) and np.all(last.k <= hi + 1e-12)
    x = problem.deformation.deformed_nodes(last.k)
    moved = problem.mesh.with_nodes(x)
    assert np.sum(moved.normals * problem.mesh.normals, axis=1).min() > 0.5
    assert (moved.areas / problem.mesh.areas).min() > 0.5
    mirror = case.extra["mirror_node_idx"]
    assert np.abs(x[mirror] * [1.0, -1.0, 1.0] - x).max() < 1e-12
    assert np.abs(x - problem.mesh.nodes).max() > 5e-3  # the fairings did change
