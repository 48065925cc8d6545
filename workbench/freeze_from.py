"""Stratford parameters averaged over earlier runs (``workbench optimise --freeze-from``).

The dissertation froze x_m, Cp,min, Vmax and L_lam at values "averaged over all
optimisations of a test case" (Section 3.2.3): it ran each case free until the parameters
settled, several times, averaged what they settled to, and ran the complete optimisation
again with those constants. The run store keeps every run's frozen parameters (the ones its
restart protocol settled on, ``runs.stratford_json``); this module reads them for a list of
run ids and averages them per design angle and per panel, so a new run can be frozen to
them from its first iterate (docs/theory.md section 8).

Cp,min, x_m and L_lam are averaged; Vmax = U sqrt(1 − Cp,min) is recomputed from the
averaged Cp,min, so the set stays the one the Stratford formula assumes. The store is opened
read-only: reading parameters never changes another process's runs.
"""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import numpy as np

from solver.stratford import StratfordParameters

#: the averaged quantities (Vmax follows from Cp,min)
AVERAGED = ("cp_min", "x_m", "l_lam")


def stored_parameters(db: Path, run_ids: list[str]) -> list[tuple[str, list[dict]]]:
    """(case name, frozen parameters as stored) of each run, in the order asked."""
    if not Path(db).is_file():
        raise ValueError(f"no run store at {db}: pass --db with the file the runs were stored in.")
    con = sqlite3.connect(f"file:{Path(db).resolve()}?mode=ro", uri=True)
    try:
        out = []
        for run_id in run_ids:
            row = con.execute("SELECT case_name, stratford_json FROM runs WHERE id=?", (run_id,)).fetchone()
            if row is None:
                raise ValueError(
                    f"no run {run_id!r} in {db}; GET /api/runs (or the viewer's past runs) lists them."
                )
            if row[1] is None:
                raise ValueError(
                    f"run {run_id} has no frozen Stratford parameters (it ended before its "
                    "parameters were frozen): choose runs that reached their frozen phase."
                )
            out.append((str(row[0]), json.loads(row[1])))
        return out
    finally:
        con.close()


def averaged_parameters(
    stored: list[tuple[str, list[dict]]], case_name: str, n_panels: int, n_angles: int, speed_m_s: float
) -> tuple[StratfordParameters, ...]:
    """The mean over ``stored`` runs of each angle's parameters, checked against the case."""
    if not stored:
        raise ValueError("--freeze-from needs at least one run id.")
    for name, params in stored:
        if name != case_name:
            raise ValueError(f"a run of case {name!r} cannot freeze a run of {case_name!r}.")
        if len(params) != n_angles:
            raise ValueError(
                f"a run has parameters for {len(params)} design angle(s), this run has {n_angles}: "
                "use runs with the same design angles."
            )
    recovery = {entry["recovery"] for _, params in stored for entry in params}
    if len(recovery) != 1:
        raise ValueError(f"the runs measured recovery differently ({', '.join(sorted(recovery))}).")
    kind = recovery.pop()
    angles = []
    for f in range(n_angles):
        mean = {}
        for quantity in AVERAGED:
            values = [_per_panel(params[f][quantity], n_panels, quantity) for _, params in stored]
            mean[quantity] = np.mean(values, axis=0)
        v_max = speed_m_s * np.sqrt(1.0 - mean["cp_min"])
        angles.append(StratfordParameters(mean["cp_min"], mean["x_m"], v_max, mean["l_lam"], kind))
    return tuple(angles)


def _per_panel(value, n_panels: int, quantity: str) -> np.ndarray:
    """(n_panels,) float of a stored scalar or per-panel list; refused when the mesh differs."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        return np.full(n_panels, float(a))
    if a.shape != (n_panels,):
        raise ValueError(
            f"a run's {quantity} has {a.shape[0]} panels, this case {n_panels}: the mesh changed "
            "since (other case parameters); use runs of the same mesh."
        )
    return a
