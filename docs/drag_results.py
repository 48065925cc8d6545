"""Boundary-layer drag of original and optimised shapes, from ``workbench optimise --json`` runs.

Each run file holds the case, its settings and the final control points k; the drag estimate
(docs/boundary_layer.md section 12) of k = 0 and of the final k is computed at every design angle and
written to docs/drag_results.json, with the markdown table printed for docs/boundary_layer.md.

    workbench optimise hpv_fairing --bias -0.2 --json runs/hpv_b-0.2.json   # one per protocol
    python docs/drag_results.py runs/*.json
    python docs/drag_results.py --table          # the table again from docs/drag_results.json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from solver.analysis import Evaluator
from solver.boundary_layer import drag_change_percent, drag_of_evaluation
from workbench.design import DISSERTATION_GRADIENT, DesignSettings, build_design_case, configured_problem

DOCS = Path(__file__).resolve().parent

#: the dissertation's OpenFOAM changes (original -> optimised) beside each case's rows
CFD_CHANGE = {
    "hpv_fairing": "pressure −10…−25 %, friction −7 % (b = −0.2), total < −10 %",
    "wing_fuselage": "8°: total −16.5 % (root separation removed)",
    "bulb_keel": "total −0.5 % / −0.43 %",
}


def drag_rows(run: dict) -> list[dict]:
    p = run["params"]
    # the fit the run was made with (run files written before they named one: the first-order)
    gradient = p.get("gradient", DISSERTATION_GRADIENT)
    settings = DesignSettings(
        run["case"], {}, p["bias"], p["weight"], tuple(p["alphas_deg"]), gradient=gradient
    )
    case = build_design_case(settings)
    problem = configured_problem(case, settings)
    evaluator = Evaluator(problem)
    k1 = np.asarray(run["k"], dtype=float)
    before, after = (
        drag_of_evaluation(evaluator.evaluate(k), problem.flow.nu_m2_s, case.s_ref_m2, case.body_symmetry)
        for k in (np.zeros_like(k1), k1)
    )
    return [
        {
            "case": run["case"],
            "bias": p["bias"],
            "weight": p["weight"],
            "status": run["final"]["status"],
            "angle_deg": b.alpha_deg if b.beta_deg == 0 else b.beta_deg,
            "original": b.to_dict(),
            "optimised": a.to_dict(),
            "change_percent": drag_change_percent(b, a),
        }
        for b, a in zip(before, after)
    ]


def markdown(rows: list[dict]) -> str:
    def pct(v):
        return "—" if v is None else f"{v:+.1f} %"

    out = [
        "| case | b | w | angle | CD_f orig → opt | CD_form orig → opt | CD total orig → opt "
        "| Δ friction | Δ form | Δ total | CFD (dissertation) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        o, a, c = r["original"], r["optimised"], r["change_percent"]
        bound = " ≥" if o["is_lower_bound"] or a["is_lower_bound"] else ""
        out.append(
            f"| {r['case']} | {r['bias']:g} | {r['weight']:g} | {r['angle_deg']:g}° | "
            f"{o['cd_friction']:.5f} → {a['cd_friction']:.5f} | {o['cd_form']:.5f} → {a['cd_form']:.5f} | "
            f"{o['cd_total']:.5f} → {a['cd_total']:.5f}{bound} | {pct(c['CD_friction'])} | "
            f"{pct(c['CD_form'])} | {pct(c['CD_total'])} | {CFD_CHANGE.get(r['case'], '—')} |"
        )
    return "\n".join(out)


def main(paths: list[str]) -> int:
    if paths == ["--table"]:
        print(markdown(json.loads((DOCS / "drag_results.json").read_text())))
        return 0
    rows = []
    for path in paths:
        rows += drag_rows(json.loads(Path(path).read_text()))
    (DOCS / "drag_results.json").write_text(json.dumps(rows, indent=2))
    print(markdown(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
