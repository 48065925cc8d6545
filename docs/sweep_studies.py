"""The dissertation's parameter studies as sweeps: run them (or reuse those already in the run
store) and write their summaries to docs/sweeps/ and the tables into docs/sweeps.md.

    python docs/sweep_studies.py [--max-iter 300] [--workers 2] [--db sweep_studies.db]
                                 [--recompute-drag] [STUDY ...]

STUDY is one of fairing_bias, wing_weight, wing_families, keel_weight (default: all). They reproduce the
dissertation's studies in its set-up (``workbench.design.dissertation_settings``: the
first-order surface fit, the Stratford region at full weight up to the trailing edges and
junctions). Each is one
``workbench sweep`` (so it is resumable and its members are ordinary runs in the store); a
study whose sweep with the same axes and iteration limit is already done in ``--db`` is not
run again, so a cut-off session picks up where it stopped. Then the drag estimate of every
member is computed on a local cluster (workbench/service/sweep_drag.py), and
docs/sweeps/STUDY.json, .csv and .svg and the block between the ``generated`` markers of
docs/sweeps.md are written.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from workbench.__main__ import main as workbench
from workbench.design import DISSERTATION_GRADIENT, dissertation_case_params
from workbench.service.sweep import sweep_client
from workbench.service.sweep_drag import member_drags
from workbench.service.sweep_report import DRAG_NOTE, markdown_table, sweep_report, write_outputs
from workbench.service.sweep_store import SweepStore

DOCS = Path(__file__).resolve().parent

#: study -> (title, case, axis option, values, start shapes): the dissertation's studies
#: (issue 12, item 5). The wing's are run from both of its start shapes, as Section 4.3 does
#: to find its two families of solutions.
STUDIES = {
    "fairing_bias": (
        "HPV fairing, bias b of F_b [1/m]",
        "hpv_fairing",
        "bias",
        [0.0, -0.1, -0.2],
        ["original"],
    ),
    "wing_weight": (
        "Wing-fuselage, angle weight w, from the original and the indented start",
        "wing_fuselage",
        "weight",
        [0.0, 0.25, 0.5, 0.75, 1.0],
        ["original", "indented"],
    ),
    # Section 4.3's two families: the intermediate weights from the w = 0 optimum and from the
    # w = 1 optimum (each the wing_weight member of that weight from the original shape)
    "wing_families": (
        "Wing-fuselage, the dissertation's two families: w = 0.25, 0.5, 0.75 from the w = 0 and "
        "the w = 1 optima",
        "wing_fuselage",
        "weight",
        [0.25, 0.5, 0.75],
        [("wing_weight", 0.0), ("wing_weight", 1.0)],
    ),
    "keel_weight": ("Bulb keel, angle weight w", "bulb_keel", "weight", [0.0, 0.5, 1.0], ["original"]),
}


def resolved_starts(store: SweepStore, ids: dict[str, str], starts: list) -> list[str]:
    """Start names, with each (study, value) replaced by the run id of that study's member of
    that axis value started from the original shape (the study must be done already)."""
    out = []
    for start in starts:
        if isinstance(start, str):
            out.append(start)
            continue
        study, value = start
        if study not in ids:
            raise SystemExit(f"the study {study} must be done before the ones that start from it")
        members = [
            run
            for run in store.list_runs()
            if run.sweep_id == ids[study]
            and (run.axis_values or {}).get(STUDIES[study][2]) == value
            and (run.axis_values or {}).get("start") == "original"
        ]
        if len(members) != 1:
            raise SystemExit(f"{study} has {len(members)} members with {STUDIES[study][2]} = {value:g}")
        out.append(members[0].id)
    return out


def done_sweep(
    store: SweepStore, case: str, axis: str, values: list[float], starts: list[str], max_iter: int
) -> str | None:
    """The id of a finished sweep of these axes, start shapes and iteration limit in the store,
    every member of it done (not failed)."""
    for sweep in reversed(store.list_sweeps()):
        spec = sweep.spec
        # a sweep stored before sweeps named a fit ran the dissertation's set-up (no params)
        set_up = spec.get("gradient") == DISSERTATION_GRADIENT and spec.get("params") == set_up_params(case)
        legacy = "gradient" not in spec and not spec.get("params")
        if (
            sweep.case == case
            and sweep.status == "done"
            and spec.get("design") == {axis: values}
            and (set_up or legacy)
            and spec.get("starts", ["original"]) == starts
            and spec.get("max_iter") == max_iter
            and all(run.status == "done" for run in store.members(sweep.id))  # none failed
        ):
            return sweep.id
    return None


def set_up_params(case: str) -> dict[str, list[str]]:
    """The dissertation set-up's case parameters as sweep axes of one value each."""
    return {name: [value] for name, value in dissertation_case_params(case).items()}


def run_study(
    db: Path, case: str, axis: str, values: list[float], starts: list[str], max_iter: int, workers: int
) -> str:
    store = SweepStore(db)
    found = done_sweep(store, case, axis, values, starts, max_iter)
    store.close()
    if found is not None:
        print(f"{case}: reusing done sweep {found}")
        return found
    spec = ",".join(f"{v:g}" for v in values)
    argv = ["sweep", case, f"--{axis}={spec}", "--start", ",".join(starts), "--max-iter", str(max_iter)]
    argv += ["--workers", str(workers), "--gradient", DISSERTATION_GRADIENT]
    argv += [f"--param={name}={values[0]}" for name, values in set_up_params(case).items()]
    code = workbench([*argv, "--db", str(db), "--no-drag", "--quiet"])
    if code != 0:
        raise SystemExit(f"workbench sweep {case} exited with {code}")
    store = SweepStore(db)
    found = done_sweep(store, case, axis, values, starts, max_iter)
    store.close()
    if found is None:
        raise SystemExit(f"the {case} sweep did not end done; resume it with workbench sweep --resume")
    return found


def study_section(name: str, title: str, report: dict) -> str:
    rows = report["members"]
    n_iter = report["sweep"]["spec"]["max_iter"]
    return "\n".join(
        [
            f"### {title}",
            "",
            f"`docs/sweeps/{name}.json` (.csv, .svg); iteration limit {n_iter}.",
            "",
            markdown_table(rows, report["axes"]),
            "",
            f"![F against the axis: {title}](sweeps/{name}.svg)",
            "",
        ]
    )


def write_markdown(sections: list[str]) -> None:
    path = DOCS / "sweeps.md"
    text = path.read_text()
    note = DRAG_NOTE.replace("->", "→").replace("'>='", "'≥'")
    body = "\n".join([*sections, note, ""])
    pattern = re.compile(
        r"(<!-- generated: sweep_studies -->\n)(.*?)(<!-- end generated: sweep_studies -->)", re.DOTALL
    )
    if len(pattern.findall(text)) != 1:
        raise SystemExit("docs/sweeps.md needs one '<!-- generated: sweep_studies -->' block")
    path.write_text(pattern.sub(lambda m: m.group(1) + body + m.group(3), text))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("studies", nargs="*", help=f"studies to run: {', '.join(STUDIES)} (default: all)")
    ap.add_argument("--max-iter", type=int, default=300)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--db", type=Path, default=Path("sweep_studies.db"))
    ap.add_argument(
        "--recompute-drag",
        action="store_true",
        help="estimate every member's drag again instead of reusing the one stored with the run "
        "(after the boundary-layer estimate changed)",
    )
    args = ap.parse_args(argv)
    unknown = [s for s in args.studies if s not in STUDIES]
    if unknown:
        ap.error(f"unknown study {unknown[0]!r}; the studies are {', '.join(STUDIES)}")
    ids = {}
    for name, (_, case, axis, values, start_spec) in STUDIES.items():
        store = SweepStore(args.db)
        try:
            starts = resolved_starts(store, ids, start_spec)
        except SystemExit:
            if name in (args.studies or STUDIES):
                raise
            continue  # not asked for and its starts not there: nothing to report
        finally:
            store.close()
        if name in (args.studies or STUDIES):
            ids[name] = run_study(args.db, case, axis, values, starts, args.max_iter, args.workers)
        else:  # not asked for: reported if it is done already
            store = SweepStore(args.db)
            found = done_sweep(store, case, axis, values, starts, args.max_iter)
            store.close()
            if found is not None:
                ids[name] = found
    out = DOCS / "sweeps"
    out.mkdir(exist_ok=True)
    sections = []
    store = SweepStore(args.db)
    with sweep_client(args.workers) as client:
        for name, sweep_id in ids.items():
            drags = member_drags(client, store, sweep_id, reuse_stored=not args.recompute_drag)
            report = sweep_report(store, sweep_id, drags)
            write_outputs(report, out / f"{name}.json")
            sections.append(study_section(name, STUDIES[name][0], report))
            print(json.dumps({"study": name, "sweep": sweep_id, "members": len(report["members"])}))
    store.close()
    write_markdown(sections)
    return 0


if __name__ == "__main__":
    sys.exit(main())
