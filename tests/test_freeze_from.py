"""``workbench optimise --freeze-from``: the Stratford parameters averaged over earlier runs of
the case (dissertation Section 3.2.3: constants "averaged over all optimisations of a test
case"), frozen from the new run's first iterate.

References: the mean of two parameter sets is their elementwise mean, with Vmax = U sqrt(1 −
Cp,min) of the mean Cp,min (workbench/freeze_from.py); a run frozen to given parameters has, at
its start, exactly the G_M that the evaluator computes with them (an identity).
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from solver.analysis import Evaluator
from static_cases import build_case
from workbench.freeze_from import averaged_parameters, stored_parameters
from workbench.service.run_store import RunStore
from workbench.service.worker import stratford_params_to_json

CASE = "hpv_fairing"


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """A store with two fairing runs whose frozen parameters are those of two real shapes."""
    case = build_case(CASE)
    ev = Evaluator(case.problem)
    k = np.zeros(ev.n_design)
    k[40] = 0.02  # a bulge: the second shape's flow, its own parameters
    params = [ev.evaluate(k0).stratford_params for k0 in (np.zeros(ev.n_design), k)]
    db = tmp_path_factory.mktemp("freeze") / "runs.db"
    store = RunStore(db)
    ids = []
    for p in params:
        run_id = store.create_run({"case": CASE}, 10, status="done")
        store.set_stratford(run_id, stratford_params_to_json(p))
        ids.append(run_id)
    store.close()
    return case, db, ids, params


def test_parameters_are_averaged_per_panel_with_vmax_from_the_mean_cp_min(two_runs):
    case, db, ids, params = two_runs
    n, u = case.problem.mesh.n_panels, case.problem.flow.speed_m_s
    mean = averaged_parameters(stored_parameters(db, ids), CASE, n, 1, u)[0]
    a, b = (p[0].per_panel(n) for p in params)
    np.testing.assert_allclose(mean.per_panel(n)[0], 0.5 * (a[0] + b[0]), rtol=1e-12)  # Cp,min
    np.testing.assert_allclose(mean.per_panel(n)[1], 0.5 * (a[1] + b[1]), rtol=1e-12)  # x_m
    np.testing.assert_allclose(mean.per_panel(n)[3], 0.5 * (a[3] + b[3]), rtol=1e-12)  # L_lam
    np.testing.assert_allclose(mean.per_panel(n)[2], u * np.sqrt(1.0 - mean.per_panel(n)[0]), rtol=1e-12)
    assert np.abs(a[0] - b[0]).max() > 1e-3  # the two runs did differ


@pytest.mark.parametrize(
    "change, words",
    [
        (lambda ids: ids + ["nosuchrun"], "no run 'nosuchrun'"),
        (lambda ids: [], "at least one run"),
    ],
)
def test_unknown_or_missing_runs_are_refused_with_the_reason(two_runs, change, words):
    case, db, ids, _ = two_runs
    with pytest.raises(ValueError, match=words):
        stored = stored_parameters(db, change(list(ids)))
        averaged_parameters(stored, CASE, case.problem.mesh.n_panels, 1, 1.0)


def test_a_run_of_another_case_or_mesh_is_refused(two_runs):
    case, db, ids, _ = two_runs
    stored = stored_parameters(db, ids)
    with pytest.raises(ValueError, match="cannot freeze a run of 'bulb_keel'"):
        averaged_parameters(stored, "bulb_keel", case.problem.mesh.n_panels, 1, 1.0)
    with pytest.raises(ValueError, match="the mesh changed"):
        averaged_parameters(stored, CASE, case.problem.mesh.n_panels + 4, 1, 1.0)


def test_the_cli_run_is_frozen_to_the_average_from_its_first_iterate(two_runs, tmp_path):
    case, db, ids, _ = two_runs
    out = tmp_path / "run.json"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "workbench",
            "optimise",
            CASE,
            "--freeze-from",
            ",".join(ids),
            "--db",
            str(db),
            "--max-iter",
            "1",
            "--json",
            str(out),
            "--quiet",
        ],  # fmt: skip
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert "averaged over 2 runs" in proc.stdout
    report = json.loads(out.read_text())
    assert report["final"]["frozen_from"] == ids
    assert [it["phase"] for it in report["iterations"]] == ["frozen", "frozen"]
    n, u = case.problem.mesh.n_panels, case.problem.flow.speed_m_s
    mean = averaged_parameters(stored_parameters(db, ids), CASE, n, 1, u)
    start = Evaluator(case.problem).evaluate(np.zeros(case.problem.deformation.n_design), mean)
    assert report["iterations"][0]["G_M"] == pytest.approx(float(start.G_M.max()), rel=1e-9)
    bad = subprocess.run(
        [sys.executable, "-m", "workbench", "optimise", CASE, "--freeze-from", "nosuchrun", "--db", str(db)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert bad.returncode == 2 and "no run 'nosuchrun'" in bad.stderr and "Traceback" not in bad.stderr
