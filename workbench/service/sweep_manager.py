"""Sweeps started from the API: one at a time, in a thread, each on its own LocalCluster or
on the existing Dask scheduler the workbench was started with (``workbench serve
--sweep-scheduler ADDRESS``: the operator chooses it, a request cannot point the server at an
address).

The manager checks a sweep against its case, stores it, and runs it with
:class:`~workbench.service.sweep.SweepRunner` on a background thread; listeners get every
member's run events (RunStarted, IterateAccepted, RunFinished, each tagged with the member's
run id) and a :class:`SweepEnded` when it is over. :meth:`stop` cancels the sweep that is
going as Ctrl-C does on the command line (its members end after their current iteration and
are left interrupted, resumable); :meth:`resume` finishes such a sweep as ``workbench sweep
--resume ID`` does; :meth:`shutdown` cancels and waits for the cluster.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

from workbench.service.records import RunEvent
from workbench.service.sweep import SweepRunner, missing_members, plan_members, store_sweep, sweep_client
from workbench.service.sweep_axes import SweepAxes
from workbench.service.sweep_store import ENDED_MEMBER_STATUSES, SweepStore

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SweepEnded:
    """The sweep's thread is done (its stored status says how it ended)."""

    sweep_id: str
    type: Literal["sweep_ended"] = field(default="sweep_ended", init=False)


SweepEvent = RunEvent | SweepEnded
SweepListener = Callable[[str, SweepEvent], None]


class SweepConflict(RuntimeError):
    def __init__(self, running_id: str):
        super().__init__(f"sweep {running_id} is still going: wait for it to end")
        self.running_id = running_id


class SweepNotResumable(RuntimeError):
    """The sweep cannot be resumed now: it is going elsewhere, or every member has ended."""


class SweepManager:
    """``scheduler``: the address of an existing Dask scheduler every sweep runs on (None: a
    LocalCluster per sweep)."""

    def __init__(self, store: SweepStore, scheduler: str | None = None):
        self.store = store
        self.scheduler = scheduler
        self._lock = threading.RLock()
        self._running: tuple[str, SweepRunner | None, threading.Thread] | None = None
        self._stop_asked: set[str] = set()  # asked to stop before its runner existed
        self._listeners: list[SweepListener] = []

    def subscribe(self, callback: SweepListener) -> None:
        with self._lock:
            self._listeners.append(callback)

    def unsubscribe(self, callback: SweepListener) -> None:
        with self._lock:
            if callback in self._listeners:
                self._listeners.remove(callback)

    def _emit(self, sweep_id: str, event: SweepEvent) -> None:
        for cb in list(self._listeners):
            try:
                cb(sweep_id, event)
            except Exception:  # a broken listener must not stop the sweep
                log.exception("sweep listener failed")

    @property
    def running_id(self) -> str | None:
        with self._lock:
            if self._running is not None and self._running[2].is_alive():
                return self._running[0]
            return None

    def _check_workers(self, workers: int | None) -> None:
        """ValueError for ``workers`` with a configured scheduler."""
        if self.scheduler is not None and workers is not None:
            raise ValueError(
                f"workers is for a local cluster: this workbench runs sweeps on the Dask scheduler "
                f"at {self.scheduler} (its workers are what it has); leave workers out."
            )

    def _check_scheduler(self) -> None:
        """SchedulerUnreachable when the configured scheduler does not answer (checked before
        anything is stored)."""
        if self.scheduler is not None:
            with sweep_client(None, self.scheduler):
                pass  # it answers

    def start(self, axes: SweepAxes, max_iter: int, workers: int | None) -> str:
        """Check, store and start a sweep; ValueError for what its case refuses,
        SchedulerUnreachable when the configured scheduler does not answer (nothing stored)."""
        self._check_workers(workers)
        planned = plan_members(axes, self.store)
        self._check_scheduler()
        with self._lock:
            if self.running_id is not None:
                raise SweepConflict(self.running_id)
            sweep_id, members = store_sweep(self.store, axes, planned, max_iter)
            self._launch(sweep_id, members, workers)
        return sweep_id

    def resume(self, sweep_id: str, workers: int | None) -> int:
        """Finish the members of a stored sweep that did not end, as ``workbench sweep --resume``
        does; how many. SweepConflict while a sweep is going here, SweepNotResumable when this
        one is going in another process or has nothing left, errors as :meth:`start`."""
        self._check_workers(workers)
        self._check_scheduler()
        with self._lock:
            if self.running_id is not None:
                raise SweepConflict(self.running_id)
            self.store.mark_interrupted()  # a client that died since the store was opened
            sweep = self.store.get_sweep(sweep_id)
            if sweep is None:
                raise LookupError(f"no sweep {sweep_id!r}: GET /api/sweeps lists them")
            if sweep.status == "running":  # only a live owner's sweep is left running
                raise SweepNotResumable(f"sweep {sweep_id} is going in another process: wait for it to end")
            if sweep.n_members == sum(sweep.counts.get(s, 0) for s in ENDED_MEMBER_STATUSES):
                raise SweepNotResumable(
                    f"sweep {sweep_id} has every member ended: there is nothing to resume"
                )
            members = missing_members(self.store, sweep_id)
            self._launch(sweep_id, members, workers)
        return len(members)

    def _launch(self, sweep_id: str, members, workers: int | None) -> None:
        """Run ``members`` of ``sweep_id`` on a new thread (the lock is held)."""
        thread = threading.Thread(
            target=self._run, args=(sweep_id, members, workers), daemon=True, name=f"sweep-{sweep_id}"
        )
        self._running = (sweep_id, None, thread)
        thread.start()

    def _run(self, sweep_id: str, members, workers: int | None) -> None:
        try:
            with sweep_client(workers, self.scheduler) as client:
                runner = SweepRunner(self.store, sweep_id, client, lambda e: self._emit(sweep_id, e))
                with self._lock:
                    self._running = (sweep_id, runner, threading.current_thread())
                    if sweep_id in self._stop_asked:  # stopped while its cluster was starting
                        runner.cancel_requested.set()
                runner.run(members)
        except KeyboardInterrupt:
            pass  # cancelled by shutdown(): the runner marked what did not end
        except Exception as exc:  # the cluster could not start, say: never left 'running'
            log.exception("sweep %s failed", sweep_id)
            self.store.set_sweep_status(sweep_id, "interrupted", f"the sweep could not run: {exc}")
        finally:
            self._emit(sweep_id, SweepEnded(sweep_id))

    def wait(self, timeout: float | None = None) -> bool:
        with self._lock:
            running = self._running
        if running is None:
            return True
        running[2].join(timeout)
        return not running[2].is_alive()

    def stop(self, sweep_id: str) -> bool:
        """Cancel ``sweep_id`` if it is the one going (False: it is not): its members end after
        their current iteration, what did not finish is left interrupted (resumable)."""
        with self._lock:
            if self.running_id != sweep_id or self._running is None:
                return False
            runner = self._running[1]
            if runner is None:
                self._stop_asked.add(sweep_id)
            else:
                runner.cancel_requested.set()
            return True

    def shutdown(self, timeout: float = 30.0) -> None:
        """Cancel the sweep that is going (if any) and wait for its cluster to close."""
        with self._lock:
            running = self._running
        if running is None:
            return
        self.stop(running[0])
        running[2].join(timeout)
