"""Mesh convergence of the design quantities of every built-in case.

For each case, F_w and G_M of each design angle at the original shape (k = 0, Stratford
parameters of that flow) on the default mesh and on meshes with about 2× and 4× the panels
(every panel count of the case's resolution parameters times √2 and 2). Prints JSON; with
``--markdown FILE`` also writes the table docs/mesh_convergence.md shows.

    python docs/case_convergence.py [--gradient cubic|quadratic|linear] [--cases wing_fuselage ...]
                                    [--levels 0 1 2] [--markdown docs/mesh_convergence_table.md]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

import numpy as np

from solver.analysis import Evaluator
from solver.gradient_fits import DEFAULT_GRADIENT, GRADIENT_FITS
from solver.stratford import reported_edges
from static_cases import CASE_NAMES, build_case, default_params

#: resolution parameters of each case, scaled by √2 (level 1) and 2 (level 2)
RESOLUTION = {
    "sphere": ("n_panels",),
    "hpv_fairing": ("n_streamwise", "n_girth"),
    "wing_fuselage": (
        "n_chordwise",
        "n_spanwise",
        "n_fuselage_above",
        "n_fuselage_below",
        "n_fuselage_ahead",
        "n_fuselage_behind",
    ),
    "bulb_keel": (
        "n_chord",
        "n_span",
        "hull_n_columns",
        "hull_rows_per_side",
        "hull_ring_layers",
        "bulb_n_columns",
        "bulb_n_around",
        "bulb_ring_layers",
    ),
}
SCALES = (1.0, np.sqrt(2.0), 2.0)


def refined_params(case: str, level: int) -> dict:
    defaults = default_params(case)
    out = {}
    for name in RESOLUTION[case]:
        value = getattr(defaults, name)
        factor = SCALES[level] ** 2 if name == "n_panels" else SCALES[level]
        out[name] = int(round(value * factor))
    return out


def measure(case: str, level: int, gradient: str) -> dict:
    params = refined_params(case, level)
    built = build_case(case, params)
    problem = dataclasses.replace(built.problem, gradient=gradient)
    t0 = time.perf_counter()
    ev = Evaluator(problem).evaluate(np.zeros(problem.deformation.n_design))
    return {
        "params": params,
        "n_panels": problem.mesh.n_panels,
        "F": ev.F,
        "G_M": [float(g) for g in ev.G_M],
        # next to trailing edges and junctions: reported, not constrained (None: no such panels)
        "G_edges": reported_edges(ev.G_edges),
        "alphas_deg": [float(a) for a in problem.flow.alphas_deg],
        "time_s": round(time.perf_counter() - t0, 2),
    }


def markdown(report: dict) -> str:
    lines = [
        f"Fit: `{report['gradient']}`. F_w and G_M at the original shape; "
        "change = (finest − default)/default.",
        "",
        "| case | panels | F_w | G_M per angle | G next to edges (reported) |",
        "|---|---|---|---|---|",
    ]

    def per_angle(values, alphas) -> str:
        return ", ".join(f"{g:.4f} ({a:g}°)" for g, a in zip(values, alphas)) if values else "—"

    def change_of(first, last) -> str:
        if not first or not last:
            return "—"
        return ", ".join(f"{100 * (g1 / g0 - 1.0):+.1f} %" for g0, g1 in zip(first, last))

    for case, rows in report["cases"].items():
        for r in rows:
            lines.append(
                f"| {case} | {r['n_panels']} | {r['F']:.4f} | {per_angle(r['G_M'], r['alphas_deg'])} | "
                f"{per_angle(r.get('G_edges'), r['alphas_deg'])} |"
            )
        if len(rows) > 1:
            df = rows[-1]["F"] / rows[0]["F"] - 1.0
            ratio = rows[-1]["n_panels"] / rows[0]["n_panels"]
            lines.append(
                f"| {case}: change | ×{ratio:.1f} | {100 * df:+.1f} % | "
                f"{change_of(rows[0]['G_M'], rows[-1]['G_M'])} | "
                f"{change_of(rows[0].get('G_edges'), rows[-1].get('G_edges'))} |"
            )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gradient", choices=list(GRADIENT_FITS), default=DEFAULT_GRADIENT)
    parser.add_argument("--cases", nargs="+", choices=list(CASE_NAMES), default=list(CASE_NAMES))
    parser.add_argument("--levels", nargs="+", type=int, choices=(0, 1, 2), default=[0, 1, 2])
    parser.add_argument("--markdown", default=None, help="also write the table to this file")
    args = parser.parse_args(argv)
    report: dict = {"gradient": args.gradient, "cases": {}}
    for case in args.cases:
        report["cases"][case] = [measure(case, level, args.gradient) for level in sorted(args.levels)]
        print(f"{case}: done", file=sys.stderr)
    json.dump(report, sys.stdout, indent=1)
    print()
    if args.markdown:
        with open(args.markdown, "w", encoding="utf-8") as fh:
            fh.write(markdown(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
