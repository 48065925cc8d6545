"""Labels and numbers of the viewer (issue 16, bugs 3–5 and 8).

References:
- the colour bar's labels are laid out on a bar BAR_WIDTH_CHARS characters wide: no two
  labels overlap (with at least LABEL_GAP_CHARS between them) and none leaves the bar, at
  every range tried (many magnitudes, signs and spans);
- a bar whose range does not cover the data says so at the clipped end ("≤"/"≥" and a
  triangle), and a bar that covers it has no such mark;
- rounding noise below NOISE_FLOOR is written 0 (CY −4.2e−13, a violation 3.5e−18), real
  values keep their digits;
- the readout names each Stratford number: the soft maximum G_M (Eq. 3.40) that the
  constraint bounds, and the panel maximum of G, with which parameters they used;
- the Cp minimum is taken over well-conditioned panels, and says when others were left out;
- two labels hang in opposite quadrants of their points, so they cannot overlap.
"""

from __future__ import annotations

import re
from types import SimpleNamespace

import numpy as np
import pytest

from solver.mesh import PanelMesh
from workbench.viewer.colour import colour_map
from workbench.viewer.colour_bar import (
    BAR_WIDTH_CHARS,
    LABEL_GAP_CHARS,
    bar_labels,
    colour_bar_html,
    format_tick,
    rounded_outward,
)
from workbench.viewer.markers import PAIR_ANCHORS, cp_min_caveat, cp_min_marker, shape_markers
from workbench.viewer.number_format import denoised, fmt_number
from workbench.viewer.readout import constraints_summary, state_markdown

RANGES = [
    (lo, hi)
    for centre in (-3.7, -0.25, 0.0, 0.0123, 1.0, 250.0)
    for half in (1e-4, 0.0137, 0.485, 0.77, 1.25, 5.3, 1e3, 4.2e5)
    for lo, hi in ((centre - half, centre + half), (centre - 0.3 * half, centre + 1.7 * half))
] + [(0.0, 0.485), (-1.25, 1.0), (-0.552, 0.552), (0.0, 0.359), (-1.13, 1.13), (-10.2, 1.0)]


@pytest.mark.parametrize("clipped", [(False, False), (True, True), (True, False)])
def test_bar_labels_never_overlap_nor_leave_the_bar(clipped):
    for vmin, vmax in RANGES:
        labels = bar_labels(vmin, vmax, low_clipped=clipped[0], high_clipped=clipped[1])
        extents = [lab.extent(BAR_WIDTH_CHARS) for lab in labels]
        assert extents[0][0] == 0.0 and extents[-1][1] == BAR_WIDTH_CHARS, (vmin, vmax)
        for (_, right), (left, _) in zip(extents, extents[1:]):
            assert left - right >= LABEL_GAP_CHARS, (vmin, vmax, [lab.text for lab in labels])
        assert labels[0].text.endswith(format_tick(vmin, vmax - vmin))
        assert labels[-1].text.endswith(format_tick(vmax, vmax - vmin))
        assert len(labels) >= 2


def test_the_issue_overlaps_are_gone():
    """ "0.40.485" and "−1.25−1": an inner tick next to an end label is dropped."""
    texts = [lab.text for lab in bar_labels(0.0, 0.485)]
    assert texts[-1] == "0.485" and "0.4" not in texts
    texts = [lab.text for lab in bar_labels(-1.25, 1.0)]
    assert texts[0] == "\u22121.25" and "\u22121" not in texts


def test_colour_bar_marks_saturation_only_where_the_data_run_past():
    cm = colour_map("coolwarm")
    covered = colour_bar_html(cm, -1.0, 1.0, "Cp", data_range=(-0.552, 1.0))
    assert "pw-saturated" not in covered and "\u2264" not in covered and "\u2265" not in covered
    low = colour_bar_html(cm, -0.52, 0.52, "Cp", data_range=(-0.552, 0.3))
    assert "pw-saturated-low" in low and "pw-saturated-high" not in low
    assert ">\u2264 \u22120.52</span>" in low and "data \u22120.552" in low
    both = colour_bar_html(cm, -0.5, 0.5, "Cp", data_range=(-0.6, 1.0))
    assert "pw-saturated-low" in both and "pw-saturated-high" in both
    assert re.search(r">\u2265 0\.5</span>", both)


def test_float_noise_is_written_as_zero():
    assert fmt_number(-4.2e-13, floor=1e-9) == "0"
    assert fmt_number(3.5e-18, 3, floor=1e-9) == "0"
    assert fmt_number(-0.01234, floor=1e-9) == "\u22120.01234"
    assert denoised(2e-9) == 2e-9 and denoised(-5e-10) == 0.0
    state = SimpleNamespace(constraints=np.array([0.2, -3.5e-18]), max_violation=3.5e-18)
    assert constraints_summary(state) == "constraints: 2/2 met, worst violation 0"


def _state(**kw):
    base = dict(
        source="solve",
        F=1.438,
        F_per_angle=np.array([1.438]),
        G_M=np.array([0.3679]),
        fields={"G": np.array([[0.1, 0.376, 0.2]])},
        CL=np.array([-4.2e-13]),
        constraints=np.array([0.1]),
        max_violation=0.0,
        latency_s=None,
        run_id=None,
        iteration=None,
        phase=None,
    )
    base.update(kw)
    return SimpleNamespace(**base)


def test_readout_names_each_stratford_number():
    text = state_markdown(_state(), (0.0,), g_crit=0.39, lift_label="CY")
    assert "soft max G\\_M 0.3679 ✓ met" in text
    assert "max G on a panel 0.376" in text
    assert "G\\_crit 0.39 bounds G\\_M" in text
    assert "parameters of this shape" in text
    assert "CY: 0" in text  # −4.2e−13 is rounding noise
    run = state_markdown(
        _state(source="run", run_id="r1", iteration=5, phase="frozen", G_M=np.array([0.36])), (0.0,), 0.35
    )
    assert "soft max G\\_M 0.36 ✗ violated" in run and "Stratford parameters frozen (run r1)" in run


def test_readout_shows_the_corner_the_taper_leaves_out_and_flags_it_above_g_crit():
    """G next to trailing edges and junctions (Evaluation.G_edges) is shown beside G_M, flagged
    where it exceeds G_crit; absent for a case without such panels (nan) or without an
    evaluation (a stored run's iterate)."""
    above = state_markdown(
        _state(evaluation=SimpleNamespace(G_edges=np.array([0.72, 0.90]))), (0.0, 8.0), 0.5
    )
    assert "next to trailing edges and junctions" in above and "max G 0.72 / 0.9" in above
    assert "above G\\_crit" in above
    below = state_markdown(_state(evaluation=SimpleNamespace(G_edges=np.array([0.2, 0.3]))), (0.0, 8.0), 0.5)
    assert "next to trailing edges" in below and "above G\\_crit" not in below
    for state in (_state(evaluation=SimpleNamespace(G_edges=np.array([np.nan]))), _state()):
        assert "next to trailing edges" not in state_markdown(state, (0.0,), 0.39)


def _strip(n: int) -> PanelMesh:
    """n unit quads in a row along x (z up), for marker placement."""
    nodes = np.array([[x, y, 0.0] for x in range(n + 1) for y in (0.0, 1.0)], dtype=float)
    quads = np.array([[2 * i, 2 * i + 2, 2 * i + 3, 2 * i + 1] for i in range(n)])
    return PanelMesh(nodes, quads)


def test_cp_min_leaves_out_panels_without_a_well_conditioned_stencil():
    mesh = _strip(4)
    cp = np.array([-0.5, -10.2, -1.1, 0.3])
    well = np.array([True, False, True, True])
    marker = cp_min_marker(mesh, cp, well)
    assert marker.panel_idx == 2 and marker.value == -1.1
    assert marker.text == "Cp,min = -1.1 (excl. 1 panels)"
    caveat = cp_min_caveat(cp, well)
    assert "Cp,min \u22121.1 is over the panels with a well-conditioned" in caveat
    assert "1 panels without one (minimum-norm fits) reach \u221210.2" in caveat
    assert cp_min_marker(mesh, cp).value == -10.2  # without a mask: every panel
    plain = cp_min_marker(mesh, cp, np.array([True, True, True, False]))
    assert plain.value == -10.2 and "excl." not in plain.text  # the minimum is well-conditioned
    assert cp_min_caveat(cp, np.array([True, True, True, False])) == ""


def test_two_labels_hang_in_opposite_quadrants():
    """Bug 8: the keel's "Cp,min" printed over "G max": the two labels now hang on opposite
    sides of their points (up-left, down-right), so they cannot cover each other when the
    points coincide on screen; the points stay on their panels."""
    mesh = _strip(4)
    cp = np.array([0.1, -1.0, 0.2, 0.3])
    g = np.array([0.0, 0.4, 0.1, 0.0])  # max G on the Cp,min panel
    a, b = shape_markers(mesh, cp, g)
    assert a.text.startswith("Cp,min") and b.text.startswith("max G (panel)")
    assert (a.anchor, b.anchor) == PAIR_ANCHORS == ("bottom-right", "top-left")
    assert a.position == b.position == cp_min_marker(mesh, cp).position
    (single,) = shape_markers(mesh, cp, np.zeros(4))  # no G > 0: one label, centred
    assert single.anchor == "bottom-center"


def test_rounded_range_covers_the_data_and_its_labels_say_so():
    """A top of 0.9845 must not read "0.98" (which looks clipped): the range is widened to the
    labels' resolution and the end labels are then its exact ends."""
    for vmin, vmax in RANGES:
        lo, hi = rounded_outward(vmin, vmax)
        tol = 1e-12 * max(abs(vmin), abs(vmax), 1.0)
        assert lo <= vmin + tol and hi >= vmax - tol
        assert hi - lo <= 1.05 * (vmax - vmin) + tol
        labels = bar_labels(lo, hi)
        assert _value(labels[0].text) <= vmin + tol
        assert _value(labels[-1].text) >= vmax - tol
    assert rounded_outward(-0.9845, 0.9845) == (-0.99, 0.99)
    assert rounded_outward(0.0, 0.3591) == (0.0, 0.36)
    assert rounded_outward(-1.13, 1.13) == (-1.13, 1.13)


def _value(text: str) -> float:
    return float(text.replace("\u2212", "-"))
