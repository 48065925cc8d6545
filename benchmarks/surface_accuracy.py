"""Surface-velocity accuracy on meshes of other kinds, against the closed-form ellipsoid flow.

For every mesh kind (solver/verification_meshes.py) and a series of refinements, the flow is
solved on the full body (no symmetry plane) and Cp on every panel is compared with the exact
Cp of the ellipsoid (solver/ellipsoid_flow.py: Lamb §114) at the panel's collocation point put
on the exact surface along the panel normal. Prints JSON with, per kind and mesh:

    n_panels, h (sqrt(area / N)), max_dcp, rms_dcp (plain RMS over the panels),
    max_dcp_pole / max_dcp_away (lat-long meshes: the pole-fan triangles / the rest),
    and per kind the fitted convergence orders (d log err / d log h) of max and rms.

The spheroid at 10° and the triaxial ellipsoid also report the Munk moment M/q about the
centre against 2 Vol (K û) × û, integrated over the flat panels and over the curved patches
(``moment_curved_*``, solver/curved_panels.py), and the spheroid in axial flow its largest
(stagnation) Cp.

    python benchmarks/surface_accuracy.py [--gradient linear|quadratic] [--kinds latlong_sphere ...]
                                          [--levels 0 1 2]

Level 1 is the issue-9 mesh of each kind (about 1000 panels); 0 and 2 halve and double the
panel size.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from solver.ellipsoid_flow import ellipsoid_surface_flow, munk_moment_over_q, project_onto_ellipsoid
from solver.flow import solve_flow
from solver.forces import force_coefficients
from solver.surface import DEFAULT_GRADIENT, GRADIENT_FITS, build_stencil, surface_fields
from solver.verification_meshes import (
    cube_sphere_mesh,
    icosphere_mesh,
    jittered_sphere_mesh,
    latlong_ellipsoid_mesh,
    mixed_sphere_mesh,
)

SPHERE = (1.0, 1.0, 1.0)
SPHEROID = (3.0, 0.5, 0.5)  # 6:1
TRIAXIAL = (1.5, 1.0, 0.5)  # 3:2:1

#: lat-long divisions and cube-face divisions of levels 0, 1, 2 (level 1: the issue's meshes)
SCALE = (1, 2, 4)
CUBE = (7, 13, 26)

#: kind -> (mesh of a level, semi-axes, α [deg], β [deg])
KINDS = {
    "latlong_sphere": (lambda lv: latlong_ellipsoid_mesh(12 * SCALE[lv], 20 * SCALE[lv]), SPHERE, 0.0, 0.0),
    "cube_sphere": (lambda lv: cube_sphere_mesh(CUBE[lv]), SPHERE, 0.0, 0.0),
    "icosphere": (lambda lv: icosphere_mesh(lv + 2), SPHERE, 0.0, 0.0),
    "mixed_sphere": (lambda lv: mixed_sphere_mesh((6, 11, 22)[lv]), SPHERE, 0.0, 0.0),
    "jittered_sphere": (lambda lv: jittered_sphere_mesh(CUBE[lv]), SPHERE, 0.0, 0.0),
    "spheroid_axial": (
        lambda lv: latlong_ellipsoid_mesh(20 * SCALE[lv], 12 * SCALE[lv], SPHEROID),
        SPHEROID,
        0.0,
        0.0,
    ),
    "spheroid_10deg": (
        lambda lv: latlong_ellipsoid_mesh(20 * SCALE[lv], 12 * SCALE[lv], SPHEROID),
        SPHEROID,
        10.0,
        0.0,
    ),
    "triaxial": (
        lambda lv: latlong_ellipsoid_mesh(16 * SCALE[lv], 16 * SCALE[lv], TRIAXIAL),
        TRIAXIAL,
        10.0,
        5.0,
    ),
}
LEVELS = (0, 1, 2)


def fields_for(solution, gradient: str):
    return surface_fields(solution, build_stencil(solution.mesh, (), gradient=gradient))


def measure(kind: str, level: int, gradient: str) -> dict:
    make, axes, alpha, beta = KINDS[kind]
    mesh = make(level)
    t0 = time.perf_counter()
    sol = solve_flow(mesh, alphas_deg=alpha, betas_deg=beta, speed=1.0)
    fields = fields_for(sol, gradient)
    elapsed = time.perf_counter() - t0
    points = project_onto_ellipsoid(mesh.centroids, mesh.normals, axes)
    _, _, cp_exact = ellipsoid_surface_flow(points, axes, sol.v_inf[0])
    err = np.abs(fields.cp[0] - cp_exact)
    out = {
        "n_panels": mesh.n_panels,
        "h": float(np.sqrt(mesh.areas.sum() / mesh.n_panels)),
        "max_dcp": float(err.max()),
        "rms_dcp": float(np.sqrt(np.mean(err**2))),
        "worst_panel_cp": [float(fields.cp[0][err.argmax()]), float(cp_exact[err.argmax()])],
        "time_s": round(elapsed, 3),
    }
    if mesh.is_triangle.any() and not mesh.is_triangle.all() and kind != "mixed_sphere":
        pole = mesh.is_triangle
        out["max_dcp_pole"] = float(err[pole].max())
        out["max_dcp_away"] = float(err[~pole].max())
        out["rms_dcp_away"] = float(np.sqrt(np.mean(err[~pole] ** 2)))
    if kind == "spheroid_axial":
        i = int(np.argmax(cp_exact))
        out["stagnation_cp"] = [float(fields.cp[0][i]), float(cp_exact[i])]
    if kind in ("spheroid_10deg", "triaxial"):
        f = force_coefficients(mesh, fields.cp[0], (), sol.v_inf[0], 1.0, 1.0, 1.0, (0.0, 0.0, 0.0))
        exact = munk_moment_over_q(axes, sol.v_inf[0])
        out["moment_over_q"] = [float(v) for v in f.M_over_q]
        out["munk_over_q"] = [float(v) for v in exact]
        out["moment_rel_err"] = float(np.linalg.norm(f.M_over_q - exact) / np.linalg.norm(exact))
        curved = force_coefficients(
            mesh, fields.cp[0], (), sol.v_inf[0], 1.0, 1.0, 1.0, (0.0, 0.0, 0.0), surface="curved"
        )
        out["moment_curved_rel_err"] = float(np.linalg.norm(curved.M_over_q - exact) / np.linalg.norm(exact))
        if kind == "spheroid_10deg":
            out["moment_y_rel_err"] = float(f.M_over_q[1] / exact[1] - 1.0)
            out["moment_y_curved_rel_err"] = float(curved.M_over_q[1] / exact[1] - 1.0)
    return out


def order(rows: list[dict], key: str) -> float | None:
    if len(rows) < 2:
        return None
    h = np.log([r["h"] for r in rows])
    e = np.log([r[key] for r in rows])
    return float(np.polyfit(h, e, 1)[0])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gradient", choices=list(GRADIENT_FITS), default=DEFAULT_GRADIENT)
    parser.add_argument("--kinds", nargs="+", choices=list(KINDS), default=list(KINDS))
    parser.add_argument("--levels", nargs="+", type=int, choices=LEVELS, default=list(LEVELS))
    args = parser.parse_args(argv)
    report: dict = {"gradient": args.gradient, "kinds": {}}
    for kind in args.kinds:
        rows = [measure(kind, level, args.gradient) for level in sorted(args.levels)]
        entry: dict = {"meshes": rows}
        for key in ("max_dcp", "rms_dcp", "max_dcp_pole", "max_dcp_away"):
            if key in rows[0]:
                entry[f"order_{key}"] = order(rows, key)
        report["kinds"][kind] = entry
        print(f"{kind}: done", file=sys.stderr)
    json.dump(report, sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
