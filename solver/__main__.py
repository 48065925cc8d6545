"""Command line: ``python -m solver analyse MESH [options]``.

Analyse your own geometry: load a mesh (OBJ with quads and groups, STL, PLY), check it,
detect the trailing edges and shed wakes, solve for every freestream from one
factorisation (or, for large meshes, one fast FMM operator: ``--solver``), and print a table of
force and moment coefficients. Bad input prints one line that says what is wrong and exits
with status 2; so does a mesh whose solve would not fit in memory (with the estimate and the
remedy: the fast path, or ``--decimate N``).
With ``--viscous`` (``--nu`` or ``--reynolds``, ``--transition michel|en``, ``--ncrit``,
``--trip``) also the boundary-layer drag estimate (docs/boundary_layer.md section 12).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

SUPPORTED = (".obj", ".stl", ".ply")


class UsageError(ValueError):
    """A problem with the command line itself."""


def _parse_point(text: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z in metres, got {text!r}") from None
    if len(values) != 3 or not all(np.isfinite(values)):
        raise argparse.ArgumentTypeError(f"expected three finite numbers X,Y,Z, got {text!r}")
    return values


def _number(text: str, is_valid: Callable[[float], bool], unreadable: str, invalid: str) -> float:
    """``text`` as a float; ``unreadable`` or ``invalid`` (with the text) when it is not one or
    ``is_valid`` refuses it."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{unreadable}, got {text!r}") from None
    if not is_valid(v):
        raise argparse.ArgumentTypeError(f"{invalid}, got {text!r}")
    return v


def _positive(text: str) -> float:
    message = "expected a positive number"
    return _number(text, lambda v: bool(np.isfinite(v) and v > 0), message, message)


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive whole number, got {text!r}") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive whole number, got {text!r}")
    return v


def _finite(text: str) -> float:
    unreadable, invalid = "expected a number of degrees", "expected a finite number"
    return _number(text, lambda v: bool(np.isfinite(v)), unreadable, invalid)


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 (argparse's own convention), no usage dump
        print(f"error: {message} (see 'python -m solver analyse --help')", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    from .surface import DEFAULT_GRADIENT, GRADIENT_FITS

    parser = _Parser(prog="python -m solver", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    a = sub.add_parser(
        "analyse",
        help="panel-method analysis of a mesh file",
        description="Panel-method analysis of a mesh file.",
    )
    a.add_argument("mesh", help="mesh file (.obj keeps quads and groups; .stl, .ply)")
    a.add_argument(
        "--alpha",
        type=_finite,
        nargs="+",
        default=[0.0],
        metavar="DEG",
        help="incidence angle(s) α in degrees (several: one factorisation)",
    )
    a.add_argument("--beta", type=_finite, default=0.0, metavar="DEG", help="sideslip β [deg]")
    a.add_argument("--speed", type=_positive, default=1.0, metavar="U", help="freestream speed [m/s]")
    a.add_argument(
        "--symmetry",
        choices=["y", "z", "yz"],
        default=None,
        help="symmetry/ground planes: the mesh is the half (quarter) on their positive side",
    )
    a.add_argument(
        "--wake",
        choices=["auto", "none"],
        default="auto",
        help="shed wakes from detected sharp trailing edges (default) or none",
    )
    a.add_argument(
        "--wake-length", type=_positive, default=None, metavar="L", help="wake length [m] (default 30 chords)"
    )
    a.add_argument("--sref", type=_positive, default=None, metavar="S", help="reference area [m²]")
    a.add_argument("--cref", type=_positive, default=None, metavar="C", help="reference chord [m]")
    a.add_argument("--bref", type=_positive, default=None, metavar="B", help="reference span [m]")
    a.add_argument(
        "--moment-ref",
        type=_parse_point,
        default=(0.0, 0.0, 0.0),
        metavar="X,Y,Z",
        help="moment reference point [m]",
    )
    a.add_argument(
        "--gradient",
        choices=list(GRADIENT_FITS),
        default=DEFAULT_GRADIENT,
        help="surface-gradient fit of V, Cp, ∇Cp: second-order cubic (default) or quadratic "
        "polynomial in each panel's tangent frame, or the first-order linear fit",
    )
    a.add_argument(
        "--force-surface",
        choices=["flat", "curved"],
        default="flat",
        help="integrate Cp over the flat panels (default) or over curved patches through the nodes",
    )
    a.add_argument(
        "--repair",
        action="store_true",
        help="repair orientation, weld duplicate nodes, drop degenerate panels",
    )
    v = a.add_argument_group("viscous drag estimate (docs/boundary_layer.md section 12)")
    v.add_argument(
        "--viscous",
        "--drag",
        action="store_true",
        help="boundary layer along surface streamlines: friction, form and total drag",
    )
    nu = v.add_mutually_exclusive_group()
    nu.add_argument(
        "--nu", type=_positive, default=None, metavar="NU", help="kinematic viscosity [m²/s] (air 1.5e-5)"
    )
    nu.add_argument(
        "--reynolds", type=_positive, default=None, metavar="RE", help="Reynolds number U c_ref / ν (sets ν)"
    )
    v.add_argument("--transition", choices=["michel", "en"], default="michel", help="transition model")
    v.add_argument("--ncrit", type=_positive, default=9.0, metavar="N", help="N_crit of the e^N model")
    v.add_argument(
        "--trip", type=float, default=None, metavar="X/L", help="forced transition at x/L in [0, 1]"
    )
    a.add_argument(
        "--solver",
        choices=["auto", "dense", "fmm"],
        default="auto",
        help="dense LU, the fast FMM-accelerated GMRES, or auto (by size and memory; default)",
    )
    a.add_argument(
        "--memory-limit",
        type=_positive,
        default=None,
        metavar="GB",
        help="memory the solve may use (default: what the machine has available now)",
    )
    a.add_argument(
        "--decimate",
        type=_positive_int,
        default=None,
        metavar="N",
        help="coarsen the mesh to about N triangles first (quadric decimation)",
    )
    a.add_argument("--json", type=Path, metavar="OUT.json", help="write coefficients as JSON")
    a.add_argument("--npz", type=Path, metavar="OUT.npz", help="write per-panel arrays")
    a.add_argument("--vtk", type=Path, metavar="OUT.vtu", help="write a VTK file for ParaView")
    return parser


def analyse_file(args) -> dict:
    """Run the analysis; returns the JSON report (and writes the requested files)."""
    from .flow import solve_flow
    from .forces import force_coefficients
    from .mesh_checks import check_mesh
    from .mesh_io import load_mesh
    from .output_paths import check_writable, write_all
    from .surface import build_stencil, surface_fields
    from .vtk import write_vtu
    from .wake import build_wake, detect_trailing_edges

    timings = {}
    t0 = time.perf_counter()
    path = Path(args.mesh)
    if path.suffix.lower() not in SUPPORTED:
        raise UsageError(
            f"unsupported mesh format {path.suffix!r} for {path}; use one of {', '.join(SUPPORTED)}."
        )
    for out, ext in ((args.json, ".json"), (args.npz, ".npz"), (args.vtk, ".vtu")):
        if out is not None and out.suffix.lower() != ext:
            raise UsageError(f"output file {out} should end in {ext}.")
    for out, option in ((args.json, "--json"), (args.npz, "--npz"), (args.vtk, "--vtk")):
        if out is not None:
            check_writable(out, option)  # before the solve, not after it
    symmetry = tuple(args.symmetry) if args.symmetry else ()
    mesh = load_mesh(path)
    if args.decimate is not None:
        from .decimate import decimate

        mesh = decimate(check_mesh(mesh, symmetry, repair=args.repair), args.decimate)
    mesh = check_mesh(mesh, symmetry, repair=args.repair)
    timings["load_s"] = time.perf_counter() - t0

    wake = None
    if args.wake == "auto":
        te = detect_trailing_edges(mesh, freestream_dir=(1.0, 0.0, 0.0))
        if len(te.upper_idx):
            wake = build_wake(mesh, te, length=args.wake_length, symmetry=symmetry)
    # Reference quantities default to the body's own: frontal/planform extents.
    full = mesh.unfolded(symmetry)
    extent = full.nodes.max(axis=0) - full.nodes.min(axis=0)
    c_ref = args.cref or float(extent[0])
    b_ref = args.bref or float(extent[1])
    s_ref = args.sref or float(c_ref * b_ref if wake is not None else extent[1] * extent[2])
    if not (s_ref > 0 and c_ref > 0 and b_ref > 0):
        raise UsageError("the mesh is flat in some direction: give --sref, --cref and --bref.")

    limit = None if args.memory_limit is None else args.memory_limit * 1e9
    sol = solve_flow(
        mesh, args.alpha, args.beta, args.speed, symmetry, wake, solver=args.solver, memory_limit_bytes=limit
    )
    timings.update(sol.timings_s)
    t1 = time.perf_counter()
    fields = surface_fields(sol, build_stencil(mesh, symmetry, wake=wake, gradient=args.gradient))
    timings["post_s"] = time.perf_counter() - t1

    rows = []
    for f in range(sol.n_freestreams):
        forces = force_coefficients(
            mesh,
            fields.cp[f],
            symmetry,
            sol.v_inf[f],
            s_ref,
            c_ref,
            b_ref,
            args.moment_ref,
            surface=args.force_surface,
        )
        rows.append(
            {
                "alpha_deg": float(sol.alphas_deg[f]),
                "beta_deg": float(sol.betas_deg[f]),
                "CL": float(forces.CL),
                "CD": float(forces.CD),
                "CY": float(forces.CY),
                "CF": forces.CF.tolist(),
                "CM": forces.CM.tolist(),
                "F_over_q": forces.F_over_q.tolist(),
                "M_over_q": forces.M_over_q.tolist(),
                "cp_min": float(fields.cp[f].min()),
            }
        )
    viscous = _viscous_estimate(args, mesh, sol, fields, s_ref, c_ref, symmetry)
    _attach_viscous(rows, timings, viscous)
    timings["total_s"] = time.perf_counter() - t0
    report = {
        "n_panels": mesh.n_panels,
        "n_wake_panels": 0 if wake is None else wake.n_panels,
        "symmetry": "".join(symmetry),
        "gradient": args.gradient,
        "force_surface": args.force_surface,
        "reference": {"s_ref": s_ref, "c_ref": c_ref, "b_ref": b_ref, "moment_ref": list(args.moment_ref)},
        "freestreams": rows,
        "timings_s": {k: round(v, 6) if k.endswith("_s") else v for k, v in timings.items()},
    }
    arrays: dict[str, Any] = dict(
        centroids=mesh.centroids,
        normals=mesh.normals,
        areas=mesh.areas,
        mu=sol.mu,
        potential=fields.potential,
        velocity=fields.velocity,
        cp=fields.cp,
        grad_cp=fields.grad_cp,
        alpha_deg=sol.alphas_deg,
        beta_deg=sol.betas_deg,
        **_viscous_arrays(viscous),
    )
    data = {}
    for f in range(sol.n_freestreams):
        tag = "" if sol.n_freestreams == 1 else f"_a{sol.alphas_deg[f]:g}_b{sol.betas_deg[f]:g}"
        data[f"Cp{tag}"] = fields.cp[f]
        data[f"mu{tag}"] = sol.mu[f]
        data[f"velocity{tag}"] = fields.velocity[f]
        data.update(_viscous_vtk_fields(viscous, f, tag))
    write_all(
        [
            (args.json, lambda p: p.write_text(json.dumps(report, indent=2)), "--json"),
            (args.npz, lambda p: np.savez_compressed(p, **arrays), "--npz"),
            (args.vtk, lambda p: write_vtu(p, mesh, data), "--vtk"),
        ]
    )
    return report


#: per-panel boundary-layer fields written to NPZ and VTU: file name -> PanelLayer attribute
_PANEL_FIELDS = {
    "Cf": "cf",
    "theta": "theta",
    "delta_star": "delta_star",
    "H": "shape_factor",
    "bl_state": "state",
}


def _viscous_estimate(args, mesh, sol, fields, s_ref, c_ref, symmetry):
    """(summaries, results) of the boundary-layer drag of every freestream; None without --viscous."""
    from .boundary_layer import ViscousSettings, drag_of_solution

    if not args.viscous:
        return None

    nu = args.nu if args.reynolds is None else float(sol.speed) * c_ref / args.reynolds
    if nu is None:
        raise UsageError("--viscous needs the viscosity: give --nu (air 1.5e-5 m²/s) or --reynolds.")
    settings = ViscousSettings(
        nu_m2_s=nu, transition=args.transition, n_crit=args.ncrit, trip_x_over_l=args.trip
    )
    angles = np.column_stack([sol.alphas_deg, sol.betas_deg])
    return drag_of_solution(
        mesh, fields.velocity, sol.v_inf, angles, settings, s_ref_m2=s_ref, symmetry=symmetry
    )


def _attach_viscous(rows: list, timings: dict, viscous) -> None:
    """Each freestream's row gets its ``viscous`` block; the timings the estimate's time."""
    if viscous is None:
        return
    timings["viscous_s"] = sum(r.timings_s["total_s"] for r in viscous[1])
    for row, summary in zip(rows, viscous[0]):
        row["viscous"] = summary.to_dict()


def _viscous_arrays(viscous) -> dict:
    """(F, N) per-panel boundary-layer arrays for the NPZ file ({} without --viscous)."""
    if viscous is None:
        return {}
    return {k: np.array([getattr(r.panels, a) for r in viscous[1]]) for k, a in _PANEL_FIELDS.items()}


def _viscous_vtk_fields(viscous, f: int, tag: str) -> dict:
    """Freestream f's per-panel boundary-layer fields for the VTU file ({} without --viscous)."""
    if viscous is None:
        return {}
    layer = viscous[1][f].panels
    return {f"{k}{tag}": getattr(layer, a) for k, a in _PANEL_FIELDS.items()}


def print_table(report: dict) -> None:
    print(
        f"{report['n_panels']} panels, {report['n_wake_panels']} wake panels, "
        f"symmetry: {report['symmetry'] or 'none'}; S_ref = {report['reference']['s_ref']:.4g} m²"
    )
    head = f"{'alpha':>7} {'beta':>7}" + "".join(f" {c:>10}" for c in ("CL", "CD", "CY", "Cl", "Cm", "Cn"))
    head += f" {'Cp_min':>8}"
    print(head)
    for r in report["freestreams"]:
        cm = r["CM"]
        print(
            f"{r['alpha_deg']:7.2f} {r['beta_deg']:7.2f} {r['CL']:10.5f} {r['CD']:10.5f} "
            f"{r['CY']:10.5f} {cm[0]:10.5f} {cm[1]:10.5f} {cm[2]:10.5f} {r['cp_min']:8.4f}"
        )
    if any("viscous" in r for r in report["freestreams"]):
        print(
            f"{'alpha':>7} {'beta':>7} {'CD_fric':>10} {'CD_form':>10} {'CD_total':>10} {'laminar':>8}  note"
        )
        for r in report["freestreams"]:
            v = r["viscous"]
            note = "lower bound: separated" if v["is_lower_bound"] else ""
            print(
                f"{r['alpha_deg']:7.2f} {r['beta_deg']:7.2f} {v['cd_friction']:10.5f} {v['cd_form']:10.5f} "
                f"{v['cd_total']:10.5f} {100 * v['laminar_fraction']:7.1f}%  {note}"
            )
    t = report["timings_s"]
    path = t.get("solver", "dense")
    if path == "fmm":
        path += f", GMRES iterations {t['iterations']}, residual {t['residual']:.1e}"
    print(
        f"time: {t['total_s']:.3f} s ({path}; assembly {t.get('assembly_s', 0):.3f}, "
        f"factor {t.get('factor_s', 0):.3f}, solve {t.get('solve_s', 0):.3f}, post {t.get('post_s', 0):.3f})"
    )


def main(argv=None) -> int:
    logging.basicConfig(level=logging.WARNING, format="warning: %(message)s")
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command != "analyse":
        parser.print_help()
        return 2
    try:
        report = analyse_file(args)
    except (ValueError, OSError) as exc:  # MeshError is a ValueError
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print_table(report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
