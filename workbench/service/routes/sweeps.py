"""/api/sweeps: start a parameter study, list the sweeps, one sweep with its members, a
Server-Sent Events stream of its member events, stop the one going and resume one that was
stopped or interrupted. Members are ordinary
runs: /api/runs/{id} (iterates, geometry, resume) works on each."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from typing import Annotated, Any

from fastapi import APIRouter, Body, Depends
from fastapi import Path as PathParam
from fastapi.responses import JSONResponse
from fastapi.sse import EventSourceResponse, ServerSentEvent
from pydantic import BaseModel, Field
from starlette.concurrency import run_in_threadpool

from workbench.service.api_models import ConflictBody, ErrorBody, RunAccepted, RunCreated, RunView
from workbench.service.dependencies import State
from workbench.service.errors import NOT_FOUND, ApiError, unprocessable
from workbench.service.records import IterateAccepted, RunFinished, RunStarted, RunSummary
from workbench.service.sweep import SchedulerUnreachable
from workbench.service.sweep_drag import drag_columns
from workbench.service.sweep_manager import (
    SweepConflict,
    SweepEnded,
    SweepEvent,
    SweepManager,
    SweepNotResumable,
)
from workbench.service.sweep_requests import SweepRequest, SweepResumeRequest, axes_from_request
from workbench.service.sweep_store import SweepSummary

#: seconds between checks that a watched sweep is still going (events arrive at once anyway)
EVENT_POLL_S = 1.0

# every sweep route answers 404 when the workbench was started without a sweep store
router = APIRouter(
    prefix="/api/sweeps",
    tags=["sweeps"],
    responses={404: {"model": ErrorBody, "description": "no such sweep, or no sweep store"}},
)


class SweepView(SweepSummary):
    pass  # the API's name of a sweep summary


class SweepMember(RunView):
    """A member's run summary plus its stored drag estimate as the sweep summary's columns
    (workbench sweep --json): start → final iterate, one value per design angle; None where
    the member has no estimate (still going, stopped, or none could be made)."""

    CD_friction0: list[float] | None = Field(description="CD friction of the start shape per design angle")
    CD_friction: list[float] | None = Field(description="CD friction of the final iterate per design angle")
    CD_total0: list[float] | None = Field(
        description="CD total (friction + form, provisional: the form drag is being revised) of the start"
    )
    CD_total: list[float] | None = Field(description="CD total (provisional) of the final iterate")
    drag_lower_bound: bool | None = Field(
        description="a layer separates before the body ends: the CD values are lower bounds"
    )


class SweepDetail(SweepView):
    members: list[SweepMember]


def member_view(member: RunSummary) -> dict[str, Any]:
    """A member as GET /api/sweeps/{id} lists it (SweepMember)."""
    return {"drag_lower_bound": None, **member.model_dump(), **drag_columns(member.drag)}


def _sweeps(state: State) -> SweepManager:
    if state.sweeps is None:
        raise ApiError(404, "this workbench was started without sweeps (its store is not a SweepStore)")
    return state.sweeps


def _existing(state: State, sweep_id: Annotated[str, PathParam(max_length=64)]) -> SweepSummary:
    """The stored sweep named in the path, or 404 (a dependency: before any streaming starts)."""
    sweep = _sweeps(state).store.get_sweep(sweep_id)
    if sweep is None:
        raise ApiError(404, f"no sweep {sweep_id!r}: GET /api/sweeps lists them")
    return sweep


ExistingSweep = Annotated[SweepSummary, Depends(_existing)]


@router.post(
    "",
    status_code=201,
    response_model=RunCreated,
    responses={
        409: {"model": ConflictBody, "description": "a sweep is going (one at a time): `running_id`"},
        413: {"model": ErrorBody, "description": "body over 64 KiB"},
        503: {"model": ErrorBody, "description": "the configured Dask scheduler does not answer"},
    },
)
def start_sweep(state: State, req: SweepRequest) -> JSONResponse:
    """Start a sweep: every combination of the axes given, each member a run optimised on a
    local Dask cluster of `workers` processes, or on the existing Dask scheduler the
    workbench was started with (`--sweep-scheduler`; `workers` is refused then). Watch it
    with `GET /api/sweeps/{id}/events`. Values are checked as a run request's are (422
    naming the field)."""
    manager = _sweeps(state)
    axes = axes_from_request(req)
    try:
        sweep_id = manager.start(axes, req.max_iter, req.workers)
    except SweepConflict as exc:
        raise ApiError(409, str(exc), running_id=exc.running_id) from None
    except SchedulerUnreachable as exc:
        raise ApiError(503, str(exc)) from None
    except ValueError as exc:
        text = str(exc)
        field = "starts" if "--start" in text else "workers" if text.startswith("workers") else "body"
        raise unprocessable(field, text) from None
    return JSONResponse({"id": sweep_id}, status_code=201, headers={"Location": f"/api/sweeps/{sweep_id}"})


@router.get("", response_model=list[SweepView])
def list_sweeps(state: State) -> list[SweepSummary]:
    """Every stored sweep, oldest first (one whose client died is `interrupted`)."""
    return _sweeps(state).store.list_sweeps()


@router.get("/{sweep_id}", response_model=SweepDetail, responses=NOT_FOUND)
def get_sweep(state: State, sweep: ExistingSweep) -> dict[str, Any]:
    """One sweep with its members (run summaries with their axis values and status, and the
    drag estimate of start → final iterate where the member has one)."""
    members = _sweeps(state).store.members(sweep.id)
    return {**sweep.model_dump(), "members": [member_view(m) for m in members]}


@router.post(
    "/{sweep_id}/stop",
    status_code=202,
    response_model=RunAccepted,
    responses={**NOT_FOUND, 409: {"model": ConflictBody, "description": "the sweep is not going"}},
)
def stop_sweep(state: State, sweep: ExistingSweep) -> dict[str, str]:
    """Cancel the sweep: its members end after their current iteration and keep their
    iterates; what did not finish is left `interrupted` (finish it with `workbench sweep
    --resume ID`). `409` when the sweep is not the one going."""
    manager = _sweeps(state)
    if not manager.stop(sweep.id):
        current = manager.store.get_sweep(sweep.id)
        status = sweep.status if current is None else current.status
        raise ApiError(
            409,
            f"sweep {sweep.id} is not going (status {status}): there is nothing to stop",
            running_id=manager.running_id,
        )
    return {
        "id": sweep.id,
        "status": "running",
        "message": "stop requested: the members end after their current iteration",
    }


@router.post(
    "/{sweep_id}/resume",
    status_code=202,
    response_model=RunAccepted,
    responses={
        **NOT_FOUND,
        409: {
            "model": ConflictBody,
            "description": "a sweep is going (`running_id`), this one is going in another "
            "process, or every member has ended",
        },
        503: {"model": ErrorBody, "description": "the configured Dask scheduler does not answer"},
    },
)
def resume_sweep(
    state: State, sweep: ExistingSweep, body: Annotated[SweepResumeRequest | None, Body()] = None
) -> dict[str, str]:
    """Finish the members of a stopped or interrupted sweep that did not end (as `workbench
    sweep --resume ID`): each continues from its last iterate, on a local cluster of `workers`
    processes or on the workbench's `--sweep-scheduler`. One sweep at a time, as for a start;
    watch it with `GET /api/sweeps/{id}/events`."""
    manager = _sweeps(state)
    workers = None if body is None else body.workers
    try:
        n = manager.resume(sweep.id, workers)
    except SweepConflict as exc:
        raise ApiError(409, str(exc), running_id=exc.running_id) from None
    except SweepNotResumable as exc:
        raise ApiError(409, str(exc), running_id=manager.running_id) from None
    except SchedulerUnreachable as exc:
        raise ApiError(503, str(exc)) from None
    except ValueError as exc:  # workers with a configured scheduler
        raise unprocessable("workers", str(exc)) from None
    except LookupError as exc:  # removed since the path was checked
        raise ApiError(404, str(exc)) from None
    return {"id": sweep.id, "status": "running", "message": f"resumed: {n} member(s) to finish"}


def _member_event(event: SweepEvent) -> ServerSentEvent | None:
    match event:
        case RunStarted(run_id=rid, resumed=resumed):
            return ServerSentEvent(event="member_started", data={"run_id": rid, "resumed": resumed})
        case IterateAccepted(run_id=rid, record=record):
            return ServerSentEvent(event="iterate", data={"run_id": rid, **record.to_json()})
        case RunFinished(run_id=rid, status=status, message=message):
            return ServerSentEvent(
                event="member_finished", data={"run_id": rid, "status": status, "message": message}
            )
    return None


@router.get("/{sweep_id}/events", response_class=EventSourceResponse, responses=NOT_FOUND)
async def sweep_events(state: State, sweep: ExistingSweep) -> AsyncIterator[ServerSentEvent]:
    """Server-Sent Events: first `event: member` with each member's run summary, then, while
    the sweep goes, `member_started`, `iterate` (the iterate record plus its `run_id`) and
    `member_finished`, then one `event: status` with the sweep summary, and the stream ends."""
    sweep_id = sweep.id
    manager = _sweeps(state)
    loop = asyncio.get_running_loop()
    inbox: asyncio.Queue[SweepEvent] = asyncio.Queue()

    def on_event(sid: str, event: SweepEvent) -> None:  # on the sweep's thread
        if sid == sweep_id:
            try:
                loop.call_soon_threadsafe(inbox.put_nowait, event)
            except RuntimeError:  # the loop is closed: the client has gone
                pass

    manager.subscribe(on_event)  # before the replay: nothing falls between the two
    try:
        for member in await run_in_threadpool(manager.store.members, sweep_id):
            yield ServerSentEvent(event="member", data=member.to_json())
        while manager.running_id == sweep_id:
            try:
                event = await asyncio.wait_for(inbox.get(), EVENT_POLL_S)
            except TimeoutError:
                continue
            if isinstance(event, SweepEnded):
                break
            sse = _member_event(event)
            if sse is not None:
                yield sse
        final = await run_in_threadpool(manager.store.get_sweep, sweep_id)
        if final is not None:
            yield ServerSentEvent(event="status", data=_json(final))
    finally:
        manager.unsubscribe(on_event)


def _json(model: BaseModel) -> dict[str, Any]:
    return model.model_dump(mode="json")
