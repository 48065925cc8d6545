"""The sphere family against closed-form potential flow (docs/theory.md section 10, dissertation 4.1).

References: the exact flow past a sphere (dissertation Eqs. 4.1–4.2,
Φ = U cos θ (r + R³/2r²), V_θ = −U sin θ (1 + R³/2r³), so on r = R: Φ = 1.5 U x,
|V| = 1.5 U sin θ, Cp = 1 − 9/4 sin²θ), the area-weighted relative errors of Eqs. 4.3–4.4 (which
the dissertation reports ∝ 1/N, Fig. 4.1a), d'Alembert's paradox (zero force on a closed body),
and Munk's moment on a prolate spheroid, M/q = Vol (k2 − k1) sin 2α with Lamb's added-mass
factors (Lamb, Hydrodynamics, 1932, §114).
"""

from __future__ import annotations

import numpy as np
import pytest

from solver.flow import solve_flow
from solver.forces import force_coefficients
from solver.primitives import sphere_mesh
from solver.surface import build_stencil, surface_fields

# The convergence claims of the first-order fit (the dissertation's Eq. 3.23 and Fig. 4.1a)
# are tested with gradient="linear"; the default second-order fit is verified on these and
# other meshes in tests/test_surface_accuracy.py.

SERIES = (200, 578, 1150, 2000)  # half-sphere panel counts (the mesh rounds them to 2 m²)


def _exact_on_sphere(centroids, speed=1.0):
    """Eqs. 4.1–4.2 at the centroids (r, θ), R = 1, V∞ = U e_x: Φ, |V_θ|, Cp at r, and θ."""
    r = np.linalg.norm(centroids, axis=1)
    cos = centroids[:, 0] / r
    sin = np.sqrt(1.0 - cos**2)
    phi = speed * cos * (r + 0.5 / r**2)
    v = speed * sin * (1.0 + 0.5 / r**3)
    cp = 1.0 - 2.25 * sin**2
    return phi, v, cp, cos


def _relative_error(areas, computed, exact):
    """Eqs. 4.3–4.4: Σ S |computed − exact| / Σ S |exact|."""
    return np.sum(areas * np.abs(computed - exact)) / np.sum(areas * np.abs(exact))


@pytest.fixture(scope="module")
def series():
    out = []
    for n in SERIES:
        mesh = sphere_mesh(n)
        sol = solve_flow(mesh, alphas_deg=0.0, speed=2.0, symmetry="y")
        out.append((mesh, sol, surface_fields(sol, gradient="linear")))
    return out


def test_sphere_errors_fall_like_one_over_n(series):
    """Eqs. 4.3–4.4 (and the same measure for Cp and ∇Cp) fall ∝ 1/N: fitted log–log slope ≈ −1.

    Measured (U = 2, panels 200, 578, 1152, 2048): e_Φ 8.1e-3 → 7.6e-4, e_|V| 1.3e-2 → 1.2e-3,
    slopes −1.02 and −1.03; e_Cp slope −0.95; e_∇Cp slope −1.00."""
    u = 2.0
    ns, e_phi, e_v, e_cp, e_gcp = [], [], [], [], []
    for mesh, _sol, fields in series:
        phi, v, cp, cos = _exact_on_sphere(mesh.centroids, u)
        s = mesh.areas
        ns.append(mesh.n_panels)
        e_phi.append(_relative_error(s, fields.potential[0], phi))
        e_v.append(_relative_error(s, fields.speed[0], v))
        e_cp.append(_relative_error(s, fields.cp[0], cp))
        # ∇Cp on the unit sphere: Cp = −5/4 + 9/4 x² → ∇_s Cp = 9/2 x P e_x (P: panel plane)
        n = mesh.normals
        pe = np.array([1.0, 0, 0]) - n[:, :1] * n
        g_exact = 4.5 * cos[:, None] * pe
        err = np.linalg.norm(fields.grad_cp[0] - g_exact, axis=1)
        e_gcp.append(np.sum(s * err) / np.sum(s * np.linalg.norm(g_exact, axis=1)))
    for errors in (e_phi, e_v, e_cp, e_gcp):
        slope = np.polyfit(np.log(ns), np.log(errors), 1)[0]
        assert -1.2 < slope < -0.8, (errors, slope)
        assert np.all(np.diff(errors) < 0)
    # Φ = −μ (docs/theory.md 2): μ = −1.5 U x to within the 1/N discretisation error
    assert e_phi[1] < 5e-3 and e_v[1] < 1e-2


def test_streamwise_gradient_on_the_sphere(series):
    """Reference: s ∥ P e_x, so ∇∥Cp = 9/2 x sin θ (< 0 upstream: favourable) and ∇⊥Cp = 0 by
    the flow's axial symmetry; pole triangles (stagnation) are finite, unit, tangential."""
    mesh, _, fields = series[1]
    _, _, _, cos = _exact_on_sphere(mesh.centroids)
    sin = np.sqrt(1 - cos**2)
    exact = 4.5 * cos * sin
    assert _relative_error(mesh.areas, fields.grad_cp_streamwise[0], exact) < 1e-2
    assert np.max(np.abs(fields.grad_cp_transverse[0])) < 1e-9
    tri = mesh.is_triangle
    assert tri.sum() == 2 * 17
    for arr in (
        fields.velocity,
        fields.cp,
        fields.grad_cp,
        fields.streamwise,
        fields.transverse,
        fields.grad_cp_streamwise,
        fields.grad_cp_transverse,
    ):
        assert np.all(np.isfinite(arr))
    s = fields.streamwise[0][tri]
    np.testing.assert_allclose(np.linalg.norm(s, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(np.sum(s * mesh.normals[tri], axis=1), 0.0, atol=1e-14)
    assert np.all(s[:, 0] > 0)  # flow leaves the front stagnation point and reaches the rear one
    # the stagnation-point speed is small: |V| ≤ 2.5 × its exact value there (a one-sided
    # linear fit on the pole fan evaluates the slope half-way to the next ring: O(h) there)
    v_exact = 3.0 * sin[tri]
    assert np.all(fields.speed[0][tri] < 2.5 * v_exact)


def test_full_sphere_equals_half_sphere_with_symmetry():
    """docs/theory.md section 3: the half sphere with its y-image equals the unfolded full sphere
    (μ and Cp on the matching panels to ~1e-10), the stencils match neighbour for neighbour."""
    half = sphere_mesh(578)
    full = half.unfolded("y")  # panels 0..N-1 are the half, N..2N-1 its mirror image
    n = half.n_panels
    sol_h = solve_flow(half, alphas_deg=(0.0, 7.0), symmetry="y")
    sol_f = solve_flow(full, alphas_deg=(0.0, 7.0))
    f_h, f_f = surface_fields(sol_h), surface_fields(sol_f)
    np.testing.assert_allclose(sol_f.mu[:, :n], sol_h.mu, rtol=0, atol=1e-10)
    np.testing.assert_allclose(sol_f.mu[:, n:], sol_h.mu, rtol=0, atol=1e-10)
    np.testing.assert_allclose(f_f.cp[:, :n], f_h.cp, rtol=0, atol=1e-10)
    np.testing.assert_allclose(f_f.cp[:, n:], f_h.cp, rtol=0, atol=1e-10)
    np.testing.assert_allclose(f_f.grad_cp[:, :n], f_h.grad_cp, rtol=0, atol=1e-9)
    np.testing.assert_allclose(f_f.grad_cp_streamwise[:, n:], f_h.grad_cp_streamwise, atol=1e-9)


def test_two_freestreams_at_once_equal_separate_solves():
    """One factorisation, two right-hand sides (docs/theory.md 2): every field equals its own solve."""
    mesh = sphere_mesh(200)
    both = surface_fields(solve_flow(mesh, alphas_deg=(0.0, 12.0), speed=3.0, symmetry="y"))
    for k, alpha in enumerate((0.0, 12.0)):
        one = surface_fields(solve_flow(mesh, alphas_deg=alpha, speed=3.0, symmetry="y"))
        for name in (
            "potential",
            "velocity",
            "cp",
            "grad_cp",
            "streamwise",
            "grad_cp_streamwise",
            "grad_cp_transverse",
        ):
            np.testing.assert_allclose(
                getattr(both, name)[k], getattr(one, name)[0], rtol=0, atol=1e-11, err_msg=name
            )


@pytest.mark.parametrize("axes", [(1.0, 1.0, 1.0), (2.0, 1.0, 0.5)])
def test_dalembert_on_centrally_symmetric_meshes(axes):
    """Reference: d'Alembert. The UV sphere and the ellipsoid scaled from it are symmetric under
    r → −r, and so is the discrete Cp (Φ odd, V even), so the force vanishes to round-off at
    any incidence, while the ellipsoid's (Munk) moment does not."""
    base = sphere_mesh(578)
    mesh = base.with_nodes(base.nodes * np.array(axes))
    sol = solve_flow(mesh, alphas_deg=(0.0, 10.0), symmetry="y")
    fields = surface_fields(sol)
    wetted = 2 * mesh.areas.sum()
    for k in range(2):
        f = force_coefficients(mesh, fields.cp[k], "y", sol.v_inf[k], wetted, 1.0, 1.0)
        assert np.max(np.abs(f.CF)) < 1e-13


@pytest.mark.parametrize("gradient", ["linear", "cubic"])
def test_dalembert_on_an_egg_scales_with_the_discretisation(gradient):
    """Reference: d'Alembert on a body without fore–aft symmetry (an egg: the sphere stretched to
    1.5 in x with its section scaled by 1 + x/4): |F|/(q S_wet) → 0 as N grows, fitted order
    about −1 (measured at 200, 578, 1152 panels: 6.5e-4, 2.9e-4, 1.6e-4, slope −0.81 with the
    linear fit; 3.1e-4, 1.3e-4, 7.6e-5, slope −0.80 with the cubic one)."""
    ns, residual = [], []
    for n in (200, 578, 1150):
        base = sphere_mesh(n)
        x = base.nodes
        scale = 1.0 + 0.25 * x[:, :1]
        egg = base.with_nodes(np.c_[1.5 * x[:, 0], x[:, 1:] * scale])
        sol = solve_flow(egg, alphas_deg=(0.0, 10.0), symmetry="y")
        fields = surface_fields(sol, gradient=gradient)
        wetted = 2 * egg.areas.sum()
        worst = 0.0
        for k in range(2):
            f = force_coefficients(egg, fields.cp[k], "y", sol.v_inf[k], wetted, 1.0, 1.0)
            worst = max(worst, float(np.linalg.norm(f.CF)))
        ns.append(egg.n_panels)
        residual.append(worst)
    slope = np.polyfit(np.log(ns), np.log(residual), 1)[0]
    assert -1.4 < slope < -0.7, (residual, slope)
    assert residual[-1] < 0.3 / ns[-1]


@pytest.mark.parametrize("gradient", ["linear", "cubic"])
def test_munk_moment_of_a_prolate_spheroid(gradient):
    """Reference: Munk's moment M/q = Vol (k2 − k1) sin 2α on a 2:1 prolate spheroid (Lamb §114:
    k1 = α0/(2 − α0), k2 = β0/(2 − β0)); positive = nose up (x downstream, z up), so it is
    destabilising. The error falls like 1/N or faster (fitted); measured 2.5 % at 200 and
    0.41 % at 1152 panels with the linear fit (slope −1.0), 0.30 %, 0.056 %, 0.026 % at 200,
    578, 1152 with the cubic one (slope −1.4)."""
    e = np.sqrt(1 - 0.25)
    log_term = np.log((1 + e) / (1 - e))
    a0 = 2 * (1 - e**2) / e**3 * (0.5 * log_term - e)
    b0 = 1 / e**2 - (1 - e**2) / (2 * e**3) * log_term
    k1, k2 = a0 / (2 - a0), b0 / (2 - b0)
    alpha = np.radians(10.0)
    munk = (4.0 / 3.0) * np.pi * 2.0 * (k2 - k1) * np.sin(2 * alpha)
    ns, errors = [], []
    for n in (200, 578, 1150):
        base = sphere_mesh(n)
        spheroid = base.with_nodes(base.nodes * np.array([2.0, 1.0, 1.0]))
        sol = solve_flow(spheroid, alphas_deg=10.0, symmetry="y")
        cp = surface_fields(sol, gradient=gradient).cp[0]
        f = force_coefficients(spheroid, cp, "y", sol.v_inf[0], 4.0, 2.0, 1.0, (0.3, 0.0, 0.1))
        assert abs(f.M_over_q[0]) < 1e-12 and abs(f.M_over_q[2]) < 1e-12
        assert np.isclose(f.CM[1], f.M_over_q[1] / (4.0 * 2.0))
        ns.append(spheroid.n_panels)
        errors.append(abs(f.M_over_q[1] / munk - 1))
    slope = np.polyfit(np.log(ns), np.log(errors), 1)[0]
    if gradient == "linear":
        assert errors[-1] < 6e-3
        assert -1.3 < slope < -0.8, (errors, slope)
    else:
        assert errors[-1] < 5e-4
        assert slope < -1.1, (errors, slope)


def test_stencil_is_reusable_across_shapes():
    """The first-order stencil depends on the topology only: the one built on the sphere serves
    the spheroid scaled from it, giving the same fields as a freshly built one. (The
    second-order fits also keep choices made on the original geometry, e.g. the nearest
    neighbours of a pole fan; they too stay fixed while the shape changes.)"""
    base = sphere_mesh(200)
    spheroid = base.with_nodes(base.nodes * np.array([2.0, 1.0, 1.0]))
    sol = solve_flow(spheroid, alphas_deg=5.0, symmetry="y")
    reused = surface_fields(sol, build_stencil(base, "y", gradient="linear"))
    fresh = surface_fields(sol, gradient="linear")
    np.testing.assert_array_equal(fresh.stencil.neighbour_idx, reused.stencil.neighbour_idx)
    np.testing.assert_allclose(reused.grad_cp, fresh.grad_cp, rtol=0, atol=1e-14)
