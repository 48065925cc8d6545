"""One sweep member as a Dask task: the run worker's own optimisation, reporting to a Dask queue.

The task runs :func:`workbench.service.worker.run_worker` (the same entry as a single run) with
a queue that publishes every message, tagged with the member's run id, to a
``distributed.Queue`` the sweep's client reads and stores. It also keeps the member's progress
(last iterate and its control points, the frozen Stratford parameters) in a
``distributed.Variable``: when a worker dies mid-member, Dask runs the task again on another
worker, and the task resumes from that progress instead of starting over (the iterates the
dead worker sent are in the queue already: none is lost, none is computed twice).
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from typing import Any, Literal

from workbench.service.records import IterateRecord
from workbench.service.thread_share import use_thread_share
from workbench.service.worker import StratfordFrozen, WorkerMessage, WorkerSpec, run_worker

#: seconds a task waits for the member's progress (the client sets it, {} at first, before submitting)
PROGRESS_WAIT_S = 30


@dataclass(frozen=True)
class SweepChannel:
    """The names of a sweep's Dask objects: message queue, stop event, progress prefix."""

    queue: str
    stop: str
    progress: str

    @classmethod
    def of(cls, sweep_id: str, session: str) -> SweepChannel:
        base = f"workbench-sweep-{sweep_id}-{session}"
        return cls(f"{base}-queue", f"{base}-stop", f"{base}-progress")

    def progress_of(self, run_id: str) -> str:
        return f"{self.progress}-{run_id}"


@dataclass(frozen=True)
class MemberStarted:
    """A worker took the member (again, after a worker died: from ``iter_offset``)."""

    iter_offset: int
    worker: str
    kind: Literal["member_started"] = "member_started"


class _QueuePublisher:
    """The ``put`` run_worker calls: publish (run id, message), keep the progress for a resume."""

    def __init__(self, run_id: str, queue: Any, progress: Any, saved: dict[str, Any]):
        self.run_id, self.queue, self.progress, self.saved = run_id, queue, progress, dict(saved)

    def put(self, item: WorkerMessage | MemberStarted) -> None:
        self.queue.put((self.run_id, item))
        # the progress is set after the message is queued: a resume never skips a queued iterate
        if isinstance(item, IterateRecord):
            self.saved.update(iter=item.iter, k=list(item.k))
            self.progress.set(self.saved)
        elif isinstance(item, StratfordFrozen):
            self.saved["stratford"] = item.params
            self.progress.set(self.saved)


def resumed_spec(spec: WorkerSpec, saved: dict[str, Any] | None) -> WorkerSpec:
    """``spec`` continued from the progress a dead worker left (unchanged when there is none)."""
    if not saved or "iter" not in saved or saved["iter"] <= spec.iter_offset:
        return spec
    done = int(saved["iter"]) - spec.iter_offset
    return dataclasses.replace(
        spec,
        k0=list(saved["k"]),
        max_iter=max(1, spec.max_iter - done),
        iter_offset=int(saved["iter"]),
        stratford_params=saved.get("stratford", spec.stratford_params),
        origin_k=spec.origin_k if spec.iter_offset else spec.k0,
    )


def run_member(run_id: str, spec: WorkerSpec, channel: SweepChannel) -> str:
    """The Dask task of one member; returns its run id (the outcome travels by the queue)."""
    from distributed import Event, Queue, Variable, get_worker

    use_thread_share()  # before any kernel runs (workbench/service/thread_share.py)
    # the same quiet streamline warnings as the headless command (workbench/__main__.py)
    logging.getLogger("solver.streamlines").setLevel(logging.ERROR)
    queue, progress = Queue(channel.queue), Variable(channel.progress_of(run_id))
    saved = progress.get(timeout=PROGRESS_WAIT_S)
    spec = resumed_spec(spec, saved)
    publisher = _QueuePublisher(run_id, queue, progress, saved or {})
    publisher.put(MemberStarted(spec.iter_offset, get_worker().address))
    run_worker(spec, publisher, Event(channel.stop))
    return run_id
