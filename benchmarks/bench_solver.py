"""Flow-analysis benchmark: half spheres on a y symmetry plane, two freestreams.

Prints JSON {"analysis": [{n_panels, assembly_s, factor_s, solve_s, post_s, total_s, lu_ref_s,
ratio_total_to_lu, peak_rss_mb}, ...]}. lu_ref_s is scipy's dense LU of a random N × N matrix
timed in the same process, so the ratio is comparable across machines and loads.
Each figure is the best of ``--repeat`` runs (default 5), stage by stage, after one warm-up. Every run starts
after a 0.2 s pause, as an interactive re-solve does: right after a LAPACK factorisation
OpenBLAS's worker threads keep spinning for a while and slow the numba assembly that follows
on a 2-core machine by 1.5-3x (measured here), which would otherwise be charged to the
assembly of the next repetition.

    python benchmarks/bench_solver.py [--sizes 578 1150 1780 5000 10000] [--repeat 3]

With ``--fast`` it measures the fast path instead (solver.fast_solve: GMRES, FMM far field):
full spheres and wings with their wakes of ``--fast-sizes`` panels (default 2 000, 10 000,
40 000, 100 000, 200 000), each in its own process (its peak RSS alone, one case at a time),
with wall time, GMRES iterations, residual, peak RSS, and the error against the dense solve
where that fits (``--dense-max``): μ (max and RMS over max |μ|) and Cp (max, 99th percentile,
RMS). The dense LU of 10 000 unknowns is timed in the same run, before and after the cases
(the median is the reference of the ratios). The crossover is the smallest size at which the
fast path's analysis is faster than the dense one's, measured on the sizes where both ran.

    python benchmarks/bench_solver.py --fast [--fast-sizes 2000 10000 40000] [--bodies sphere wing]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

import numpy as np
import scipy.linalg

from solver.flow import solve_flow
from solver.primitives import sphere_mesh
from solver.surface import build_stencil, surface_fields


def peak_rss_mb() -> float:
    # ru_maxrss is in kB on Linux.
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def time_lu(n: int, repeat: int) -> float:
    """The best of ``repeat`` dense LUs of n unknowns [s]."""
    return min(lu_times(n, repeat))


def lu_times(n: int, repeat: int) -> list[float]:
    """``repeat`` timings of a dense LU of n unknowns [s], each after a 0.2 s pause."""
    rng = np.random.default_rng(0)
    times = []
    for _ in range(repeat):
        a = rng.random((n, n)) + n * np.eye(n)
        time.sleep(0.2)
        t0 = time.perf_counter()
        scipy.linalg.lu_factor(a, overwrite_a=True, check_finite=False)
        times.append(time.perf_counter() - t0)
        del a
    return times


def time_analysis(n_panels: int, repeat: int) -> dict:
    mesh = sphere_mesh(n_panels, half=True)
    stencil = build_stencil(mesh, ("y",))
    best = None
    for _ in range(repeat):
        time.sleep(0.2)
        t0 = time.perf_counter()
        sol = solve_flow(mesh, alphas_deg=[0.0, 5.0], symmetry=("y",))
        t1 = time.perf_counter()
        fields = surface_fields(sol, stencil)
        t2 = time.perf_counter()
        assert np.all(np.isfinite(fields.cp))
        row = {
            "assembly_s": sol.timings_s["assembly_s"],
            "factor_s": sol.timings_s["factor_s"],
            "solve_s": sol.timings_s["solve_s"],
            "post_s": t2 - t1,
            "total_s": t2 - t0,
        }
        # the floor of each stage over the repetitions (the VM's neighbours add noise)
        best = row if best is None else {k: min(best[k], row[k]) for k in row}
        del sol, fields
    lu = time_lu(mesh.n_panels, repeat)
    return {
        "n_panels": mesh.n_panels,
        **{k: round(v, 5) for k, v in best.items()},
        "lu_ref_s": round(lu, 5),
        "ratio_total_to_lu": round(best["total_s"] / lu, 3),
        "peak_rss_mb": round(peak_rss_mb(), 1),
    }


def body_case(body: str, n: int):
    """(mesh, symmetry, wake, alphas) of a full sphere or a wing (span 6, chord 1) with its wake."""
    from solver.wake import build_wake, detect_trailing_edges
    from solver.wing import wing_mesh

    if body == "sphere":
        return sphere_mesh(n, half=False), (), None, [0.0]
    n_chord = max(4, int(round(np.sqrt(n / 6.0))))
    mesh = wing_mesh(6.0, 1.0, "0012", n_chord=n_chord, n_span=int(round(n / (2 * n_chord))) // 2 * 2)
    return mesh, (), build_wake(mesh, detect_trailing_edges(mesh), length=30.0), [4.0]


def time_one_case(body: str, n: int, dense_max: int) -> dict:
    """The fast path on one mesh (in this process), and the dense one if it fits."""
    from solver.flow import solve_flow

    mesh, symmetry, wake, alphas = body_case(body, n)
    stencil = build_stencil(mesh, symmetry, wake=wake)
    solve_flow(sphere_mesh(300, half=False), [0.0], solver="fmm")  # warm-up: numba caches
    t0 = time.perf_counter()
    fast = solve_flow(mesh, alphas, symmetry=symmetry, wake=wake, solver="fmm")
    cp_fast = surface_fields(fast, stencil).cp
    wall = time.perf_counter() - t0
    t = fast.timings_s
    row = {
        "body": body,
        "n_panels": mesh.n_panels,
        "n_wake_panels": 0 if wake is None else wake.n_panels,
        "wall_s": round(wall, 3),
        **{k: round(t[k], 3) for k in ("assembly_s", "factor_s", "solve_s", "near_field_s", "closure_s")},
        "closure": t["closure"],
        "iterations": t["iterations"],
        "residual": t["residual"],
        "rtol": t["rtol"],
        "near_pairs": t["near_pairs"],
        "fmm_sources": t["fmm_sources"],
        "memory_estimate_gb": t["memory_estimate_gb"],
        "peak_rss_gb": round(peak_rss_mb() / 1024.0, 3),
    }
    if mesh.n_panels <= dense_max:
        t1 = time.perf_counter()
        dense = solve_flow(mesh, alphas, symmetry=symmetry, wake=wake, solver="dense")
        cp_dense = surface_fields(dense, stencil).cp
        row["dense_wall_s"] = round(time.perf_counter() - t1, 3)
        scale = np.abs(dense.mu).max()
        d_mu, d_cp = np.abs(fast.mu - dense.mu), np.abs(cp_fast - cp_dense)
        row.update(
            mu_err_max=float(d_mu.max() / scale),
            mu_err_rms=float(np.sqrt(np.mean(d_mu**2)) / scale),
            cp_err_max=float(d_cp.max()),
            cp_err_p99=float(np.percentile(d_cp, 99)),
            cp_err_rms=float(np.sqrt(np.mean(d_cp**2))),
            **cp_error_by_conditioning(d_cp, stencil),
        )
    return row


def cp_error_by_conditioning(d_cp: np.ndarray, stencil) -> dict:
    """Cp errors (F, N) on the panels whose surface fit is well-conditioned, and by stencil level.

    Where the least-squares fit is ill-conditioned (slivers at wing-tip caps) Cp amplifies any
    difference in μ: a 5e-9 μ difference there gave 1.7e-3 in Cp. The dense Cp is no more
    trustworthy there, so both figures are reported.
    """
    well = np.asarray(stencil.is_well_conditioned, dtype=bool)
    levels = np.asarray(stencil.levels)
    return {
        "cp_err_max_well_conditioned": float(d_cp[:, well].max()) if well.any() else None,
        "ill_conditioned_panels": int((~well).sum()),
        "cp_err_max_by_stencil_level": {
            str(int(lv)): float(d_cp[:, levels == lv].max()) for lv in np.unique(levels)
        },
        "panels_by_stencil_level": {str(int(lv)): int((levels == lv).sum()) for lv in np.unique(levels)},
    }


def run_fast_table(bodies, sizes, dense_max: int) -> dict:
    """Every case in its own process, one after the other; the 10 000-unknown LU around them."""

    def child(*args) -> str:
        proc = subprocess.run(
            [sys.executable, __file__, *map(str, args)], capture_output=True, text=True, check=False
        )
        if proc.returncode != 0:
            return json.dumps({"error": proc.stderr.strip().splitlines()[-1:]})
        return proc.stdout

    lu = [json.loads(child("--lu-only", 10000))["lu_s"]]
    rows = []
    for n in sizes:
        for body in bodies:
            row = json.loads(child("--one", body, n, "--dense-max", dense_max))
            rows.append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
    lu.append(json.loads(child("--lu-only", 10000))["lu_s"])
    lu_ref = float(np.median(lu))
    for row in rows:
        if "wall_s" in row:
            row["ratio_to_lu10000"] = round(row["wall_s"] / lu_ref, 3)
    both = sorted((r["n_panels"], r["wall_s"] < r["dense_wall_s"]) for r in rows if "dense_wall_s" in r)
    faster = [n for n, fast_wins in both if fast_wins]
    return {
        "fast_path": rows,
        "lu_10000_s": [round(v, 3) for v in lu],
        "lu_ref_s": round(lu_ref, 3),
        "crossover_panels": faster[0] if faster else None,
        "crossover_note": "smallest measured size where the fast analysis beat the dense one"
        if faster
        else f"the fast path was slower than dense at every size up to {dense_max} panels",
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[578, 1150, 1780, 5000, 10000])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--fast", action="store_true", help="the fast-path table (see the docstring)")
    parser.add_argument("--fast-sizes", type=int, nargs="+", default=[2000, 10000, 40000, 100000, 200000])
    parser.add_argument("--bodies", nargs="+", default=["sphere", "wing"], choices=["sphere", "wing"])
    parser.add_argument("--dense-max", type=int, default=10500, help="largest dense reference solve")
    parser.add_argument("--one", nargs=2, metavar=("BODY", "N"), help=argparse.SUPPRESS)
    parser.add_argument("--lu-only", type=int, metavar="N", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.lu_only:
        print(json.dumps({"lu_s": time_lu(args.lu_only, 2)}))
        return 0
    if args.one:
        print(json.dumps(time_one_case(args.one[0], int(args.one[1]), args.dense_max)))
        return 0
    if args.fast:
        json.dump(run_fast_table(args.bodies, args.fast_sizes, args.dense_max), sys.stdout, indent=2)
        print()
        return 0
    # Warm-up: numba kernels load from their cache (or compile once) outside the timings.
    time_analysis(200, 1)
    rows = [time_analysis(n, args.repeat if n <= 5000 else 2) for n in args.sizes]
    json.dump({"analysis": rows}, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
