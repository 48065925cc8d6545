"""Viscous (boundary-layer) drag estimate against one analysis of the same case, same run.

For every built-in case: one analysis is ``Evaluator.evaluate`` at k = 0 with the Stratford
parameters held (flow solve, surface fields, cost, Stratford constraint: what a slider move and
a frozen SLSQP step cost; ``analysis_traced_s`` is the analysis that also traces every region
panel's streamline for its own parameters, the restart protocol's phase 1), the viscous estimate is
``drag_of_evaluation`` on it (strips, layers and drag of every design angle). Each time is
the median of ``--repeat`` runs after one warm-up (numba compiled or loaded from its cache);
the ratio is viscous / analysis, measured in the same process one after the other. The issue's
target is a ratio ≤ 1 on the 1780-panel keel.

    python benchmarks/bench_viscous.py [--cases bulb_keel hpv_fairing] [--repeat 5]

Prints JSON {"cases": [{case, n_panels, n_angles, analysis_s, analysis_traced_s, viscous_s, ratio,
n_strips}, ...]}.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time

import numpy as np

from solver.analysis import Evaluator
from solver.boundary_layer.summary import layers_of_evaluation
from static_cases import CASE_NAMES, build_case


def bench_case(name: str, repeat: int) -> dict:
    case = build_case(name)
    problem = case.problem
    evaluator = Evaluator(problem)
    k0 = np.zeros(evaluator.n_design)

    def viscous(ev):  # the same call the workbench makes (solver.boundary_layer.summary)
        return layers_of_evaluation(ev, problem.flow.nu_m2_s, case.s_ref_m2, case.body_symmetry)

    ev = evaluator.evaluate(k0)
    held = ev.stratford_params  # None without a Stratford constraint: nothing to trace
    viscous(ev)  # warm-up
    analysis, traced, estimate, strips = [], [], [], 0
    for _ in range(repeat):
        time.sleep(0.2)  # let OpenBLAS threads settle after the previous factorisation
        t0 = time.perf_counter()
        ev = evaluator.evaluate(k0, held)
        t1 = time.perf_counter()
        _, results = viscous(ev)
        t2 = time.perf_counter()
        evaluator.evaluate(k0)
        t3 = time.perf_counter()
        analysis.append(t1 - t0)
        estimate.append(t2 - t1)
        traced.append(t3 - t2)
        strips = sum(r.n_strips for r in results)
    a, v = float(np.median(analysis)), float(np.median(estimate))
    return {
        "case": name,
        "n_panels": problem.mesh.n_panels,
        "n_angles": len(problem.flow.alphas_deg),
        "analysis_s": round(a, 4),
        "analysis_traced_s": round(float(np.median(traced)), 4),
        "viscous_s": round(v, 4),
        "ratio": round(v / a, 3),
        "n_strips": strips,
    }


def main(argv=None) -> int:
    logging.basicConfig(level=logging.ERROR)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", default=[c for c in CASE_NAMES], choices=CASE_NAMES)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    out = {"cases": [bench_case(name, args.repeat) for name in args.cases]}
    json.dump(out, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
