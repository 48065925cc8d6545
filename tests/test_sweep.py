"""Parameter sweeps on Dask (workbench sweep): axes, bad input, the store's sweep schema, a 2 x 2
sweep on a LocalCluster, the --scheduler path on a scheduler and two workers this test starts,
and a worker killed while its member runs.

The members are the fairing on a coarse mesh (128 panels, 12 control points) with 1 or 2
iterations, so a member is seconds, not minutes; the Dask tests share one scheduler.
"""

from __future__ import annotations

import itertools
import json
import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from dask_cluster import free_port, loopback_dask_cluster

from solver.optimise import FEASIBILITY_TOL
from workbench.__main__ import main
from workbench.design import DesignSettings, build_design_case
from workbench.service import sweep as sweep_module
from workbench.service.run_store import RunStore
from workbench.service.sweep_axes import SweepAxes, check_members, parse_values
from workbench.service.sweep_store import SweepStore

#: a coarse fairing: every member is a few seconds
COARSE = ["--param", "n_streamwise=16", "--param", "n_girth=8", "--param", "n_control_u=4"]
COARSE += ["--param", "n_control_v=3"]
COARSE_PARAMS = {"n_streamwise": 16, "n_girth": 8, "n_control_u": 4, "n_control_v": 3}


# --- axes and bad input (no Dask) ---------------------------------------------------------------
def test_axis_range_list_and_value():
    assert parse_values("bias", "-0.3:0:4") == [-0.3, -0.2, -0.1, 0.0]
    assert parse_values("weight", "0,0.5,1") == [0.0, 0.5, 1.0]
    assert parse_values("bias", "-0.1") == [-0.1]


def test_grid_is_every_combination_first_axis_slowest():
    axes = SweepAxes("hpv_fairing", {"bias": [-0.1, 0.0]}, {"g_crit": [0.3, 0.4]})
    got = [(m["bias"], m["g_crit"]) for m in axes.members()]
    assert got == list(itertools.product([-0.1, 0.0], [0.3, 0.4]))
    assert axes.varied() == ["bias", "g_crit"]


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--bias", "-0.3:0"], "start:stop:count"),
        (["--bias", "a,b"], "start:stop:count"),
        (["--bias", "0:1:0"], "count >= 1"),
        (["--bias", "0,0"], "repeats"),
        (["--bias", "-3:0:2"], "bias must lie in [-2, 2]"),
        (["--weight", "0,0.5"], "one design angle"),
        (["--param", "n_girth=2"], "n_girth"),
        (["--param", "no_such=1"], "no parameter 'no_such'"),
        (["--param", "n_girth=8.5"], "whole numbers"),
        (["--start", "nosuchrun"], "no stored run"),
        (["--max-iter", "0"], "--max-iter"),
    ],
)
def test_bad_input_is_one_line_exit_2_nothing_stored(tmp_path, capsys, argv, words):
    db = tmp_path / "runs.db"
    code = main(["sweep", "hpv_fairing", *argv, "--db", str(db), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and words in err, err
    # nothing stored: no database, or (a --start lookup opened it) one without runs or sweeps
    assert not db.exists() or (not SweepStore(db).list_runs() and not SweepStore(db).list_sweeps())


def test_unreachable_scheduler_is_one_line_exit_2_nothing_stored(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(sweep_module, "CONNECT_TIMEOUT_S", 2)
    db = tmp_path / "runs.db"
    port = free_port()  # nothing listens there
    code = main(
        ["sweep", "hpv_fairing", "--bias", "0", "--scheduler", f"tcp://127.0.0.1:{port}", "--db", str(db)]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "cannot reach the Dask scheduler" in err, err
    assert not db.exists()


def test_members_checked_against_the_case_before_anything_runs():
    axes = SweepAxes("hpv_fairing", {"alpha1": [0.0, 2.0]})
    with pytest.raises(ValueError, match="symmetry plane"):
        check_members(axes, {})


def test_a_start_shape_the_case_names_is_an_axis_without_a_stored_run():
    """The wing's second start shape (Section 4.3's second family) is a sweep value by name: each
    member starts from the case's own "indented" control points, the other from the original."""
    from workbench.service.sweep import plan_members

    axes = SweepAxes("wing_fuselage", {"weight": [0.5]}, {}, ["original", "indented"])
    planned = plan_members(axes, None)  # no store: neither start is a stored run
    indented = build_design_case(DesignSettings("wing_fuselage")).extra["start_shapes"]["indented"]
    assert [m["values"]["start"] for m in planned] == ["original", "indented"]
    assert planned[0]["k0"] is None
    np.testing.assert_array_equal(planned[1]["k0"], indented)
    assert np.all(np.asarray(planned[1]["k0"]) < 0)  # a real indentation, not the original shape
    with pytest.raises(ValueError, match="not a start shape of wing_fuselage .*original, indented"):
        plan_members(SweepAxes("wing_fuselage", {"weight": [0.5]}, {}, ["dented"]), None)


def test_a_choice_parameter_and_the_fit_reach_every_member():
    """``--param stratford_edges=tapered,full`` is an axis of names; ``--gradient`` is the fit
    of every member; a name where the case wants a number (or the reverse) is one line."""
    from workbench.__main__ import build_parser
    from workbench.service.sweep import plan_members
    from workbench.sweep_cli import axes_from_args

    def axes_of(*argv):
        return axes_from_args(build_parser().parse_args(["sweep", *argv]))

    axes = axes_of("wing_fuselage", "--param", "stratford_edges=tapered,full", "--gradient", "linear")
    assert axes.params == {"stratford_edges": ["tapered", "full"]} and axes.gradient == "linear"
    planned = plan_members(axes, None)
    assert [m["settings"].case_params["stratford_edges"] for m in planned] == ["tapered", "full"]
    assert {m["settings"].gradient for m in planned} == {"linear"}
    assert SweepAxes.from_json(axes.to_json()) == axes
    with pytest.raises(ValueError, match="takes numbers"):
        plan_members(axes_of("hpv_fairing", "--param", "n_girth=many"), None)
    with pytest.raises(ValueError, match="one of its names"):
        plan_members(axes_of("wing_fuselage", "--param", "stratford_edges=2"), None)


# --- the store ------------------------------------------------------------------------------
def test_old_database_gains_the_sweep_columns_and_keeps_its_runs(tmp_path):
    db = tmp_path / "old.db"
    con = sqlite3.connect(db)  # the runs table as it was before sweeps
    con.executescript(
        "CREATE TABLE runs (id TEXT PRIMARY KEY, case_name TEXT NOT NULL, settings_json TEXT NOT NULL,"
        " max_iter INTEGER NOT NULL, status TEXT NOT NULL, message TEXT NOT NULL DEFAULT '',"
        " result_status TEXT, created_at REAL NOT NULL, updated_at REAL NOT NULL, stratford_json TEXT,"
        " k0_json TEXT);"
        "INSERT INTO runs VALUES ('old1', 'hpv_fairing', '{\"case\": \"hpv_fairing\"}', 5, 'done', '',"
        " 'converged', 1.0, 2.0, NULL, NULL);"
    )
    con.commit()
    con.close()
    store = SweepStore(db)
    (run,) = store.list_runs()
    assert run.id == "old1" and run.status == "done" and run.sweep_id is None
    sweep_id = store.create_sweep("hpv_fairing", {"max_iter": 1})
    member = store.create_run({"case": "hpv_fairing"}, 1, sweep_id=sweep_id, axis_values={"bias": -0.1})
    assert [m.id for m in store.members(sweep_id)] == [member]
    assert store.get_run(member).axis_values == {"bias": -0.1}
    store.close()
    # a plain RunStore reads the same database
    assert {r.id for r in RunStore(db).list_runs()} == {"old1", member}


def test_a_running_sweep_is_interrupted_when_the_store_is_opened_again(tmp_path):
    db = tmp_path / "runs.db"
    store = SweepStore(db)
    sweep_id = store.create_sweep("hpv_fairing", {})
    run_id = store.create_run({"case": "hpv_fairing"}, 1, status="queued", sweep_id=sweep_id)
    store.close()
    again = SweepStore(db)
    assert again.get_sweep(sweep_id).status == "interrupted"
    assert again.get_run(run_id).status == "interrupted"


#: a sweep client that stays alive (until its stdin closes) with a sweep going on the store
LIVE_CLIENT = """
import sys
from workbench.service.sweep_store import SweepStore
store = SweepStore(sys.argv[1])
sweep_id = store.create_sweep("hpv_fairing", {})
member = store.create_run({"case": "hpv_fairing"}, 1, status="queued", sweep_id=sweep_id)
single = store.create_run({"case": "hpv_fairing"}, 1)
store.set_status(member, "running", "on a worker")
print(sweep_id, member, single, flush=True)
sys.stdin.readline()
"""


def test_opening_the_store_leaves_alone_what_a_live_process_is_driving(tmp_path):
    """docs/sweeps.md: a second process opening the store (``workbench serve`` while a
    ``workbench sweep`` is going) must not mark the live sweep interrupted; once that sweep's
    process is gone, the next opening does."""
    db = tmp_path / "runs.db"
    client = subprocess.Popen(
        [sys.executable, "-c", LIVE_CLIENT, str(db)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        sweep_id, member, single = client.stdout.readline().split()
        viewer = SweepStore(db)
        assert viewer.get_sweep(sweep_id).status == "running"
        assert viewer.get_run(member).status == "running"
        assert viewer.get_run(single).status == "running"
        assert viewer.mark_interrupted() == 0
        viewer.close()
    finally:
        client.kill()
        client.wait(timeout=30)
    again = SweepStore(db)  # the client died without a word: its rows are orphaned now
    assert again.get_sweep(sweep_id).status == "interrupted"
    assert again.get_run(member).status == "interrupted"
    assert again.get_run(single).status == "interrupted" and "resume" in again.get_run(single).message


def test_a_store_open_in_this_process_keeps_its_rows_until_it_is_closed(tmp_path):
    db = tmp_path / "runs.db"
    first = SweepStore(db)
    sweep_id = first.create_sweep("hpv_fairing", {})
    second = SweepStore(db)  # the CLI opens a second store on the same file, say
    assert second.get_sweep(sweep_id).status == "running"
    second.close()
    first.close()
    assert SweepStore(db).get_sweep(sweep_id).status == "interrupted"


class _RecordingClient:
    """Stands for a Dask client: records what the summary asks the workers to solve."""

    def __init__(self):
        self.solved: dict[str, tuple] = {}

    def submit(self, fn, settings, k0, k1, pure, key):
        self.solved[key.removeprefix("drag-")] = (list(k0), list(k1))
        return key

    def gather(self, futures):
        return [{"solved": key} for key in futures]


def test_the_summary_reuses_a_members_stored_drag_only_where_it_is_of_the_summarys_shapes(tmp_path):
    """sweep_drag.member_drags: the worker's stored estimate is of the zero design vector and
    the final iterate; the summary wants the member's start and its best feasible (else last)
    iterate. Reused where the two agree, solved again where they do not."""
    from made_up_records import made_up_iterate

    from workbench.service.sweep_drag import member_drags

    store = SweepStore(tmp_path / "runs.db")
    sweep_id = store.create_sweep("hpv_fairing", {})
    zero, moved = [0.0, 0.0], [0.1, 0.0]

    def member(start, iterates, final_iter):
        run_id = store.create_run({"case": "hpv_fairing"}, 3, sweep_id=sweep_id, axis_values={})
        for i, (F, violation) in enumerate(iterates):
            store.add_iterate(
                run_id, made_up_iterate(i, start if i == 0 else [0.01 * i, 0.0], F=F, max_violation=violation)
            )
        if final_iter is not None:
            store.set_drag(run_id, {"original": [], "final": [], "final_iter": final_iter})
        return run_id

    best_is_last = member(zero, [(1.0, 0.0), (0.9, 0.0)], final_iter=1)
    none_feasible = member(zero, [(1.0, 0.3), (0.9, 0.2)], final_iter=1)
    best_before_last = member(zero, [(1.0, 0.0), (0.8, 0.0), (0.7, 0.5)], final_iter=2)
    from_a_stored_shape = member(moved, [(1.0, 0.0), (0.9, 0.0)], final_iter=1)
    stopped = member(zero, [(1.0, 0.0), (0.9, 0.0)], final_iter=None)
    client = _RecordingClient()
    drags = member_drags(client, store, sweep_id)
    assert drags[best_is_last]["final_iter"] == 1 and drags[none_feasible]["final_iter"] == 1
    assert set(client.solved) == {best_before_last, from_a_stored_shape, stopped}
    assert client.solved[best_before_last] == (zero, [0.01, 0.0])  # iterate 1, the best feasible
    assert client.solved[from_a_stored_shape] == (moved, [0.01, 0.0])
    assert drags[stopped] == {"solved": f"drag-{stopped}"}
    everything = _RecordingClient()
    member_drags(everything, store, sweep_id, reuse_stored=False)
    assert len(everything.solved) == 5


# --- sweeps on Dask -----------------------------------------------------------------------------
def _check_sweep(db: Path, report_path: Path, grid: list[dict], max_iter: int) -> dict:
    """Every member stored with all its iterates; the summary JSON says what the store holds."""
    store = SweepStore(db)
    (sweep,) = store.list_sweeps()
    assert sweep.status == "done" and sweep.counts == {"done": len(grid)}
    members = store.members(sweep.id)
    assert [{k: m.axis_values[k] for k in grid[0]} for m in members] == grid
    for m in members:
        iterates = store.iterates(m.id)
        assert [r.iter for r in iterates] == list(range(max_iter + 1)), m.id
        assert store.iterate(m.id, 0).panel_fields  # the per-panel fields are stored too
    report = json.loads(report_path.read_text())
    assert report["varied"] == list(grid[0])
    for row, m in zip(report["members"], members):
        first, best = store.iterate(m.id, 0, with_fields=False), m.best
        assert row["run_id"] == m.id and row["F0"] == first.F
        assert row["feasible"] == (best is not None)
        assert row["F"] == (best.F if best is not None else store.iterate(m.id, None).F)
        if best is not None:
            assert best.max_violation <= FEASIBILITY_TOL
    assert len(report_path.with_suffix(".csv").read_text().splitlines()) == len(grid) + 1
    assert report_path.with_suffix(".svg").read_text().count("<circle") == sum(
        r["F"] is not None for r in report["members"]
    ) * len(report["varied"])
    return report


@pytest.mark.slow
def test_2x2_sweep_on_a_local_cluster_of_two_processes(tmp_path, capsys):
    db, out = tmp_path / "runs.db", tmp_path / "study.json"
    argv = ["sweep", "hpv_fairing", "--bias", "-0.1,0", "--param", "g_crit=0.3,0.4", *COARSE]
    code = main([*argv, "--max-iter", "2", "--workers", "2", "--db", str(db), "--json", str(out), "--quiet"])
    assert code == 0, capsys.readouterr().err
    grid = [{"bias": b, "g_crit": g} for b, g in itertools.product([-0.1, 0.0], [0.3, 0.4])]
    _check_sweep(db, out, grid, max_iter=2)
    assert "on 2 Dask worker(s)" in capsys.readouterr().out


@pytest.fixture(scope="module")
def dask_scheduler(tmp_path_factory):
    """A `dask scheduler` and two `dask worker` processes on loopback; stopped afterwards."""
    with loopback_dask_cluster(tmp_path_factory.mktemp("dask")) as address:
        yield address


def test_sweep_on_an_existing_scheduler(tmp_path, capsys, dask_scheduler):
    db, out = tmp_path / "runs.db", tmp_path / "study.json"
    argv = ["sweep", "hpv_fairing", "--bias", "-0.1:0:2", *COARSE, "--max-iter", "1"]
    code = main([*argv, "--scheduler", dask_scheduler, "--db", str(db), "--json", str(out), "--quiet"])
    assert code == 0, capsys.readouterr().err
    report = _check_sweep(db, out, [{"bias": -0.1}, {"bias": 0.0}], max_iter=1)
    printed = capsys.readouterr().out
    assert "CD friction" in printed and "form drag, which is still being" in printed
    # the drag columns are the estimate of each member's own start and result, as the
    # headless run's summary computes it here (workbench/__main__.py drag_before_after)
    from workbench.__main__ import drag_before_after
    from workbench.design import DesignSettings, build_design_case, configured_problem

    store = SweepStore(db)
    for row in report["members"]:
        settings = DesignSettings.from_dict(store.run_settings(row["run_id"])[0])
        case = build_design_case(settings)
        best = store.get_run(row["run_id"]).best
        chosen = store.iterate(row["run_id"], None if best is None else best.iter, with_fields=False)
        here = drag_before_after(
            case, configured_problem(case, settings), store.iterate(row["run_id"], 0).k, chosen.k
        )
        # (to rounding: the workers solve with one thread, this process with all the cores)
        assert row["CD_friction0"] == pytest.approx([d["cd_friction"] for d in here["original"]], rel=1e-9)
        assert row["CD_friction"] == pytest.approx([d["cd_friction"] for d in here["final"]], rel=1e-9)
        assert row["CD_total"] == pytest.approx([d["cd_total"] for d in here["final"]], rel=1e-9)
        assert all(v > 0 for v in row["CD_friction"] + row["CD_friction0"])
    header = out.with_suffix(".csv").read_text().splitlines()[0]
    assert "CD_friction0,CD_friction,CD_total0,CD_total" in header


@pytest.mark.slow
def test_a_killed_worker_member_is_resumed_elsewhere_and_no_iterate_is_lost(tmp_path, dask_scheduler):
    from distributed import Client

    from workbench.service.records import IterateAccepted, RunStarted
    from workbench.service.sweep import SweepRunner, plan_members, store_sweep

    store = SweepStore(tmp_path / "runs.db")
    axes = SweepAxes("hpv_fairing", {"bias": [-0.1, 0.0]}, {k: [v] for k, v in COARSE_PARAMS.items()})
    max_iter = 4
    sweep_id, members = store_sweep(store, axes, plan_members(axes, None), max_iter)
    victim: dict[str, str] = {}
    second_iterate = threading.Event()

    def listener(event):
        if isinstance(event, RunStarted) and not victim:
            victim["run_id"] = event.run_id
        if (
            isinstance(event, IterateAccepted)
            and event.run_id == victim.get("run_id")
            and event.record.iter >= 1
        ):
            second_iterate.set()

    with Client(dask_scheduler, timeout=30) as client:
        runner = SweepRunner(store, sweep_id, client, listener)
        thread = threading.Thread(target=runner.run, args=(members,))
        thread.start()
        assert second_iterate.wait(300), "the member never reached iterate 1"
        worker = store.get_run(victim["run_id"]).message.split("worker ")[1].split(",")[0]
        pids = client.run(os.getpid, workers=[worker])
        os.kill(pids[worker], signal.SIGKILL)  # the worker process itself; its nanny restarts one
        thread.join(600)
        assert not thread.is_alive()
    killed = store.get_run(victim["run_id"])
    assert killed.status == "done" and "resumed at iterate" in killed.message, killed.message
    for m in store.members(sweep_id):
        assert m.status == "done"
        # every iterate from the start point on, none missing, none twice (SLSQP may end early)
        assert [r.iter for r in store.iterates(m.id)] == list(range(m.n_iter + 1)), m.id
    assert killed.n_iter >= 2
    assert store.get_sweep(sweep_id).status == "done"


def _descendants(pid: int) -> set[int]:
    """Every process below ``pid`` (from /proc: no extra dependency)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry.name))
    out, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            out.add(child)
            todo.append(child)
    return out


def _done_members(db: Path) -> int:
    """How many runs in ``db`` are done; 0 while the store is not created yet (its file can
    exist before its tables do)."""
    if not db.exists():
        return 0
    with sqlite3.connect(db) as con:
        try:
            return con.execute("SELECT COUNT(*) FROM runs WHERE status='done'").fetchone()[0]
        except sqlite3.OperationalError:
            return 0


def _terminal_sigint() -> None:
    """In the child before exec: SIGINT at its default disposition and unblocked, as in a
    user's terminal. Ignored dispositions and signal masks are inherited across exec, and in
    the full suite the child ignored the Ctrl-C (exit 0; alone it passed), so some earlier
    test leaves SIGINT ignored or blocked in the pytest process (not found yet)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


@pytest.mark.slow
def test_ctrl_c_cancels_cleanly_and_resume_finishes_only_what_is_missing(tmp_path, dask_scheduler):
    db = tmp_path / "runs.db"
    # five members of 12 iterations on two workers: when the first has finished, a wave or two
    # is still to run (three members of 3 iterations could all end before the Ctrl-C arrived,
    # now that the summary reuses the workers' drag instead of solving every member again)
    argv = ["sweep", "hpv_fairing", "--bias", "-0.2:0:5", *COARSE, "--max-iter", "12", "--workers", "2"]
    proc = subprocess.Popen(
        [Path(sys.executable).parent / "workbench", *argv, "--db", str(db), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_terminal_sigint,
    )
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:  # wait for the first member to finish
        if _done_members(db):
            break
        time.sleep(0.5)
    workers = _descendants(proc.pid)
    assert workers, "the local cluster has no processes"
    assert _done_members(db) < 5, "every member ended before the Ctrl-C: the test needs longer members"
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "--resume" in err
    time.sleep(2)
    assert not {p for p in workers if Path(f"/proc/{p}").exists()}, "cluster processes left behind"
    store = SweepStore(db)
    (sweep,) = store.list_sweeps()
    assert sweep.status == "interrupted"
    before = {m.id: (m.status, m.updated_at, m.n_iterates) for m in store.members(sweep.id)}
    assert "done" in {s for s, _, _ in before.values()}
    assert {s for s, _, _ in before.values()} <= {"done", "interrupted", "stopped"}
    store.close()
    assert (
        main(["sweep", "--resume", sweep.id, "--scheduler", dask_scheduler, "--db", str(db), "--quiet"]) == 0
    )
    store = SweepStore(db)
    assert store.get_sweep(sweep.id).status == "done"
    for m in store.members(sweep.id):
        assert m.status == "done"
        if before[m.id][0] == "done":  # finished members were left alone
            assert (m.updated_at, m.n_iterates) == before[m.id][1:]
        assert [r.iter for r in store.iterates(m.id)] == list(range(m.n_iter + 1))


def test_a_failing_member_is_recorded_with_its_reason_and_the_others_finish(tmp_path, dask_scheduler):
    from distributed import Client

    from workbench.service.sweep import Member, SweepRunner, plan_members, store_sweep
    from workbench.service.worker import WorkerSpec

    store = SweepStore(tmp_path / "runs.db")
    axes = SweepAxes("hpv_fairing", {"bias": [-0.1, 0.0]}, {k: [v] for k, v in COARSE_PARAMS.items()})
    sweep_id, members = store_sweep(store, axes, plan_members(axes, None), 1)
    # the first member's worker meets a case parameter its case refuses (as a stored run whose
    # case changed since would): it must fail alone, with the case's own message
    bad = members[0]
    broken = {**bad.spec.settings, "case_params": {**bad.spec.settings["case_params"], "n_girth": 2}}
    members[0] = Member(bad.run_id, bad.values, WorkerSpec(broken, 1))
    with Client(dask_scheduler, timeout=30) as client:
        SweepRunner(store, sweep_id, client).run(members)
    failed, good = (store.get_run(m.run_id) for m in members)
    assert failed.status == "failed" and "n_girth" in failed.message, failed.message
    assert good.status == "done" and good.n_iter == 1
    assert store.get_sweep(sweep_id).message.endswith("1 failed")


# --- the local cluster's workers: threads and profiler ------------------------------------------
def test_worker_environment_gives_each_worker_its_share_of_the_cores():
    share = sweep_module.worker_environment
    assert set(share(2, cores=2).values()) == {"1"}  # two workers on two cores: one core each
    assert share(2, cores=16)["NUMBA_NUM_THREADS"] == "8"
    assert share(None, cores=4)["OPENBLAS_NUM_THREADS"] == "1"  # default: a worker per core
    assert share(8, cores=2)["OMP_NUM_THREADS"] == "1"  # never below one
    assert set(share(1, cores=4)) == set(sweep_module.THREAD_VARIABLES)


def _worker_threads_and_profiler():
    import dask
    import numba

    return numba.get_num_threads(), dask.config.get("distributed.worker.profile.enabled")


@pytest.mark.slow
def test_local_workers_run_with_their_share_of_threads_and_no_profiler():
    with sweep_module.sweep_client(2) as client:
        client.wait_for_workers(2)
        seen = set(client.run(_worker_threads_and_profiler).values())
    assert seen == {(int(sweep_module.worker_environment(2)["NUMBA_NUM_THREADS"]), False)}


def test_summary_table_labels_the_drag_columns_and_marks_lower_bounds(tmp_path):
    from workbench.service.sweep_report import DRAG_NOTE, format_table, markdown_table, write_csv

    rows = [
        {"bias": -0.1, "F0": 1.5, "F": 1.2, "CD_friction0": [0.004], "CD_friction": [0.0035],
         "CD_total0": [0.006], "CD_total": [0.005], "drag_lower_bound": False, "run_id": "a"},
        {"bias": 0.0, "F0": 1.4, "F": 1.3, "CD_friction0": [0.004, 0.0041], "CD_friction": [0.0039, 0.004],
         "CD_total0": [0.007, 0.0072], "CD_total": [0.0065, 0.007], "drag_lower_bound": True, "run_id": "b"},
        {"bias": 0.1, "F0": None, "F": None, "CD_friction0": None, "CD_friction": None,
         "CD_total0": None, "CD_total": None, "run_id": "c"},
    ]  # fmt: skip
    table = format_table(rows, ["bias"])
    assert "CD friction" in table.splitlines()[0] and "CD total (provisional)" in table.splitlines()[0]
    assert "0.00400 -> 0.00350" in table and ">=0.00700 -> >=0.00650 / >=0.00720 -> >=0.00700" in table
    assert table.endswith(DRAG_NOTE) and "still being revised" in DRAG_NOTE
    assert "| 0.00400 → 0.00350 |" in markdown_table(rows, ["bias"])
    write_csv(rows, ["bias"], tmp_path / "s.csv")
    lines = (tmp_path / "s.csv").read_text().splitlines()
    assert "CD_friction0,CD_friction,CD_total0,CD_total,drag_lower_bound" in lines[0]
    assert "0.004;0.0041" in lines[2]
    # without drag columns (--no-drag) the table is as before, with no note
    plain = [{k: v for k, v in r.items() if not k.startswith(("CD", "drag"))} for r in rows]
    assert "CD" not in format_table(plain, ["bias"])
