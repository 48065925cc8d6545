"""The sweep endpoints (workbench/service/routes/sweeps.py): the run request's validation, token
and size rules, one small sweep run through the API on a LocalCluster, watched by SSE, whose
members answer at /api/runs/{id} like any run, and sweeps on an existing scheduler (a `dask
scheduler` and two `dask worker` processes this module starts) stopped through the API."""

from __future__ import annotations

import time
import warnings

import pytest
from sse_client import read_sse

with warnings.catch_warnings():  # starlette's TestClient warns about httpx itself
    warnings.simplefilter("ignore", DeprecationWarning)
    from fastapi.testclient import TestClient

from dask_cluster import free_port, loopback_dask_cluster

from workbench.design import BIAS_RANGE_PER_M
from workbench.service import sweep as sweep_module
from workbench.service.api import MAX_BODY_BYTES, create_app
from workbench.service.run_manager import RunManager
from workbench.service.run_store import RunStore
from workbench.service.sweep_store import ENDED_MEMBER_STATUSES, SweepStore


@pytest.fixture(scope="module")
def api(tmp_path_factory):
    store = SweepStore(tmp_path_factory.mktemp("sweeps") / "runs.db")
    runs = RunManager(store)
    app = create_app(None, runs, store)
    client = TestClient(app, base_url="http://127.0.0.1")
    yield client, store
    app.state.workbench.sweeps.shutdown()
    runs.shutdown()
    store.close()


INVALID = [
    ({"case": "hpv_fairing", "bias": [BIAS_RANGE_PER_M[1] + 1]}, "bias[0]"),
    ({"case": "hpv_fairing", "bias": []}, "bias"),
    ({"case": "hpv_fairing", "bias": [0.0, "x"]}, "bias[1]"),
    ({"case": "hpv_fairing", "weight": [0.0, 0.5]}, "weight"),  # one design angle
    ({"case": "hpv_fairing", "alpha1_deg": [2.0]}, "alpha1_deg"),  # locked by its symmetry plane
    ({"case": "no_such_case"}, "case"),
    ({"case": "hpv_fairing", "max_iter": 0}, "max_iter"),
    ({"case": "hpv_fairing", "workers": 0}, "workers"),
    ({"case": "hpv_fairing", "starts": ["nosuchrun"]}, "starts"),
    ({"case": "hpv_fairing", "case_params": {"n_streamwise": 10**9}}, "case_params"),
]


@pytest.mark.parametrize("body, field", INVALID, ids=[f for _, f in INVALID])
def test_invalid_sweep_is_422_naming_the_field_and_stores_nothing(api, body, field):
    client, store = api
    n_runs, n_sweeps = len(store.list_runs()), len(store.list_sweeps())
    response = client.post("/api/sweeps", json=body)
    assert response.status_code == 422, response.text
    assert response.json()["errors"][0]["field"] == field
    assert (len(store.list_runs()), len(store.list_sweeps())) == (n_runs, n_sweeps)


def test_size_and_token_rules_are_the_runs(tmp_path, api):
    client, _ = api
    body = b'{"case": "hpv_fairing", "bias": [' + b"0.0," * (MAX_BODY_BYTES // 4) + b"0.0]}"
    response = client.post("/api/sweeps", content=body, headers={"content-type": "application/json"})
    assert response.status_code == 413
    store = SweepStore(tmp_path / "runs.db")
    guarded = TestClient(
        create_app(None, RunManager(store), store, token="tok", require_token=True),
        base_url="http://workbench.example:8081",
    )
    assert guarded.post("/api/sweeps", json={"case": "hpv_fairing"}).status_code == 401
    assert guarded.get("/api/sweeps").status_code == 200  # reads need no token, as for runs


def test_unknown_sweep_is_404_and_a_plain_run_store_has_no_sweeps(tmp_path, api):
    client, _ = api
    assert client.get("/api/sweeps/nosuch").status_code == 404
    assert client.get("/api/sweeps/nosuch/events").status_code == 404
    store = RunStore(tmp_path / "plain.db")
    plain = TestClient(create_app(None, RunManager(store), store), base_url="http://127.0.0.1")
    assert plain.get("/api/sweeps").status_code == 404


def _events(client, sweep_id):
    """The sweep's SSE stream as [(event, data)], read to its end."""
    with client.stream("GET", f"/api/sweeps/{sweep_id}/events") as response:
        assert response.status_code == 200
        return [(event, data) for event, _, data in read_sse(response.iter_lines())]


@pytest.mark.slow
def test_a_sweep_through_the_api_stored_and_watched(api):
    client, store = api
    response = client.post(
        "/api/sweeps", json={"case": "hpv_fairing", "bias": [-0.1, 0.0], "max_iter": 1, "workers": 2}
    )
    assert response.status_code == 201, response.text
    sweep_id = response.json()["id"]
    events = _events(client, sweep_id)
    kinds = [e for e, _ in events]
    assert kinds[:2] == ["member", "member"] and kinds[-1] == "status"
    member_ids = {d["id"] for e, d in events if e == "member"}
    iterates = [d for e, d in events if e == "iterate"]
    finished = {d["run_id"]: d["status"] for e, d in events if e == "member_finished"}
    assert {d["run_id"] for d in iterates} <= member_ids
    status = events[-1][1]
    assert status["id"] == sweep_id and status["status"] == "done"
    # finished members: the same as the store says, every one a run at /api/runs/{id}
    detail = client.get(f"/api/sweeps/{sweep_id}").json()
    assert {m["id"] for m in detail["members"]} == member_ids
    assert sorted(m["axis_values"]["bias"] for m in detail["members"]) == [-0.1, 0.0]
    for m in detail["members"]:
        run = client.get(f"/api/runs/{m['id']}").json()
        assert run["status"] == "done" and run["sweep_id"] == sweep_id and run["n_iter"] == 1
        assert finished.get(m["id"], "done") == "done"
        stl = client.get(f"/api/runs/{m['id']}/geometry", params={"format": "stl"})
        assert stl.status_code == 200 and len(stl.content) > 1000
    assert [s["id"] for s in client.get("/api/sweeps").json()] == [sweep_id]


# --- an existing scheduler, and stopping a sweep ------------------------------------------------
def _app_on(scheduler: str, db):
    store = SweepStore(db)
    runs = RunManager(store)
    app = create_app(None, runs, store, sweep_scheduler=scheduler)
    return TestClient(app, base_url="http://127.0.0.1"), app.state.workbench.sweeps, store


def test_an_unreachable_sweep_scheduler_is_503_in_one_line_and_stores_nothing(tmp_path, monkeypatch):
    monkeypatch.setattr(sweep_module, "CONNECT_TIMEOUT_S", 2)
    client, _, store = _app_on(f"tcp://127.0.0.1:{free_port()}", tmp_path / "runs.db")  # no one there
    response = client.post("/api/sweeps", json={"case": "hpv_fairing", "bias": [0.0]})
    assert response.status_code == 503, response.text
    detail = response.json()["detail"]
    assert "cannot reach the Dask scheduler" in detail and "\n" not in detail
    # workers are the scheduler's own: asking for local ones is refused, naming the field
    response = client.post("/api/sweeps", json={"case": "hpv_fairing", "bias": [0.0], "workers": 2})
    assert response.status_code == 422 and response.json()["errors"][0]["field"] == "workers"
    assert store.list_runs() == [] and store.list_sweeps() == []
    # a resume follows the same rules, and leaves the interrupted sweep as it was
    sweep_id = store.create_sweep("hpv_fairing", {"design": {}, "params": {}, "starts": ["original"]})
    store.create_run({"case": "hpv_fairing"}, 1, status="queued", sweep_id=sweep_id, axis_values={})
    store.interrupt_sweep(sweep_id, "made up for this test")
    response = client.post(f"/api/sweeps/{sweep_id}/resume", json={"workers": 2})
    assert response.status_code == 422 and response.json()["errors"][0]["field"] == "workers"
    response = client.post(f"/api/sweeps/{sweep_id}/resume")
    assert response.status_code == 503 and "cannot reach the Dask scheduler" in response.json()["detail"]
    assert store.get_sweep(sweep_id).status == "interrupted"


def test_stopping_a_sweep_that_is_not_going_is_409_and_an_unknown_one_404(api):
    client, store = api
    assert client.post("/api/sweeps/nosuch/stop").status_code == 404
    sweep_id = store.create_sweep("hpv_fairing", {"design": {}, "params": {}, "starts": ["original"]})
    store.set_sweep_status(sweep_id, "done", "made up for this test")
    response = client.post(f"/api/sweeps/{sweep_id}/stop")
    assert response.status_code == 409 and "not going (status done)" in response.json()["detail"]


@pytest.fixture(scope="module")
def dask_scheduler(tmp_path_factory):
    with loopback_dask_cluster(tmp_path_factory.mktemp("dask")) as address:
        yield address


def _wait(condition, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.2)


@pytest.mark.slow
def test_a_sweep_on_an_existing_scheduler_stopped_through_the_api(tmp_path, dask_scheduler):
    from distributed import Client

    with Client(dask_scheduler, timeout=30) as dask_client:
        worker_addresses = set(dask_client.scheduler_info()["workers"])
    client, manager, store = _app_on(dask_scheduler, tmp_path / "runs.db")
    try:
        body = {"case": "hpv_fairing", "bias": [-0.1, 0.0], "max_iter": 200}
        response = client.post("/api/sweeps", json=body)
        assert response.status_code == 201, response.text
        sweep_id = response.json()["id"]
        members = lambda: store.members(sweep_id)  # noqa: E731
        _wait(lambda: any(m.n_iter >= 1 for m in members()), 240, "a member's first iterate")
        # the members run on the scheduler's workers, not on a cluster of the workbench's own
        for m in members():
            if m.status == "running":
                assert any(m.message.endswith(a) for a in worker_addresses), m.message
        response = client.post(f"/api/sweeps/{sweep_id}/stop")
        assert response.status_code == 202, response.text
        assert manager.wait(120), "the stopped sweep did not end"
        sweep = store.get_sweep(sweep_id)
        assert sweep.status == "interrupted" and f"--resume {sweep_id}" in sweep.message
        for m in members():  # far from their 200 iterations, their iterates kept, resumable:
            # "stopped" when its worker's last words came in the drain window, else "interrupted"
            assert m.status in ("stopped", "interrupted"), (m.status, m.message)
            assert m.status not in ENDED_MEMBER_STATUSES  # what --resume finishes
            numbers = [r.iter for r in store.iterates(m.id)]
            assert numbers == list(range(len(numbers))), numbers
        assert any(m.n_iter >= 1 for m in members())
        assert client.post(f"/api/sweeps/{sweep_id}/stop").status_code == 409
    finally:
        manager.shutdown()
        store.close()


def _drag(cd_friction: float, cd_total: float, lower_bound: bool) -> dict:
    """A stored drag estimate as workbench.drag_report.drag_before_after gives it (one angle)."""

    def summary(scale: float) -> dict:
        return {
            "cd_friction": cd_friction * scale,
            "cd_total": cd_total * scale,
            "is_lower_bound": lower_bound,
        }

    return {"original": [summary(1.0)], "final": [summary(0.9)], "change_percent": [{}], "final_iter": 3}


def test_sweep_members_show_their_stored_drag_start_to_final(api):
    client, store = api
    sweep_id = store.create_sweep("hpv_fairing", {"design": {"bias": [-0.1, 0.0]}, "params": {}})
    with_drag = store.create_run({"case": "hpv_fairing"}, 3, sweep_id=sweep_id, axis_values={"bias": -0.1})
    without = store.create_run({"case": "hpv_fairing"}, 3, sweep_id=sweep_id, axis_values={"bias": 0.0})
    store.set_drag(with_drag, _drag(0.0177, 0.0179, lower_bound=True))
    members = {m["id"]: m for m in client.get(f"/api/sweeps/{sweep_id}").json()["members"]}
    shown = members[with_drag]
    assert shown["CD_friction0"] == [0.0177] and shown["CD_friction"] == [pytest.approx(0.0177 * 0.9)]
    assert shown["CD_total0"] == [0.0179] and shown["CD_total"] == [pytest.approx(0.0179 * 0.9)]
    assert shown["drag_lower_bound"] is True
    assert shown["drag"]["final_iter"] == 3  # the run's full estimate is there too
    assert all(
        members[without][k] is None for k in ("CD_friction0", "CD_friction", "CD_total", "drag_lower_bound")
    )


# --- resuming a sweep ---------------------------------------------------------------------------
def test_resume_refuses_what_it_cannot_resume_with_the_routes_rules(tmp_path, api):
    client, store = api
    assert client.post("/api/sweeps/nosuch/resume").status_code == 404
    done = store.create_sweep("hpv_fairing", {"design": {}, "params": {}, "starts": ["original"]})
    member = store.create_run({"case": "hpv_fairing"}, 1, sweep_id=done, axis_values={})
    store.set_status(member, "done", "made up for this test")
    store.set_sweep_status(done, "done", "made up for this test")
    response = client.post(f"/api/sweeps/{done}/resume")
    assert response.status_code == 409 and "nothing to resume" in response.json()["detail"]
    # a sweep whose live owner (this store, as another process would be) is still driving it
    going = store.create_sweep("hpv_fairing", {"design": {}, "params": {}, "starts": ["original"]})
    response = client.post(f"/api/sweeps/{going}/resume")
    assert response.status_code == 409 and "going in another process" in response.json()["detail"]
    assert store.get_sweep(going).status == "running"  # untouched
    response = client.post(f"/api/sweeps/{done}/resume", json={"workers": 0})
    assert response.status_code == 422 and response.json()["errors"][0]["field"] == "workers"
    response = client.post(f"/api/sweeps/{done}/resume", json={"workers": 1, "extra": 2})
    assert response.status_code == 422
    guarded_store = SweepStore(tmp_path / "guarded.db")
    guarded = TestClient(
        create_app(None, RunManager(guarded_store), guarded_store, token="tok", require_token=True),
        base_url="http://workbench.example:8081",
    )
    assert guarded.post(f"/api/sweeps/{done}/resume").status_code == 401


@pytest.mark.slow
def test_an_interrupted_sweep_is_resumed_through_the_api_to_the_end(tmp_path):
    from workbench.service.sweep import plan_members, store_sweep
    from workbench.service.sweep_axes import SweepAxes

    store = SweepStore(tmp_path / "runs.db")
    coarse = {"n_streamwise": [16], "n_girth": [8], "n_control_u": [4], "n_control_v": [3]}
    axes = SweepAxes("hpv_fairing", {"bias": [-0.1, 0.0]}, coarse)
    sweep_id, members = store_sweep(store, axes, plan_members(axes, None), 1)
    store.interrupt_sweep(sweep_id, "made up: the client died before any member ran")
    runs = RunManager(store)
    app = create_app(None, runs, store)
    client = TestClient(app, base_url="http://127.0.0.1")
    manager = app.state.workbench.sweeps
    try:
        response = client.post(f"/api/sweeps/{sweep_id}/resume", json={"workers": 1})
        assert response.status_code == 202, response.text
        assert response.json()["message"] == "resumed: 2 member(s) to finish"
        assert manager.wait(300), "the resumed sweep did not end"
        assert store.get_sweep(sweep_id).status == "done"
        for m in store.members(sweep_id):
            assert m.status == "done" and [r.iter for r in store.iterates(m.id)] == [0, 1]
        assert client.post(f"/api/sweeps/{sweep_id}/resume").status_code == 409  # nothing left
    finally:
        manager.shutdown()
        runs.shutdown()
        store.close()
