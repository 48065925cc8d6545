"""The durable run store (workbench.service.run_store) and the run manager's pump
(workbench.service.run_manager).

References are properties that could fail:

- durability: every iterate committed before a process is killed with SIGKILL is there when
  the file is opened again, and the run that was going is marked ``interrupted``;
- the best iterate is, by definition (issue: "best = lowest-F feasible iterate"), the
  lowest-F iterate whose worst violation is within the solver's feasibility tolerance,
  recomputed here by brute force from the records;
- a failed write rolls back and leaves the store usable (no transaction left open);
- the pump turns what a worker sends (iterates, an infeasible end, a death — even in the
  middle of a message) into the run's stored status without hanging.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import socket
import sqlite3
import struct
import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest
from pydantic import ValidationError

from workbench.service import run_store as run_store_module
from workbench.service.records import IterateAccepted, IterateRecord, RunFinished
from workbench.service.run_manager import RunManager, _ActiveRun
from workbench.service.run_store import RunStore
from workbench.service.worker import WorkerDone, WorkerFailed

SETTINGS = {"case": "hpv_fairing", "case_params": {}, "bias": None, "weight": None, "alphas_deg": None}
N_PANELS = 6  # fields of a made-up record: any size is stored as it comes


def record(i: int, F: float, violation: float, n_k: int = 3) -> IterateRecord:
    """A worker-like iterate record (as workbench.service.worker.iterate_record makes them)."""
    return IterateRecord(
        iter=i,
        F=F,
        F_per_angle=[F],
        G_M=[0.3 + 0.01 * i],
        constraints=[-violation, 0.1],
        constraint_names=["G_M(angle 1) <= 0.35", "h"],
        max_violation=violation,
        time_s=0.5 * i,
        phase="free",
        k=[0.001 * i] * n_k,
        panel_fields={
            "cp": np.full((1, N_PANELS), -0.1 * i, np.float32),
            "mu": np.zeros((1, N_PANELS), np.float32),
            "G": np.zeros((1, N_PANELS), np.float32),
            "density": np.ones((1, N_PANELS), np.float32),
        },
    )


def test_feasibility_tolerance_is_the_solvers():
    from solver.optimise import FEASIBILITY_TOL

    assert run_store_module.FEASIBILITY_TOL == FEASIBILITY_TOL


def test_iterates_round_trip_and_since(tmp_path):
    store = RunStore(tmp_path / "runs.db")
    run_id = store.create_run(SETTINGS, 10, k0=[0.0, 0.0, 0.0])
    for i in range(4):
        store.add_iterate(run_id, record(i, 2.0 - 0.1 * i, 0.0))
    assert [r.iter for r in store.iterates(run_id)] == [0, 1, 2, 3]
    assert [r.iter for r in store.iterates(run_id, since=1)] == [2, 3]
    assert [r.iter for r in store.iterates(run_id, since=0, limit=2)] == [1, 2]
    one = store.iterate(run_id, 2)
    sent = record(2, 2.0 - 0.1 * 2, 0.0)
    assert one.to_json() == sent.to_json()  # the JSON record comes back as it was sent
    assert one.k == (0.002,) * 3 and one.constraint_names[0].startswith("G_M")
    for name, field in sent.panel_fields.items():  # float32 kept exactly
        np.testing.assert_array_equal(one.panel_fields[name], field)
    assert one.F_per_angle is None  # not stored
    assert store.iterate(run_id, None).iter == 3  # None: the last one
    assert store.iterate(run_id, 7) is None
    assert store.iterate("no-such-run", None) is None
    assert store.iterate(run_id, 1, with_fields=False).panel_fields == {}
    assert store.run_settings(run_id) == (SETTINGS, 10, None, [0.0, 0.0, 0.0])
    store.close()


def test_best_is_the_lowest_F_feasible_iterate(tmp_path):
    store = RunStore(tmp_path / "runs.db")
    run_id = store.create_run(SETTINGS, 10)
    tol = run_store_module.FEASIBILITY_TOL
    # lowest F overall is infeasible; a violation just inside the tolerance counts as feasible
    cases = [(0, 3.0, 0.02), (1, 1.0, 0.5), (2, 2.5, tol * 0.99), (3, 2.7, 0.0), (4, 2.4, tol * 1.5)]
    for i, F, v in cases:
        store.add_iterate(run_id, record(i, F, v))
    feasible = [(F, i) for i, F, v in cases if v <= tol]
    F_best, i_best = min(feasible)
    best = store.get_run(run_id).best
    assert (best.iter, best.F) == (i_best, F_best) == (2, 2.5)
    other = store.create_run(SETTINGS, 10)
    store.add_iterate(other, record(0, 1.0, 1.0))
    assert store.get_run(other).best is None  # no feasible iterate: none claimed
    store.close()


def test_a_failed_write_leaves_the_store_usable(tmp_path):
    store = RunStore(tmp_path / "runs.db")
    run_id = store.create_run(SETTINGS, 10)
    store.add_iterate(run_id, record(0, 1.0, 0.0))
    incomplete = record(1, 1.0, 0.0).model_dump(exclude={"k"})
    with pytest.raises(ValidationError, match="k"):  # no record to store: nothing written
        IterateRecord(**incomplete)
    with pytest.raises(ValidationError, match="phase"):
        IterateRecord(**{**incomplete, "k": [0.0], "phase": "thawed"})
    # a failure inside the transaction (as a full disk would be): a trigger refuses iter 99
    store._db.execute(
        "CREATE TRIGGER refuse BEFORE INSERT ON iterates WHEN NEW.iter = 99 "
        "BEGIN SELECT RAISE(ABORT, 'simulated write failure'); END"
    )
    with pytest.raises(sqlite3.DatabaseError, match="simulated write failure"):
        store.add_iterate(run_id, record(99, 1.0, 0.0))
    store.add_iterate(run_id, record(1, 0.9, 0.0))  # fails if the transaction was left open
    store.set_status(run_id, "done", "ok")
    assert [r.iter for r in store.iterates(run_id)] == [0, 1]
    assert store.get_run(run_id).status == "done"
    with pytest.raises(ValueError, match="unknown run status"):
        store.set_status(run_id, "finished")
    store.close()


def test_reopening_marks_running_runs_interrupted_and_keeps_everything(tmp_path):
    path = tmp_path / "runs.db"
    store = RunStore(path)
    going = store.create_run(SETTINGS, 10)
    finished = store.create_run(SETTINGS, 5)
    for i in range(3):
        store.add_iterate(going, record(i, 2.0 - 0.1 * i, 0.0))
    store.set_status(finished, "done", "reached the iteration limit (5)")
    store.close()

    again = RunStore(path)
    runs = {r.id: r for r in again.list_runs()}
    assert runs[going].status == "interrupted" and "resume" in runs[going].message
    assert runs[going].n_iter == 2 and runs[going].n_iterates == 3
    assert runs[finished].status == "done"  # only running runs change
    assert [r.iter for r in again.iterates(going)] == [0, 1, 2]
    assert again.mark_interrupted() == 0  # nothing is running any more
    again.close()


def test_a_running_row_whose_pid_now_names_another_process_is_orphaned():
    """workbench/service/row_owner.py: the owner token carries the process's start time, so
    a live pid that started at another time (the system reused it) is not the owner."""
    from workbench.service import row_owner

    host = socket.gethostname()
    start = row_owner.process_start(os.getppid())
    assert start  # Linux: /proc gives it
    assert not row_owner.owner_is_gone(f"{host}:{os.getppid()}:{start}:abc")
    assert row_owner.owner_is_gone(f"{host}:{os.getppid()}:{int(start) + 1}:abc")
    assert row_owner.owner_is_gone(f"{host}:{2**22 + 17}:1:abc")  # above Linux's pid_max
    assert row_owner.owner_is_gone(None) and row_owner.owner_is_gone("not a token")
    assert not row_owner.owner_is_gone(f"another-{host}:1:1:abc")  # cannot be checked here


WRITER = textwrap.dedent("""
    import os, signal, sys
    import numpy as np
    from workbench.service.records import IterateRecord
    from workbench.service.run_store import RunStore
    store = RunStore(sys.argv[1])
    run_id = store.create_run({"case": "hpv_fairing"}, 100)
    for i in range(5):
        store.add_iterate(run_id, IterateRecord(
            iter=i, F=1.0, G_M=[0.3], constraints=[0.0], constraint_names=["c"],
            max_violation=0.0, time_s=0.0, phase="free", k=[0.0],
            panel_fields={"cp": np.zeros((1, 4))}))
    print(run_id, flush=True)
    os.kill(os.getpid(), signal.SIGKILL)  # no close, no clean-up: as a crash
""")


def test_committed_iterates_survive_sigkill(tmp_path):
    path = tmp_path / "runs.db"
    proc = subprocess.run(
        [sys.executable, "-c", WRITER, str(path)], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == -signal.SIGKILL
    run_id = proc.stdout.strip()
    store = RunStore(path)
    run = store.get_run(run_id)
    assert run.status == "interrupted"
    assert [r.iter for r in store.iterates(run_id)] == [0, 1, 2, 3, 4]
    assert store._db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    store.close()


# --- the run manager's pump: what a worker sends becomes the run's stored status ------------
class _DeadProcess:
    """Stands for a worker process that has exited (the pump only joins and reads exitcode)."""

    def __init__(self, exitcode):
        self.exitcode = exitcode
        self.pid = None

    def is_alive(self):
        return False

    def join(self, timeout=None):
        pass

    def terminate(self):
        pass


def _pump_messages(store, run_id, send, exitcode=0, iter_offset=0):
    """Run RunManager._pump on a real pipe fed by ``send(writer)``; returns the events."""
    manager = RunManager(store)
    events = []
    manager.subscribe(events.append)
    reader, writer = multiprocessing.Pipe(duplex=False)
    active = _ActiveRun(run_id, _DeadProcess(exitcode), reader, threading.Event())
    active.iter_offset = iter_offset
    send(writer)
    writer.close()
    thread = threading.Thread(target=manager._pump, args=(active,), daemon=True)
    thread.start()
    thread.join(10.0)
    assert not thread.is_alive(), "the pump hung"
    assert active.finished.is_set()
    return events


def test_pump_infeasible_end_says_so_and_keeps_the_best_feasible(tmp_path):
    store = RunStore(tmp_path / "runs.db")
    run_id = store.create_run(SETTINGS, 10)
    sent = [record(0, 2.0, 0.03), record(1, 1.8, 0.0), record(2, 1.5, 0.0), record(3, 1.2, 0.2)]

    def send(w):
        for r in sent:
            w.send(r)
        w.send(
            WorkerDone(
                status="infeasible",
                message="converged to an infeasible point (worst violation 0.2); "
                "the best feasible iterate is kept",
                n_iter=3,
                best_iter=2,
                stratford_params=None,
                wall_s=1.0,
            )
        )

    events = _pump_messages(store, run_id, send)
    run = store.get_run(run_id)
    assert run.status == "done" and run.result == "infeasible"
    assert "infeasible" in run.message and "best feasible: iterate 2" in run.message
    assert run.best.iter == 2 and run.n_iter == 3  # the infeasible last one is kept too
    assert [e.type for e in events] == ["iterate"] * 4 + ["run_finished"]
    assert [e.record.iter for e in events if isinstance(e, IterateAccepted)] == [0, 1, 2, 3]


def test_pump_worker_death_marks_failed_and_keeps_iterates(tmp_path):
    store = RunStore(tmp_path / "runs.db")
    run_id = store.create_run(SETTINGS, 10)

    def send(w):
        w.send(record(0, 2.0, 0.0))
        w.send(record(1, 1.9, 0.0))

    events = _pump_messages(store, run_id, send, exitcode=-9)
    run = store.get_run(run_id)
    assert run.status == "failed" and "exit code -9" in run.message
    assert run.n_iterates == 2
    assert events[-1] == RunFinished(run_id=run_id, status="failed", message=run.message)


def test_pump_survives_a_message_cut_by_the_worker_s_death(tmp_path):
    """SIGKILL in the middle of a message: the pump must end, not wait for the rest."""
    store = RunStore(tmp_path / "runs.db")
    run_id = store.create_run(SETTINGS, 10)

    def send(w):
        w.send(record(0, 2.0, 0.0))
        os.write(w.fileno(), struct.pack("!i", 100_000) + b"\x80\x04partial")  # header + a bit

    _pump_messages(store, run_id, send, exitcode=-9)
    run = store.get_run(run_id)
    assert run.status == "failed" and "died" in run.message and run.n_iterates == 1


def test_pump_worker_exception_and_resumed_message(tmp_path):
    store = RunStore(tmp_path / "runs.db")
    run_id = store.create_run(SETTINGS, 10)
    _pump_messages(
        store,
        run_id,
        lambda w: w.send(WorkerFailed("KeyError: 'cp_min'", "...")),
        exitcode=0,
    )
    assert store.get_run(run_id).status == "failed"
    assert store.get_run(run_id).message == "KeyError: 'cp_min'"

    _pump_messages(
        store,
        run_id,
        lambda w: w.send(
            WorkerDone(
                status="iteration_limit",
                message="reached the iteration limit (2)",
                n_iter=2,
                best_iter=None,
                stratford_params=None,
                wall_s=1.0,
            )
        ),
        iter_offset=5,
    )
    run = store.get_run(run_id)
    assert run.status == "done"
    assert run.message == "resumed at iterate 5, then reached the iteration limit (2)"


def test_frozen_stratford_parameters_are_kept_for_a_resume(tmp_path):
    from workbench.service.run_store import RunStore

    store = RunStore(tmp_path / "s.db")
    run_id = store.create_run({"case": "hpv_fairing"}, 5)
    params = [{"cp_min": -0.5, "x_m": 1.0, "v_max": 30.0, "l_lam": 0.4}]
    store.set_stratford(run_id, params)
    store.close()
    reopened = RunStore(tmp_path / "s.db")  # a restart: the run is interrupted ...
    assert reopened.get_run(run_id).status == "interrupted"
    assert reopened.run_settings(run_id)[2] == params  # ... and keeps its frozen parameters
