"""Surface-velocity accuracy of the default (cubic) fit in the max norm, on meshes of kinds the
cases do not use, against the closed-form ellipsoid flow.

References: the exact flow past an ellipsoid (Lamb, Hydrodynamics, 1932, §114:
solver.ellipsoid_flow), so Cp is exact at every point of the surface, and Munk's moment
M/q = 2 Vol (K û) × û with Lamb's added-mass coefficients. The bounds marked "issue 9" are the
targets of that issue (better than APAME and paraBEM on the same meshes); the others are the
measured values (benchmarks/surface_accuracy.py, docs/surface_accuracy_cubic.json) with a
margin. Cp of a panel is compared at its centroid put on the exact surface along the normal.
"""

from __future__ import annotations

import numpy as np
import pytest

from solver.ellipsoid_flow import ellipsoid_surface_flow, munk_moment_over_q, project_onto_ellipsoid
from solver.flow import solve_flow
from solver.forces import force_coefficients
from solver.surface import surface_fields
from solver.verification_meshes import (
    cube_sphere_mesh,
    icosphere_mesh,
    jittered_sphere_mesh,
    latlong_ellipsoid_mesh,
    mixed_sphere_mesh,
)

SPHERE, SPHEROID, TRIAXIAL = (1.0, 1.0, 1.0), (3.0, 0.5, 0.5), (1.5, 1.0, 0.5)

#: kind -> (mesh of level 0, 1, 2 (level 1: about 1000 panels), semi-axes, α, β)
KINDS = {
    "latlong_sphere": (lambda lv: latlong_ellipsoid_mesh(12 * 2**lv, 20 * 2**lv), SPHERE, 0.0, 0.0),
    "cube_sphere": (lambda lv: cube_sphere_mesh((7, 13, 26)[lv]), SPHERE, 0.0, 0.0),
    "icosphere": (lambda lv: icosphere_mesh(lv + 2), SPHERE, 0.0, 0.0),
    "mixed_sphere": (lambda lv: mixed_sphere_mesh((6, 11, 22)[lv]), SPHERE, 0.0, 0.0),
    "jittered_sphere": (lambda lv: jittered_sphere_mesh((7, 13, 26)[lv]), SPHERE, 0.0, 0.0),
    "spheroid_axial": (
        lambda lv: latlong_ellipsoid_mesh(20 * 2**lv, 12 * 2**lv, SPHEROID),
        SPHEROID,
        0.0,
        0.0,
    ),
    "spheroid_10deg": (
        lambda lv: latlong_ellipsoid_mesh(20 * 2**lv, 12 * 2**lv, SPHEROID),
        SPHEROID,
        10.0,
        0.0,
    ),
    "triaxial": (lambda lv: latlong_ellipsoid_mesh(16 * 2**lv, 16 * 2**lv, TRIAXIAL), TRIAXIAL, 10.0, 5.0),
}

#: (max, rms) |ΔCp| bounds on the level-1 meshes
BOUNDS = {
    "latlong_sphere": (0.006, 0.004),  # issue 9 (measured 0.0048, 0.0029)
    "cube_sphere": (0.015, 0.005),  # issue 9 (measured 0.0079, 0.0028)
    "icosphere": (0.018, 0.0035),  # measured 0.0145, 0.0028
    "mixed_sphere": (0.02, 0.0075),  # measured 0.0166, 0.0061
    "jittered_sphere": (0.02, 0.006),  # measured 0.0152, 0.0050
    "spheroid_axial": (0.025, 0.008),  # issue 9, stagnation points included (measured 0.0166, 0.0052)
    "spheroid_10deg": (0.045, 0.007),  # measured 0.0380, 0.0054
    "triaxial": (0.035, 0.006),  # rms: issue 9 (measured 0.0274, 0.0039)
}


def cp_errors(kind: str, level: int, gradient: str = "cubic"):
    make, axes, alpha, beta = KINDS[kind]
    mesh = make(level)
    sol = solve_flow(mesh, alphas_deg=alpha, betas_deg=beta)
    fields = surface_fields(sol, gradient=gradient)
    points = project_onto_ellipsoid(mesh.centroids, mesh.normals, axes)
    _, _, cp_exact = ellipsoid_surface_flow(points, axes, sol.v_inf[0])
    return mesh, sol, fields, np.abs(fields.cp[0] - cp_exact)


@pytest.mark.parametrize("kind", list(BOUNDS))
def test_max_and_rms_cp_errors_on_about_1000_panels(kind):
    mesh, _, _, err = cp_errors(kind, 1)
    assert 900 < mesh.n_panels < 1300
    max_bound, rms_bound = BOUNDS[kind]
    assert err.max() < max_bound, err.max()
    assert np.sqrt(np.mean(err**2)) < rms_bound
    # and the first-order fit on the same mesh is worse in both norms
    _, _, _, err_linear = cp_errors(kind, 1, "linear")
    assert err_linear.max() > err.max() and np.mean(err_linear**2) > np.mean(err**2)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["latlong_sphere", "cube_sphere", "spheroid_axial"])
def test_second_order_in_the_max_norm_on_smooth_regular_meshes(kind):
    """Fitted order of max |ΔCp| against the panel size over three meshes (h halving) ≥ 1.5.
    Measured: 1.86 (lat-long sphere; 3.9 on its pole fans alone), 1.69 (cube sphere), 1.69
    (6:1 spheroid in axial flow, stagnation points included; 3.4 on the pole fans)."""
    h, e_max, e_pole = [], [], []
    for level in (0, 1, 2):
        mesh, _, _, err = cp_errors(kind, level)
        h.append(np.sqrt(mesh.areas.sum() / mesh.n_panels))
        e_max.append(err.max())
        e_pole.append(err[mesh.is_triangle].max() if mesh.is_triangle.any() else np.nan)
    order = np.polyfit(np.log(h), np.log(e_max), 1)[0]
    assert order >= 1.5, (e_max, order)
    if kind != "cube_sphere":
        assert np.polyfit(np.log(h), np.log(e_pole), 1)[0] >= 1.5, e_pole


def test_stagnation_cp_on_the_pole_fans_of_the_slender_spheroid():
    """The 6:1 spheroid in axial flow, 40 × 24: Cp at the panel nearest the stagnation point is
    0.900 exactly; the first-order fit gave 0.750 there (issue 9), the cubic fit within 0.02."""
    mesh, _, fields, err = cp_errors("spheroid_axial", 1)
    points = project_onto_ellipsoid(mesh.centroids, mesh.normals, SPHEROID)
    _, _, cp_exact = ellipsoid_surface_flow(points, SPHEROID, (1.0, 0.0, 0.0))
    i = int(np.argmax(cp_exact))
    assert cp_exact[i] == pytest.approx(0.900, abs=1e-3)
    assert abs(fields.cp[0][i] - cp_exact[i]) < 0.02


@pytest.mark.parametrize(
    "kind, bound",
    [
        # issue 9 asks for 0.2 %: not met, measured 0.37 % (the first-order fit: 1.7 %; the
        # flat-panel integration of the exact Cp alone is off by −0.53 % on this mesh)
        ("spheroid_10deg", 0.005),
        ("triaxial", 0.002),  # measured 0.11 % (first-order fit 0.63 %)
    ],
)
def test_munk_moment_at_incidence_and_sideslip(kind, bound):
    """Reference: M/q = 2 Vol (K û) × û about the centre (Lamb's added masses), the 6:1 spheroid
    at α = 10° (M_y/q = Vol (k2 − k1) sin 2α) and the 3:2:1 ellipsoid at α = 10°, β = 5°."""
    _, axes, _, _ = KINDS[kind]
    mesh, sol, fields, _ = cp_errors(kind, 1)
    f = force_coefficients(mesh, fields.cp[0], (), sol.v_inf[0], 1.0, 1.0, 1.0, (0.0, 0.0, 0.0))
    exact = munk_moment_over_q(axes, sol.v_inf[0])
    assert np.linalg.norm(f.M_over_q - exact) < bound * np.linalg.norm(exact)
