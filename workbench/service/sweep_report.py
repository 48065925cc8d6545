"""A sweep's results: one row per member (axis values, F0 -> F, G_M, feasible, iterations, time,
and, when computed, the boundary-layer drag estimate of start and result), as a printed table,
JSON, CSV and an SVG plot of F against each varied axis.

F is the member's best feasible iterate (worst violation within solver.optimise.FEASIBILITY_TOL),
or its last iterate when none is feasible (``feasible`` false then); F0 is its start point.
The drag columns (workbench/service/sweep_drag.py) are lists, one value per design angle:
CD_friction0 -> CD_friction (skin friction: the reliable part) and CD_total0 -> CD_total
(friction plus the form drag, which is still being revised: read it as provisional).
"""

from __future__ import annotations

import csv
import html
import io
import json
import math
from pathlib import Path
from typing import Any

from workbench.service.sweep_axes import SweepAxes
from workbench.service.sweep_drag import drag_columns
from workbench.service.sweep_store import SweepStore

COLUMNS = ("F0", "F", "G_M", "feasible", "iterations", "time_s", "status", "run_id")
DRAG_COLUMNS = ("CD_friction0", "CD_friction", "CD_total0", "CD_total", "drag_lower_bound")
#: printed under a table with drag columns
DRAG_NOTE = (
    "CD: boundary-layer estimate (docs/boundary_layer.md section 12) of start -> result, one value per "
    "design angle; friction is the reliable part, total adds the form drag, which is still being "
    "revised (provisional); '>=': some layer of this member's start or result separates before "
    "the body ends, so its values are lower bounds."
)


def summary_rows(
    store: SweepStore, sweep_id: str, drags: dict[str, dict[str, Any]] | None = None
) -> list[dict[str, Any]]:
    """One row per member, in the grid's order; with ``drags`` (run id -> estimate,
    sweep_drag.member_drags), the drag columns too."""
    rows = []
    for run in store.members(sweep_id):
        first = store.iterate(run.id, 0, with_fields=False)
        last = store.iterate(run.id, None, with_fields=False)
        chosen = last if run.best is None else store.iterate(run.id, run.best.iter, with_fields=False)
        rows.append(
            {
                **(run.axis_values or {}),
                "F0": None if first is None else first.F,
                "F": None if chosen is None else chosen.F,
                "G_M": None if chosen is None or not chosen.G_M else max(chosen.G_M),
                "feasible": run.best is not None,
                "iterations": run.n_iter,
                "time_s": None if last is None else last.time_s,
                "status": run.status,
                "message": run.message,
                "run_id": run.id,
                **({} if drags is None else drag_columns(drags.get(run.id))),
            }
        )
    return rows


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.5g}"
    return str(value)


def has_drag(rows: list[dict[str, Any]]) -> bool:
    return any("CD_friction" in r for r in rows)


def drag_cell(row: dict[str, Any], name: str) -> str:
    """``start -> result`` of a drag column, design angles separated by '/'; '-' when missing."""
    before, after = row.get(f"{name}0"), row.get(name)
    if before is None or after is None:
        return "-"
    bound = ">=" if row.get("drag_lower_bound") else ""
    return " / ".join(f"{bound}{b:.5f} -> {bound}{a:.5f}" for b, a in zip(before, after))


def typeset(cell: str) -> str:
    """A text cell with its arrows and bounds as Markdown shows them (→, ≥)."""
    return cell.replace("->", "→").replace(">=", "≥")


def table_cells(rows: list[dict[str, Any]], axis_names: list[str]) -> tuple[list[str], list[list[str]]]:
    """The header and the cells of the summary table (the drag columns when computed)."""
    head = [*axis_names, "F0", "F", "G_M", "feasible", "iter", "time_s", "status", "run"]
    keys = [*axis_names, "F0", "F", "G_M", "feasible", "iterations", "time_s", "status", "run_id"]
    body = [[_cell(r.get(k)) for k in keys] for r in rows]
    if has_drag(rows):
        head[-2:-2] = ["CD friction", "CD total (provisional)"]
        for b, r in zip(body, rows):
            b[-2:-2] = [drag_cell(r, "CD_friction"), drag_cell(r, "CD_total")]
    return head, body


def format_table(rows: list[dict[str, Any]], axis_names: list[str]) -> str:
    """The rows as a fixed-width text table: axis columns, then F0 -> F and the rest."""
    head, body = table_cells(rows, axis_names)
    widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(head)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(head, widths))]
    lines += ["  ".join(c.rjust(w) for c, w in zip(b, widths)) for b in body]
    if has_drag(rows):
        lines.append(DRAG_NOTE)
    return "\n".join(lines)


def markdown_table(rows: list[dict[str, Any]], axis_names: list[str]) -> str:
    """The same table in Markdown (docs/sweeps.md)."""
    head, body = table_cells(rows, axis_names)
    lines = ["| " + " | ".join(head) + " |", "|" + "---:|" * len(head)]
    lines += ["| " + " | ".join(typeset(c) for c in b) + " |" for b in body]
    return "\n".join(lines)


def write_csv(rows: list[dict[str, Any]], axis_names: list[str], path: Path) -> None:
    drag = list(DRAG_COLUMNS) if has_drag(rows) else []
    buf = io.StringIO()
    fields = [*axis_names, *COLUMNS, *drag, "message"]
    writer = csv.DictWriter(buf, fieldnames=fields, extrasaction="ignore")
    writer.writeheader()
    for r in rows:  # a per-angle list as "a;b" (a comma would need quoting in every reader)
        writer.writerow(
            {
                k: ";".join(f"{v:.6g}" for v in r[k]) if isinstance(r.get(k), list) else r.get(k)
                for k in fields
            }
        )
    path.write_text(buf.getvalue())


def sweep_report(
    store: SweepStore, sweep_id: str, drags: dict[str, dict[str, Any]] | None = None
) -> dict[str, Any]:
    """The sweep, its axes and its rows as one JSON-ready dict (``drags``: see summary_rows)."""
    sweep = store.get_sweep(sweep_id)
    if sweep is None:
        raise ValueError(f"no sweep {sweep_id!r}")
    axes = SweepAxes.from_json(sweep.spec)
    return {
        "sweep": sweep.model_dump(mode="json"),
        "axes": axes.names(),
        "varied": axes.varied(),
        "members": summary_rows(store, sweep_id, drags),
    }


def write_outputs(report: dict[str, Any], json_path: Path) -> list[Path]:
    """``json_path`` and, beside it, the same stem as .csv and .svg; the paths written."""
    csv_path, svg_path = json_path.with_suffix(".csv"), json_path.with_suffix(".svg")
    json_path.write_text(json.dumps(report, indent=2))
    write_csv(report["members"], report["axes"], csv_path)
    svg_path.write_text(plot_svg(report["members"], report["varied"] or report["axes"][:1]))
    return [json_path, csv_path, svg_path]


# --- the plot ----------------------------------------------------------------------------------
_W, _H, _PAD = 320, 240, 48


def _scale(values: list[float], lo_px: float, hi_px: float):
    lo, hi = min(values), max(values)
    span = hi - lo or 1.0
    return lambda v: lo_px + (v - lo) / span * (hi_px - lo_px), lo, hi


def _panel(rows: list[dict[str, Any]], axis: str, x0: float) -> list[str]:
    """One panel: F against ``axis``; feasible members filled, infeasible hollow, failed absent."""
    pts = [r for r in rows if r.get("F") is not None and math.isfinite(r["F"])]
    numeric = all(isinstance(r.get(axis), (int, float)) for r in pts)
    labels = sorted({str(r.get(axis)) for r in pts})
    xs = [float(r[axis]) if numeric else float(labels.index(str(r[axis]))) for r in pts]
    out = [
        f'<g transform="translate({x0},0)">',
        f'<rect x="{_PAD}" y="16" width="{_W - _PAD - 10}" height="{_H - _PAD - 16}" '
        'fill="none" stroke="#888"/>',
        f'<text x="{_W / 2}" y="{_H - 8}" text-anchor="middle" font-size="12">{html.escape(axis)}</text>',
        f'<text x="12" y="{_H / 2}" font-size="12" transform="rotate(-90 12 {_H / 2})">F</text>',
    ]
    if not pts:
        out.append(f'<text x="{_W / 2}" y="{_H / 2}" text-anchor="middle" font-size="12">no results</text>')
        return [*out, "</g>"]
    sx, xlo, xhi = _scale(xs, _PAD + 12, _W - 22)
    sy, ylo, yhi = _scale([r["F"] for r in pts], _H - _PAD - 12, 28)
    for value, anchor, y in ((ylo, "end", _H - _PAD - 12), (yhi, "end", 28)):
        out.append(
            f'<text x="{_PAD - 4}" y="{y + 4}" text-anchor="{anchor}" font-size="10">{value:.4g}</text>'
        )
    ticks = [(xlo, f"{xlo:g}"), (xhi, f"{xhi:g}")] if numeric else list(enumerate(labels))
    for value, text in ticks:
        out.append(
            f'<text x="{sx(float(value))}" y="{_H - _PAD + 14}" text-anchor="middle" '
            f'font-size="10">{html.escape(str(text))}</text>'
        )
    for x, r in zip(xs, pts):
        fill = "#1f77b4" if r["feasible"] else "none"
        out.append(
            f'<circle cx="{sx(x):.1f}" cy="{sy(r["F"]):.1f}" r="4" fill="{fill}" stroke="#1f77b4">'
            f"<title>{html.escape(r['run_id'])}: F {r['F']:.5g}</title></circle>"
        )
    return [*out, "</g>"]


def plot_svg(rows: list[dict[str, Any]], axes: list[str]) -> str:
    """F against each axis, one panel per axis (filled: feasible, hollow: infeasible)."""
    axes = axes or ["start"]
    width = _W * len(axes)
    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{_H}" '
        f'viewBox="0 0 {width} {_H}" font-family="sans-serif">'
    ]
    for i, axis in enumerate(axes):
        parts += _panel(rows, axis, i * _W)
    parts.append("</svg>")
    return "\n".join(parts)
