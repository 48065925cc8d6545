"""Run each built-in case's default optimisation and write the README's figures.

For every run: F, G_M and wall time before/after (docs/case_results.json) and an SVG chart of
Cp along the case's cut line, original against optimised (docs/img/cp_<run>.svg), drawn by
the small SVG writer below (no plotting library needed).

    python docs/case_results.py [RUN ...]        # default: all runs in RUNS
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from solver.optimise import optimise
from solver.stratford import reported_edges
from workbench.design import DesignSettings, build_design_case, configured_problem
from workbench.viewer.charts import cut_samples

DOCS = Path(__file__).resolve().parent

#: run name -> (case, settings overrides, design angle index shown in the chart)
RUNS = {
    "hpv_fairing_b0": ("hpv_fairing", {"bias_per_m": 0.0}, 0),
    "hpv_fairing_b-0.2": ("hpv_fairing", {"bias_per_m": -0.2}, 0),
    "wing_fuselage_w1": ("wing_fuselage", {"angle_weight": 1.0}, 1),
    "bulb_keel_w0.5": ("bulb_keel", {"angle_weight": 0.5}, 0),
    # the rest of the dissertation's weight sweeps (numbers only; the README shows the above)
    "wing_fuselage_w0": ("wing_fuselage", {"angle_weight": 0.0}, 1),
    "wing_fuselage_w0.25": ("wing_fuselage", {"angle_weight": 0.25}, 1),
    "wing_fuselage_w0.5": ("wing_fuselage", {"angle_weight": 0.5}, 1),
    "wing_fuselage_w0.75": ("wing_fuselage", {"angle_weight": 0.75}, 1),
    "bulb_keel_w0": ("bulb_keel", {"angle_weight": 0.0}, 0),
    "bulb_keel_w1": ("bulb_keel", {"angle_weight": 1.0}, 0),
}
MAX_ITER = 300


def svg_chart(x, series, title, x_label, y_label, invert_y=True, width=640, height=360) -> str:
    """A line chart as SVG text: series = [(label, colour, y values)]."""
    left, right, top, bottom = 60, 20, 30, 45
    xs = np.asarray(x, dtype=float)
    ys = np.concatenate([np.asarray(s[2], dtype=float) for s in series])
    x0, x1 = float(xs.min()), float(xs.max())
    y0, y1 = float(np.nanmin(ys)), float(np.nanmax(ys))
    pad = 0.05 * (y1 - y0 or 1.0)
    y0, y1 = y0 - pad, y1 + pad

    def px(v):
        return left + (v - x0) / (x1 - x0 or 1.0) * (width - left - right)

    def py(v):
        t = (v - y0) / (y1 - y0)
        t = t if invert_y else 1.0 - t
        return top + t * (height - top - bottom)

    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
        f'font-family="sans-serif" font-size="12">',
        f'<rect width="{width}" height="{height}" fill="white"/>',
        f'<text x="{width / 2}" y="18" text-anchor="middle" font-size="14">{title}</text>',
    ]
    for t in np.linspace(y0 + pad, y1 - pad, 5):
        out.append(
            f'<line x1="{left}" x2="{width - right}" y1="{py(t):.1f}" y2="{py(t):.1f}" stroke="#ddd"/>'
        )
        out.append(f'<text x="{left - 6}" y="{py(t) + 4:.1f}" text-anchor="end">{t:.2f}</text>')
    for t in np.linspace(x0, x1, 6):
        out.append(f'<text x="{px(t):.1f}" y="{height - bottom + 16}" text-anchor="middle">{t:.2f}</text>')
    out.append(
        f'<text x="{(left + width - right) / 2}" y="{height - 8}" text-anchor="middle">{x_label}</text>'
    )
    out.append(
        f'<text x="14" y="{(top + height - bottom) / 2}" text-anchor="middle" '
        f'transform="rotate(-90 14 {(top + height - bottom) / 2})">{y_label}</text>'
    )
    for i, (label, colour, y) in enumerate(series):
        pts = " ".join(f"{px(a):.1f},{py(b):.1f}" for a, b in zip(xs, y))
        out.append(f'<polyline points="{pts}" fill="none" stroke="{colour}" stroke-width="2"/>')
        ly = height - bottom - 40 + 16 * i  # legend in the lower middle, clear of the curves
        out.append(
            f'<line x1="{width / 2 - 60}" x2="{width / 2 - 40}" y1="{ly}" '
            f'y2="{ly}" stroke="{colour}" stroke-width="2"/>'
        )
        out.append(f'<text x="{width / 2 - 35}" y="{ly + 4}">{label}</text>')
    out.append("</svg>")
    return "\n".join(out)


def run_case(name: str) -> dict:
    case_name, overrides, angle = RUNS[name]
    settings = DesignSettings(case_name, {}, overrides.get("bias_per_m"), overrides.get("angle_weight"))
    case = build_design_case(settings)
    problem = configured_problem(case, settings)
    t0 = time.perf_counter()
    result = optimise(problem, max_iter=MAX_ITER)
    wall = time.perf_counter() - t0
    first, last = result.iterates[0], result.final
    cut = case.cut_lines[0]
    samples = cut_samples(problem.mesh, cut.points_m, cut.label)
    cp0 = first.cp[angle][samples.panel_idx]
    cp1 = last.cp[angle][samples.panel_idx]
    nodes = problem.deformation.deformed_nodes(last.k)
    alpha = problem.flow.alphas_deg[angle]
    chart = svg_chart(
        samples.arc_length_m,
        [("original", "#7f7f7f", cp0), ("optimised", "#c0392b", cp1)],
        f"{name}: Cp along the {cut.label} (angle {alpha:g}°)",
        "arc length [m]",
        "Cp (suction up)",
    )
    (DOCS / "img").mkdir(exist_ok=True)
    (DOCS / "img" / f"cp_{name}.svg").write_text(chart)
    return {
        "run": name,
        "case": case_name,
        "settings": overrides,
        "angles_deg": list(problem.flow.alphas_deg),
        "F0": first.F,
        "F": last.F,
        "F_change_percent": 100.0 * (last.F / first.F - 1.0),
        "G_M0": first.G_M.tolist(),
        "G_M": last.G_M.tolist(),
        # next to trailing edges and junctions: reported, not constrained (None: no such panels)
        "G_edges0": reported_edges(first.G_edges),
        "G_edges": reported_edges(last.G_edges),
        "gradient": problem.gradient,
        "g_crit": None if problem.stratford is None else problem.stratford.g_crit,
        "feasible": last.is_feasible,
        "max_violation": last.max_violation,
        "status": result.status,
        "message": result.message,
        "n_iter": result.n_iter,
        "wall_s": round(wall, 1),
        "max_half_width_x_m": {
            "original": float(problem.mesh.nodes[np.argmax(np.abs(problem.mesh.nodes[:, 1])), 0]),
            "optimised": float(nodes[np.argmax(np.abs(nodes[:, 1])), 0]),
        },
        "cut": {
            "label": cut.label,
            "arc_length_m": samples.arc_length_m.tolist(),
            "cp_original": cp0.tolist(),
            "cp_optimised": cp1.tolist(),
        },
    }


def main(argv=None) -> int:
    names = (argv if argv else sys.argv[1:]) or list(RUNS)
    path = DOCS / "case_results.json"
    results = json.loads(path.read_text()) if path.exists() else {}
    for name in names:
        res = run_case(name)
        results[name] = res
        print(
            f"{name}: F {res['F0']:.4g} -> {res['F']:.4g} ({res['F_change_percent']:+.1f} %), "
            f"G_M {np.round(res['G_M0'], 3).tolist()} -> {np.round(res['G_M'], 3).tolist()}, "
            f"{res['status']}, {res['n_iter']} iterations, {res['wall_s']} s",
            flush=True,
        )
        path.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
