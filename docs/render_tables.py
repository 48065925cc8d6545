"""Render the README's result and speed tables from the benchmark JSON committed in docs/.

    python docs/render_tables.py           # rewrite the generated blocks of README.md
    python docs/render_tables.py --check   # exit 1 when README.md differs from what the JSON gives

A generated block is the text between ``<!-- generated: NAME ... -->`` and
``<!-- end generated: NAME -->``; NAME is a key of :data:`BLOCKS`. Measured numbers reach the
README only this way, so they cannot drift from the JSON (tests/test_readme_tables.py checks it).
The JSON files and the commands that write them:

    docs/case_results.json   python docs/case_results.py
    docs/bench_solver.json   python benchmarks/bench_solver.py > docs/bench_solver.json
    docs/bench_gradient.json python benchmarks/bench_gradient.py > docs/bench_gradient.json
    docs/bench_latency.json  a JSON list of the output of
                             python benchmarks/bench_slider_latency.py --case CASE, one per case
"""

from __future__ import annotations

import json
import re
import sys
from collections.abc import Callable
from pathlib import Path

DOCS = Path(__file__).resolve().parent
README = DOCS.parent / "README.md"

#: README labels of the cases and of the design settings a run overrides
CASE_LABELS = {"hpv_fairing": "fairing", "wing_fuselage": "wing–fuselage", "bulb_keel": "bulb keel"}
SETTING_LABELS = {"bias_per_m": "b", "angle_weight": "w"}


# --- number formats --------------------------------------------------------------------------
def _minus(text: str) -> str:
    """Typographic minus signs, as in the rest of the README."""
    return text.replace("-", "−")


def _seconds(x: float) -> str:
    if x >= 10:
        return f"{x:.0f} s"
    if x >= 1:
        return f"{x:.1f} s"
    if x >= 0.1:
        return f"{x:.2f} s"
    ms = 1000 * x
    return f"{ms:.0f} ms" if ms >= 10 else f"{ms:.1f} ms"


def _megabytes(mb: float) -> str:
    return f"{mb / 1000:.1f} GB" if mb >= 1000 else f"{mb:.0f} MB"


def _count(n: int) -> str:
    """10082 -> '10 082'; four digits stay together."""
    return f"{n:,}".replace(",", " ") if n >= 10000 else str(n)


# --- the tables ------------------------------------------------------------------------------
def _run_label(run: dict) -> str:
    case = CASE_LABELS.get(run["case"], run["case"])
    settings = ", ".join(
        f"{SETTING_LABELS.get(k, k)} = {_minus(f'{v:g}')}" for k, v in run.get("settings", {}).items()
    )
    return f"{case}, {settings}" if settings else case


def _run_order(run: dict) -> tuple:
    cases = list(CASE_LABELS)
    case_idx = cases.index(run["case"]) if run["case"] in cases else len(cases)
    return (case_idx, run["case"], tuple(abs(v) for v in run.get("settings", {}).values()))


def _stratford_column(run: dict) -> str:
    before, after, angles = run["G_M0"], run["G_M"], run["angles_deg"]
    pairs = [f"{b:.3f} → {a:.3f}" for b, a in zip(before, after)]
    if len(pairs) > 1:
        pairs = [f"{_minus(f'{ang:g}')}°: {p}" for ang, p in zip(angles, pairs)]
    return f"{', '.join(pairs)} ({run['g_crit']:.2f})"


def _edges_column(run: dict) -> str:
    """The largest G next to trailing edges and junctions, before → after, per angle ("–" for
    a case without such panels or a run from before it was reported)."""
    before, after = run.get("G_edges0"), run.get("G_edges")
    if not before or not after:
        return "–"
    return ", ".join(f"{b:.2f} → {a:.2f}" for b, a in zip(before, after))


def case_results_table(results: dict) -> str:
    """The default optimisation of every case in ``docs/case_results.json`` as a Markdown table."""
    lines = [
        "| run | F before → after | G_M before → after (limit) | G next to edges and junctions "
        "(reported) | feasible | iterations | time |",
        "|---|---|---|---|---|---|---|",
    ]
    for run in sorted(results.values(), key=_run_order):
        pct = run["F_change_percent"]
        change = _minus(f"{pct:.0f}" if abs(pct) >= 10 else f"{pct:.1f}")
        ending = {"converged": "", "iteration_limit": " (limit)"}.get(run["status"], f" ({run['status']})")
        lines.append(
            f"| {_run_label(run)} | {run['F0']:.4g} → {run['F']:.4g} ({change} %) | "
            f"{_stratford_column(run)} | {_edges_column(run)} | {'yes' if run['feasible'] else 'no'} | "
            f"{run['n_iter']}{ending} | {_seconds(run['wall_s'])} |"
        )
    return "\n".join(lines)


def speed_table(solver: dict, gradient: dict, latency: list) -> str:
    """Analysis, gradient, SLSQP iteration and slider latency from the three benchmark files."""
    lines = ["| what | figure |", "|---|---|"]
    for row in solver["analysis"]:
        lines.append(
            f"| analysis, {_count(row['n_panels'])} panels (half sphere, 2 freestreams) | "
            f"{_seconds(row['total_s'])} = {row['ratio_total_to_lu']:.2f} × one dense LU of the same "
            f"size (assembly {_seconds(row['assembly_s'])}, LU {_seconds(row['factor_s'])}), "
            f"peak memory {_megabytes(row['peak_rss_mb'])} |"
        )
    g = gradient
    lines.append(
        f"| exact gradient of F_w and both G_M, {g['n_design']} control points, {g['n_panels']} panels "
        f"({g['n_moving_panels']} moving) | {_seconds(g['gradient_s'])} = "
        f"{g['ratio_gradient_to_analysis']:.2f} analyses (forward differences: "
        f"{_seconds(g['fd_gradient_s'])}, {g['ratio_fd_to_gradient']:.0f} ×); largest relative "
        f"difference to central differences {g['fd_check_max_rel_err']:.1e} |"
    )
    lines.append(
        f"| SLSQP iteration: frozen Stratford parameters / free phase (restarted each iteration) | "
        f"{_seconds(g['slsqp_iteration_s'])} = {g['ratio_slsqp_iteration_to_analysis']:.1f} analyses / "
        f"{_seconds(g['slsqp_free_phase_iteration_s'])} |"
    )
    for row in sorted(latency, key=lambda r: -r["n_panels"]):
        lines.append(
            f"| slider → new scene, {row['case']} ({row['n_panels']} panels) | median "
            f"{_seconds(row['median_s'])}, p90 {_seconds(row['p90_s'])} ({row['n']} events) |"
        )
    return "\n".join(lines)


def _load(name: str, docs: Path):
    return json.loads((docs / name).read_text(encoding="utf-8"))


#: block name -> renderer reading the JSON files of a docs folder
BLOCKS: dict[str, Callable[[Path], str]] = {
    "case_results": lambda d: case_results_table(_load("case_results.json", d)),
    "speed": lambda d: speed_table(
        _load("bench_solver.json", d), _load("bench_gradient.json", d), _load("bench_latency.json", d)
    ),
}


def render_blocks(docs: Path = DOCS) -> dict[str, str]:
    """Every generated block, rendered from the JSON in ``docs``."""
    return {name: render(docs) for name, render in BLOCKS.items()}


def replace_blocks(text: str, blocks: dict[str, str]) -> str:
    """``text`` with the body of every generated block replaced by ``blocks[name]``.

    Raises ValueError when a block's start or end marker is missing or appears twice.
    """
    for name, body in blocks.items():
        key = re.escape(name)
        pattern = re.compile(
            rf"(<!-- generated: {key}\b[^>]*-->\n)(.*?)(<!-- end generated: {key} -->)", re.DOTALL
        )
        found = list(pattern.finditer(text))
        if len(found) != 1:
            raise ValueError(
                f"README.md needs exactly one block '<!-- generated: {name} -->' … "
                f"'<!-- end generated: {name} -->'; found {len(found)}: restore the markers."
            )
        m = found[0]
        text = text[: m.start()] + m.group(1) + body + "\n" + m.group(3) + text[m.end() :]
    return text


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if args not in ([], ["--check"]):
        print("usage: python docs/render_tables.py [--check]", file=sys.stderr)
        return 2
    try:
        current = README.read_text(encoding="utf-8")
        new = replace_blocks(current, render_blocks())
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyError as exc:
        print(
            f"error: a benchmark JSON file in docs/ lacks the field {exc}: rerun its benchmark.",
            file=sys.stderr,
        )
        return 1
    if args == ["--check"]:
        if new != current:
            print("README.md is out of date: run python docs/render_tables.py", file=sys.stderr)
            return 1
        return 0
    README.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
