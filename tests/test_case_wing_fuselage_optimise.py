"""Wing–fuselage junction (dissertation Section 4.3): the mesh-converged Stratford number of the
original, SQP lowers F within it; with the dissertation's un-tapered region and the first-order
fit the original separates at 8° and SQP cures it.

References
----------
- Dissertation Section 4.3: the original configuration has a massive wing-root separation at
  α = 8° (its CFD, Figs. 4.21–4.23) and attached flow at α = 0°, and the optimisation with the
  Stratford constraint G_M ≤ 0.50 (a0 = 50, Eqs. 3.35–3.39) removes it while lowering
  F = Σ |∇Cp| S (Eq. 3.32).
- docs/mesh_convergence.md and static_cases.singular_edges: G on the panels beside the
  trailing edge and the junction grows without bound as the mesh is refined (G_M(8°) 0.54 →
  0.74 → 1.01 with 1×, 2×, 4× the panels, first-order fit, one recovery for the region);
  with G left out there and tapered to full weight at 15 % of the local chord (the case's
  default, ``stratford_edges="tapered"``), G_M converges (0.34 at 8°, 0.18 at 0°, within
  1.3 % from 1× to 4×, measured with one recovery for the region). With the recovery per
  streamline and L_lam traced per angle the tapered original has G_M 0.204 / 0.397 (0° / 8°,
  cubic fit; 0.241 / 0.402 first-order): by the converged criterion it does not separate at
  either angle. The separation the dissertation cured is seen with every region panel at full
  weight (``stratford_edges="full"``) and the first-order fit (G_M 0.430 / 0.750 traced,
  0.392 / 0.527 with ``laminar="fixed"``); the cubic fit resolves the trailing-edge
  singularity more sharply there (0.711 / 0.890: separated at 0° too), so the dissertation's
  set-up is tested with ``gradient="linear"``.
- solver.optimise: a run ends feasible when every constraint is violated by at most
  FEASIBILITY_TOL (5e-4 in G_M).
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest

from solver.analysis import Evaluator
from solver.optimise import FEASIBILITY_TOL, optimise
from solver.stratford import NO_RECOVERY_M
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


def dissertation_set_up(**params):
    """The case with every region panel at full weight and the first-order fit: the set-up
    in which the original root separates at 8° (module docstring)."""
    case = wf.build(wf.Params(stratford_edges="full", **params))
    return case, dataclasses.replace(case.problem, gradient="linear")


@pytest.fixture(scope="module")
def original_full_edges():
    logging.getLogger("solver.surface").setLevel(logging.ERROR)
    case, problem = dissertation_set_up()
    ev = Evaluator(problem)
    return case, problem, ev.evaluate(np.zeros(ev.n_design))


def test_the_converged_stratford_number_of_the_original(original):
    """G_M(8°) > G_M(0°), both below G_crit = 0.5 once the panels next to the trailing edge and
    the junction are tapered out; the largest weighted G at 8° is on the suction side of the
    wing near the root, upstream of the taper."""
    case, e = original
    g_crit = case.problem.stratford.g_crit
    assert g_crit == 0.5
    assert case.problem.gradient == "cubic" and case.problem.stratford.panel_weights is not None
    i0, i8 = (case.problem.flow.alphas_deg.index(a) for a in (0.0, 8.0))
    # measured 0.204 / 0.397 (module docstring)
    assert 0.35 < e.G_M[i8] < 0.44 and 0.17 < e.G_M[i0] < 0.24
    assert e.G_M[i8] < g_crit - 0.08
    jm = case.extra["junction_mesh"]
    g = np.real(e.stratford[i8].g_panels)
    j = int(np.argmax(g))
    c = case.problem.mesh.centroids[j]
    assert jm.panel_side[j] == 1
    assert c[1] < P.fuselage_radius_m + 0.5 * P.wing_root_chord_m
    te_x = jm.geometry.te_x(c[1])
    assert te_x - c[0] > 0.1 * jm.geometry.chord(c[1])  # at least 10 % of the chord ahead of the TE


def test_with_full_edges_the_original_root_separates_at_8_degrees_and_not_at_0(original_full_edges):
    """The dissertation's set-up (module docstring): separated at 8°, attached at 0°."""
    case, problem, e = original_full_edges
    g_crit = problem.stratford.g_crit
    assert g_crit == 0.5
    i0, i8 = (problem.flow.alphas_deg.index(a) for a in (0.0, 8.0))
    assert e.G_M[i8] > g_crit + 0.02
    assert e.G_M[i0] < g_crit - 0.02
    # the largest G at 8° is at the wing root on the suction side, not out on the wing
    jm = case.extra["junction_mesh"]
    g = np.real(e.stratford[i8].g_panels)
    j = int(np.argmax(g))
    c = problem.mesh.centroids[j]
    assert jm.panel_side[j] == 1
    assert c[1] < P.fuselage_radius_m + 0.1 * P.wing_root_chord_m
    # the soft maximum is carried by the root: outboard of 0.2 root chords from the fuselage
    # the 8° maximum is lower by more than 0.05 (0.565 with L_lam traced per angle; 0.500 with
    # laminar="fixed", whose wing-side length is half as long)
    outboard = problem.mesh.centroids[:, 1] > P.fuselage_radius_m + 0.2 * P.wing_root_chord_m
    region = problem.stratford.region_idx
    g_out = g[region[outboard[region]]].max()
    assert g_out < g.max() - 0.05


def test_the_approach_to_the_root_leading_edge_is_no_stratford_recovery(original):
    # Recovery per streamline (docs/theory.md section 8): the fuselage panels whose streamlines
    # run into the junction's leading-edge attachment decelerate into a stagnation region, not
    # into the recovery behind a suction peak; measured from the nose's minimum they had
    # G = 1.36 at 0°. They, and only they, carry no recovery start (x_m beyond the panel).
    case, e = original
    c = case.problem.mesh.centroids
    region = case.problem.stratford.region_idx
    i0 = case.problem.flow.alphas_deg.index(0.0)
    _, x_m, _, _ = e.stratford_params[i0].per_panel(len(c))
    none = region[x_m[region] - c[region, 0] > 0.5 * NO_RECOVERY_M]
    assert len(none) >= 3
    assert np.all(c[none, 0] < P.wing_le_x_m + 0.05)  # ahead of the root's leading edge
    assert np.all(np.abs(c[none, 2]) < 0.1)  # in the corner, at the chord plane
    assert np.all(np.abs(c[none, 1] - P.fuselage_radius_m) < 0.02)  # on the fuselage
    assert e.G_M[i0] < 0.45  # and the 0° soft maximum is the recovery's again


def test_the_indented_start_is_a_valid_mesh_with_the_fuselage_pressed_in(original):
    # Section 4.3: two families of solutions from different initial shapes; the second start
    # (`--start indented`) must be a valid design: no panel turned over or collapsed, the
    # fuselage's patch nodes moved inward along the span and none outward
    case, _ = original
    problem = case.problem
    k = case.extra["start_shapes"]["indented"]
    lo, hi = problem.deformation.bounds()
    assert np.all(k >= lo) and np.all(k <= hi)
    x0, x1 = problem.mesh.nodes, problem.deformation.deformed_nodes(k)
    moved = problem.mesh.with_nodes(x1)
    assert np.sum(moved.normals * problem.mesh.normals, axis=1).min() > 0.5
    assert (moved.areas / problem.mesh.areas).min() > 0.3
    fuselage = problem.mesh.corner_idx[problem.mesh.group_idx == problem.mesh.group_names.index("fuselage")]
    nodes = np.intersect1d(problem.deformation.patches[0].node_idx, fuselage)
    dy = (x1 - x0)[nodes, 1]
    assert dy.min() < -0.05 and dy.max() <= 1e-12


@pytest.mark.slow
def test_optimisation_at_w1_lowers_f_within_the_converged_stratford_limit():
    """The defaults (tapered edges, cubic fit, L_lam traced per angle): the original meets the
    converged constraint, and SQP lowers F within it."""
    logging.getLogger("solver.surface").setLevel(logging.ERROR)
    case = wf.build(wf.Params(angle_weight=1.0))
    res = optimise(case.problem, max_iter=MAX_ITER_TEST)
    first = res.iterates[0]
    last = res.final if res.final.is_feasible else res.iterates[res.best_feasible or 0]
    assert res.status in ("converged", "iteration_limit"), res.message
    g_crit = case.problem.stratford.g_crit
    assert first.G_M.max() < g_crit  # the converged constraint holds at the start ...
    assert np.all(last.G_M <= g_crit + FEASIBILITY_TOL)  # ... and at the end, at both angles
    assert last.is_feasible
    assert last.F < first.F - 1e-3 * first.F  # F(8°) lower by more than 0.1 %
    lo, hi = case.problem.deformation.bounds()
    assert np.all(last.k >= lo - 1e-12) and np.all(last.k <= hi + 1e-12)
    assert np.abs(last.k).max() > 0.01  # the shape did change


@pytest.mark.slow
def test_optimisation_at_w1_cures_the_root_separation_and_lowers_f():
    """The dissertation's set-up with one L_lam law for both angles (``laminar="fixed"``, the
    8° integrals with the region's Vmax): separation cured and F lower."""
    logging.getLogger("solver.surface").setLevel(logging.ERROR)
    case, problem = dissertation_set_up(angle_weight=1.0, laminar="fixed")
    res = optimise(problem, max_iter=MAX_ITER_TEST)
    first, last = res.iterates[0], res.final
    assert res.status in ("converged", "iteration_limit"), res.message
    g_crit = problem.stratford.g_crit
    assert first.G_M.max() > g_crit + 0.02  # from above ...
    assert np.all(last.G_M <= g_crit + FEASIBILITY_TOL)  # ... to the bound, at both angles
    assert last.is_feasible
    assert last.F < first.F - 1e-3 * first.F  # F(8°) lower by more than 0.1 %
    lo, hi = problem.deformation.bounds()
    assert np.all(last.k >= lo - 1e-12) and np.all(last.k <= hi + 1e-12)
    assert np.abs(last.k).max() > 0.01  # the shape did change


@pytest.mark.slow
def test_with_laminar_lengths_traced_per_angle_the_root_separation_is_cured():
    """In the dissertation's set-up the L_lam traced per design angle (each streamline's own
    Vmax) makes the original root at 8° far worse (G_M 0.750 against 0.50): the run (60
    iterates: the restart protocol's phase 2 is feasible after about 16) still ends on the
    bound at both angles. Measured, not asserted: F at w = 1 ends about 2 % above the
    original's, the price of the cure under this stricter constraint (with
    ``laminar="fixed"`` it falls, test above)."""
    logging.getLogger("solver.surface").setLevel(logging.ERROR)
    case, problem = dissertation_set_up(angle_weight=1.0)
    assert problem.stratford.laminar.mode == "blend"
    res = optimise(problem, max_iter=60)
    first = res.iterates[0]
    last = res.final if res.final.is_feasible else res.iterates[res.best_feasible or 0]
    g_crit = problem.stratford.g_crit
    assert first.G_M.max() > g_crit + 0.2
    assert last.is_feasible and np.all(last.G_M <= g_crit + FEASIBILITY_TOL)
    assert np.all(res.G_M_live <= g_crit + 0.01)  # with the final shape's own parameters too
