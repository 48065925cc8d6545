"""Cost of the surface-gradient fits on the built-in cases' meshes: the post-processing and the
whole evaluation of one shape (what a slider event computes), per fit, in one process.

For each case and fit: ``fields_s`` (V, Cp, ∇Cp from μ: the weights and the two gradients),
``evaluate_s`` (Evaluator.evaluate at a small random design vector: solve, fields, cost,
Stratford) and ``gradient_s`` (the adjoint gradient), each the minimum over ``--repeat`` runs
of the CPU time of this process (``time.process_time``: less disturbed than wall time when
other jobs share the machine), the fits interleaved run by run. Prints JSON with the ratios to
the first-order fit:

    python benchmarks/bench_surface_fit.py [--cases bulb_keel wing_fuselage hpv_fairing] [--repeat 7]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
import time

import numpy as np

from solver.adjoint import compute_gradients
from solver.analysis import Evaluator
from solver.surface import GRADIENT_FITS, surface_fields
from static_cases import build_case


def cpu_time(fn, *args) -> float:
    t0 = time.process_time()
    fn(*args)
    return time.process_time() - t0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", default=["bulb_keel", "wing_fuselage", "hpv_fairing"])
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    report: dict = {"benchmark": "surface_fit_cost", "repeat": args.repeat, "cases": {}}
    for name in args.cases:
        case = build_case(name)
        evaluators = {g: Evaluator(dataclasses.replace(case.problem, gradient=g)) for g in GRADIENT_FITS}
        k = 0.01 * np.random.default_rng(0).standard_normal(case.problem.deformation.n_design)
        evaluations = {g: ev.evaluate(k) for g, ev in evaluators.items()}  # warm-up, numba cache
        for g, ev in evaluators.items():
            compute_gradients(ev, evaluations[g])
        times: dict[str, dict[str, list[float]]] = {
            g: {"fields_s": [], "evaluate_s": [], "gradient_s": []} for g in GRADIENT_FITS
        }
        for _ in range(args.repeat):
            for g, ev in evaluators.items():
                e = evaluations[g]
                times[g]["fields_s"].append(cpu_time(surface_fields, e.solution, ev.stencil))
                times[g]["evaluate_s"].append(cpu_time(ev.evaluate, k, e.stratford_params))
                times[g]["gradient_s"].append(cpu_time(compute_gradients, ev, e))
        best = {g: {key: min(v) for key, v in t.items()} for g, t in times.items()}
        report["cases"][name] = {
            "n_panels": case.problem.mesh.n_panels,
            "cpu_s": {g: {key: round(v, 5) for key, v in b.items()} for g, b in best.items()},
            "ratio_to_linear": {
                g: {key: round(best[g][key] / best["linear"][key], 3) for key in best[g]}
                for g in GRADIENT_FITS
            },
            "gradient_to_evaluate": {
                g: round(best[g]["gradient_s"] / best[g]["evaluate_s"], 3) for g in best
            },
        }
        print(f"{name}: done", file=sys.stderr)
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
