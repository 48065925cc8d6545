"""Wing–fuselage junction (dissertation Section 4.3): the mesh-converged Stratford number of the
original, and SQP lowers F within it.

References
----------
- Dissertation Section 4.3: the original configuration has a massive wing-root separation at
  α = 8° (its CFD, Figs. 4.21–4.23) and attached flow at α = 0°, and the optimisation with the
  Stratford constraint G_M ≤ 0.50 (a0 = 50, Eqs. 3.35–3.39) removes it while lowering
  F = Σ |∇Cp| S (Eq. 3.32).
- docs/mesh_convergence.md and static_cases.singular_edges: G on the panels beside the
  trailing edge and the junction grows without bound as the mesh is refined (G_M(8°) 0.54 →
  0.74 → 1.01 with 1×, 2×, 4× the panels); with G left out there and tapered to full weight
  at 15 % of the local chord, G_M converges (0.34 at 8°, 0.18 at 0°, within 1.3 % from 1× to
  4×). By that converged criterion the original does not separate at either angle: what the
  constraint saw at 8° before was the trailing-edge singularity at the root.
- solver.optimise: a run ends feasible when every constraint is violated by at most
  FEASIBILITY_TOL (5e-4 in G_M).
"""

from __future__ import annotations

import logging

import numpy as np
import pytest

from solver.analysis import Evaluator
from solver.optimise import FEASIBILITY_TOL, optimise
from static_cases import wing_fuselage as wf

P = wf.Params()
#: Iterations of the slow run: the 8° constraint is met after 3 and F keeps falling (~30 s on
#: the shared 2-core machine; a full default run is 60–100 iterations).
MAX_ITER_TEST = 30


@pytest.fixture(scope="module")
def original():
    logging.getLogger("solver.surface").setLevel(logging.ERROR)  # the flat tip's TE corner
    case = wf.build(P)
    ev = Evaluator(case.problem)
    return case, ev.evaluate(np.zeros(ev.n_design))


def test_the_converged_stratford_number_of_the_original(original):
    """G_M(8°) > G_M(0°), both below G_crit = 0.5 once the panels next to the trailing edge and
    the junction are tapered out; the largest weighted G at 8° is on the suction side of the
    wing near the root, upstream of the taper."""
    case, e = original
    g_crit = case.problem.stratford.g_crit
    assert g_crit == 0.5
    i0, i8 = (case.problem.flow.alphas_deg.index(a) for a in (0.0, 8.0))
    assert 0.30 < e.G_M[i8] < 0.38 and 0.15 < e.G_M[i0] < 0.21
    assert e.G_M[i8] < g_crit - 0.1
    jm = case.extra["junction_mesh"]
    g = np.real(e.stratford[i8].g_panels)
    j = int(np.argmax(g))
    c = case.problem.mesh.centroids[j]
    assert jm.panel_side[j] == 1
    assert c[1] < P.fuselage_radius_m + 0.5 * P.wing_root_chord_m
    te_x = jm.geometry.te_x(c[1])
    assert te_x - c[0] > 0.1 * jm.geometry.chord(c[1])  # at least 10 % of the chord ahead of the TE


@pytest.mark.slow
def test_optimisation_at_w1_lowers_f_within_the_stratford_limit():
    logging.getLogger("solver.surface").setLevel(logging.ERROR)
    case = wf.build(wf.Params(angle_weight=1.0))
    res = optimise(case.problem, max_iter=MAX_ITER_TEST)
    first, last = res.iterates[0], res.final
    assert res.status in ("converged", "iteration_limit"), res.message
    g_crit = case.problem.stratford.g_crit
    assert first.G_M.max() < g_crit  # the converged constraint holds at the start ...
    assert np.all(last.G_M <= g_crit + FEASIBILITY_TOL)  # ... and at the end, at both angles
    assert last.is_feasible
    assert last.F < first.F - 1e-3 * first.F  # F(8°) lower by more than 0.1 %
    lo, hi = case.problem.deformation.bounds()
    assert np.all(last.k >= lo - 1e-12) and np.all(last.k <= hi + 1e-12)
    assert np.abs(last.k).max() > 0.01  # the shape did change
