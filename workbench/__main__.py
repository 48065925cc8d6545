"""``workbench`` / ``python -m workbench``: serve the browser workbench, list the cases, or
run an optimisation headless.

    workbench [serve] [--case NAME|CASE.toml] [--mesh BODY.obj [--symmetry y|z|yz]] [--host H]
                      [--port P] [--api-port P] [--db PATH] [--token T]
    workbench cases
    workbench optimise CASE|CASE.toml [--bias B] [--weight W] [--alpha1 DEG] [--alpha2 DEG]
                            [--max-iter N] [--json OUT.json] [--export OUT.stl|.obj|.vtu]
    workbench sweep CASE [--bias SPEC] [--weight SPEC] ... [--workers N | --scheduler ADDRESS]
    workbench sweep --resume SWEEP_ID;  workbench sweeps   (see workbench/sweep_cli.py)

CASE is a built-in case or a case file of one's own body (.toml or .json, docs/own_body.md).
The optimisation summary (and the JSON's ``drag`` block) gives the boundary-layer drag
estimate of the original and the final shape (docs/boundary_layer.md section 12).

Bad input prints one line and exits with status 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import signal
import sys
import threading
import time
from pathlib import Path

from workbench.drag_report import drag_before_after, drag_lines


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        print(f"error: {message} (see 'workbench --help')", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    from solver.gradient_fits import DEFAULT_GRADIENT, GRADIENT_FITS
    from static_cases import CASE_NAMES, DEFAULT_CASE

    # The whole first paragraph of the module docstring (one line of it stopped mid-sentence).
    summary = " ".join(__doc__.split("\n\n")[0].split()).replace("``", "")
    parser = _Parser(
        prog="workbench",
        description=summary,
        epilog="Bad input prints one line and exits with status 2. "
        "'workbench optimise --help' lists the options of a headless run.",
    )
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    serve = sub.add_parser("serve", help="serve the workbench in the browser (default)")
    for p in (parser, serve):
        p.add_argument(
            "--case",
            default=DEFAULT_CASE,
            help=f"one of {', '.join(CASE_NAMES)}, or a case file (.toml/.json, docs/own_body.md)",
        )
        p.add_argument(
            "--mesh",
            type=Path,
            default=None,
            help="serve your own body (OBJ/STL/PLY) with an empty patch to define in the browser",
        )
        p.add_argument(
            "--symmetry",
            choices=("y", "z", "yz"),
            default=None,
            help="symmetry planes of --mesh (the mesh is then the half on their positive side)",
        )
        p.add_argument(
            "--host",
            default="127.0.0.1",
            help="address to listen on (default loopback; elsewhere the printed token is needed)",
        )
        p.add_argument("--port", type=int, default=8080, help="viewer port (busy: the next free)")
        p.add_argument("--api-port", type=int, default=None, help="REST API port (default port + 1)")
        p.add_argument("--db", default="runs.db", help="run store (SQLite file)")
        p.add_argument(
            "--token", default=None, help="API bearer token when not on loopback (default: generated)"
        )
        p.add_argument(
            "--sweep-scheduler",
            default=None,
            metavar="ADDRESS",
            help="run the API's sweeps on this existing Dask scheduler (default: a local cluster)",
        )
    sub.add_parser("cases", help="list the built-in cases")
    opt = sub.add_parser("optimise", help="run an optimisation without the browser")
    opt.add_argument("case", help=f"one of {', '.join(CASE_NAMES)}, or a case file (.toml/.json)")
    opt.add_argument("--bias", type=float, default=None, help="bias b of F_b [1/m]")
    opt.add_argument("--weight", type=float, default=None, help="angle weight w in [0, 1]")
    opt.add_argument("--alpha1", type=float, default=None, help="first design angle [deg]")
    opt.add_argument("--alpha2", type=float, default=None, help="second design angle [deg]")
    opt.add_argument(
        "--max-iter", type=int, default=300, help="iteration limit (SLSQP usually converges before it)"
    )
    opt.add_argument(
        "--drag-weight",
        type=float,
        default=0.0,
        help="add W * CD_total/CD_total(start) of the boundary-layer estimate to the objective "
        "(docs/boundary_layer.md)",
    )
    opt.add_argument(
        "--drag-gradient",
        choices=("adjoint", "fd"),
        default="adjoint",
        help="the drag term's gradient: adjoint (exact along the frozen strips; default) or fd "
        "(central differences, 2 analyses per control point per iteration)",
    )
    opt.add_argument(
        "--protocol",
        choices=("restart", "continue"),
        default="restart",
        help="Stratford freezing: restart (settle, then rerun from the original shape; default) "
        "or continue (freeze after the first iterations)",
    )
    opt.add_argument(
        "--start",
        default="original",
        help="initial shape: original (k = 0), or one the case names (wing_fuselage: indented)",
    )
    opt.add_argument(
        "--freeze-from",
        default=None,
        metavar="RUN_IDS",
        help="freeze the Stratford parameters from the first iterate to their average over these "
        "stored runs of the case (comma-separated ids; the dissertation's averaged constants)",
    )
    opt.add_argument("--db", default="runs.db", help="run store that --freeze-from reads")
    opt.add_argument(
        "--gradient",
        choices=GRADIENT_FITS,
        default=DEFAULT_GRADIENT,
        help="surface-gradient fit of V, Cp, ∇Cp: cubic (default), quadratic or the first-order "
        "linear of the dissertation (with --param stratford_edges=full: the dissertation's set-up)",
    )
    opt.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a parameter of a built-in case (e.g. stratford_edges=full, n_girth=12); repeatable",
    )
    opt.add_argument("--json", type=Path, default=None, help="write the run as JSON")
    opt.add_argument(
        "--export", type=Path, default=None, help="write the optimised full body (.stl, .obj or .vtu)"
    )
    opt.add_argument("--quiet", action="store_true", help="no progress bar")
    from workbench.sweep_cli import add_sweep_parsers

    add_sweep_parsers(sub, CASE_NAMES)
    return parser


def cmd_cases() -> int:
    from static_cases import CASE_NAMES, build_case
    from workbench.design import case_summary

    print(f"{'name':<15} {'panels':>6} {'controls':>8}  title")
    for name in CASE_NAMES:
        s = case_summary(build_case(name))
        print(f"{name:<15} {s['panels']:>6} {s['control_points']:>8}  {s['title']}")
    return 0


class ProgressBar:
    """A one-line progress bar on stderr: iteration, F, G_M and the worst violation."""

    def __init__(self, total: int, enabled: bool = True):
        self.total, self.enabled = total, enabled
        self.start = time.perf_counter()

    def update(self, it) -> None:
        if not self.enabled:
            return
        frac = min(it.index / max(self.total, 1), 1.0)
        bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
        gm = f" G_M {it.G_M.max():.3f}" if len(it.G_M) else ""
        sys.stderr.write(
            f"\r[{bar}] {it.index:3d}/{self.total} F {it.F:.5g}{gm} viol {it.max_violation:.2g}"
            f" {time.perf_counter() - self.start:6.1f} s"
        )
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def cmd_optimise(args) -> int:
    from solver.optimise import optimise
    from solver.output_paths import check_writable, write_all
    from solver.stratford import reported_edges
    from static_cases import params_to_dict
    from workbench.design import build_design_case, configured_problem
    from workbench.export import export_shape  # moved to workbench/export.py (shared with the viewer)
    from workbench.service.records import final_g_m_text

    if args.export is not None and args.export.suffix.lower() not in (".stl", ".obj", ".vtu"):
        raise ValueError(f"--export must end in .stl, .obj or .vtu; got {args.export.name}.")
    for out, option in ((args.json, "--json"), (args.export, "--export")):
        if out is not None:
            check_writable(out, option)  # before a minute of optimising, not after it
    if not 1 <= args.max_iter <= 1000:
        raise ValueError(f"--max-iter must lie in [1, 1000]; got {args.max_iter}.")
    settings = optimise_settings(args)
    case = build_design_case(settings)
    problem = configured_problem(case, settings)
    if problem.deformation.n_design == 0:
        raise ValueError(f"case {args.case!r} has no control points to optimise.")
    starts = case.extra.get("start_shapes", {})
    if args.start != "original" and args.start not in starts:
        names = ", ".join(["original", *starts])
        raise ValueError(
            f"--start {args.start!r} is not a start shape of {args.case}; choose one of: {names}."
        )
    k0 = starts.get(args.start)  # None: the original shape
    drag = None
    if args.drag_weight:
        from .design import case_drag_term

        drag = case_drag_term(case, args.drag_weight, args.drag_gradient)
    frozen_from, frozen = frozen_parameters(args, case, problem)
    bar = ProgressBar(args.max_iter, enabled=not args.quiet)
    result = optimise(
        problem,
        k0=k0,
        max_iter=args.max_iter,
        callback=bar.update,
        protocol=args.protocol,
        drag=drag,
        stratford_params=frozen,
    )
    bar.close()
    first, last = result.iterates[0], result.final
    report = {
        "case": case.name,
        **({} if settings.own_case is None else {"case_file": str(Path(args.case).resolve())}),
        "params": {
            **(params_to_dict(case.params) if case.params is not None else {}),
            "bias": problem.cost.bias_per_m,
            "weight": problem.cost.angle_weight,
            "alphas_deg": list(problem.flow.alphas_deg),
            "gradient": problem.gradient,
            "max_iter": args.max_iter,
        },
        "iterations": [
            {
                "iter": it.index,
                "F": it.F,
                "G_M": (float(it.G_M.max()) if len(it.G_M) else None),
                "G_M_per_angle": it.G_M.tolist(),
                "max_violation": it.max_violation,
                "time_s": it.wall_s,
                "phase": it.phase,
            }
            for it in result.iterates
        ],
        "final": {
            "F0": first.F,
            "F": last.F,
            "G_M0": float(first.G_M.max()) if len(first.G_M) else None,
            "G_M": float(last.G_M.max()) if len(last.G_M) else None,
            "G_M_live": float(result.G_M_live.max()) if len(result.G_M_live) else None,
            "G_M_per_angle": last.G_M.tolist(),
            "G_M_live_per_angle": result.G_M_live.tolist(),
            # unconstrained report next to trailing edges and junctions (None: no such panels)
            "G_edges0_per_angle": reported_edges(first.G_edges),
            "G_edges_per_angle": reported_edges(last.G_edges),
            "protocol": result.protocol,
            "frozen_from": frozen_from,
            "start": args.start,
            "frozen_params": [q.summary(problem.stratford.region_idx) for q in result.stratford_params or ()]
            if problem.stratford is not None
            else [],
            "live_params": [q.summary(problem.stratford.region_idx) for q in result.live_params or ()]
            if problem.stratford is not None
            else [],
            "converged": result.converged,
            "status": result.status,
            "message": result.message,
            "n_iter": result.n_iter,
            "wall_s": result.wall_s,
            "feasible": last.is_feasible,
            "best_feasible_iter": result.best_feasible,
        },
        "k": last.k.tolist(),
    }
    print(
        f"{case.name}: {result.status} after {result.n_iter} iterations in {result.wall_s:.1f} s; "
        f"F {first.F:.5g} -> {last.F:.5g}"
        + (f", G_M {report['final']['G_M0']:.3f} -> {report['final']['G_M']:.3f}" if len(last.G_M) else "")
        + f" ({result.message})"
    )
    if len(last.G_M) and len(result.G_M_live):  # no own-parameter G_M after a stop or failure
        print(f"{final_g_m_text(last.G_M, result.G_M_live)} ({result.protocol} protocol)")
    edges0, edges = reported_edges(first.G_edges), reported_edges(last.G_edges)
    if edges0 is not None and edges is not None:
        g_crit = problem.stratford.g_crit if problem.stratford is not None else float("inf")
        warn = "; above G_crit: a separation risk this criterion cannot judge" if max(edges) > g_crit else ""
        print(
            "next to trailing edges and junctions (left out of G_M, not mesh-converged): max G "
            f"{'/'.join(f'{v:.3f}' for v in edges0)} -> {'/'.join(f'{v:.3f}' for v in edges)}{warn}"
        )
    report["drag"] = drag_before_after(case, problem, first.k, last.k)
    for line in drag_lines(report["drag"]):
        print(line)
    fields = {"Cp": last.cp, "mu": last.mu, "G": last.G}
    write_all(  # a failed write keeps its file elsewhere and says where
        [
            (args.json, lambda p: p.write_text(json.dumps(report, indent=2)), "--json"),
            (
                args.export,
                lambda p: export_shape(case, last.k, p, fields if p.suffix.lower() == ".vtu" else None),
                "--export",
            ),
        ]
    )
    return 0


def frozen_parameters(args, case, problem) -> tuple[list[str] | None, tuple | None]:
    """(run ids, their averaged Stratford parameters) of --freeze-from, or (None, None)."""
    if not args.freeze_from:
        return None, None
    from workbench.freeze_from import averaged_parameters, stored_parameters

    if problem.stratford is None:
        raise ValueError(f"--freeze-from: case {case.name!r} has no Stratford constraint to freeze.")
    ids = [s.strip() for s in args.freeze_from.split(",") if s.strip()]
    stored = stored_parameters(Path(args.db), ids)
    n_angles = len(problem.flow.alphas_deg)
    params = averaged_parameters(stored, case.name, problem.mesh.n_panels, n_angles, problem.flow.speed_m_s)
    print(
        f"Stratford parameters frozen from the first iterate, averaged over {len(ids)} runs: {', '.join(ids)}"
    )
    return ids, params


def is_case_file(argument: str) -> bool:
    return Path(argument).suffix.lower() in (".toml", ".json")


def optimise_settings(args):
    """The DesignSettings of ``workbench optimise``: the case (or case file), its --param
    values, bias, weight, design angles and the surface-gradient fit."""
    from workbench.design import build_design_case

    base_settings = settings_of_case_argument(args.case)
    if args.param:
        if base_settings.own_case is not None:
            raise ValueError("--param sets a built-in case's parameters; a case file sets its own.")
        base_settings = dataclasses.replace(base_settings, case_params=case_param_values(args.param))
    alphas = None
    if args.alpha1 is not None or args.alpha2 is not None:
        base = list(build_design_case(base_settings).problem.flow.alphas_deg)
        if args.alpha1 is not None:
            base[0] = args.alpha1
        if args.alpha2 is not None:
            if len(base) < 2:
                raise ValueError(f"case {args.case!r} has one design angle: --alpha2 does not apply.")
            base[1] = args.alpha2
        alphas = tuple(base)
    return dataclasses.replace(
        base_settings,
        bias_per_m=args.bias,
        angle_weight=args.weight,
        alphas_deg=alphas,
        gradient=args.gradient,
    )


def case_param_values(items: list[str]) -> dict:
    """``NAME=VALUE`` items as a dict of case parameters: numbers where they read as numbers,
    names otherwise (the case checks names, ranges and choices when it is built)."""
    out: dict = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name.strip() or not text.strip():
            raise ValueError(f"--param {item!r}: write NAME=VALUE, e.g. --param stratford_edges=full.")
        text = text.strip()
        try:
            value: object = int(text)
        except ValueError:
            try:
                value = float(text)
            except ValueError:
                value = text
        out[name.strip()] = value
    return out


def settings_of_case_argument(argument: str):
    """The DesignSettings of a built-in case name or of a case file (.toml, .json)."""
    from workbench.design import DesignSettings, own_settings

    if is_case_file(argument):
        from static_cases.case_file import load_case_spec

        return own_settings(load_case_spec(argument))
    return DesignSettings(argument)


def serve_settings(args):
    """What ``workbench serve`` shows first: --mesh (a default own case), a case file, or a
    built-in case."""
    from workbench.design import own_settings

    if args.mesh is not None:
        from static_cases.own_body import default_spec

        return own_settings(default_spec(args.mesh, tuple(args.symmetry or "")))
    if args.symmetry is not None:
        raise ValueError("--symmetry belongs to --mesh (a case file names its own planes).")
    return settings_of_case_argument(args.case)


def cmd_serve(args) -> int:
    from workbench.app import start_workbench

    settings = serve_settings(args)
    wb = start_workbench(
        settings.case,
        settings=settings,
        host=args.host,
        port=args.port,
        api_port=args.api_port,
        db=args.db,
        token=args.token,
        sweep_scheduler=args.sweep_scheduler,
    )
    from workbench.access_rules import is_loopback

    host_shown = "localhost" if args.host in ("127.0.0.1", "localhost") else args.host
    viewer_query = "" if is_loopback(args.host) else f"/?token={wb.token}"
    print(
        f"workbench: http://{host_shown}:{wb.viewer_port}{viewer_query}  (case {settings.case})", flush=True
    )
    print(f"REST API:  http://{host_shown}:{wb.api_port}/api  (docs at /docs; runs in {args.db})", flush=True)
    if not is_loopback(args.host):
        print(
            f"API token: {wb.token}  (send 'Authorization: Bearer <token>' to change anything; "
            "the viewer URL above carries it)",
            flush=True,
        )
        print(
            "warning: the token travels unencrypted over plain HTTP; prefer --host 127.0.0.1 "
            "with an SSH tunnel (ssh -L 8080:localhost:8080 ...).",
            file=sys.stderr,
            flush=True,
        )
    stop = threading.Event()
    # Ctrl-C and SIGTERM both end the loop below; setting SIGINT explicitly also covers a
    # process started with SIGINT ignored (a background job of a non-interactive shell).
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    try:
        while not stop.is_set():
            stop.wait(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        print("stopping the workbench ...", file=sys.stderr, flush=True)
        wb.close()
    return 0


def main(argv=None) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s: %(message)s")
    logging.getLogger("solver.streamlines").setLevel(logging.ERROR)
    from workbench.sweep_cli import join_negative_values

    args = build_parser().parse_args(join_negative_values(sys.argv[1:] if argv is None else list(argv)))
    try:
        if args.command == "cases":
            return cmd_cases()
        if args.command == "optimise":
            return cmd_optimise(args)
        if args.command in ("sweep", "sweeps"):
            from workbench.sweep_cli import cmd_sweep, cmd_sweeps

            return cmd_sweep(args) if args.command == "sweep" else cmd_sweeps(args)
        return cmd_serve(args)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
