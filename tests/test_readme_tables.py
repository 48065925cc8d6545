"""The README's measured numbers are generated from the JSON in docs/ (docs/render_tables.py).

References: the committed JSON files themselves (the README block must be exactly what the
renderer makes of them, so a rerun benchmark cannot leave stale numbers behind), and the case
builders for the panel counts of the README's case table (properties of the code).
"""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import pytest

from static_cases import CASE_NAMES, build_case

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"


def _renderer():
    spec = importlib.util.spec_from_file_location("render_tables", ROOT / "docs" / "render_tables.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


render_tables = _renderer()


def test_readme_blocks_equal_what_the_committed_json_renders():
    text = README.read_text(encoding="utf-8")
    assert render_tables.replace_blocks(text, render_tables.render_blocks()) == text, (
        "README.md is out of date with docs/*.json: run python docs/render_tables.py"
    )


def test_a_stale_block_is_rewritten_and_a_missing_marker_is_refused():
    text = README.read_text(encoding="utf-8")
    blocks = render_tables.render_blocks()
    # the first row of the generated case table, changed as a stale copy would be
    block = text.index("<!-- generated: case_results")
    row = re.search(r"^\|[^\n]*\| (yes|no) \|[^\n]*$", text[block:], re.M)
    assert row is not None
    stale = text[:block] + text[block:].replace(row.group(0), "| a stale row |", 1)
    assert stale != text
    assert render_tables.replace_blocks(stale, blocks) == text
    without = text.replace("<!-- end generated: speed -->", "")
    with pytest.raises(ValueError, match="generated: speed"):
        render_tables.replace_blocks(without, blocks)


def test_speed_table_shows_every_benchmarked_size():
    solver = json.loads((ROOT / "docs" / "bench_solver.json").read_text(encoding="utf-8"))
    speed = render_tables.render_blocks()["speed"]
    for row in solver["analysis"]:
        assert f"analysis, {render_tables._count(row['n_panels'])} panels" in speed


def test_case_table_panel_counts_are_the_builders():
    rows = {
        m.group(1): m.group(2)
        for m in re.finditer(r"^\| `(\w+)` \| [^|]* \| ([^|]*) \|", README.read_text(encoding="utf-8"), re.M)
    }
    assert set(rows) == set(CASE_NAMES)
    for name in CASE_NAMES:
        n_panels = build_case(name).problem.mesh.n_panels
        numbers = [int(v) for v in re.findall(r"\d+", rows[name])]
        assert n_panels in numbers, (
            f"README's case table gives {rows[name]!r} for {name}, the builder {n_panels}"
        )
