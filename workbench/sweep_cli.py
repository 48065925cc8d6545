"""``workbench sweep CASE``: a parameter study on Dask, every member a stored run.

    workbench sweep CASE [--bias SPEC] [--weight SPEC] [--alpha1 SPEC] [--alpha2 SPEC]
                         [--param NAME=SPEC ...] [--start original,indented,RUN_ID,...] [--max-iter N]
                         [--workers N | --scheduler tcp://HOST:8786] [--db PATH] [--json OUT.json]
                         [--no-drag]
    workbench sweep --resume SWEEP_ID [--workers N | --scheduler ADDRESS] [--db PATH] [--json OUT]
    workbench sweeps [--db PATH]

SPEC is a value (``-0.1``), a list (``0,0.5,1``) or a range ``start:stop:count``
(``-0.3:0:4``: four values). ``--json OUT.json`` also writes OUT.csv and OUT.svg. The summary
has the boundary-layer drag estimate of each member's start and result, computed on the
sweep's workers after the members (workbench/service/sweep_drag.py; ``--no-drag`` skips it).
"""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path

from solver.gradient_fits import DEFAULT_GRADIENT, GRADIENT_FITS
from solver.optimise import FEASIBILITY_TOL
from workbench.design import MAX_ITER_RANGE
from workbench.service.records import IterateAccepted, RunEvent, RunFinished
from workbench.service.sweep_axes import (
    DESIGN_AXES,
    ORIGINAL_START,
    SweepAxes,
    parse_names,
    parse_values,
)

#: options whose value may start with a minus sign (``--bias -0.3:0:4``)
_AXIS_OPTIONS = {f"--{name}" for name in DESIGN_AXES} | {"--param"}


def join_negative_values(argv: list[str]) -> list[str]:
    """``--bias -0.3:0:4`` as ``--bias=-0.3:0:4``: argparse would take the range for an option
    (it only knows plain negative numbers)."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        arg = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else ""
        if arg in _AXIS_OPTIONS and len(nxt) > 1 and nxt[0] == "-" and (nxt[1].isdigit() or nxt[1] == "."):
            out.append(f"{arg}={nxt}")
            i += 2
            continue
        out.append(arg)
        i += 1
    return out


def add_sweep_parsers(sub, case_names) -> None:
    sweep = sub.add_parser("sweep", help="run a parameter study on Dask (every member a stored run)")
    sweep.add_argument(
        "case", nargs="?", help=f"one of {', '.join(case_names)}, or a case file (.toml/.json)"
    )
    for name, what in (
        ("bias", "bias b of F_b [1/m]"),
        ("weight", "angle weight w in [0, 1]"),
        ("alpha1", "first design angle [deg]"),
        ("alpha2", "second design angle [deg]"),
    ):
        sweep.add_argument(f"--{name}", default=None, help=f"{what}: value, v1,v2,... or start:stop:count")
    sweep.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=SPEC",
        help="a case parameter as an axis (e.g. mesh density n_streamwise=24:40:3); repeatable",
    )
    sweep.add_argument(
        "--start",
        default=ORIGINAL_START,
        help="start shapes, comma-separated: 'original', a start shape the case names "
        "(wing_fuselage: 'indented') and/or stored run ids",
    )
    sweep.add_argument(
        "--gradient",
        choices=GRADIENT_FITS,
        default=DEFAULT_GRADIENT,
        help="surface-gradient fit of every member: cubic (default), quadratic or the first-order "
        "linear of the dissertation",
    )
    sweep.add_argument("--max-iter", type=int, default=300, help="iteration limit of every member")
    sweep.add_argument(
        "--workers", type=int, default=None, help="local worker processes (default: the cores)"
    )
    sweep.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    sweep.add_argument("--db", default="runs.db", help="run store (SQLite file)")
    sweep.add_argument("--json", type=Path, default=None, help="write the summary as JSON (+ .csv, .svg)")
    sweep.add_argument("--resume", default=None, metavar="SWEEP_ID", help="finish an interrupted sweep")
    sweep.add_argument(
        "--no-drag",
        action="store_true",
        help="leave the boundary-layer drag estimate of each member out of the summary",
    )
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    listing = sub.add_parser("sweeps", help="list the stored sweeps")
    listing.add_argument("--db", default="runs.db", help="run store (SQLite file)")


def axes_from_args(args) -> SweepAxes:
    if args.case is None:
        raise ValueError("name the case to sweep (workbench sweep CASE ...) or give --resume SWEEP_ID.")
    design = {name: parse_values(name, getattr(args, name)) for name in DESIGN_AXES if getattr(args, name)}
    params: dict[str, list] = {}
    for item in args.param:
        name, sep, spec = item.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"--param {item!r}: write NAME=SPEC, e.g. --param n_streamwise=24:40:3.")
        label = f"param {name.strip()}"
        try:
            params[name.strip()] = parse_values(label, spec)
        except ValueError:
            if not spec.strip()[:1].isalpha():
                raise  # a malformed number or range, said as such
            params[name.strip()] = parse_names(label, spec)  # a choice: stratford_edges=full
    starts = [s.strip() for s in args.start.split(",") if s.strip()]
    if not starts or len(set(starts)) != len(starts):
        raise ValueError(f"--start {args.start!r}: give distinct names ('original' or stored run ids).")
    if Path(args.case).suffix.lower() in (".toml", ".json"):  # an own body's case file
        from static_cases.case_file import load_case_spec, spec_to_dict

        spec = load_case_spec(args.case)
        return SweepAxes(spec.name, design, params, starts, spec_to_dict(spec), args.gradient)
    return SweepAxes(args.case, design, params, starts, gradient=args.gradient)


class SweepProgress:
    """One line on stderr: members finished (failed), the best feasible F so far, elapsed time."""

    def __init__(self, total: int, enabled: bool = True):
        self.total, self.enabled = total, enabled
        self.finished = self.failed = 0
        self.best: float | None = None
        self.start = time.perf_counter()

    def __call__(self, event: RunEvent) -> None:
        match event:
            case IterateAccepted(record=r) if r.max_violation <= FEASIBILITY_TOL:
                self.best = r.F if self.best is None else min(self.best, r.F)
            case RunFinished(status=status):
                self.finished += 1
                self.failed += status == "failed"
            case _:
                return
        self.draw()

    def draw(self) -> None:
        if not self.enabled:
            return
        frac = self.finished / max(self.total, 1)
        bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
        best = "-" if self.best is None else f"{self.best:.5g}"
        failed = f" ({self.failed} failed)" if self.failed else ""
        sys.stderr.write(
            f"\r[{bar}] {self.finished}/{self.total} members{failed}  best feasible F {best}"
            f"  {time.perf_counter() - self.start:6.1f} s"
        )
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def _check_args(args) -> None:
    lo, hi = MAX_ITER_RANGE
    if not lo <= args.max_iter <= hi:
        raise ValueError(f"--max-iter must lie in [{lo}, {hi}]; got {args.max_iter}.")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be at least 1; got {args.workers}.")
    if args.workers is not None and args.scheduler is not None:
        raise ValueError("--workers is for the local cluster: leave it out with --scheduler.")
    if args.json is not None and not args.json.resolve().parent.is_dir():
        raise ValueError(f"the folder of {args.json} does not exist; create it first.")


def cmd_sweep(args) -> int:
    from workbench.service.sweep import (
        SweepRunner,
        cancelled_message,
        missing_members,
        plan_members,
        store_sweep,
        sweep_client,
    )
    from workbench.service.sweep_drag import member_drags
    from workbench.service.sweep_report import format_table, sweep_report, write_outputs
    from workbench.service.sweep_store import SweepStore

    _check_args(args)
    if args.resume is None:
        axes = axes_from_args(args)
        # everything is checked before the store is opened: bad input leaves nothing behind
        planned = plan_members(axes, lambda: SweepStore(args.db))  # opened for a stored-run start only
    elif not Path(args.db).is_file():
        raise ValueError(f"no run store {args.db}: give the --db the sweep was run with.")
    # SIGTERM ends the sweep as Ctrl-C does: cancelled, members kept, the cluster closed
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    sweep_id: str | None = None
    store: SweepStore | None = None
    try:
        with sweep_client(args.workers, args.scheduler) as client:
            store = SweepStore(args.db)
            if args.resume is None:
                sweep_id, members = store_sweep(store, axes, planned, args.max_iter)
            else:
                sweep_id, members = args.resume, missing_members(store, args.resume)
            n_workers = len(client.scheduler_info().get("workers", {}))
            print(
                f"sweep {sweep_id}: {len(members)} member(s) on {n_workers} Dask worker(s); runs in {args.db}"
            )
            progress = SweepProgress(len(members), enabled=not args.quiet)
            progress.draw()
            try:
                SweepRunner(store, sweep_id, client, progress).run(members)
            finally:
                progress.close()
            drags = None if args.no_drag else member_drags(client, store, sweep_id)
    except KeyboardInterrupt:
        if sweep_id is None:
            print("sweep cancelled before it started; nothing was run.", file=sys.stderr)
            return 130
        assert store is not None
        store.interrupt_sweep(sweep_id, cancelled_message(sweep_id))  # a no-op when the runner did it
        print(
            f"sweep {sweep_id} cancelled; finished members are kept. Continue it with: "
            f"workbench sweep --resume {sweep_id} --db {args.db}",
            file=sys.stderr,
        )
        return 130
    report = sweep_report(store, sweep_id, drags)
    print(format_table(report["members"], report["axes"]))
    if args.json is not None:
        written = write_outputs(report, args.json)
        print("wrote " + ", ".join(str(p) for p in written))
    return 0


def cmd_sweeps(args) -> int:
    from workbench.service.sweep_store import SweepStore

    if not Path(args.db).is_file():
        raise ValueError(f"no run store {args.db}: give --db PATH.")
    store = SweepStore(args.db)
    print(f"{'id':<13} {'case':<14} {'status':<12} members")
    for s in store.list_sweeps():
        counts = ", ".join(f"{n} {status}" for status, n in sorted(s.counts.items()))
        print(f"{s.id:<13} {s.case:<14} {s.status:<12} {s.n_members} ({counts})")
    return 0
