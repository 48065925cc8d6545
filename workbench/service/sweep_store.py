"""Sweeps in the run store: a sweep row, and its members as ordinary runs that name it.

A member is a run like any other (same tables, its iterates committed as they arrive), so the
viewer's run list, ``GET /api/runs/{id}``, export and resume all work on it; the ``runs`` row
also carries the sweep's id and the member's axis values (columns added by
:meth:`RunStore._migrate`, so a database made before sweeps opens unchanged).

A sweep is ``running`` while its client drives it, then ``done`` (every member ended: done or
failed) or ``interrupted`` (cancelled, or its client died: opening the store again marks it so,
and its members with it, once that client's process is gone: workbench/service/row_owner.py);
``workbench sweep --resume ID`` finishes the members that did not end.
"""

from __future__ import annotations

import json
import time
import uuid
from typing import Any, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field

from workbench.service.records import RunSummary
from workbench.service.run_store import RunStore

SweepStatus = Literal["running", "done", "interrupted"]
SWEEP_STATUSES: tuple[SweepStatus, ...] = get_args(SweepStatus)
#: member run statuses that need no more work (a failed member is recorded with its reason)
ENDED_MEMBER_STATUSES = ("done", "failed")


class SweepSummary(BaseModel):
    """A stored sweep: its case, axes, iteration limit, status and member counts."""

    model_config = ConfigDict(frozen=True)

    id: str
    case: str
    spec: dict[str, Any] = Field(description="axes (design, params, starts) and max_iter")
    status: SweepStatus
    message: str
    n_members: int
    counts: dict[str, int] = Field(description="members per run status")
    created_at: float
    updated_at: float


class SweepStore(RunStore):
    """The run store plus sweeps (one database, one connection)."""

    def mark_interrupted(self) -> int:
        """Runs and sweeps left going by a process that died: mark them interrupted."""
        n = super().mark_interrupted()
        with self._lock:
            self._mark_orphaned(
                "sweeps", "the sweep's client stopped; finish it with: workbench sweep --resume ID"
            )
        return n

    def create_sweep(self, case: str, spec: dict[str, Any]) -> str:
        sweep_id = "s" + uuid.uuid4().hex[:11]
        now = time.time()
        with self._transaction() as db:
            db.execute(
                "INSERT INTO sweeps (id, case_name, spec_json, status, created_at, updated_at, owner)"
                " VALUES (?,?,?,?,?,?,?)",
                (sweep_id, case, json.dumps(spec), "running", now, now, self.owner),
            )
        return sweep_id

    def set_sweep_status(self, sweep_id: str, status: SweepStatus, message: str = "") -> None:
        if status not in SWEEP_STATUSES:
            raise ValueError(f"unknown sweep status {status!r}")
        with self._transaction() as db:
            db.execute(
                "UPDATE sweeps SET status=?, message=?, updated_at=? WHERE id=?",
                (status, message, time.time(), sweep_id),
            )
            if status == "running":  # this store's client drives it now (a resume)
                db.execute("UPDATE sweeps SET owner=? WHERE id=?", (self.owner, sweep_id))

    def interrupt_sweep(self, sweep_id: str, message: str) -> None:
        """The sweep and its members that did not end (queued or running) become interrupted."""
        now = time.time()
        with self._transaction() as db:
            db.execute(
                "UPDATE runs SET status='interrupted', message=?, updated_at=? "
                "WHERE sweep_id=? AND status IN ('queued','running')",
                (message, now, sweep_id),
            )
            db.execute(
                "UPDATE sweeps SET status='interrupted', message=?, updated_at=? WHERE id=?",
                (message, now, sweep_id),
            )

    def get_sweep(self, sweep_id: str) -> SweepSummary | None:
        with self._lock:
            row = self._db.execute("SELECT * FROM sweeps WHERE id=?", (sweep_id,)).fetchone()
            return None if row is None else self._sweep_summary(row)

    def list_sweeps(self) -> list[SweepSummary]:
        with self._lock:
            rows = self._db.execute("SELECT * FROM sweeps ORDER BY created_at").fetchall()
            return [self._sweep_summary(r) for r in rows]

    def members(self, sweep_id: str) -> list[RunSummary]:
        """The member runs, in the order they were created (the grid's order)."""
        with self._lock:
            rows = self._db.execute(
                "SELECT * FROM runs WHERE sweep_id=? ORDER BY created_at, rowid", (sweep_id,)
            ).fetchall()
            return [self._run_summary(r) for r in rows]

    def _sweep_summary(self, row) -> SweepSummary:
        counts = dict(
            self._db.execute(
                "SELECT status, COUNT(*) FROM runs WHERE sweep_id=? GROUP BY status", (row["id"],)
            ).fetchall()
        )
        return SweepSummary(
            id=row["id"],
            case=row["case_name"],
            spec=json.loads(row["spec_json"]),
            status=row["status"],
            message=row["message"],
            n_members=sum(counts.values()),
            counts=counts,
            created_at=row["created_at"],
            updated_at=row["updated_at"],
        )
