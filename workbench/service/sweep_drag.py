"""The boundary-layer drag estimate of every sweep member (docs/boundary_layer.md section 12), one Dask
task per member on the sweep's own workers, for the summary's drag columns.

Each member's start point and result (its best feasible iterate, else its last: the shape the
summary's F is of) are analysed as ``workbench optimise`` does for its summary
(``workbench.drag_report.drag_before_after``). The friction drag of the estimate is the
reliable part; its form drag is still being revised (solver/boundary_layer), so the summary
shows friction and total as computed and labels them so. The summary's JSON/CSV carry it.

A member's worker already estimated the drag of its original and final shapes when it ended,
and the run keeps it (``drag_json``; workbench/service/worker.py). Where that is the shape the
summary wants (the final iterate is the chosen one and the member started from the original
shape), the stored estimate is used as it is instead of solving both shapes again: for a
short member the estimate costs about half as much as its optimisation.
"""

from __future__ import annotations

from typing import Any

from workbench.service.sweep_store import SweepStore


def member_drag(settings: dict, k0: list[float], k1: list[float]) -> dict[str, Any]:
    """The drag estimate of one member (a Dask task): ``drag_before_after``'s dict, or
    ``{"error": ...}`` in one line when the estimate fails (the member itself is kept)."""
    try:
        from workbench.design import DesignSettings, build_design_case, configured_problem
        from workbench.drag_report import drag_before_after
        from workbench.service.thread_share import use_thread_share

        use_thread_share()  # before any kernel runs (workbench/service/thread_share.py)

        design = DesignSettings.from_dict(settings)
        case = build_design_case(design)
        return drag_before_after(case, configured_problem(case, design), k0, k1)
    except Exception as exc:  # a failed estimate is a missing cell, not a failed sweep
        return {"error": f"{type(exc).__name__}: {exc}".splitlines()[0]}


def _chosen(store: SweepStore, run_id: str, best_iter: int | None) -> tuple[list, list, int] | None:
    """The start point, the summary's shape (best feasible, else last) and its iterate number."""
    first = store.iterate(run_id, 0, with_fields=False)
    chosen = store.iterate(run_id, best_iter, with_fields=False)  # None: the last
    if first is None or chosen is None:
        return None
    return list(first.k), list(chosen.k), chosen.iter


def stored_drag_fits(drag: dict[str, Any] | None, k0: list[float], chosen_iter: int) -> bool:
    """Whether a run's stored drag (its worker's: original shape -> final iterate) is the
    estimate of the start ``k0`` and the iterate ``chosen_iter``."""
    return (
        drag is not None
        and "error" not in drag
        and drag.get("final_iter") == chosen_iter
        and not any(k0)  # the worker's "original" is the zero design vector
    )


def member_drags(
    client: Any, store: SweepStore, sweep_id: str, reuse_stored: bool = True
) -> dict[str, dict[str, Any]]:
    """run id -> drag estimate of every member with iterates: the stored one where it fits
    (``reuse_stored``; False solves every member again, for benchmarks/bench_sweep.py), the
    others computed on ``client``'s workers."""
    futures, stored = {}, {}
    for run in store.members(sweep_id):
        chosen = _chosen(store, run.id, None if run.best is None else run.best.iter)
        if chosen is None:
            continue
        k0, k1, chosen_iter = chosen
        if reuse_stored and stored_drag_fits(run.drag, k0, chosen_iter):
            stored[run.id] = run.drag
            continue
        settings = store.run_settings(run.id)[0]
        futures[run.id] = client.submit(member_drag, settings, k0, k1, pure=False, key=f"drag-{run.id}")
    return {**stored, **dict(zip(futures, client.gather(list(futures.values()))))}


def drag_columns(drag: dict[str, Any] | None) -> dict[str, Any]:
    """A member's drag as summary columns: per design angle (lists), original and result."""
    if drag is None or "error" in drag:
        return {"CD_friction0": None, "CD_friction": None, "CD_total0": None, "CD_total": None}
    return {
        "CD_friction0": [d["cd_friction"] for d in drag["original"]],
        "CD_friction": [d["cd_friction"] for d in drag["final"]],
        "CD_total0": [d["cd_total"] for d in drag["original"]],
        "CD_total": [d["cd_total"] for d in drag["final"]],
        "drag_lower_bound": any(d["is_lower_bound"] for d in drag["original"] + drag["final"]),
    }
