"""The REST API of a real ``python -m workbench`` process (viewer, API, worker, run store).

What the TestClient tests cannot show: the command line wiring (ports printed, the token
printed off loopback), a server killed with SIGKILL in the middle of a run (its worker must
die with it; the run must come back ``interrupted`` with every iterate it had committed,
and resume to its end on a fresh server over the same database), a run started from the
API followed by the browser session, and a clean SIGTERM.

Never binds outside loopback: the token test uses 127.0.0.2, which the workbench treats as
"another address" (it is not in app.LOOPBACK) while the kernel keeps it on the loopback
interface.
"""

from __future__ import annotations

import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import pytest
from sse_client import read_sse

from static_cases import build_case

pytestmark = pytest.mark.slow

CASE = "hpv_fairing"
START_TIMEOUT_S = 90.0
API_LINE = re.compile(r"REST API:\s+http://([^\s/]+):(\d+)/api")
TOKEN_LINE = re.compile(r"API token: (\S+)")


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def can_bind(host: str) -> bool:
    try:
        free_port(host)
        return True
    except OSError:
        return False


def child_pids(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (from /proc/*/stat)."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        if int(fields[1]) == pid:
            out.append(int(entry.name))
    return out


def is_running(pid: int) -> bool:
    """True while ``pid`` exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2] != "Z"


def ready_session(server: Server) -> dict:
    """/api/session once the fresh server's interactive session has its first state (404
    "starting" until then: the first solve loads the numba kernels and builds the stencil)."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while True:
        reply = server.client.get("/api/session")
        if reply.status_code == 200 or time.monotonic() > deadline:
            return reply.json()
        time.sleep(0.1)


class Server:
    """``python -m workbench --port 0 --api-port P --db DB`` in a subprocess."""

    def __init__(self, tmp_path: Path, db: Path, host: str | None = None):
        self.host = host or "127.0.0.1"
        port = free_port(self.host)
        cmd = [sys.executable, "-m", "workbench", "--port", "0", "--api-port", str(port), "--db", str(db)] + (
            ["--host", host] if host else []
        )
        self.stderr_path = tmp_path / f"server-{port}.err"
        self.proc = subprocess.Popen(
            cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=self.stderr_path.open("w"), text=True
        )
        self.lines: list[str] = []
        self._got_line = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()
        api = self.wait_for(API_LINE)
        assert int(api.group(2)) == port  # the port printed is the one asked for
        self.url = f"http://{self.host}:{port}"
        self.client = httpx.Client(base_url=self.url, timeout=30.0)

    def _read(self) -> None:
        for line in self.proc.stdout:
            with self._got_line:
                self.lines.append(line.rstrip("\n"))
                self._got_line.notify_all()

    def wait_for(self, pattern: re.Pattern) -> re.Match:
        deadline = time.monotonic() + START_TIMEOUT_S
        with self._got_line:
            while True:
                for line in self.lines:
                    if m := pattern.search(line):
                        return m
                if self.proc.poll() is not None or time.monotonic() > deadline:
                    raise AssertionError(
                        f"the workbench did not print {pattern.pattern!r}; "
                        f"stdout {self.lines}, stderr "
                        f"{self.stderr_path.read_text()[-2000:]}"
                    )
                self._got_line.wait(0.2)

    def events(self, run_id: str, last_event_id: int | None = None, on_event=None):
        """The run's SSE stream as [(event, id, data)]; ``on_event`` returning True stops."""
        headers = {} if last_event_id is None else {"Last-Event-ID": str(last_event_id)}
        with self.client.stream(
            "GET", f"/api/runs/{run_id}/events", headers=headers, timeout=httpx.Timeout(60.0)
        ) as response:
            assert response.status_code == 200
            return read_sse(response.iter_lines(), on_event)

    def stop(self) -> int:
        """SIGTERM, as a user's Ctrl-C or a service manager would; returns the exit status."""
        self.client.close()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
                raise AssertionError("the workbench did not end within 30 s of SIGTERM") from None
        return self.proc.returncode

    def kill(self) -> None:
        self.client.close()
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)


@pytest.fixture
def servers():
    started: list[Server] = []
    yield started
    for server in started:  # never leave one running, whatever failed
        server.kill()


def test_killed_server_run_is_interrupted_then_resumed_to_the_end(tmp_path, servers):
    db = tmp_path / "runs.db"
    first = Server(tmp_path, db)
    servers.append(first)
    started = first.client.post("/api/runs", json={"case": CASE, "max_iter": 3})
    assert started.status_code == 201, started.text
    run_id = started.json()["id"]

    # SIGKILL the server as soon as iterate 1 is out: the worker is in the middle of the run
    workers: list[int] = []

    def kill_at_iterate_1(event):
        if event[0] == "iterate" and event[1] == "1":
            workers.extend(child_pids(first.proc.pid))
            first.proc.kill()
            return True
        return False

    received = first.events(run_id, on_event=kill_at_iterate_1)
    first.proc.wait(10)
    assert [e[1] for e in received] == ["0", "1"]
    assert workers, "the server had no worker process"
    deadline = time.monotonic() + 10
    while any(is_running(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(is_running(p) for p in workers), "the worker outlived its killed server"

    # a fresh server on the same database: the run is interrupted, with its iterates
    second = Server(tmp_path, db)
    servers.append(second)
    run = second.client.get(f"/api/runs/{run_id}").json()
    assert run["status"] == "interrupted" and "resume" in run["message"]
    stored = second.client.get(f"/api/runs/{run_id}/iterates").json()
    assert [r["iter"] for r in stored][:2] == [0, 1]  # what was sent had been committed
    assert [r for r in stored if r["iter"] <= 1] == [e[2] for e in received]
    assert [r["id"] for r in second.client.get("/api/runs").json()] == [run_id]

    resumed = second.client.post(f"/api/runs/{run_id}/resume")
    assert resumed.status_code == 202, resumed.text
    session = ready_session(second)
    assert session["locked_by_run"] == run_id  # the browser follows the API's run

    shown = []

    def check_session(event):
        # the session's listener runs before the API's on the same thread, so by the time
        # this event is out the browser's session already shows this iterate (or a later one)
        if event[0] == "iterate":
            state = second.client.get("/api/session").json()
            shown.append((state["source"], state["run_id"], state["iteration"], int(event[1])))
        return False

    last = stored[-1]["iter"]
    rest = second.events(run_id, last_event_id=last, on_event=check_session)
    assert [e[1] for e in rest[:-1]] == [str(i) for i in range(last + 1, 4)]
    assert shown and all(s[:2] == ("run", run_id) and s[2] >= s[3] for s in shown), shown
    status = rest[-1]
    assert status[0] == "status" and status[2]["status"] == "done" and status[2]["n_iter"] == 3
    every = second.client.get(f"/api/runs/{run_id}/iterates").json()
    assert [r["iter"] for r in every] == [0, 1, 2, 3]
    assert second.client.get("/api/session").json()["locked_by_run"] is None

    # the shape at the last iterate: the case's deformation at its k, images unfolded
    obj = second.client.get(f"/api/runs/{run_id}/geometry", params={"iter": 3, "format": "obj"})
    assert obj.status_code == 200
    (tmp_path / "final.obj").write_bytes(obj.content)
    from solver.mesh_io import load_mesh

    case = build_case(CASE)
    k = np.array(every[-1]["k"])
    full = case.problem.deformation.deformed(k).unfolded(case.body_symmetry)
    np.testing.assert_array_equal(load_mesh(tmp_path / "final.obj").nodes, full.nodes)

    assert second.stop() == 0
    assert "stopping the workbench" in second.stderr_path.read_text()


def test_stop_and_error_statuses_on_a_real_server(tmp_path, servers):
    server = Server(tmp_path, tmp_path / "runs.db")
    servers.append(server)
    c = server.client
    started = c.post("/api/runs", json={"case": CASE, "max_iter": 50})
    assert started.status_code == 201
    run_id = started.json()["id"]
    conflict = c.post("/api/runs", json={"case": CASE, "max_iter": 2})
    assert conflict.status_code == 409 and conflict.json()["running_id"] == run_id

    bad_bias = c.post("/api/runs", json={"case": CASE, "bias": 9})
    assert bad_bias.status_code == 422 and bad_bias.json()["errors"][0]["field"] == "bias"
    assert c.post("/api/runs", content=b"{", headers={"content-type": "application/json"}).status_code == 422
    assert (
        c.post("/api/runs", content=b" " * 70_000, headers={"content-type": "application/json"}).status_code
        == 413
    )
    assert c.get("/api/runs/feedface0000").status_code == 404
    path_like = c.get(f"/api/runs/{run_id}/geometry", params={"format": "/etc/passwd"})
    assert path_like.status_code == 422
    assert c.get("/api/health", headers={"host": "rebound.example"}).status_code == 400

    def stop_at_first_iterate(event):
        if event[0] == "iterate" and event[1] == "0":
            assert c.post(f"/api/runs/{run_id}/stop").status_code == 202
        return False

    events = server.events(run_id, on_event=stop_at_first_iterate)
    assert events[-1][0] == "status" and events[-1][2]["status"] == "stopped"
    assert events[-1][2]["n_iterates"] == len(events) - 1 >= 1  # every iterate kept
    assert c.post(f"/api/runs/{run_id}/stop").status_code == 409  # nothing left to stop
    assert server.stop() == 0


@pytest.mark.slow
def test_ctrl_c_during_a_run_ends_everything_and_keeps_the_run(tmp_path, servers):
    """Ctrl-C (SIGINT) while a worker is optimising: the server exits 0, no worker process is
    left behind, and the run is kept with its iterates (stopped, resumable)."""
    server = Server(tmp_path, tmp_path / "runs.db")
    servers.append(server)
    run_id = server.client.post("/api/runs", json={"case": CASE, "max_iter": 200}).json()["id"]
    server.events(run_id, on_event=lambda e: e[0] == "iterate" and e[1] == "1")
    workers = child_pids(server.proc.pid)
    assert workers, "the optimisation should run in a child process"
    server.client.close()
    server.proc.send_signal(signal.SIGINT)
    assert server.proc.wait(30) == 0
    deadline = time.monotonic() + 10
    while any(is_running(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(is_running(p) for p in workers)
    again = Server(tmp_path, tmp_path / "runs.db")
    servers.append(again)
    run = again.client.get(f"/api/runs/{run_id}").json()
    assert run["status"] in ("stopped", "interrupted") and run["n_iterates"] >= 2
    assert again.stop() == 0


@pytest.mark.skipif(not can_bind("127.0.0.2"), reason="127.0.0.2 is not bindable here")
def test_off_loopback_prints_a_token_and_requires_it(tmp_path, servers):
    server = Server(tmp_path, tmp_path / "runs.db", host="127.0.0.2")
    servers.append(server)
    token = server.wait_for(TOKEN_LINE).group(1)
    assert len(token) >= 24
    c = server.client
    assert c.get("/api/health").json()["token_required"] is True
    assert c.get("/api/runs").status_code == 200  # reading needs no token
    assert c.post("/api/runs", json={"case": CASE}).status_code == 401
    assert (
        c.post(
            "/api/runs", json={"case": CASE}, headers={"Authorization": "Bearer not-the-token"}
        ).status_code
        == 403
    )
    authorised = c.post(
        "/api/runs", json={"case": CASE, "max_iter": 0}, headers={"Authorization": f"Bearer {token}"}
    )
    assert authorised.status_code == 422  # past the guard, refused on its merits
    assert c.get("/api/runs").json() == []
    # the viewer needs the same token: the printed URL carries it, the page sets the cookie
    viewer = server.wait_for(re.compile(r"workbench: http://\S+:(\d+)/\?token=(\S+)"))
    assert viewer.group(2) == token
    viewer_url = f"http://{server.host}:{viewer.group(1)}/"
    assert httpx.get(viewer_url, timeout=30).status_code == 401
    page = httpx.get(viewer_url, params={"token": token}, timeout=30)
    assert page.status_code == 200 and "HttpOnly" in page.headers["set-cookie"]
    assert "unencrypted" in server.stderr_path.read_text()  # the warning is printed
    assert server.stop() == 0
