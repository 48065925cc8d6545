"""Each built-in case optimised with the old set-up (one suction peak for the region, one L_lam
law for all angles, parameters frozen after the first iterations and SLSQP continuing) and the
dissertation's (recovery per streamline, L_lam traced per angle, parameters settled with live
values, then SLSQP again from the original shape with them frozen); writes
docs/protocol_comparison.json (docs/theory.md section 8). Every row uses the dissertation's
set-up of the flow (``workbench.design.dissertation_settings``: the first-order surface fit and
the Stratford region at full weight up to the trailing edges and junctions), so that the rows
differ in the protocol only.

    python docs/protocol_comparison.py [CASE ...] [--max-iter N] [--setups old new new-indented]
    python docs/protocol_comparison.py --measure-only     # shape measures of the stored rows
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

from solver.optimise import optimise
from workbench.design import DesignSettings, build_design_case, configured_problem, dissertation_settings

DOCS = Path(__file__).resolve().parent
STRATFORD_CASES = ("hpv_fairing", "wing_fuselage", "bulb_keel")
#: (label, recovery, protocol, start shape: None for the original)
SETUPS = (
    ("old", "region", "continue", None),
    ("new", "streamline", "restart", None),
    ("new-indented", "streamline", "restart", "indented"),  # another start, another optimum (4.3)
)
#: the cases whose L_lam is traced per design angle by default; the old set-up uses their
#: earlier one law for both angles (``laminar="fixed"``)
TRACED_LAMINAR = ("wing_fuselage", "bulb_keel")


def outcome(result) -> dict:
    """F and G_M before and after (frozen and the final shape's own), feasibility, ending."""
    first, last = result.iterates[0], result.final
    return {
        "F0": first.F,
        "F": last.F,
        "G_M0": first.G_M.tolist(),
        "G_M_frozen": last.G_M.tolist(),
        "G_M_live": result.G_M_live.tolist(),
        "feasible": last.is_feasible,
        "status": result.status,
        "n_iter": result.n_iter,
    }


def run(case_name: str, recovery: str, protocol: str, max_iter: int, start: str | None = None) -> dict:
    fixed = recovery == "region" and case_name in TRACED_LAMINAR
    # the dissertation's set-up (first-order fit, Stratford region at full weight up to the
    # trailing edges and junctions) for every row: the comparison is of the protocols
    settings = dissertation_settings(case_name, {"laminar": "fixed"} if fixed else {})
    case = build_design_case(settings)
    problem = configured_problem(case, settings)
    problem = replace(problem, stratford=replace(problem.stratford, recovery=recovery))
    k0 = None if start is None else case.extra["start_shapes"][start]
    t0 = time.perf_counter()
    result = optimise(problem, k0=k0, max_iter=max_iter, protocol=protocol)
    first, last = result.iterates[0], result.final
    region = problem.stratford.region_idx
    return {
        "case": case_name,
        "laminar": problem.stratford.laminar.mode,
        "recovery": recovery,
        "protocol": protocol,
        "g_crit": problem.stratford.g_crit,
        **outcome(result),
        "n_free": sum(it.phase == "free" for it in result.iterates),
        "wall_s": time.perf_counter() - t0,
        "start_params": list(first.params_summary),
        "frozen_params": [q.summary(region) for q in result.stratford_params or ()],
        "live_params": [q.summary(region) for q in result.live_params or ()],
        "k": last.k.tolist(),
    }


def shape_measures(case_name: str, k) -> dict:
    """What the qualitative claims of Chapter 4 look at, from the design vector alone (no solve):
    per patch the largest node displacement [m]; the fairing's widest section (x of the node of
    largest y) before and after; the wing–fuselage fuselage nodes' spanwise displacement above
    and below the wing (negative: the fuselage indents)."""
    import numpy as np

    settings = DesignSettings(case_name)
    problem = configured_problem(build_design_case(settings), settings)
    d = problem.deformation
    x0 = problem.mesh.nodes
    x1 = d.deformed_nodes(np.asarray(k, dtype=float))
    moved = np.linalg.norm(x1 - x0, axis=1)
    out: dict = {"max_displacement_m": {p.name: float(moved[p.node_idx].max()) for p in d.patches}}
    if case_name == "hpv_fairing":
        out["widest_x_m"] = [float(x0[np.argmax(x0[:, 1]), 0]), float(x1[np.argmax(x1[:, 1]), 0])]
    if case_name == "wing_fuselage":
        mesh = problem.mesh
        fuselage = mesh.corner_idx[mesh.group_idx == mesh.group_names.index("fuselage")]
        on_fuselage = np.intersect1d(d.patches[0].node_idx, fuselage)
        dy = (x1 - x0)[on_fuselage, 1]
        z = x0[on_fuselage, 2]
        out["fuselage_dy_min_m"] = {"above": float(dy[z > 0].min()), "below": float(dy[z < 0].min())}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cases", nargs="*", default=list(STRATFORD_CASES))
    parser.add_argument("--max-iter", type=int, default=300)
    parser.add_argument("--setups", nargs="*", default=[s[0] for s in SETUPS])
    parser.add_argument("--out", type=Path, default=DOCS / "protocol_comparison.json")
    parser.add_argument(
        "--measure-only", action="store_true", help="only recompute the shape measures of the rows"
    )
    args = parser.parse_args()
    rows = json.loads(args.out.read_text()) if args.out.exists() else []
    if args.measure_only:
        for row in rows:
            if "k" in row:  # rows of an earlier version of this script kept no design vector
                row["shape"] = shape_measures(row["case"], row["k"])
        args.out.write_text(json.dumps(rows, indent=1))
        return
    for case_name in args.cases:
        starts = build_design_case(DesignSettings(case_name)).extra.get("start_shapes", {})
        for label, recovery, protocol, start in (s for s in SETUPS if s[0] in args.setups):
            if start is not None and start not in starts:
                continue  # a start shape only some cases have
            row = {"setup": label, **run(case_name, recovery, protocol, args.max_iter, start)}
            row["shape"] = shape_measures(case_name, row["k"])
            rows = [r for r in rows if (r["case"], r["setup"]) != (case_name, label)] + [row]
            args.out.write_text(json.dumps(rows, indent=1))
            print(
                json.dumps(
                    {
                        k: row[k]
                        for k in (
                            "case",
                            "setup",
                            "F0",
                            "F",
                            "G_M0",
                            "G_M_frozen",
                            "G_M_live",
                            "feasible",
                            "status",
                            "n_iter",
                            "wall_s",
                        )
                    }
                ),
                flush=True,
            )


if __name__ == "__main__":
    main()
