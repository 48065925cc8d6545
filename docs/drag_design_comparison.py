"""Does minimising F give the shape that minimises the drag estimate? (issue 11, item 7)

Two optimisations of the same case from the original shape, under the same Stratford
constraint and geometric bounds:

- "F": the dissertation's objective, the pressure-gradient functional F alone;
- "drag": F / F0 + W · CD_total / CD_total0 with the boundary-layer estimate
  (solver.drag_objective.DragTerm; its gradient by default the exact one along the frozen
  strips of each iterate, solver/drag_gradient.py, or ``--drag-gradient fd``: central
  differences over the control points), W large enough that the drag decides.

For the original and both optima: F, G_M, the drag estimate (friction, form, total,
laminar fraction), and how far apart the two optimal shapes are (the control-point vectors:
their distance relative to the F optimum's norm, and the cosine of the angle between them).
Writes docs/drag_design_comparison.json and prints the markdown table of
docs/boundary_layer.md ("As a design quantity").

    python docs/drag_design_comparison.py [--case hpv_fairing] [--params JSON]
                                          [--drag-weight 10] [--max-iter 300]
                                          [--drag-gradient adjoint|fd]
"""

from __future__ import annotations

import argparse
import json
import shlex
import time
from pathlib import Path

import numpy as np

from solver.analysis import Evaluator
from solver.drag_objective import DragTerm
from solver.optimise import optimise
from static_cases import build_case
from workbench.design import case_drag_term

DOCS = Path(__file__).resolve().parent


def drag_numbers(term: DragTerm, evaluator: Evaluator, k: np.ndarray) -> dict:
    """F, G_M and the estimate (averaged over the design angles) of the shape k."""
    from solver.boundary_layer import layers_of_evaluation

    e = evaluator.evaluate(k)
    try:
        drag, _ = layers_of_evaluation(
            e, term.settings.nu_m2_s, term.s_ref_m2, term.body_symmetry, term.settings, None
        )
    except ValueError as exc:  # the estimate refuses a broken shape
        return {"F": float(e.F), "G_M": float(np.max(e.G_M)), "error": str(exc)}

    def mean(q: str) -> float:
        return float(np.mean([getattr(d, q) for d in drag]))

    return {
        "F": float(e.F),
        "G_M": float(np.max(e.G_M)) if np.ndim(e.G_M) else float(e.G_M),
        "cd_friction": mean("cd_friction"),
        "cd_form": mean("cd_form"),
        "cd_total": mean("cd_total"),
        "laminar_fraction": mean("laminar_fraction"),
        "is_lower_bound": bool(any(d.is_lower_bound for d in drag)),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", default="hpv_fairing")
    parser.add_argument("--params", default="{}", help="case parameters as JSON")
    parser.add_argument("--drag-weight", type=float, default=10.0)
    parser.add_argument("--max-iter", type=int, default=300)
    parser.add_argument("--drag-gradient", choices=("adjoint", "fd"), default="adjoint")
    parser.add_argument("--out", type=Path, default=DOCS / "drag_design_comparison.json")
    args = parser.parse_args(argv)
    params = json.loads(args.params)
    case = build_case(args.case, params)
    evaluator = Evaluator(case.problem)
    term = case_drag_term(case, args.drag_weight, args.drag_gradient)
    rows = {"original": drag_numbers(term, evaluator, np.zeros(evaluator.n_design))}
    ks, runs = {}, {}
    for name, drag in (("F", None), ("drag", term)):
        t0 = time.perf_counter()
        result = optimise(case.problem, max_iter=args.max_iter, drag=drag)
        final = result.final
        ks[name] = np.asarray(result.k, dtype=float)
        rows[name] = drag_numbers(term, evaluator, ks[name])
        runs[name] = {
            "status": result.status,
            "n_iter": result.n_iter,
            "feasible": bool(final.is_feasible),
            "wall_s": round(time.perf_counter() - t0, 1),
        }
        print(name, runs[name], rows[name], flush=True)
    k_f, k_d = ks["F"], ks["drag"]
    shape = {
        "distance_over_norm_F": float(np.linalg.norm(k_d - k_f) / max(np.linalg.norm(k_f), 1e-300)),
        "cosine": float(k_f @ k_d / max(np.linalg.norm(k_f) * np.linalg.norm(k_d), 1e-300)),
        "max_abs_difference_m": float(np.max(np.abs(k_d - k_f))),
        "max_abs_k_F_m": float(np.max(np.abs(k_f))),
    }
    out = {
        "command": shlex.join(
            ["python", "docs/drag_design_comparison.py"]
            + [f"--{k.replace('_', '-')}={v}" for k, v in vars(args).items() if k != "out"]
        ),
        "case": args.case,
        "n_panels": case.problem.mesh.n_panels,
        "n_design": evaluator.n_design,
        "drag_weight": args.drag_weight,
        "drag_gradient": args.drag_gradient,
        "runs": runs,
        "rows": rows,
        "shape": shape,
        "k": {name: k.tolist() for name, k in ks.items()},
    }
    args.out.write_text(json.dumps(out, indent=1))
    print(markdown(out))
    return 0


def markdown(out: dict) -> str:
    lines = [
        "| shape | F | G_M | CD friction | CD form | CD total | laminar |",
        "|---|---|---|---|---|---|---|",
    ]
    base = out["rows"]["original"]
    for name, label in (
        ("original", "original"),
        ("F", "min F"),
        ("drag", f"min F/F0 + {out['drag_weight']:g} CD/CD0"),
    ):
        r = out["rows"][name]
        if "error" in r:
            lines.append(f"| {label} | {r['F']:.4g} | {r['G_M']:.3f} | (no estimate: {r['error']}) |||||")
            continue
        change = "" if name == "original" else f" ({100 * (r['cd_total'] / base['cd_total'] - 1):+.1f} %)"
        lines.append(
            f"| {label} | {r['F']:.4f} | {r['G_M']:.3f} | {r['cd_friction']:.5f} | {r['cd_form']:.5f} "
            f"| {r['cd_total']:.5f}{change} | {r['laminar_fraction']:.3f} |"
        )
    s = out["shape"]
    lines.append("")
    lines.append(
        f"Shapes: |k_drag − k_F| / |k_F| = {s['distance_over_norm_F']:.2f}, cosine {s['cosine']:.2f}, "
        f"largest control-point difference {1000 * s['max_abs_difference_m']:.1f} mm "
        f"(largest F-optimum displacement {1000 * s['max_abs_k_F_m']:.1f} mm)."
    )
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
