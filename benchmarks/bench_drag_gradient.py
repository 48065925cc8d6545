"""The exact drag gradient (solver/drag_gradient.py) against one analysis of the same case.

For every built-in case near k = 0: one analysis (``Evaluator.evaluate`` with the Stratford
parameters held, of a shape 0.1 mm from the last one along a random direction: what an
optimiser's step or a finite difference costs), the drag estimate on it (strips traced), the
gradient of CD_total along those strips (reverse sweep + the flow adjoint) and, for scale, the
adjoint gradient of F and G_M. Each time is the median of ``--repeat`` runs after one
warm-up, measured one after the other in the same process; the ratios are to the analysis.
The finite-difference gradient it replaces costs 2 n_design analyses and estimates
(``fd_ratio``, not run).

    python benchmarks/bench_drag_gradient.py [--cases hpv_fairing bulb_keel] [--repeat 3]

Prints JSON {"cases": [{case, n_panels, n_design, n_angles, analysis_s, estimate_s,
drag_gradient_s, functional_gradient_s, drag_gradient_ratio, fd_ratio}, ...]}.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time

import numpy as np

from solver.adjoint import compute_gradients
from solver.analysis import Evaluator
from solver.boundary_layer import ViscousSettings
from solver.boundary_layer.summary import layers_of_evaluation
from solver.drag_gradient import drag_gradient
from static_cases import CASE_NAMES, build_case


def bench_case(name: str, repeat: int) -> dict:
    case = build_case(name)
    problem = case.problem
    evaluator = Evaluator(problem)
    settings = ViscousSettings(nu_m2_s=problem.flow.nu_m2_s)
    k0 = np.zeros(evaluator.n_design)
    ev = evaluator.evaluate(k0)
    held = ev.stratford_params

    def estimate(e):
        return layers_of_evaluation(e, settings.nu_m2_s, case.s_ref_m2, case.body_symmetry, settings)[1]

    def gradient(e, results):
        return drag_gradient(
            evaluator, e, settings, s_ref_m2=case.s_ref_m2, body_symmetry=case.body_symmetry, results=results
        )

    gradient(ev, estimate(ev))  # warm-up (numba compiled or loaded from its cache)
    times: dict[str, list[float]] = {"analysis": [], "estimate": [], "drag": [], "functional": []}
    rng = np.random.default_rng(0)
    for r in range(repeat):
        time.sleep(0.2)
        k = k0 + 1e-4 * (r + 1) * rng.standard_normal(evaluator.n_design) / np.sqrt(evaluator.n_design)
        t0 = time.perf_counter()
        ev = evaluator.evaluate(k, held)
        t1 = time.perf_counter()
        results = estimate(ev)
        t2 = time.perf_counter()
        gradient(ev, results)
        t3 = time.perf_counter()
        compute_gradients(evaluator, ev)
        t4 = time.perf_counter()
        for key, dt in zip(times, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
            times[key].append(dt)
    med = {key: float(np.median(v)) for key, v in times.items()}
    return {
        "case": name,
        "n_panels": problem.mesh.n_panels,
        "n_design": evaluator.n_design,
        "n_angles": len(evaluator.alphas_deg),
        "analysis_s": round(med["analysis"], 4),
        "estimate_s": round(med["estimate"], 4),
        "drag_gradient_s": round(med["drag"], 4),
        "functional_gradient_s": round(med["functional"], 4),
        "drag_gradient_ratio": round(med["drag"] / med["analysis"], 3),
        "fd_ratio": round(2 * evaluator.n_design * (1.0 + med["estimate"] / med["analysis"]), 1),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", default=[c for c in CASE_NAMES if c != "sphere"])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    logging.disable(logging.WARNING)  # the estimate's lower-bound warnings are not timings
    print(json.dumps({"cases": [bench_case(c, args.repeat) for c in args.cases]}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
