"""A parameter sweep on Dask: every member a run in the store, optimised on a Dask worker.

:func:`sweep_client` connects to an existing scheduler or starts a ``LocalCluster`` of worker
processes; :func:`prepare_sweep` stores a new sweep (or picks up an interrupted one) and says
what is left to run; :class:`SweepRunner` submits one :func:`~workbench.service.sweep_task.run_member`
task per member, stores every message the workers publish as it arrives (through the run
manager's own :func:`~workbench.service.run_manager.record_worker_message`) and records how
each member ended. A member that fails is recorded failed with its reason; the others go on.
Ctrl-C (KeyboardInterrupt) sets the sweep's stop event, cancels the futures and marks what
did not end ``interrupted`` (resumable with ``workbench sweep --resume ID``).
"""

from __future__ import annotations

import logging
import os
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from workbench.service.records import RunEvent, RunFinished, RunStarted
from workbench.service.run_manager import record_worker_message
from workbench.service.sigint_hold import sigint_held
from workbench.service.sweep_axes import (
    ORIGINAL_START,
    SweepAxes,
    case_start_names,
    check_members,
    default_case,
)
from workbench.service.sweep_store import ENDED_MEMBER_STATUSES, SweepStore
from workbench.service.sweep_task import MemberStarted, SweepChannel, run_member
from workbench.service.worker import WorkerSpec

log = logging.getLogger(__name__)

#: seconds to wait for a scheduler at --scheduler before saying it cannot be reached
CONNECT_TIMEOUT_S = 10
#: seconds a cancelled sweep keeps storing what the workers still send (their last iterates)
CANCEL_DRAIN_S = 3.0
#: seconds between polls of the message queue when nothing arrived (a member's iteration
#: takes seconds; a long poll, Queue.get(timeout=...), logs every timeout as a scheduler ERROR)
POLL_S = 0.5
#: Dask's statistical profiler samples a running task's stack 100 times a second; a member
#: does not need it and its CPU comes out of the members' cores (measured on a loaded 2-core
#: machine: 0.6 s of a worker's CPU per member of 7 s CPU, docs/sweeps.md "Speed")
WORKER_CONFIG = {"distributed.worker.profile.enabled": False}


#: the variables that size the thread pools of numba (its prange kernels) and of BLAS/OpenMP
THREAD_VARIABLES = ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def worker_environment(workers: int | None, cores: int | None = None) -> dict[str, str]:
    """The environment of a local worker process: its share of the cores for every thread pool.

    Left alone, numba sizes its pool to all the cores in every worker process, so two workers
    on two cores run four solver threads that preempt each other (Dask's nanny pins only
    OMP/MKL/OpenBLAS to one thread, not numba). With the share, N workers use N cores."""
    cores = cores or os.cpu_count() or 1
    share = str(max(1, cores // (workers or cores)))
    return {name: share for name in THREAD_VARIABLES}


def cancelled_message(sweep_id: str) -> str:
    return f"the sweep was cancelled; 'workbench sweep --resume {sweep_id}' finishes it"


class SchedulerUnreachable(ValueError):
    """No Dask scheduler answered at the address given (a ValueError: bad input, one line)."""


@dataclass(frozen=True)
class Member:
    """One member to run: its run id, axis values and what its worker runs."""

    run_id: str
    values: dict[str, Any]
    spec: WorkerSpec


@contextmanager
def sweep_client(workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A Dask client: of the scheduler at ``scheduler``, or of a LocalCluster of ``workers``
    single-threaded worker processes (default: one per core). Closed (the local cluster
    with it: no process left behind) when the block ends, however it ends."""
    from distributed import Client, LocalCluster

    logging.getLogger("distributed").setLevel(logging.ERROR)  # its INFO lines would bury the table
    cluster = None
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except Exception as exc:
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise SchedulerUnreachable(
                f"cannot reach the Dask scheduler at {scheduler!r} ({reason}); start one with "
                f"'dask scheduler' or leave --scheduler out to use this machine."
            ) from None
    else:
        import dask

        with dask.config.set(WORKER_CONFIG):  # the nannies pass this config to their workers
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",  # any free port: two sweeps side by side do not clash
                silence_logs=logging.ERROR,
                env=worker_environment(workers),  # set before the worker imports numba
            )
        client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def plan_members(
    axes: SweepAxes, store: SweepStore | Callable[[], SweepStore] | None
) -> list[dict[str, Any]]:
    """Every member checked against its case (nothing is stored): see sweep_axes.check_members.
    ``store`` gives the start shapes of ``--start RUN_ID``: a store, or a function that opens
    one, called only when a start is a stored run (so that bad input creates no database);
    None: only the original start and the start shapes the case names itself."""
    default = default_case(axes)
    named = case_start_names(default)
    starts = {}
    for start in axes.starts:
        if start != ORIGINAL_START and start not in named:
            if callable(store):
                store = store()  # the first stored-run start opens it
            last = None if store is None else store.iterate(start, None, with_fields=False)
            if last is None:
                own = ", ".join([ORIGINAL_START, *sorted(named)])
                raise ValueError(
                    f"--start {start}: not a start shape of {axes.case} (those are: {own}) and no "
                    "stored run with that id has an iterate."
                )
            starts[start] = list(last.k)
    return check_members(axes, starts, default)


def store_sweep(
    store: SweepStore, axes: SweepAxes, planned: list[dict[str, Any]], max_iter: int
) -> tuple[str, list[Member]]:
    """Store the sweep and its planned members (queued runs); its id and the members to run."""
    sweep_id = store.create_sweep(axes.case, {**axes.to_json(), "max_iter": max_iter})
    members = []
    for m in planned:
        settings = m["settings"].to_dict()
        run_id = store.create_run(
            settings, max_iter, m["k0"], status="queued", sweep_id=sweep_id, axis_values=m["values"]
        )
        members.append(Member(run_id, m["values"], WorkerSpec(settings, max_iter, m["k0"])))
    return sweep_id, members


def missing_members(store: SweepStore, sweep_id: str) -> list[Member]:
    """The members of a stored sweep that did not end, each continued from its last iterate."""
    sweep = store.get_sweep(sweep_id)
    if sweep is None:
        raise ValueError(f"no sweep {sweep_id!r} in {store.path}; 'workbench sweeps' lists them.")
    members = []
    for run in store.members(sweep_id):
        if run.status in ENDED_MEMBER_STATUSES:
            continue
        settings, max_iter, stratford, k0 = store.run_settings(run.id)
        last = store.iterate(run.id, None, with_fields=False)
        offset = 0 if last is None else last.iter
        remaining = max(1, max_iter - offset)
        k = k0 if last is None else list(last.k)
        spec = WorkerSpec(settings, remaining, k, iter_offset=offset, stratford_params=stratford, origin_k=k0)
        members.append(Member(run.id, dict(run.axis_values or {}), spec))
    store.set_sweep_status(sweep_id, "running", f"resumed: {len(members)} member(s) to finish")
    return members


class SweepRunner:
    """Runs members on a Dask client and stores what they send; ``listener`` sees the run
    events (RunStarted, IterateAccepted, RunFinished) of every member once they are stored."""

    def __init__(
        self,
        store: SweepStore,
        sweep_id: str,
        client: Any,
        listener: Callable[[RunEvent], None] | None = None,
    ):
        from distributed import Event, Queue, Variable

        self.store, self.sweep_id, self.client = store, sweep_id, client
        self.listener = listener
        self.channel = SweepChannel.of(sweep_id, uuid.uuid4().hex[:8])
        self._queue = Queue(self.channel.queue, client=client)
        self._stop = Event(self.channel.stop, client=client)
        self._offsets: dict[str, int] = {}
        self._ended: set[str] = set()
        #: set from another thread to cancel the sweep as Ctrl-C does (the API's shutdown)
        self.cancel_requested = threading.Event()
        self._variable = Variable  # the member progress variables (sweep_task.run_member)

    def _emit(self, event: RunEvent) -> None:
        if self.listener is not None:
            self.listener(event)

    def run(self, members: list[Member]) -> None:
        """Run every member to its end (KeyboardInterrupt: cancel, mark the rest interrupted)."""
        self._offsets = {m.run_id: m.spec.iter_offset for m in members}
        for m in members:  # no progress yet: a task that finds none would wait for it
            self._variable(self.channel.progress_of(m.run_id), client=self.client).set({})
        futures = {
            self.client.submit(
                run_member, m.run_id, m.spec, self.channel, key=f"member-{m.run_id}-{uuid.uuid4().hex[:6]}"
            ): m
            for m in members
        }
        try:
            while len(self._ended) < len(members):
                if self.cancel_requested.is_set():
                    raise KeyboardInterrupt
                finished = [(f, m) for f, m in futures.items() if f.done() and m.run_id not in self._ended]
                arrived = self._drain()  # after the check: a finished task's messages are queued
                for future, member in finished:
                    if member.run_id not in self._ended:
                        self._task_ended_without_result(future, member)
                if not arrived:
                    self._wait_for_an_end([f for f, m in futures.items() if m.run_id not in self._ended])
        except KeyboardInterrupt:
            self._cancel(list(futures), members)
            raise
        n_failed = sum(1 for r in self.store.members(self.sweep_id) if r.status == "failed")
        self.store.set_sweep_status(self.sweep_id, "done", f"{len(members)} member(s) ran, {n_failed} failed")

    @staticmethod
    def _wait_for_an_end(pending: list[Any]) -> None:
        """Up to POLL_S, returning as soon as a member's task ends: the last member's end is
        seen at once, not up to a poll later (its messages are queued before it returns)."""
        from distributed import wait

        if not pending:
            time.sleep(POLL_S)
            return
        try:
            wait(pending, timeout=POLL_S, return_when="FIRST_COMPLETED")
        except TimeoutError:
            pass

    def _drain(self) -> int:
        items = self._queue.get(batch=True)
        for run_id, message in items:
            with sigint_held():  # a Ctrl-C lands between two records, never inside one
                self._handle(run_id, message)
        return len(items)

    def _handle(self, run_id: str, message: Any) -> None:
        if run_id in self._ended:
            return  # a cancelled member's last words after it was marked interrupted
        if isinstance(message, MemberStarted):
            self._offsets[run_id] = message.iter_offset
            text = f"on Dask worker {message.worker}"
            if message.iter_offset:
                text += f", continuing from iterate {message.iter_offset}"
            self.store.set_status(run_id, "running", text)
            settings, max_iter, _, _ = self.store.run_settings(run_id)
            self._emit(RunStarted(run_id, settings, max_iter, message.iter_offset > 0))
            return
        ending = record_worker_message(self.store, run_id, self._offsets.get(run_id, 0), message, self._emit)
        if ending is not None:
            self._finish(run_id, ending.status, ending.message, ending.result, ending.stratford)

    def _finish(self, run_id, status, message, result=None, stratford=None) -> None:
        self.store.set_status(run_id, status, message, result_status=result, stratford=stratford)
        self._ended.add(run_id)
        self._emit(RunFinished(run_id, status, message))

    def _task_ended_without_result(self, future: Any, member: Member) -> None:
        """The task ended but no outcome came: it raised, or its workers kept dying."""
        if future.status == "error":
            exc = future.exception()
            text = f"{type(exc).__name__}: {exc}".splitlines()[0]
        else:
            text = f"the member's Dask task ended as {future.status!r} without a result"
        self._finish(member.run_id, "failed", f"{text}; the iterates so far are kept", "failed")

    def _cancel(self, futures: list[Any], members: list[Member]) -> None:
        """Stop the workers at their next iteration, keep what they still send, mark the rest."""
        self._stop.set()
        self.client.cancel(futures)
        deadline = time.monotonic() + CANCEL_DRAIN_S
        while time.monotonic() < deadline and len(self._ended) < len(members):
            try:
                if not self._drain():
                    time.sleep(POLL_S)
            except Exception:  # the cluster is going down: what was stored is kept
                break
        self.store.interrupt_sweep(self.sweep_id, cancelled_message(self.sweep_id))
