"""Durable run store: SQLite (WAL), written as iterates arrive, one transaction per iterate.

Nothing a user made is lost when the process dies: every accepted iterate is committed the
moment it arrives (``synchronous=FULL``: the commit survives a power cut too, at one fsync per
iterate, about one a second), and a run still marked running or queued when the store is
opened again is marked ``interrupted`` (it can be resumed from its last iterate) once the
store that set it going is gone: each running row names its owner (workbench/service/row_owner.py),
so a run or sweep that another live process is still driving on the same file is left alone.
"""

from __future__ import annotations

import io
import json
import sqlite3
import threading
import time
import uuid
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from solver.optimise import FEASIBILITY_TOL  # one tolerance: the solver's
from workbench.service.records import (
    FIELD_NAMES,
    RUN_STATUSES,
    BestIterate,
    FieldName,
    IterateRecord,
    OptimisationStatus,
    RunStatus,
    RunSummary,
    StratfordJSON,
)
from workbench.service.row_owner import new_owner, owner_is_gone, release

SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    id TEXT PRIMARY KEY,
    case_name TEXT NOT NULL,
    settings_json TEXT NOT NULL,
    max_iter INTEGER NOT NULL,
    status TEXT NOT NULL,
    message TEXT NOT NULL DEFAULT '',
    result_status TEXT,
    created_at REAL NOT NULL,
    updated_at REAL NOT NULL,
    stratford_json TEXT,
    k0_json TEXT
);
CREATE TABLE IF NOT EXISTS iterates (
    run_id TEXT NOT NULL REFERENCES runs(id),
    iter INTEGER NOT NULL,
    F REAL NOT NULL,
    G_M_json TEXT NOT NULL,
    constraints_json TEXT NOT NULL,
    max_violation REAL NOT NULL,
    time_s REAL NOT NULL,
    phase TEXT NOT NULL,
    k_json TEXT NOT NULL,
    fields BLOB,
    PRIMARY KEY (run_id, iter)
);
CREATE TABLE IF NOT EXISTS sweeps (
    id TEXT PRIMARY KEY,
    case_name TEXT NOT NULL,
    spec_json TEXT NOT NULL,
    status TEXT NOT NULL,
    message TEXT NOT NULL DEFAULT '',
    created_at REAL NOT NULL,
    updated_at REAL NOT NULL
);
"""

#: columns added to ``runs`` after the first release, as (name, SQL type): a database made
#: before them gets them on opening (NULL for its old runs), so old databases keep working
ADDED_RUN_COLUMNS = (("sweep_id", "TEXT"), ("axis_json", "TEXT"), ("drag_json", "TEXT"), ("owner", "TEXT"))
#: the same for ``sweeps``
ADDED_SWEEP_COLUMNS = (("owner", "TEXT"),)
#: the statuses of a row that some process is (or was) driving: its owner is recorded
GOING_STATUSES = ("running", "queued")


def _pack_fields(record: IterateRecord) -> bytes:
    """The record's per-panel fields as one compressed .npz blob (float32)."""
    arrays: dict[str, Any] = {k: np.asarray(v, dtype=np.float32) for k, v in record.panel_fields.items()}
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


class UnusableStore(ValueError):
    """The run store file cannot be opened, read or written (the message names it and the remedy)."""


class DamagedRecord(Exception):
    """A stored record cannot be read back (a damaged blob); the rest of the store is fine."""


def _unpack_fields(blob: bytes | None, iteration: int) -> dict[FieldName, np.ndarray]:
    if not blob:
        return {}
    try:
        with np.load(io.BytesIO(blob)) as data:
            return {name: data[name] for name in FIELD_NAMES if name in data.files}
    except Exception as exc:  # BadZipFile, zlib.error, ValueError ...: whatever a damaged blob raises
        raise DamagedRecord(
            f"the stored per-panel fields of iterate {iteration} are damaged ({type(exc).__name__}); "
            "its shape and numbers are still served without them (STL, OBJ, /iterates)"
        ) from exc


def _open_problem(path: Path, exc: BaseException) -> str:
    """One line: why the store at ``path`` cannot be used and what to do about it."""
    text = str(exc)
    if "readonly" in text or "read-only" in text or isinstance(exc, PermissionError):
        return f"the run store {path} cannot be written ({text}): choose a writable --db"
    if "not a database" in text or "malformed" in text or "corrupt" in text:
        return (
            f"{path} is not a usable run store ({text}): move it aside (it may be damaged) "
            "or choose another --db"
        )
    return f"the run store {path} cannot be opened ({text}): choose another --db"


def connect_store(path: str) -> sqlite3.Connection:
    """The SQLite connection of a run store, checked readable and writable, or UnusableStore."""
    if path == ":memory:":
        return sqlite3.connect(path, check_same_thread=False, isolation_level=None)
    file = Path(path)
    if file.is_dir():
        raise UnusableStore(f"--db {file} is a folder: name a file in it, e.g. --db {file / 'runs.db'}")
    if not file.parent.is_dir():
        raise UnusableStore(f"the folder of the run store {file} does not exist: create it first")
    db = None
    try:
        db = sqlite3.connect(path, check_same_thread=False, isolation_level=None)
        db.execute("PRAGMA journal_mode=WAL")
        check = db.execute("PRAGMA quick_check").fetchone()[0]
        if check != "ok":
            raise sqlite3.DatabaseError(f"database disk image is malformed: {check.splitlines()[-1]}")
        db.execute("PRAGMA user_version = 0")  # a write: a read-only file or folder fails here
        return db
    except (sqlite3.Error, OSError) as exc:
        if db is not None:
            db.close()
        raise UnusableStore(_open_problem(file, exc)) from None


class RunStore:
    """Thread-safe access to the run database at ``path`` (":memory:" for tests)."""

    def __init__(self, path: str | Path = "runs.db"):
        self.path = str(path)
        self._lock = threading.RLock()
        #: this store's owner token, written into every row it sets going (row_owner.py)
        self.owner = new_owner(self)
        self._db = connect_store(self.path)  # WAL mode, checked readable and writable
        self._db.row_factory = sqlite3.Row
        with self._lock:
            # FULL: a committed iterate survives an OS crash or power cut, not only a killed
            # process (NORMAL in WAL mode may lose the last commits then). One fsync a second.
            try:
                self._db.execute("PRAGMA synchronous=FULL")
                self._db.executescript(SCHEMA)
                self._migrate()
                self.mark_interrupted()
            except sqlite3.Error as exc:  # another program's database, or a write refused
                self._db.close()
                raise UnusableStore(_open_problem(Path(self.path), exc)) from None

    def _migrate(self) -> None:
        """Add the columns an older database lacks (a sweep member's sweep id and axis values,
        the owner of a running row)."""
        for table, added in (("runs", ADDED_RUN_COLUMNS), ("sweeps", ADDED_SWEEP_COLUMNS)):
            have = {row[1] for row in self._db.execute(f"PRAGMA table_info({table})")}
            for name, sql_type in added:
                if name not in have:
                    self._db.execute(f"ALTER TABLE {table} ADD COLUMN {name} {sql_type}")

    def close(self) -> None:
        release(self.owner)  # what this store left going is orphaned now
        with self._lock:
            self._db.close()

    def _orphaned(self, table: str) -> list[str]:
        """The ids of the rows of ``table`` still going whose owner is gone."""
        rows = self._db.execute(
            f"SELECT id, owner FROM {table} WHERE status IN (?, ?)", GOING_STATUSES
        ).fetchall()
        return [row[0] for row in rows if owner_is_gone(row[1])]

    def _mark_orphaned(self, table: str, message: str) -> int:
        """Mark the orphaned rows of ``table`` interrupted with ``message``; how many."""
        ids = self._orphaned(table)
        now = time.time()
        self._db.executemany(
            f"UPDATE {table} SET status='interrupted', message=?, updated_at=? WHERE id=?",
            [(message, now, i) for i in ids],
        )
        return len(ids)

    @contextmanager
    def _transaction(self):
        """BEGIN … COMMIT, rolled back when the body raises.

        The connection is in autocommit mode (``isolation_level=None``); without the rollback a
        failed statement would leave the transaction open and every later BEGIN would fail
        ("cannot start a transaction within a transaction"), losing all later iterates.
        """
        with self._lock:
            self._db.execute("BEGIN")
            try:
                yield self._db
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            self._db.execute("COMMIT")

    # --- runs -------------------------------------------------------------------------------
    def mark_interrupted(self) -> int:
        """Runs left running/queued by a process that died (or a store that was closed):
        mark them interrupted; how many. Runs a live owner drives are left alone."""
        with self._lock:
            return self._mark_orphaned(
                "runs", "the workbench stopped while this run was going; resume it to continue"
            )

    def create_run(
        self,
        settings: dict,
        max_iter: int,
        k0: list[float] | None = None,
        status: RunStatus = "running",
        *,
        sweep_id: str | None = None,
        axis_values: dict | None = None,
    ) -> str:
        """A new run; a sweep member names its sweep and its values of the sweep's axes."""
        run_id = uuid.uuid4().hex[:12]
        now = time.time()
        with self._lock:
            self._db.execute(
                "INSERT INTO runs (id, case_name, settings_json, max_iter, status, created_at,"
                " updated_at, k0_json, sweep_id, axis_json, owner) VALUES (?,?,?,?,?,?,?,?,?,?,?)",
                (
                    run_id,
                    settings["case"],
                    json.dumps(settings),
                    int(max_iter),
                    status,
                    now,
                    now,
                    None if k0 is None else json.dumps([float(v) for v in k0]),
                    sweep_id,
                    None if axis_values is None else json.dumps(axis_values),
                    self.owner,
                ),
            )
        return run_id

    def set_status(
        self,
        run_id: str,
        status: RunStatus,
        message: str = "",
        *,
        result_status: OptimisationStatus | None = None,
        stratford: StratfordJSON | None = None,
        max_iter: int | None = None,
    ) -> None:
        if status not in RUN_STATUSES:  # a caller without a type checker
            raise ValueError(f"unknown run status {status!r}")
        stratford_json = None if stratford is None else json.dumps(stratford)
        with self._transaction() as db:
            db.execute(
                "UPDATE runs SET status=?, message=?, updated_at=? WHERE id=?",
                (status, message, time.time(), run_id),
            )
            if status in GOING_STATUSES:  # this store drives it now (a resume, say)
                db.execute("UPDATE runs SET owner=? WHERE id=?", (self.owner, run_id))
            if result_status is not None:
                db.execute("UPDATE runs SET result_status=? WHERE id=?", (result_status, run_id))
            if stratford_json is not None:
                db.execute("UPDATE runs SET stratford_json=? WHERE id=?", (stratford_json, run_id))
            if max_iter is not None:
                db.execute("UPDATE runs SET max_iter=? WHERE id=?", (int(max_iter), run_id))

    def set_stratford(self, run_id: str, stratford: StratfordJSON) -> None:
        """Keep a run's frozen Stratford parameters (a resume continues with them)."""
        with self._transaction() as db:
            db.execute(
                "UPDATE runs SET stratford_json=?, updated_at=? WHERE id=?",
                (json.dumps(stratford), time.time(), run_id),
            )

    def set_drag(self, run_id: str, drag: dict) -> None:
        """Keep the boundary-layer drag of a run's original and final shapes
        (workbench.drag_report); a resumed run's replaces it."""
        with self._transaction() as db:
            db.execute(
                "UPDATE runs SET drag_json=?, updated_at=? WHERE id=?",
                (json.dumps(drag), time.time(), run_id),
            )

    def add_iterate(self, run_id: str, record: IterateRecord) -> None:
        """Commit one iterate (its own transaction; a failed write is rolled back and the
        store stays usable for the next one)."""
        row = (
            run_id,
            record.iter,
            record.F,
            json.dumps(list(record.G_M)),
            # the Stratford parameter summary rides in the constraints JSON (no schema change)
            json.dumps(
                {
                    "values": list(record.constraints),
                    "names": list(record.constraint_names),
                    "stratford_params": list(record.stratford_params),
                }
            ),
            record.max_violation,
            record.time_s,
            record.phase,
            json.dumps(list(record.k)),
            _pack_fields(record),
        )
        with self._transaction() as db:
            db.execute(
                "INSERT OR REPLACE INTO iterates (run_id, iter, F, G_M_json, constraints_json,"
                " max_violation, time_s, phase, k_json, fields) VALUES (?,?,?,?,?,?,?,?,?,?)",
                row,
            )
            db.execute("UPDATE runs SET updated_at=? WHERE id=?", (time.time(), run_id))

    def get_run(self, run_id: str) -> RunSummary | None:
        with self._lock:
            row = self._db.execute("SELECT * FROM runs WHERE id=?", (run_id,)).fetchone()
            if row is None:
                return None
            return self._run_summary(row)

    def list_runs(self) -> list[RunSummary]:
        with self._lock:
            rows = self._db.execute("SELECT * FROM runs ORDER BY created_at").fetchall()
            return [self._run_summary(r) for r in rows]

    def running_run_ids(self) -> list[str]:
        with self._lock:
            return [
                r[0]
                for r in self._db.execute(
                    "SELECT id FROM runs WHERE status IN ('running','queued')"
                ).fetchall()
            ]

    def _run_summary(self, row: sqlite3.Row) -> RunSummary:
        stats = self._db.execute(
            "SELECT COUNT(*), MAX(iter) FROM iterates WHERE run_id=?", (row["id"],)
        ).fetchone()
        n_records, last_iter = stats
        best = self._db.execute(
            f"SELECT {self._ITERATE_COLS} FROM iterates WHERE run_id=? AND "
            "max_violation <= ? ORDER BY F LIMIT 1",
            (row["id"], FEASIBILITY_TOL),
        ).fetchone()
        settings = json.loads(row["settings_json"])
        return RunSummary(
            id=row["id"],
            case=row["case_name"],
            params={**settings, "max_iter": row["max_iter"]},
            status=row["status"],
            message=row["message"],
            result=row["result_status"],
            n_iter=0 if last_iter is None else int(last_iter),
            n_iterates=int(n_records),
            best=None if best is None else BestIterate.of(self._record(best, with_fields=False)),
            created_at=row["created_at"],
            updated_at=row["updated_at"],
            sweep_id=row["sweep_id"],
            axis_values=None if row["axis_json"] is None else json.loads(row["axis_json"]),
            drag=None if row["drag_json"] is None else json.loads(row["drag_json"]),
        )

    def run_settings(self, run_id: str) -> tuple[dict, int, StratfordJSON | None, list[float] | None]:
        """(settings, max_iter, frozen Stratford parameters, k0) a run was started with."""
        with self._lock:
            row = self._db.execute(
                "SELECT settings_json, max_iter, stratford_json, k0_json FROM runs WHERE id=?",
                (run_id,),
            ).fetchone()
        if row is None:
            raise KeyError(run_id)
        return (
            json.loads(row[0]),
            int(row[1]),
            None if row[2] is None else json.loads(row[2]),
            None if row[3] is None else json.loads(row[3]),
        )

    # --- iterates ---------------------------------------------------------------------------
    _ITERATE_COLS = "iter, F, G_M_json, constraints_json, max_violation, time_s, phase, k_json"

    @staticmethod
    def _record(row: sqlite3.Row, with_fields: bool) -> IterateRecord:
        cons = json.loads(row["constraints_json"])
        return IterateRecord(
            iter=row["iter"],
            F=row["F"],
            G_M=json.loads(row["G_M_json"]),
            constraints=cons["values"],
            constraint_names=cons["names"],
            max_violation=row["max_violation"],
            time_s=row["time_s"],
            phase=row["phase"],
            k=json.loads(row["k_json"]),
            stratford_params=tuple(cons.get("stratford_params", ())),
            panel_fields=_unpack_fields(row["fields"], row["iter"]) if with_fields else {},
        )

    def iterates(
        self, run_id: str, since: int = -1, with_fields: bool = False, limit: int | None = None
    ) -> list[IterateRecord]:
        """Iterates with iter > since, in order (at most ``limit`` of them)."""
        cols = self._ITERATE_COLS + (", fields" if with_fields else "")
        with self._lock:
            rows = self._db.execute(
                f"SELECT {cols} FROM iterates WHERE run_id=? AND iter>? ORDER BY iter LIMIT ?",
                (run_id, int(since), -1 if limit is None else int(limit)),
            ).fetchall()
        return [self._record(r, with_fields) for r in rows]

    def iterate(
        self, run_id: str, iter_index: int | None = None, with_fields: bool = True
    ) -> IterateRecord | None:
        """One iterate (the last when ``iter_index`` is None); None when there is none."""
        cols = self._ITERATE_COLS + (", fields" if with_fields else "")
        with self._lock:
            if iter_index is None:
                row = self._db.execute(
                    f"SELECT {cols} FROM iterates WHERE run_id=? ORDER BY iter DESC LIMIT 1", (run_id,)
                ).fetchone()
            else:
                row = self._db.execute(
                    f"SELECT {cols} FROM iterates WHERE run_id=? AND iter=?", (run_id, int(iter_index))
                ).fetchone()
        return None if row is None else self._record(row, with_fields)
