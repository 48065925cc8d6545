"""The viewer's Sweeps tab: the stored sweeps, the members of the one chosen (live), and a button
that shows a member's shape and fields in the scene.

Members are ordinary runs (workbench/service/sweep_store.py), so loading one is loading a stored
iterate, as the optimisation panel does: the member's best feasible iterate, or its last one
when none is feasible. The tab polls the store (one small query per sweep and member, and only
a changed listing is sent to the browsers), so a sweep shows live whichever process drives it:
``workbench sweep`` in a terminal writing the same database, or POST /api/sweeps in this one.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass

from workbench.design import DesignSettings
from workbench.service.records import RunSummary
from workbench.service.sweep_drag import drag_columns
from workbench.service.sweep_report import drag_cell, typeset
from workbench.service.sweep_store import SweepStore, SweepSummary
from workbench.viewer.dropdowns import fill_dropdown
from workbench.viewer.number_format import fmt_number

log = logging.getLogger(__name__)

#: seconds between two looks at the store (a member's iteration takes seconds)
POLL_S = 1.0
NO_SWEEPS = "(no sweeps yet)"
NO_MEMBERS = "(no members)"


def _md(text: str) -> str:
    return text.replace("_", "\\_")  # g_crit, not g<i>crit</i>


def sweep_label(sweep: SweepSummary) -> str:
    """A sweep as the dropdown lists it: id, case, status and how many members ended."""
    ended = sweep.counts.get("done", 0) + sweep.counts.get("failed", 0)
    return f"{sweep.id} · {sweep.case} · {sweep.status} · {ended}/{sweep.n_members} ended"


def axis_text(member: RunSummary) -> str:
    values = member.axis_values or {}
    return ", ".join(f"{k} = {fmt_number(v) if isinstance(v, float) else v}" for k, v in values.items())


@dataclass(frozen=True)
class MemberRow:
    """What the tab shows of one member; ``F`` is the best feasible one, else the last."""

    member: RunSummary
    F: float | None
    feasible: bool

    @property
    def label(self) -> str:
        m = self.member
        return f"{axis_text(m) or m.id} · {m.status} · {m.n_iter} it · {m.id}"

    @property
    def load_iter(self) -> int | None:
        """The iterate a click shows (None: the member has none yet)."""
        if self.member.best is not None:
            return self.member.best.iter
        return self.member.n_iter if self.member.n_iterates else None


def member_row(store: SweepStore, member: RunSummary) -> MemberRow:
    if member.best is not None:
        return MemberRow(member, member.best.F, True)
    last = store.iterate(member.id, None, with_fields=False) if member.n_iterates else None
    return MemberRow(member, None if last is None else last.F, False)


def member_rows(store: SweepStore, sweep_id: str) -> list[MemberRow]:
    return [member_row(store, m) for m in store.members(sweep_id)]


#: under a member table with drag columns
DRAG_NOTE = (
    "CD: boundary-layer estimate (docs/boundary_layer.md section 12) of the member's start → its final "
    "iterate, one value per design angle, made when the member ended; friction is the reliable "
    "part, total adds the form drag (provisional); ≥: lower bounds (a layer separates)."
)


def drag_cells(member: RunSummary) -> list[str]:
    """CD friction and CD total of a member's stored drag estimate, start → final ('–': none)."""
    columns = drag_columns(member.drag)
    cells = [typeset(drag_cell(columns, name)) for name in ("CD_friction", "CD_total")]
    return ["–" if c == "-" else c for c in cells]


def members_markdown(rows: list[MemberRow]) -> str:
    """The members as a table: axis values, status, iterations, F (best feasible, else last),
    and the drag estimate (start → final) once some member has one."""
    if not rows:
        return "No members."
    with_drag = any(r.member.drag is not None for r in rows)
    head = "| member | status | it | F |" + (" CD friction | CD total (provisional) |" if with_drag else "")
    lines = [head, "|---|---|---:|---:|" + ("---:|---:|" if with_drag else "")]
    for r in rows:
        f = "–" if r.F is None else fmt_number(r.F, 5) + ("" if r.feasible else " (infeasible)")
        name = _md(axis_text(r.member) or r.member.id)
        drag = "".join(f" {c} |" for c in drag_cells(r.member)) if with_drag else ""
        lines.append(f"| {name} | {r.member.status} | {r.member.n_iter} | {f} |{drag}")
    if with_drag:
        lines += ["", DRAG_NOTE]
    return "\n".join(lines)


class SweepPanel:
    """Builds the Sweeps controls in the current GUI container and keeps them live.

    Parameters
    ----------
    gui : viser GuiApi (shared by every browser)
    session : the workbench's DesignSession (a loaded member is drawn through it)
    store : the SweepStore the sweeps are in
    on_message : callable(str), shows why a click did nothing
    poll_s : seconds between looks at the store (None: only :meth:`refresh`, for tests)
    """

    def __init__(self, gui, session, store: SweepStore, on_message, poll_s: float | None = POLL_S):
        self._session, self._store, self._message = session, store, on_message
        self._lock = threading.RLock()
        self._sweep_ids: dict[str, str] = {}  # dropdown label -> sweep id
        self._rows: dict[str, MemberRow] = {}  # dropdown label -> member
        self._shown: tuple = ()
        self.sweep_dropdown = gui.add_dropdown("Sweep", (NO_SWEEPS,))
        self.members_md = gui.add_markdown("No sweep chosen.")
        self.member_dropdown = gui.add_dropdown("Member", (NO_MEMBERS,))
        self.load_button = gui.add_button(
            "Load member",
            disabled=True,
            hint="show the member's best feasible iterate (else its last): its shape and fields",
        )
        self.status = gui.add_markdown("")
        self.sweep_dropdown.on_update(lambda _: self.refresh())
        self.load_button.on_click(lambda _: self.load_selected())
        self._closed = threading.Event()
        self.refresh()
        self._thread = None
        if poll_s is not None:
            self._thread = threading.Thread(
                target=self._poll, args=(poll_s,), daemon=True, name="sweep-panel"
            )
            self._thread.start()

    def close(self) -> None:
        self._closed.set()
        if self._thread is not None:
            self._thread.join(2 * POLL_S)

    def _poll(self, poll_s: float) -> None:
        while not self._closed.wait(poll_s):
            try:
                self.refresh()
            except Exception:  # a store closed under us at shutdown, say: the next look retries
                log.debug("sweep panel refresh failed", exc_info=True)

    # --- listing ------------------------------------------------------------------------------
    def selected_sweep_id(self) -> str | None:
        return self._sweep_ids.get(str(self.sweep_dropdown.value))

    def selected_member(self) -> MemberRow | None:
        return self._rows.get(str(self.member_dropdown.value))

    def refresh(self) -> None:
        """Read the sweeps and the chosen sweep's members; send only what changed."""
        with self._lock:
            sweeps = list(reversed(self._store.list_sweeps()))  # newest first
            labels = {sweep_label(s): s.id for s in sweeps}
            keep = self.selected_sweep_id()
            self._sweep_ids = labels
            # a changed choice runs refresh() again, inline: harmless
            chosen = fill_dropdown(self.sweep_dropdown, labels, keep, NO_SWEEPS)
            sweep_id = labels.get(chosen)
            rows = [] if sweep_id is None else member_rows(self._store, sweep_id)
            shown = (
                sweep_id,
                tuple(
                    (r.member.id, r.member.status, r.member.n_iter, r.F, r.member.drag is not None)
                    for r in rows
                ),
            )
            if shown == self._shown:
                return
            self._shown = shown
            self._show_members(sweep_id, rows)

    def _show_members(self, sweep_id: str | None, rows: list[MemberRow]) -> None:
        keep = self.selected_member()
        self._rows = {r.label: r for r in rows}
        self.members_md.content = "No sweep chosen." if sweep_id is None else members_markdown(rows)
        labels = {label: r.member.id for label, r in self._rows.items()}
        fill_dropdown(self.member_dropdown, labels, None if keep is None else keep.member.id, NO_MEMBERS)
        self.load_button.disabled = not any(r.load_iter is not None for r in rows)

    # --- loading ------------------------------------------------------------------------------
    def load_selected(self):
        """Show the chosen member's best feasible (else last) iterate; its session state."""
        with self._lock:
            row = self.selected_member()
        if row is None:
            self._message("No sweep member to load.")
            return None
        current = self._store.get_run(row.member.id) or row.member  # it may have moved on
        row = member_row(self._store, current)
        i = row.load_iter
        if i is None:
            self._message(f"Member {current.id} has no iterate yet.")
            return None
        record = self._store.iterate(current.id, i, with_fields=True)
        if record is None:
            self._message(f"Member {current.id} has no iterate {i}.")
            return None
        settings = DesignSettings.from_dict(self._store.run_settings(current.id)[0])
        state = self._session.show_iterate(current.id, record, settings=settings)
        which = "best feasible" if row.feasible else "last (none feasible)"
        self.status.content = _md(
            f"Loaded member {current.id} ({axis_text(current)}): iterate {i}, its {which}, "
            f"F = {fmt_number(record.F, 6)}."
        )
        return state
