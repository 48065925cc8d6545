"""The closed-form ellipsoid flow and the verification meshes it is compared on.

References: Lamb, Hydrodynamics (1932) §114 — α1 + α2 + α3 = 2; the sphere (α = 2/3, Φ = 1.5 U x
on the surface, the dissertation's Eq. 4.1); the prolate spheroid's closed forms
α0 = 2(1 − e²)/e³ (½ ln((1 + e)/(1 − e)) − e), β0 = 1/e² − (1 − e²)/(2e³) ln((1 + e)/(1 − e));
the surface velocity is tangential; meshes are closed (every edge shared by two panels),
oriented outwards and have their nodes on the exact surface.
"""

from __future__ import annotations

import numpy as np
import pytest

from solver.ellipsoid_flow import (
    added_mass_coefficients,
    ellipsoid_surface_flow,
    lamb_alphas,
    munk_moment_over_q,
    project_onto_ellipsoid,
    surface_potential_gradient,
)
from solver.verification_meshes import (
    cube_sphere_mesh,
    ellipsoid_mesh_from_sphere,
    icosphere_mesh,
    jittered_sphere_mesh,
    latlong_ellipsoid_mesh,
    mixed_sphere_mesh,
)


def test_lamb_coefficients():
    np.testing.assert_allclose(lamb_alphas((1, 1, 1)), 2 / 3, rtol=1e-13)
    np.testing.assert_allclose(surface_potential_gradient((2, 2, 2), (3.0, 0, 0)), (4.5, 0, 0), rtol=1e-13)
    for axes in ((1.5, 1.0, 0.5), (3.0, 0.5, 0.5), (0.4, 2.0, 1.0)):
        assert lamb_alphas(axes).sum() == pytest.approx(2.0, abs=1e-12)
    e = np.sqrt(1 - 0.25)
    log_term = np.log((1 + e) / (1 - e))
    a0 = 2 * (1 - e**2) / e**3 * (0.5 * log_term - e)
    b0 = 1 / e**2 - (1 - e**2) / (2 * e**3) * log_term
    np.testing.assert_allclose(lamb_alphas((2, 1, 1)), (a0, b0, b0), rtol=1e-12)
    np.testing.assert_allclose(added_mass_coefficients((2, 1, 1))[0], a0 / (2 - a0), rtol=1e-12)
    alpha = np.radians(10.0)
    k1, k2 = a0 / (2 - a0), b0 / (2 - b0)
    m = munk_moment_over_q((2, 1, 1), (np.cos(alpha), 0.0, np.sin(alpha)))
    np.testing.assert_allclose(m, (0, 4 / 3 * np.pi * 2 * (k2 - k1) * np.sin(2 * alpha), 0), atol=1e-14)
    with pytest.raises(ValueError, match="semi-axes"):
        lamb_alphas((1, -1, 1))
    with pytest.raises(ValueError, match="misses"):
        project_onto_ellipsoid([[3.0, 0, 0]], [[0, 1.0, 0]], (1, 1, 1))


def test_surface_flow_is_tangential_and_the_sphere_is_eq_4_1():
    axes = (1.5, 1.0, 0.5)
    rng = np.random.default_rng(0)
    inside = 0.9 * rng.uniform(-1, 1, size=(50, 3)) * np.asarray(axes) / np.sqrt(3)
    p = project_onto_ellipsoid(inside, rng.normal(size=(50, 3)), axes)
    np.testing.assert_allclose(np.sum((p / axes) ** 2, axis=1), 1.0, atol=1e-12)
    _, v, _ = ellipsoid_surface_flow(p, axes, (0.9, 0.2, 0.3))
    nu = p / np.asarray(axes) ** 2
    assert np.max(np.abs(np.sum(v * nu, axis=1))) < 1e-12
    x = p / np.linalg.norm(p, axis=1)[:, None]
    phi, _, cp = ellipsoid_surface_flow(x, (1, 1, 1), (2.0, 0, 0))
    np.testing.assert_allclose(phi, 3.0 * x[:, 0], atol=1e-12)
    np.testing.assert_allclose(cp, 1 - 2.25 * (1 - x[:, 0] ** 2), atol=1e-12)


@pytest.mark.parametrize(
    "mesh, axes, n_panels",
    [
        (latlong_ellipsoid_mesh(24, 40), (1, 1, 1), 960),
        (latlong_ellipsoid_mesh(40, 24, (3, 0.5, 0.5)), (3, 0.5, 0.5), 960),
        (cube_sphere_mesh(13), (1, 1, 1), 1014),
        (icosphere_mesh(3), (1, 1, 1), 1280),
        (mixed_sphere_mesh(11), (1, 1, 1), 972),
        (jittered_sphere_mesh(13), (1, 1, 1), 1014),
        (ellipsoid_mesh_from_sphere(cube_sphere_mesh(5), (1.5, 1, 0.5)), (1.5, 1, 0.5), 150),
    ],
    ids=["latlong", "spheroid", "cube", "icosphere", "mixed", "jittered", "stretched"],
)
def test_verification_meshes_are_closed_outward_and_on_the_surface(mesh, axes, n_panels):
    assert mesh.n_panels == n_panels
    assert np.all(mesh.edge_panel_counts == 2)
    np.testing.assert_allclose(np.sum((mesh.nodes / axes) ** 2, axis=1), 1.0, atol=1e-12)
    assert np.all(np.sum(mesh.normals * mesh.centroids, axis=1) > 0)
    if axes == (1, 1, 1):  # an inscribed polyhedron: slightly less than 4π
        assert 0.98 * 4 * np.pi < np.sum(mesh.areas) < 4 * np.pi
