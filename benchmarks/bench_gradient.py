"""Gradient benchmark: exact adjoint gradient against one analysis and against finite differences.

A prolate spheroid (3:1, 1800 panels on the half y >= 0, y symmetry plane), a patch of 12 × 7 =
84 control points on about a quarter of the panels (normal deformation, Eq. 4.5 tapers), two
design angles (0° and 4°), the biased cost F_b, the Stratford constraint and the analysis as in
an optimisation. Prints JSON:

    {"n_panels", "n_design", "n_moving_panels", "analysis_s", "gradient_s", "fd_gradient_s",
     "ratio_gradient_to_analysis", "ratio_fd_to_gradient", "fd_check_max_rel_err",
     "slsqp_iteration_s", "slsqp_iterations", "ratio_slsqp_iteration_to_analysis",
     "slsqp_free_phase_iteration_s", "final_live_parameters_s", "recovery", "gradient_stages_s"}

analysis_s and gradient_s are the best of ``--repeat`` runs. fd_gradient_s is the cost of the
same gradient by forward differences (n_design + 1 analyses, timed). fd_check_max_rel_err
compares the adjoint with central differences (Richardson-extrapolated) on 6 control points.
slsqp_iteration_s is the mean wall time per SLSQP iteration of a short optimisation with frozen
Stratford parameters (the steady state), from the iterates' own clock; final_live_parameters_s is
the one evaluation at the end of every run under the final shape's own live parameters (the
second G_M; with ``recovery="streamline"`` it traces the region's streamlines);
slsqp_free_phase_iteration_s is the mean per iteration of a run whose parameters are recomputed
every iteration (``protocol="continue"``, 3 iterations, that final evaluation included).

    python benchmarks/bench_gradient.py [--repeat 3] [--gradient cubic|quadratic|linear]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

import numpy as np

from solver.adjoint import compute_gradients
from solver.analysis import Evaluator
from solver.deformation import Deformation, Patch, node_normals, taper_two_sided
from solver.primitives import sphere_mesh
from solver.problem import (
    CostSettings,
    DesignProblem,
    FlowConditions,
    LaminarLength,
    StratfordSettings,
)


def spheroid_problem(n_panels: int = 1780) -> DesignProblem:
    sphere = sphere_mesh(n_panels, half=True)
    nodes = sphere.nodes * np.array([1.5, 0.5, 0.5])  # 3 m long, 1 m diameter
    mesh = sphere.with_nodes(nodes)
    symmetry = ("y",)
    normals = node_normals(mesh, symmetry)
    # Patch: the rear half of the upper side (x > 0 is downstream... x runs nose(+1.5) to tail(-1.5)
    # in sphere coordinates; use the afterbody x < 0 and z > 0: about a quarter of the panels).
    sel = np.nonzero((nodes[:, 0] <= 0.0) & (nodes[:, 2] >= 0.0))[0]
    x, y, z = nodes[sel].T
    u = np.clip(-x / 1.5, 0.0, 1.0)
    v = np.clip(np.arctan2(z, y) / np.pi * 2.0, 0.0, 1.0)  # 0 at the side (z = 0), 1 on top
    vectors = normals[sel] * (taper_two_sided(u) * taper_two_sided(0.5 * v + 0.25))[:, None]
    patch = Patch("afterbody", sel, np.stack([u, v], axis=1), vectors, 12, 7)
    return DesignProblem(
        mesh=mesh,
        symmetry=symmetry,
        deformation=Deformation(mesh, (patch,)),
        flow=FlowConditions(alphas_deg=(0.0, 4.0), speed_m_s=20.0, nu_m2_s=1.5e-5),
        cost=CostSettings(bias_per_m=-0.1, angle_weight=0.5),
        stratford=StratfordSettings(
            g_crit=0.35,
            a0=100.0,
            heaviside=(0.2, 0.01),
            laminar=LaminarLength("constant", value_m=0.5),
        ),
    )


def central_difference(evaluator, k0, params, c, step):
    """(F, G_M...) derivatives with respect to control point c by a central difference."""
    kp, km = k0.copy(), k0.copy()
    kp[c] += step
    km[c] -= step
    ep, em = evaluator.evaluate(kp, params), evaluator.evaluate(km, params)
    return np.concatenate([[ep.F - em.F], ep.G_M - em.G_M]) / (2 * step)


def best_of(fn, repeat):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--gradient", default=None, help="surface-gradient fit (default: the problem's)")
    args = parser.parse_args(argv)
    problem = spheroid_problem()
    if args.gradient is not None:
        problem = dataclasses.replace(problem, gradient=args.gradient)
    evaluator = Evaluator(problem)
    rng = np.random.default_rng(0)
    k0 = 0.01 * rng.standard_normal(evaluator.n_design)
    ev = evaluator.evaluate(k0)
    compute_gradients(evaluator, ev)  # warm-up (numba cache load)
    params = ev.stratford_params
    analysis_s, ev = best_of(lambda: evaluator.evaluate(k0, params), args.repeat)
    gradient_s, grad = best_of(lambda: compute_gradients(evaluator, ev), args.repeat)

    # forward differences: n_design + 1 analyses
    t0 = time.perf_counter()
    h = 1e-6
    base = evaluator.evaluate(k0, params)
    for c in range(evaluator.n_design):
        k = k0.copy()
        k[c] += h
        evaluator.evaluate(k, params)
    fd_gradient_s = time.perf_counter() - t0 + 0.0 * base.F

    # accuracy check: central differences with Richardson extrapolation on 6 control points
    errs = []
    for c in np.linspace(0, evaluator.n_design - 1, 6).astype(int):
        # steps large enough that rounding in the solve does not dominate: G_M derivatives are
        # ~1e-5, and the error of Richardson central differences fell from 3e-4 to 3e-6 going
        # from h = 1e-4 to 1.6e-3 (measured), i.e. it was rounding, not truncation
        fine = central_difference(evaluator, k0, params, c, 8e-4)
        coarse = central_difference(evaluator, k0, params, c, 1.6e-3)
        fd = (4 * fine - coarse) / 3
        ad = np.concatenate([[grad.dF_dk[c]], grad.dG_M_dk[:, c]])
        scale = np.maximum(np.abs(fd), 1e-3 * np.max(np.abs(fd)))
        errs.append(np.max(np.abs(ad - fd) / scale))

    # a few SLSQP iterations
    from solver.optimise import optimise

    # steady state: frozen Stratford parameters (the phase an optimisation spends most time in)
    # timed from the iterates' own clock: the run ends with one evaluation of the final shape
    # under its own live parameters (both G_M values are reported), once per run, not per step
    result = optimise(problem, max_iter=8, stratford_params=params, evaluator=evaluator)
    its = result.iterates
    slsqp_iteration_s = (its[-1].wall_s - its[0].wall_s) / max(result.n_iter, 1)
    final_live_s = result.wall_s - its[-1].wall_s
    # the free phase restarts SLSQP every iteration with new Stratford parameters
    t0 = time.perf_counter()
    free = optimise(problem, max_iter=3, evaluator=evaluator, protocol="continue")
    slsqp_free_iteration_s = (time.perf_counter() - t0) / max(free.n_iter, 1)

    out = {
        "gradient": problem.gradient,
        "n_panels": problem.mesh.n_panels,
        "n_design": evaluator.n_design,
        "n_moving_panels": int(len(problem.deformation.moving_panel_idx)),
        "analysis_s": round(analysis_s, 4),
        "gradient_s": round(gradient_s, 4),
        "fd_gradient_s": round(fd_gradient_s, 3),
        "ratio_gradient_to_analysis": round(gradient_s / analysis_s, 3),
        "ratio_fd_to_gradient": round(fd_gradient_s / gradient_s, 1),
        "fd_check_max_rel_err": float(f"{max(errs):.3g}"),
        "slsqp_iteration_s": round(slsqp_iteration_s, 4),
        "slsqp_iterations": result.n_iter,
        "ratio_slsqp_iteration_to_analysis": round(slsqp_iteration_s / analysis_s, 2),
        "slsqp_free_phase_iteration_s": round(slsqp_free_iteration_s, 4),
        "final_live_parameters_s": round(final_live_s, 4),
        "recovery": problem.stratford.recovery if problem.stratford is not None else None,
        "gradient_stages_s": {k: round(v, 4) for k, v in grad.timings_s.items()},
    }
    json.dump(out, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
