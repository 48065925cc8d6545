"""Every optimisation result carries the boundary-layer drag of its original and final shapes
(issue 11 item 6): the worker estimates it, the run store keeps it (an older database gains
the column), and ``GET /api/runs/{id}`` returns it."""

from __future__ import annotations

import sqlite3
import warnings

import numpy as np
import pytest

from solver.analysis import Evaluator
from solver.boundary_layer import drag_of_evaluation
from static_cases import build_case
from workbench.design import DesignSettings
from workbench.service.records import IterateRecord
from workbench.service.run_manager import record_worker_message
from workbench.service.run_store import RunStore
from workbench.service.worker import WorkerDone, WorkerSpec, run_worker

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

#: the case's defaults as a run stores them (the fit named: without one a record is read in the
#: dissertation's set-up, workbench.design.DesignSettings.from_dict)
SETTINGS = DesignSettings("hpv_fairing").to_dict()


class _Flag:
    def is_set(self) -> bool:
        return False


def test_the_worker_reports_the_drag_of_the_original_and_the_final_shape():
    sent: list = []

    class Queue:
        def put(self, item):
            sent.append(item)

    run_worker(WorkerSpec(settings=SETTINGS, max_iter=1), Queue(), _Flag())
    done = sent[-1]
    assert isinstance(done, WorkerDone), done
    drag = done.drag
    assert drag is not None and len(drag["original"]) == len(drag["final"]) == 1
    case = build_case("hpv_fairing")
    evaluator = Evaluator(case.problem)
    last_k = np.asarray([m for m in sent if isinstance(m, IterateRecord)][-1].k)  # the final shape
    for key, k in (("original", np.zeros_like(last_k)), ("final", last_k)):
        direct = drag_of_evaluation(
            evaluator.evaluate(k), case.problem.flow.nu_m2_s, case.s_ref_m2, case.body_symmetry
        )
        assert drag[key][0]["cd_total"] == pytest.approx(direct[0].cd_total, rel=1e-9)
    change = drag["change_percent"][0]["CD_total"]
    assert change == pytest.approx(100 * (drag["final"][0]["cd_total"] / drag["original"][0]["cd_total"] - 1))


DRAG = {
    "original": [{"alpha_deg": 0.0, "beta_deg": 0.0, "cd_total": 0.02, "is_lower_bound": False}],
    "final": [{"alpha_deg": 0.0, "beta_deg": 0.0, "cd_total": 0.018, "is_lower_bound": False}],
    "change_percent": [{"CD_friction": -5.0, "CD_form": -20.0, "CD_total": -10.0}],
}


def test_the_store_and_the_api_keep_the_drag(tmp_path):
    from workbench.service.api import create_app

    store = RunStore(tmp_path / "runs.db")
    run_id = store.create_run(SETTINGS, 5)
    assert store.get_run(run_id).drag is None  # not yet ended
    done = WorkerDone("converged", "ok", 3, 3, None, 1.0, drag=DRAG)
    ending = record_worker_message(store, run_id, 0, done)
    assert ending is not None and ending.status == "done"
    assert store.get_run(run_id).drag == DRAG
    client = TestClient(create_app(None, None, store), base_url="http://127.0.0.1")
    body = client.get(f"/api/runs/{run_id}").json()
    assert body["drag"] == DRAG
    store.close()


def test_an_older_database_gains_the_drag_column(tmp_path):
    path = tmp_path / "old.db"
    store = RunStore(path)
    run_id = store.create_run(SETTINGS, 5)
    store.close()
    db = sqlite3.connect(path)
    db.execute("ALTER TABLE runs DROP COLUMN drag_json")  # as a database made before it
    db.commit()
    db.close()
    reopened = RunStore(path)
    assert reopened.get_run(run_id).drag is None
    reopened.set_drag(run_id, DRAG)
    assert reopened.get_run(run_id).drag == DRAG
    reopened.close()
