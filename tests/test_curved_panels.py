"""Curved panels (solver/curved_panels.py) and the curved force integration (solver/forces.py)."""

from __future__ import annotations

import numpy as np
import pytest

from solver.curved_panels import curved_panels, side_curvature
from solver.ellipsoid_flow import ellipsoid_surface_flow, munk_moment_over_q, project_onto_ellipsoid
from solver.forces import force_coefficients, integrate_pressure, integrate_pressure_curved
from solver.mesh import PanelMesh
from solver.primitives import sphere_mesh
from solver.verification_meshes import (
    cube_sphere_mesh,
    icosphere_mesh,
    latlong_ellipsoid_mesh,
    mixed_sphere_mesh,
)

SPHEROID = (3.0, 0.5, 0.5)


def _exact_munk_error(n_lat: int, n_lon: int, curved: bool) -> float:
    """Relative error of M_y/q of the exact Cp (Lamb) on the 6:1 spheroid at α = 10°."""
    mesh = latlong_ellipsoid_mesh(n_lat, n_lon, SPHEROID)
    a = np.radians(10.0)
    v = np.array([np.cos(a), 0.0, np.sin(a)])
    exact = munk_moment_over_q(SPHEROID, v)
    if curved:
        cv = curved_panels(mesh)
        q = cv.points.shape[1]
        pts = project_onto_ellipsoid(cv.points.reshape(-1, 3), np.repeat(mesh.normals, q, axis=0), SPHEROID)
        cp = ellipsoid_surface_flow(pts, SPHEROID, v)[2].reshape(-1, q)
        moment = np.sum(np.cross(cv.points, -cp[..., None] * cv.area_vectors), axis=(0, 1))
    else:
        pts = project_onto_ellipsoid(mesh.centroids, mesh.normals, SPHEROID)
        cp = ellipsoid_surface_flow(pts, SPHEROID, v)[2]
        moment = integrate_pressure(cp, mesh.centroids, mesh.normals, mesh.areas)[1]
    return float(moment[1] / exact[1] - 1.0)


def test_exact_pressure_on_the_curved_patches_gives_munks_moment():
    """Reference: Munk's moment M = 2 Vol (K û) × û (Lamb's added masses) of the 6:1 spheroid at
    10°. The exact Cp integrated the flat way misses it by −0.53 % on the 40 × 24 mesh
    (the geometry of flat panels, not the pressure); on the curved patches by −0.016 %, with an
    order of about 4 (measured −0.22 % → −0.016 % from 20 × 12 to 40 × 24)."""
    flat = _exact_munk_error(40, 24, curved=False)
    coarse = _exact_munk_error(20, 12, curved=True)
    fine = _exact_munk_error(40, 24, curved=True)
    assert abs(flat) > 0.004  # what the curved integration is for
    assert abs(fine) < 3e-4
    assert np.log2(abs(coarse) / abs(fine)) > 3.0


@pytest.mark.parametrize(
    "mesh", [cube_sphere_mesh(8), icosphere_mesh(3), mixed_sphere_mesh(8)], ids=["cube", "ico", "mixed"]
)
def test_patches_close_the_sphere_and_give_its_area(mesh):
    """Identity: ∮ n dA = 0 on a closed surface, exact here because neighbouring patches share
    their side curves (a gap would leave a residual of the gap's area); area 4π within the
    patches' O(h⁴) (the flat panels' area is short by O(h²))."""
    cv = curved_panels(mesh)
    total = np.sum(cv.area_vectors, axis=(0, 1))
    assert np.linalg.norm(total) < 1e-12 * cv.areas.sum()
    assert abs(cv.areas.sum() / (4 * np.pi) - 1) < 0.25 * abs(mesh.areas.sum() / (4 * np.pi) - 1)
    assert abs(cv.areas.sum() / (4 * np.pi) - 1) < 2e-4


def test_patches_keep_creases_flat():
    """A cube (every edge a 90° crease): no side may curve, so the patches are the panels."""
    ball = cube_sphere_mesh(4)
    cube = ball.with_nodes(ball.nodes / np.abs(ball.nodes).max(axis=1)[:, None])
    cv = curved_panels(cube)
    assert cv.areas == pytest.approx(cube.areas, rel=1e-12)
    assert np.allclose(np.sum(cv.area_vectors, axis=1), cube.area_vectors, atol=1e-13)


def test_half_body_with_its_image_gives_the_full_body_forces():
    """Identity: a y-symmetric half sphere with its image integrates like the full sphere."""
    half = sphere_mesh(578, half=True)
    full = half.unfolded("y")
    cp_of = lambda m: 1.0 - 2.25 * (1 - (m.centroids[:, 0] / np.linalg.norm(m.centroids, axis=1)) ** 2)  # noqa: E731
    v = np.array([1.0, 0.0, 0.0])
    f_full = force_coefficients(full, cp_of(full), (), v, 1.0, 1.0, 1.0, (0.5, 0.0, 0.2), surface="curved")
    f_half = force_coefficients(half, cp_of(half), "y", v, 1.0, 1.0, 1.0, (0.5, 0.0, 0.2), surface="curved")
    # to rounding (the welded plane nodes differ by ~1e-17 m; ∫|Cp| dA ≈ 10 m²)
    assert np.allclose(f_half.F_over_q, f_full.F_over_q, atol=1e-9)
    assert np.allclose(f_half.M_over_q, f_full.M_over_q, atol=1e-9)


def test_side_curve_is_the_circle_to_second_order():
    """A side of a circle of radius 1 between normals 20° apart: the quadratic's midpoint lies
    on the circle to O(θ⁴) (the flat chord misses by the sagitta 1 − cos 10° = 0.015)."""
    t = np.radians(20.0)
    xa, xb = np.array([1.0, 0.0, 0.0]), np.array([np.cos(t), np.sin(t), 0.0])
    c = side_curvature(xa, xb, xa, xb)
    mid = xa + 0.5 * (xb - xa - c) + 0.25 * c
    assert abs(np.linalg.norm(mid) - 1.0) < 2e-4


def test_bad_input_is_refused():
    mesh = PanelMesh(np.eye(3), np.array([[0, 1, 2, -1]]))
    with pytest.raises(ValueError, match="one value per panel"):
        integrate_pressure_curved(np.zeros(2), curved_panels(mesh))
    with pytest.raises(ValueError, match="surface must be one of"):
        force_coefficients(mesh, np.zeros(1), (), (1.0, 0.0, 0.0), 1.0, 1.0, 1.0, surface="bent")
