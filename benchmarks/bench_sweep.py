"""Speed-up of a 2 x 4 sweep on 2 local Dask workers over the same members one after another,
and the overhead per member (scheduling, transfer, store writes) against its own optimisation.

    nice -n 5 python benchmarks/bench_sweep.py [--max-iter 3] [--repeats 2]

Sequential: each member through workbench.service.worker.run_worker in this process (the
entry a Dask worker runs, with the threads a plain run gets: numba and BLAS on every core),
messages kept in a list. Parallel: workbench.service.sweep's SweepRunner on a LocalCluster of
2 single-threaded worker processes (each with its share of the cores for numba and BLAS,
sweep.worker_environment), storing every iterate in a SweepStore (SQLite, synchronous=FULL) as
it arrives. Both sides are warmed alike before the clock starts: one member runs in this
process and one on every worker (imports, numba's cached kernels); the cold start of a worker
(what a real sweep pays once per worker) is reported apart. The repeats alternate which side
goes first, so that a load that grows or falls during the run does not favour one side.

A member's own time is the whole worker call as the worker times it (WorkerDone.worker_s:
case build, optimisation, drag estimate of its original and final shapes), the same on both
sides. Overhead per member = (workers x makespan - sum of the members' own times) / members:
what the sweep adds around its members (scheduling, transfer, the client's store writes,
noticing the end) plus the idle tail when the members are unequal (reported apart:
"idle_tail_s", the makespan less each worker's last member's end as the client saw it). The
members' slow-down from sharing the cores (their own time on a worker against alone) is not
overhead: it is reported as "member_slowdown". The client's own work per member (storing every
message as it arrives) and the delay from submitting to a worker's start message are timed
separately. The machine may be shared: the load average (os.getloadavg) is printed before and
after each side, and the CPU seconds each side got (this process, or the worker processes)
against its wall time say how many cores it actually had.
Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from collections import Counter
from pathlib import Path

from workbench.service.sweep import SweepRunner, plan_members, store_sweep, sweep_client
from workbench.service.sweep_axes import SweepAxes
from workbench.service.sweep_drag import member_drags, stored_drag_fits
from workbench.service.sweep_store import SweepStore
from workbench.service.sweep_task import MemberStarted
from workbench.service.worker import WorkerDone, WorkerSpec, run_worker

COARSE = {"n_streamwise": [24], "n_girth": [12], "n_control_u": [6], "n_control_v": [4]}
AXES = SweepAxes("hpv_fairing", {"bias": [-0.3, -0.2, -0.1, 0.0]}, {"g_crit": [0.3, 0.4], **COARSE})


class _TimedRunner(SweepRunner):
    """The sweep runner, timing the client's own work on each message (store commits, events),
    for each member the time from the start of run() to its MemberStarted message, each
    member's own time (WorkerDone.worker_s), its worker and when its end arrived."""

    handling_s = 0.0
    started_after_s: list[float] = []

    def run(self, members):
        self._t0 = time.perf_counter()
        self.started_after_s = []
        self.own_s: dict[str, float] = {}
        self.optimisation_s: dict[str, float] = {}
        self.worker_of: dict[str, str] = {}
        self.ended_after_s: dict[str, float] = {}
        return super().run(members)

    def _handle(self, run_id, message):
        t = time.perf_counter()
        if isinstance(message, MemberStarted):
            self.started_after_s.append(t - self._t0)
            self.worker_of[run_id] = message.worker
        elif isinstance(message, WorkerDone):
            self.own_s[run_id] = message.worker_s
            self.optimisation_s[run_id] = message.wall_s
            self.ended_after_s[run_id] = t - self._t0
        super()._handle(run_id, message)
        self.handling_s += time.perf_counter() - t

    def idle_tail_s(self, makespan: float) -> list[float]:
        """Per worker: the makespan after its last member ended (as the client saw it)."""
        last: dict[str, float] = {}
        for run_id, ended in self.ended_after_s.items():
            worker = self.worker_of.get(run_id, "?")
            last[worker] = max(last.get(worker, 0.0), ended)
        return [makespan - t for t in last.values()]


class _ListQueue(list):
    def put(self, item) -> None:
        self.append(item)


class _Never:
    def is_set(self) -> bool:
        return False


def run_one(spec: WorkerSpec) -> float:
    """Run one member here; its own time as the worker reports it (WorkerDone.worker_s)."""
    queue = _ListQueue()
    run_worker(spec, queue, _Never())
    done = [m for m in queue if isinstance(m, WorkerDone)]
    return done[0].worker_s


def _timed_warm_up(spec: WorkerSpec) -> dict[str, float]:
    """On a worker: its first member (imports, numba's cached kernels), timed; its CPU so far."""
    t0 = time.perf_counter()
    run_one(spec)
    return {"first_member_s": time.perf_counter() - t0, "cpu_s": time.process_time()}


def _cpu_seconds() -> float:
    return time.process_time()


def _time_summary_drag(client, store: SweepStore, sweep_id: str) -> dict:
    """The summary's drag columns (workbench sweep, after the members): solving every member's
    start and result again, against reusing the estimates the workers stored where they fit."""
    out = {}
    for name, reuse in (("solved_again_s", False), ("reusing_stored_s", True)):
        t = time.perf_counter()
        drags = member_drags(client, store, sweep_id, reuse_stored=reuse)
        out[name] = time.perf_counter() - t
    fits = [stored_drag_fits(r.drag, *_start_and_chosen(store, r)) for r in store.members(sweep_id)]
    out["members_reusing"] = sum(fits)
    out["members_with_drag"] = sum("error" not in d for d in drags.values())
    return out


def _start_and_chosen(store: SweepStore, run) -> tuple[list[float], int]:
    first = store.iterate(run.id, 0, with_fields=False)
    chosen = store.iterate(run.id, None if run.best is None else run.best.iter, with_fields=False)
    return list(first.k), chosen.iter


def sequential(specs: list[WorkerSpec]) -> dict:
    """All members one after another here: wall, each member's own time, CPU seconds."""
    load, cpu0, t0 = os.getloadavg()[0], time.process_time(), time.perf_counter()
    own = [run_one(spec) for spec in specs]
    wall = time.perf_counter() - t0
    cpu = time.process_time() - cpu0
    load_end = os.getloadavg()[0]
    return {"wall_s": wall, "own": own, "cpu_s": cpu, "cores_used": cpu / wall, "load": [load, load_end]}


def parallel(max_iter: int, workers: int, warm: WorkerSpec) -> dict:
    """The sweep on a fresh local cluster: makespan, members' own times, start-up costs, CPU."""
    with tempfile.TemporaryDirectory() as tmp:
        store = SweepStore(Path(tmp) / "runs.db")
        t_start = time.perf_counter()
        with sweep_client(workers) as client:
            client.wait_for_workers(workers)
            t_cluster = time.perf_counter() - t_start
            # one member on every worker at once (a task pinned to each), as this process was
            addresses = list(client.scheduler_info()["workers"])
            pinned = [client.submit(_timed_warm_up, warm, workers=[a], pure=False) for a in addresses]
            cold = client.gather(pinned)
            sweep_id, members = store_sweep(store, AXES, plan_members(AXES, None), max_iter)
            load, cpu0 = os.getloadavg()[0], client.run(_cpu_seconds)
            t0 = time.perf_counter()
            runner = _TimedRunner(store, sweep_id, client)
            runner.run(members)
            makespan = time.perf_counter() - t0
            cpu1 = client.run(_cpu_seconds)
            summary_drag = _time_summary_drag(client, store, sweep_id)
        own = list(runner.own_s.values())
        assert len(own) == len(members), "a member sent no WorkerDone"
        store.close()
    cpu = sum(cpu1[w] - cpu0[w] for w in cpu1)
    return {
        "wall_s": makespan,
        "own": own,
        "cpu_s": cpu,
        "cores_used": cpu / makespan,
        "load": [load, os.getloadavg()[0]],
        "cluster_start_s": t_cluster,
        "worker_first_member_s": [c["first_member_s"] for c in cold],
        "idle_tail_s": runner.idle_tail_s(makespan),
        "members_per_worker": sorted(Counter(runner.worker_of.values()).values()),
        "optimisation_s": list(runner.optimisation_s.values()),
        "summary_drag": summary_drag,
        "runner": runner,
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--max-iter", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    load_before = os.getloadavg()
    planned = plan_members(AXES, None)
    specs = [WorkerSpec(m["settings"].to_dict(), args.max_iter, m["k0"]) for m in planned]
    warm = WorkerSpec(specs[0].settings, 1, specs[0].k0)
    t0 = time.perf_counter()
    run_one(warm)  # warm this process (imports, numba's cached kernels)
    first_member_here = time.perf_counter() - t0
    results = []
    for r in range(args.repeats):
        if r % 2 == 0:
            seq, par = sequential(specs), parallel(args.max_iter, args.workers, warm)
        else:
            par, seq = parallel(args.max_iter, args.workers, warm), sequential(specs)
        n = len(specs)
        runner = par.pop("runner")
        overhead = (args.workers * par["wall_s"] - sum(par["own"])) / n
        results.append(
            {
                "order": "sequential first" if r % 2 == 0 else "parallel first",
                "sequential_s": seq["wall_s"],
                "parallel_s": par["wall_s"],
                "speedup": seq["wall_s"] / par["wall_s"],
                "sequential_cpu_s": seq["cpu_s"],
                "parallel_cpu_s": par["cpu_s"],
                "sequential_cores_used": seq["cores_used"],
                "parallel_cores_used": par["cores_used"],
                "sequential_load_start_end": seq["load"],
                "parallel_load_start_end": par["load"],
                "cluster_start_s": par["cluster_start_s"],
                "worker_first_member_s": par["worker_first_member_s"],
                "member_own_s_sequential_median": statistics.median(seq["own"]),
                "member_own_s_parallel_median": statistics.median(par["own"]),
                "member_slowdown": statistics.median(par["own"]) / statistics.median(seq["own"]),
                "idle_tail_s": par["idle_tail_s"],
                "member_own_s_parallel": sorted(round(t, 2) for t in par["own"]),
                "members_per_worker": par["members_per_worker"],
                "overhead_per_member_s": overhead,
                "overhead_fraction_against_optimisation_only": (
                    args.workers * par["wall_s"] - sum(par["optimisation_s"])
                )
                / n
                / statistics.mean(par["optimisation_s"]),
                "summary_drag": par["summary_drag"],
                "overhead_fraction_without_idle_tail": (overhead - sum(par["idle_tail_s"]) / n)
                / statistics.mean(par["own"]),
                "overhead_fraction": overhead / statistics.mean(par["own"]),
                "client_handling_s_per_member": runner.handling_s / n,
                "client_handling_fraction": runner.handling_s / n / statistics.mean(par["own"]),
                "first_wave_start_latency_s": sorted(runner.started_after_s)[: args.workers],
            }
        )
    print(
        json.dumps(
            {
                "benchmark": "sweep_2x4_on_2_local_workers",
                "members": len(specs),
                "max_iter": args.max_iter,
                "workers": args.workers,
                "cpu_count": os.cpu_count(),
                "loadavg_before": load_before,
                "loadavg_after": os.getloadavg(),
                "first_member_in_this_process_s": first_member_here,
                "repeats": results,
                "speedup_median": statistics.median(r["speedup"] for r in results),
                "overhead_fraction_median": statistics.median(r["overhead_fraction"] for r in results),
                "client_handling_fraction_median": statistics.median(
                    r["client_handling_fraction"] for r in results
                ),
                "targets": {"speedup": ">= 1.8", "overhead_fraction": "<= 0.02"},
                "overhead_counts": "workers x makespan - sum of the members' own times "
                "(WorkerDone.worker_s: case build + optimisation + drag estimate), per member: "
                "scheduling, transfer, client store writes, end detection, idle tail; "
                "overhead_fraction_against_optimisation_only is the earlier definition, which "
                "also counted each member's case build and drag estimate (run alike on both "
                "sides) as overhead",
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
