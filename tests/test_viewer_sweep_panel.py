"""The viewer's Sweeps tab (workbench/viewer/sweep_panel.py) over a real store and viser GUI:
members listed as they change, a click showing the member's best feasible iterate (else its
last), and a member with nothing stored refused with a message. The session is a recorder:
what reaches the scene from a loaded iterate is the optimisation panel's path (tested there);
the browser test (tests/test_browser_sweep_panel.py) loads a member into a real session."""

from __future__ import annotations

import pytest
from made_up_records import made_up_iterate

from workbench.design import DesignSettings
from workbench.service.sweep_store import SweepStore
from workbench.viewer.sweep_panel import NO_SWEEPS, SweepPanel

K = [0.0, 0.0, 0.0]


class RecordingSession:
    def __init__(self):
        self.shown = []

    def show_iterate(self, run_id, record, settings=None):
        self.shown.append((run_id, record, settings))
        return "state"


@pytest.fixture
def panel_on(tmp_path):
    import viser

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    store = SweepStore(tmp_path / "runs.db")
    session, messages = RecordingSession(), []
    panel = SweepPanel(server.gui, session, store, messages.append, poll_s=None)
    yield panel, store, session, messages
    panel.close()
    server.stop()
    store.close()


def _sweep(store, biases):
    sweep_id = store.create_sweep(
        "hpv_fairing", {"design": {"bias": biases}, "params": {}, "starts": ["original"]}
    )
    ids = []
    for b in biases:
        settings = DesignSettings("hpv_fairing", bias_per_m=b).to_dict()
        ids.append(
            store.create_run(settings, 5, K, status="queued", sweep_id=sweep_id, axis_values={"bias": b})
        )
    return sweep_id, ids


def test_members_are_listed_live_and_a_click_loads_the_best_feasible_iterate(panel_on):
    panel, store, session, messages = panel_on
    assert panel.sweep_dropdown.options == (NO_SWEEPS,) and panel.load_button.disabled
    sweep_id, (first, second) = _sweep(store, [-0.1, 0.0])
    panel.refresh()
    assert str(panel.sweep_dropdown.value).startswith(sweep_id) and "0/2 ended" in panel.sweep_dropdown.value
    assert panel.members_md.content.count("| queued | 0 | – |") == 2
    assert panel.load_button.disabled  # nothing stored yet: nothing to show

    # the first member streams iterates: 1 is its best feasible, 2 is lower but infeasible
    store.set_status(first, "running", "on Dask worker tcp://127.0.0.1:1")
    for i, (F, violation) in enumerate([(1.0, 0.0), (0.8, 0.0), (0.7, 0.5)]):
        store.add_iterate(first, made_up_iterate(i, [0.01 * i] * 3, F=F, max_violation=violation))
    panel.refresh()
    assert "| bias = −0.1 | running | 2 | 0.8 |" in panel.members_md.content
    assert not panel.load_button.disabled
    assert panel.selected_member().member.id == first  # the first member is chosen

    assert panel.load_selected() == "state"
    run_id, record, settings = session.shown[-1]
    assert (run_id, record.iter, record.F) == (first, 1, 0.8)
    assert settings.bias_per_m == -0.1 and settings.case == "hpv_fairing"
    assert "iterate 1, its best feasible" in panel.status.content

    # the second member: only infeasible iterates, so its last one is shown, and marked
    store.add_iterate(second, made_up_iterate(0, K, F=2.0, max_violation=0.3))
    store.add_iterate(second, made_up_iterate(1, K, F=1.5, max_violation=0.2))
    store.set_status(second, "done", "iteration limit")
    panel.refresh()
    assert "| bias = 0 | done | 1 | 1.5 (infeasible) |" in panel.members_md.content
    assert "1/2 ended" in panel.sweep_dropdown.value
    panel.member_dropdown.value = next(o for o in panel.member_dropdown.options if second in o)
    panel.load_selected()
    assert (session.shown[-1][0], session.shown[-1][1].iter) == (second, 1)
    assert "its last (none feasible)" in panel.status.content
    assert messages == []


def test_a_newer_sweep_is_listed_first_and_the_choice_is_kept(panel_on):
    panel, store, session, messages = panel_on
    old_id, _ = _sweep(store, [0.0])
    panel.refresh()
    new_id, (member,) = _sweep(store, [-0.2])
    panel.refresh()
    assert panel.sweep_dropdown.options[0].startswith(new_id)
    assert panel.selected_sweep_id() == old_id  # what the user chose is not taken away
    panel.sweep_dropdown.value = panel.sweep_dropdown.options[0]  # choosing refreshes the members
    assert panel.selected_member().member.id == member
    # a member with nothing stored cannot be shown: a message, nothing drawn
    assert panel.load_selected() is None
    assert session.shown == [] and messages == [f"Member {member} has no iterate yet."]


def test_the_member_table_shows_the_stored_drag_start_to_final(panel_on):
    panel, store, session, messages = panel_on
    sweep_id, (first, second) = _sweep(store, [-0.1, 0.0])
    panel.refresh()
    assert "CD friction" not in panel.members_md.content  # no member has an estimate yet
    drag = {
        "original": [{"cd_friction": 0.01773, "cd_total": 0.01787, "is_lower_bound": False}],
        "final": [{"cd_friction": 0.01798, "cd_total": 0.01831, "is_lower_bound": False}],
        "change_percent": [{}],
    }
    store.set_drag(first, drag)
    store.set_status(first, "done", "iteration limit")
    panel.refresh()
    table = panel.members_md.content
    assert "| CD friction | CD total (provisional) |" in table
    assert "| bias = −0.1 | done | 0 | – | 0.01773 → 0.01798 | 0.01787 → 0.01831 |" in table
    assert "| bias = 0 | queued | 0 | – | – | – |" in table
    separated = {k: [dict(v[0], is_lower_bound=True)] for k, v in drag.items() if k != "change_percent"}
    store.set_drag(second, separated)
    store.set_status(second, "done", "iteration limit")
    panel.refresh()
    assert "| bias = 0 | done | 0 | – | ≥0.01773 → ≥0.01798 |" in panel.members_md.content
