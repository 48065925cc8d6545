"""The optimisation worker: runs one SLSQP optimisation in a separate process.

The viewer and the API stay responsive because the solver never holds the main process's
GIL (docs/viser.md, "Threads": a busy solver thread made slider latency jerky). The process
is started with the "spawn" method (viser already runs threads, so fork is unsafe), gets a
:class:`WorkerSpec` and reports through a queue (pickled objects, read by run_manager's pump):

    IterateRecord     one per accepted iterate, the start point first (per-panel fields float32)
    StratfordFrozen   the Stratford parameters, once they are frozen (kept for a resume)
    WorkerDone        status, message, best feasible iterate, frozen Stratford parameters,
                      the drag estimate of the original and final shapes (workbench.drag_report)
    WorkerFailed      an exception in the worker, with its message

A stop event set by the parent ends the run before its next analysis or gradient (inside
SLSQP's line search too), at the last accepted iterate.
"""

from __future__ import annotations

import logging
import time
import traceback
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Protocol

import numpy as np

from workbench.service.records import (
    FIELD_NAMES,
    IterateRecord,
    OptimisationStatus,
    StratfordJSON,
)

if TYPE_CHECKING:
    from solver.optimise import Iterate
    from solver.stratford import StratfordParameters


@dataclass(frozen=True)
class WorkerSpec:
    """What one worker process runs.

    settings : DesignSettings.to_dict(); k0 : start point (None: the original shape);
    iter_offset : iterate numbering continues from it on a resume (its start point, the
    previous run's last iterate, is not sent again); stratford_params : frozen parameters to
    continue with (None: recompute them first); origin_k : on a resume, the run's own original
    start (None: the original shape), where the restart protocol's phase 2 begins when the run
    is resumed before it got there
    """

    settings: dict
    max_iter: int
    k0: list[float] | None = None
    iter_offset: int = 0
    stratford_params: StratfordJSON | None = None
    origin_k: list[float] | None = None


@dataclass(frozen=True)
class StratfordFrozen:
    """The optimiser froze the Stratford parameters (sent once, when the free phase ends)."""

    params: StratfordJSON
    kind: Literal["stratford"] = "stratford"


@dataclass(frozen=True)
class WorkerDone:
    """The optimisation ended: the optimiser's verdict, numbered on from the resume point."""

    status: OptimisationStatus
    message: str
    n_iter: int
    best_iter: int | None
    stratford_params: StratfordJSON | None
    wall_s: float
    drag: dict | None = None  # workbench.drag_report.drag_before_after, or None
    g_m_frozen: tuple[float, ...] = ()
    g_m_live: tuple[float, ...] = ()
    #: seconds of the whole worker call: case build, optimisation (``wall_s``), drag estimate
    worker_s: float = 0.0
    kind: Literal["done"] = "done"


@dataclass(frozen=True)
class WorkerFailed:
    """The worker raised: the exception in one line, and its traceback for the log."""

    message: str
    traceback: str
    kind: Literal["failed"] = "failed"


WorkerMessage = IterateRecord | StratfordFrozen | WorkerDone | WorkerFailed


class MessageQueue(Protocol):
    def put(self, item: WorkerMessage) -> None: ...


class StopFlag(Protocol):
    def is_set(self) -> bool: ...


def iterate_record(it: Iterate, run_offset: int = 0) -> IterateRecord:
    """The record of one iterate (per-panel fields as float32), numbered on from ``run_offset``."""
    return IterateRecord(
        iter=int(it.index + run_offset),
        F=float(it.F),
        F_per_angle=tuple(float(v) for v in it.F_per_angle),
        G_M=tuple(float(v) for v in it.G_M),
        constraints=tuple(float(v) for v in it.constraints),
        constraint_names=tuple(it.constraint_names),
        max_violation=float(it.max_violation),
        time_s=float(it.wall_s),
        phase=it.phase,
        k=tuple(float(v) for v in it.k),
        stratford_params=tuple(it.params_summary),
        panel_fields={name: np.asarray(getattr(it, name), dtype=np.float32) for name in FIELD_NAMES},
    )


def stratford_params_to_json(params: tuple[StratfordParameters, ...] | None) -> StratfordJSON | None:
    if params is None:
        return None
    out: StratfordJSON = []
    for p in params:
        entry: dict = {"recovery": p.recovery}
        for name in ("cp_min", "x_m", "v_max", "l_lam"):
            value = getattr(p, name)
            entry[name] = value.tolist() if isinstance(value, np.ndarray) else float(value)
        out.append(entry)
    return out


def stratford_params_from_json(data: StratfordJSON | None) -> tuple[StratfordParameters, ...] | None:
    if data is None:
        return None
    from solver.stratford import StratfordParameters

    def value(d: dict, name: str):
        return np.asarray(d[name]) if isinstance(d[name], list) else d[name]

    return tuple(
        StratfordParameters(
            value(d, "cp_min"),
            value(d, "x_m"),
            value(d, "v_max"),
            value(d, "l_lam"),
            d.get("recovery", "region"),
        )
        for d in data
    )


def run_worker(spec: WorkerSpec, queue: MessageQueue, stop_event: StopFlag, interruptible=None) -> None:
    """Process entry point: optimise as ``spec`` says, reporting every step to ``queue``.

    ``interruptible``: see :func:`solver.optimise.optimise` (the run manager's process passes
    :meth:`workbench.service.stop_signal.StopSignal.interruptible`)."""
    logging.basicConfig(level=logging.WARNING)
    t_start = time.perf_counter()
    try:
        from solver.optimise import optimise
        from workbench.design import DesignSettings, build_design_case, configured_problem
        from workbench.drag_report import drag_or_none

        settings = DesignSettings.from_dict(spec.settings)
        case = build_design_case(settings)
        problem = configured_problem(case, settings)
        offset = int(spec.iter_offset)
        resumed = offset > 0

        def on_iterate(it: Iterate) -> None:
            if resumed and it.index == 0:
                return  # the resumed start point is the previous run's last iterate
            queue.put(iterate_record(it, offset))

        def on_frozen(params: tuple[StratfordParameters, ...]) -> None:
            queue.put(StratfordFrozen(stratford_params_to_json(params) or []))

        origin = None  # a fresh run's phase 2 restarts from its own start point
        if resumed:
            n_design = problem.deformation.n_design
            origin = np.zeros(n_design) if spec.origin_k is None else np.asarray(spec.origin_k, dtype=float)
        result = optimise(
            problem,
            k0=None if spec.k0 is None else np.asarray(spec.k0, dtype=float),
            restart_from=origin,
            max_iter=int(spec.max_iter),
            callback=on_iterate,
            should_stop=stop_event.is_set,
            stratford_params=stratford_params_from_json(spec.stratford_params),
            on_frozen=on_frozen,
            interruptible=interruptible,
        )
        best = result.best_feasible
        # the drag of the original and final shapes (two more solves); skipped on a stop, which
        # must be quick: `workbench optimise` and the viewer can still estimate it
        n = case.problem.deformation.n_design
        drag = None if stop_event.is_set() else drag_or_none(case, problem, np.zeros(n), result.final.k)
        if drag is not None:  # which iterate "final" is: a sweep's summary reuses it for that one
            drag["final_iter"] = int(result.final.index + offset)
        queue.put(
            WorkerDone(
                status=result.status,
                message=result.message,
                n_iter=result.n_iter + offset,
                best_iter=None if best is None else best + offset,
                stratford_params=stratford_params_to_json(result.stratford_params),
                wall_s=result.wall_s,
                drag=drag,
                g_m_frozen=tuple(float(v) for v in result.final.G_M),
                g_m_live=tuple(float(v) for v in result.G_M_live),
                worker_s=time.perf_counter() - t_start,
            )
        )
    except BaseException as exc:  # report everything, the parent marks the run failed
        queue.put(WorkerFailed(f"{type(exc).__name__}: {exc}", traceback.format_exc()))
