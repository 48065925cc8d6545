"""Server-side latency from a slider event to the new scene sent, in-process.

    python benchmarks/bench_slider_latency.py [--case bulb_keel] [--params JSON] [--n 30]
                                              [--no-laminar-cache] [--compare-fresh]
                                              [--gradient cubic] [--compare-gradient linear --rounds 2]

``--compare-gradient G`` times the case with ``--gradient`` and with G alternately in one process
(``--rounds`` times each) and adds the ratio of their medians (the surface fit's share of the
slider path; the machine is shared, so only ratios from one run are compared).

(``--params '{"n_span": 14, "hull_n_columns": 30}'`` gives the keel 1768 panels.)

Drives the real DesignSession + Viewer on a viser server (127.0.0.1, no browser): each
event assigns a control-point slider's value from Python, which runs the very callback a
browser's slider event runs (viser calls ``on_update`` callbacks inline on assignment).
The clock stops when the viewer's new GLB has been handed to viser for the browsers
(tests/scene_probe.py records ``add_glb`` / ``glb_data`` writes). Events are isolated: the
next one is sent after the previous frame has been swapped in (SceneView's swap delay is
not part of the latency; while a drag is faster than a solve, latest-wins drops requests).

Prints JSON: median, p90 and n of the latency, and the median of each stage:

    session_s   slider event -> SessionState emitted (request, solver-thread wake-up, solve)
      assembly_s, factor_s, solve_s   the flow solve (solver.flow timings)
      post_s      surface fields, cost, Stratford parameters and G, geometric constraints
      other_s     constraints vector, CL, the state itself
    draw_s      state -> GLB built and queued (field, range, overlays, GLB, colour bar, readout)
    handoff_s   the rest: thread hand-offs and the SceneView writer assigning glb_data

The session solves each shape from the last one's matrices (solver.dense_update: the moved
panels' rows and columns reassembled, GMRES on an earlier LU with the exact difference,
solver.lu_update); ``update_median`` gives the panels each event moved, the panels in that
difference and the GMRES iterations. ``lu_ref_s`` is the median of ten dense LUs of the
case's size timed in the same run, five before the events and five after (the best of them in
``lu_ref_min_s``: on a loaded machine one LU varies by 2x over minutes, and a median latency
compares with a median LU), ``ratio_to_lu`` the median latency over it; with
``--compare-fresh`` the same events are also timed with a fresh assembly and LU per shape.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from workbench_stack import viewer_stack  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_solver import lu_times  # noqa: E402  (the same dense-LU reference as the solver benchmark)

STAGES = ("session_s", "assembly_s", "factor_s", "solve_s", "post_s", "other_s", "draw_s", "handoff_s")
UPDATE_KEYS = ("moved_panels", "update_rank_panels", "iterations")


def run(
    case: str,
    n: int,
    cache_laminar_length: bool,
    params: dict | None = None,
    warmup: int = 3,
    incremental: bool = True,
    gradient: str | None = None,
) -> dict:
    from solver.analysis import Evaluator
    from static_cases import build_case

    if not incremental:  # the fresh assembly and LU of every shape, for comparison
        Evaluator.use_incremental_solves = lambda self: None  # type: ignore[method-assign]

    rows = []
    # before the session starts (its drag estimate would run beside these LUs)
    lu_before = lu_times(int(build_case(case, params).problem.mesh.n_panels), 5)
    from workbench.design import DesignSettings

    # the fit travels with the settings, as it does with a run (None: the default)
    settings = DesignSettings(
        case, dict(params or {}), **({} if gradient is None else {"gradient": gradient})
    )
    with viewer_stack(case, params, cache_laminar_length=cache_laminar_length, settings=settings) as stack:
        probed, session, viewer = stack.probed, stack.session, stack.viewer
        if not viewer.wait_drawn(1, 60) or probed.scene.wait_for(1, 30) is None:
            raise RuntimeError("the first state was never drawn")
        viewer.scene_view.wait_displayed(5.0)
        sliders = viewer.controls.control_sliders
        if not sliders:
            raise ValueError(f"case {case!r} has no control points to move.")
        rng = np.random.default_rng(1)
        lo, hi = sliders[0].min, sliders[0].max
        for event in range(warmup + n):
            slider = sliders[int(rng.integers(len(sliders)))]
            value = float(np.round(rng.uniform(0.3 * lo, 0.3 * hi) / slider.step) * slider.step)
            if value == slider.value:
                value = 0.0 if slider.value != 0 else slider.step
            count = probed.scene.count
            t0 = time.perf_counter()
            slider.value = value  # the slider's own callback: session.request(control=...)
            write = probed.scene.wait_for(count + 1, 30)
            if write is None:
                raise RuntimeError("no new GLB within 30 s of a slider event")
            state = session.state
            timings = state.evaluation.timings_s
            viewer.scene_view.wait_displayed(5.0)  # isolate the next event from this swap
            time.sleep(0.05)
            if event < warmup:
                continue
            total = write.t - t0
            draw = viewer.last_draw_s or 0.0
            rows.append(
                {
                    "latency_s": total,
                    "session_s": state.latency_s,
                    "assembly_s": timings["assembly_s"],
                    "factor_s": timings["factor_s"],
                    "solve_s": timings["solve_s"],
                    "post_s": timings["post_s"],
                    "other_s": state.latency_s - timings["total_s"],
                    "draw_s": draw,
                    "handoff_s": total - state.latency_s - draw,
                    "moved_panels": timings.get("moved_panels", np.nan),
                    "update_rank_panels": timings.get("update_rank_panels", np.nan),
                    "iterations": max(timings.get("iterations", [0]), default=0),
                }
            )
    lat = np.array([r["latency_s"] for r in rows])
    lu_all = lu_before + lu_times(int(session.case.problem.mesh.n_panels), 5)
    lu_ref = float(np.median(lu_all))
    return {
        "benchmark": "slider_latency",
        "case": case,
        "case_params": params or {},
        "n_panels": int(session.case.problem.mesh.n_panels),
        "gradient": settings.gradient,
        "laminar_cache": cache_laminar_length,
        "n": len(rows),
        "incremental_solves": incremental,
        "median_s": float(np.median(lat)),
        "lu_ref_s": lu_ref,
        "lu_ref_min_s": min(lu_all),
        "ratio_to_lu": float(np.median(lat) / lu_ref),
        "session_ratio_to_lu": float(np.median([r["session_s"] for r in rows]) / lu_ref),
        "p90_s": float(np.percentile(lat, 90)),
        "max_s": float(lat.max()),
        "stages_median_s": {key: float(np.median([r[key] for r in rows])) for key in STAGES},
        # the slider path's work per event (solver.dense_update): panels moved by the event, panels
        # in the difference from the factorised matrix, GMRES iterations (NaN on the fresh path)
        "update_median": {key: float(np.median([r[key] for r in rows])) for key in UPDATE_KEYS},
        "cpus": os.cpu_count(),
        "load_avg_1min": os.getloadavg()[0],
        "python": platform.python_version(),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", default="bulb_keel", help="bulb_keel has 1784 panels")
    parser.add_argument(
        "--params", type=json.loads, default=None, help="case parameters as JSON (e.g. mesh sizes)"
    )
    parser.add_argument("--n", type=int, default=30, help="slider events timed")
    parser.add_argument(
        "--no-laminar-cache",
        action="store_true",
        help="trace L_lam streamlines on every solve (session default: cached)",
    )
    parser.add_argument(
        "--compare-fresh", action="store_true", help="also time a fresh assembly and LU per shape"
    )
    parser.add_argument("--gradient", default=None, help="surface-gradient fit (default: the case's)")
    parser.add_argument("--compare-gradient", default=None, help="also time this fit, alternately")
    parser.add_argument("--rounds", type=int, default=2, help="alternations with --compare-gradient")
    args = parser.parse_args(argv)
    if args.n < 1 or args.rounds < 1:
        print("error: --n and --rounds must be at least 1", file=sys.stderr)
        return 2
    import logging

    logging.basicConfig(level=logging.ERROR)
    cache = not args.no_laminar_cache
    if args.compare_gradient is not None:
        print(json.dumps(compare_gradients(args, cache), indent=2))
        return 0
    results = [run(args.case, args.n, cache, args.params, gradient=args.gradient)]
    if args.compare_fresh:
        results.append(run(args.case, args.n, cache, args.params, incremental=False, gradient=args.gradient))
    print(json.dumps(results if args.compare_fresh else results[0], indent=2))
    return 0


def compare_gradients(args, cache: bool) -> dict:
    """``--gradient`` and ``--compare-gradient`` timed alternately, ``--rounds`` times each."""
    results: dict[str, list[dict]] = {"fit": [], "compare": []}
    for _ in range(args.rounds):
        results["fit"].append(run(args.case, args.n, cache, args.params, gradient=args.gradient))
        results["compare"].append(run(args.case, args.n, cache, args.params, gradient=args.compare_gradient))
    med = {key: float(np.median([r["median_s"] for r in rows])) for key, rows in results.items()}
    post = {
        key: float(np.median([r["stages_median_s"]["post_s"] for r in rows])) for key, rows in results.items()
    }
    return {
        "benchmark": "slider_latency_fit_ratio",
        "case": args.case,
        "gradient": results["fit"][0]["gradient"],
        "compare_gradient": results["compare"][0]["gradient"],
        "median_s": med["fit"],
        "compare_median_s": med["compare"],
        "ratio_median": med["fit"] / med["compare"],
        "post_s": post["fit"],
        "compare_post_s": post["compare"],
        "runs": results,
    }


if __name__ == "__main__":
    raise SystemExit(main())
