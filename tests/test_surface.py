"""Least-squares surface gradients, stencils and pressure forces (solver.surface, solver.forces).

The fit tests here are those of the first-order fit (``gradient="linear"``, Eq. 3.23); the
second-order fits have theirs in tests/test_polynomial_fit.py and tests/test_surface_accuracy.py.

References: docs/theory.md section 5 (the weighted least-squares fit in the panel plane, Eq. 3.23),
section 3 (images), exactness of a linear fit for linear data on flat stencils, the divergence
theorem (buoyancy of a linear pressure field: Archimedes), and complex-step derivatives against
central differences.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest

from solver.flow import FlowSolution
from solver.forces import force_coefficients, integrate_pressure, wind_axes
from solver.mesh import PanelMesh, merge_meshes
from solver.primitives import sphere_mesh
from solver.surface import (
    LEVEL_ANY_ANGLE,
    LEVEL_EDGE,
    LEVEL_VERTEX,
    Stencil,
    build_stencil,
    fields_from_potential,
    gradient_operator,
    gradient_weights,
    panel_geometry,
    surface_fields,
    surface_gradient,
)


# --- test meshes ---------------------------------------------------------------------------
def _oriented(nodes, panels, outward_from):
    """A mesh whose normals point away from ``outward_from`` (flipping panel by panel)."""
    mesh = PanelMesh(nodes, panels)
    bad = np.sum(mesh.normals * (mesh.centroids - outward_from), axis=1) < 0
    p = mesh.panels.copy()
    p[bad] = np.where(mesh.is_triangle[bad, None], p[bad][:, [0, 2, 1, 3]], p[bad][:, [0, 3, 2, 1]])
    return PanelMesh(nodes, p)


def box_mesh(lo, hi, n, drop=()):
    """Closed box [lo, hi] with n × n quads per face; faces named "x-", "x+", ... can be dropped."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    parts = []
    for k in range(3):
        i, j = [a for a in range(3) if a != k]
        for side, val in (("-", lo[k]), ("+", hi[k])):
            if f"{'xyz'[k]}{side}" in drop:
                continue
            u = np.linspace(lo[i], hi[i], n + 1)
            v = np.linspace(lo[j], hi[j], n + 1)
            uu, vv = np.meshgrid(u, v, indexing="ij")
            nodes = np.zeros((n + 1, n + 1, 3))
            nodes[..., i], nodes[..., j], nodes[..., k] = uu, vv, val
            idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
            quads = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1).reshape(-1, 4)
            parts.append(_oriented(nodes.reshape(-1, 3), quads, 0.5 * (lo + hi)))
    return merge_meshes(parts, weld_tol=1e-9)


def flat_mesh(seed=0, n=6):
    """An irregular planar sheet in a tilted plane: jittered quads, some split into triangles."""
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 0.7, n + 1), indexing="ij")
    uv = np.stack([u, v], axis=-1)
    uv[1:-1, 1:-1] += rng.uniform(-0.25, 0.25, (n - 1, n - 1, 2)) * np.array([1 / n, 0.7 / n])
    t1, t2 = np.array([1.0, 0.3, -0.4]), np.array([0.2, -0.5, 0.9])
    nodes = 0.3 + uv[..., :1] * t1 + uv[..., 1:] * t2
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    panels = []
    for a in range(n):
        for b in range(n):
            q = [idx[a, b], idx[a + 1, b], idx[a + 1, b + 1], idx[a, b + 1]]
            if (a + 2 * b) % 3 == 0:
                panels += [[q[0], q[1], q[2], -1], [q[0], q[2], q[3], -1]]
            else:
                panels.append(q)
    return PanelMesh(nodes.reshape(-1, 3), np.array(panels))


def half_tube(nx=8, n_phi=12, length=3.0):
    """Open half cylinder of radius 1 about the x axis, y >= 0 (its long edges on y = 0)."""
    x = np.linspace(0.0, length, nx + 1)
    phi = np.linspace(-0.5 * np.pi, 0.5 * np.pi, n_phi + 1)
    xx, pp = np.meshgrid(x, phi, indexing="ij")
    nodes = np.stack([xx, np.cos(pp), np.sin(pp)], axis=-1).reshape(-1, 3)
    nodes[np.abs(nodes[:, 1]) < 1e-12, 1] = 0.0
    idx = np.arange((nx + 1) * (n_phi + 1)).reshape(nx + 1, n_phi + 1)
    quads = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    mesh = PanelMesh(nodes, quads)
    axis_pt = np.c_[mesh.centroids[:, 0], np.zeros((mesh.n_panels, 2))]
    if np.mean(np.sum(mesh.normals * (mesh.centroids - axis_pt), axis=1)) < 0:
        mesh = PanelMesh(nodes, quads[:, [0, 3, 2, 1]])
    return mesh


def _tangential(a, normals):
    """(N, 3): the projection of the constant vector a onto each panel plane."""
    return a - (normals @ a)[:, None] * normals


# --- panel geometry ------------------------------------------------------------------------
@pytest.mark.parametrize("mesh", [sphere_mesh(200), flat_mesh(), box_mesh([0, 0, 0], [1, 2, 3], 2)])
def test_panel_geometry_equals_panel_mesh(mesh):
    """Reference: PanelMesh's centroids, normals and areas (same formulas, docs/theory.md 2)."""
    c, n, a = panel_geometry(mesh.corners, mesh.is_triangle)
    np.testing.assert_allclose(c, mesh.centroids, rtol=0, atol=1e-14)
    np.testing.assert_allclose(n, mesh.normals, rtol=0, atol=1e-14)
    np.testing.assert_allclose(a, mesh.areas, rtol=1e-14, atol=0)
    # A triangle's fourth corner is ignored whatever it holds.
    corners = mesh.corners.copy()
    corners[mesh.is_triangle, 3] = 99.0
    c2, n2, a2 = panel_geometry(corners, mesh.is_triangle)
    np.testing.assert_array_equal(c2, c)
    np.testing.assert_array_equal(a2, a)


def _complex_step_vs_central(fun, x0, dx, h_fd=1e-6):
    cs = fun(x0 + 1e-30j * dx).imag / 1e-30
    fd = (fun(x0 + h_fd * dx) - fun(x0 - h_fd * dx)) / (2 * h_fd)
    return cs, fd


def test_complex_step_of_geometry_and_weights_matches_central_differences():
    """Reference: central differences. The chain nodes → panel_geometry → gradient_weights →
    Cp, ∇Cp → F/q, M/q is analytic (no abs/norm/conjugation), so its complex step is exact."""
    mesh = sphere_mesh(200)
    stencil = build_stencil(mesh, "y", gradient="linear")  # includes image neighbours
    dx = np.random.default_rng(1).standard_normal(mesh.nodes.shape)
    v_inf = np.array([[1.0, 0.0, 0.0]])

    def geometry(x):
        c, n, a = panel_geometry(x[mesh.corner_idx], mesh.is_triangle)
        return np.concatenate([c.ravel(), n.ravel(), a])

    def weights(x):
        c, n, _ = panel_geometry(x[mesh.corner_idx], mesh.is_triangle)
        return gradient_weights(c, n, stencil).ravel()

    def chain(x):
        c, n, a = panel_geometry(x[mesh.corner_idx], mesh.is_triangle)
        phi = 1.5 * c[:, 0] + 0.3 * c[:, 2] ** 2  # any smooth surface potential
        f = fields_from_potential(phi[None], c, n, v_inf, stencil)
        force, moment = integrate_pressure(f.cp[0], c, n, a, "y", (0.1, 0.0, 0.2))
        return np.concatenate(
            [f.cp.ravel(), f.grad_cp_streamwise.ravel(), f.grad_cp_transverse.ravel(), force, moment]
        )

    for fun in (geometry, weights, chain):
        cs, fd = _complex_step_vs_central(fun, mesh.nodes, dx)
        assert np.max(np.abs(cs)) > 0
        np.testing.assert_allclose(cs, fd, rtol=0, atol=1e-7 * np.max(np.abs(cs)))


# --- the fit -------------------------------------------------------------------------------
def test_weights_equal_the_two_by_two_fit_of_method_md():
    """Reference: docs/theory.md section 5's 2×2 normal equations in the panel frame (e1, e2)."""
    mesh = sphere_mesh(200)
    stencil = build_stencil(mesh, "y", gradient="linear")
    w3 = gradient_weights(mesh.centroids, mesh.normals, stencil)
    e1, e2 = mesh.frames[:, 0], mesh.frames[:, 1]
    mask = stencil.is_neighbour
    safe = np.where(mask, stencil.neighbour_idx, 0)
    d = stencil.neighbour_signs * mesh.centroids[safe] - mesh.centroids[:, None]
    w = np.where(mask, 1 / np.where(mask, np.sum(d * d, -1), 1), 0)
    x, y = np.einsum("nkj,nj->nk", d, e1), np.einsum("nkj,nj->nk", d, e2)
    lhs = np.stack(
        [
            np.stack([np.sum(w * x * x, 1), np.sum(w * x * y, 1)], -1),
            np.stack([np.sum(w * x * y, 1), np.sum(w * y * y, 1)], -1),
        ],
        -2,
    )
    rhs = np.stack([w * x, w * y], -1)  # (N, K, 2): coefficients of (f_k − f_i)
    coef = np.linalg.solve(lhs[:, None], rhs[..., None])[..., 0]
    w2 = coef[..., :1] * e1[:, None] + coef[..., 1:] * e2[:, None]
    np.testing.assert_allclose(w3, w2, rtol=0, atol=1e-10 * np.abs(w2).max())
    # tangential: W·n = 0
    assert np.max(np.abs(np.einsum("nka,na->nk", w3, mesh.normals))) < 1e-12 * np.abs(w3).max()


def test_linear_field_exact_on_an_irregular_flat_mesh():
    """Reference: a linear fit reproduces linear data exactly when the stencil is coplanar
    (any a: the gradient is its tangential projection), including the widened corner stencils
    and triangles of an open irregular sheet."""
    mesh = flat_mesh()
    stencil = build_stencil(mesh, gradient="linear")
    assert np.any(stencil.levels > LEVEL_EDGE)  # the sheet's corners needed widening
    assert np.all(stencil.is_well_conditioned)
    w = gradient_weights(mesh.centroids, mesh.normals, stencil)
    a = np.array([0.7, -1.3, 2.1])
    g = surface_gradient(mesh.centroids @ a + 4.0, w, stencil)
    np.testing.assert_allclose(g, _tangential(a, mesh.normals), rtol=0, atol=1e-11)


def test_linear_field_exact_on_every_face_of_a_box_corners_included():
    """Reference: as above, face by face: the 60° rule keeps each stencil on its own face, so
    the fit is coplanar and exact even for the corner panels that need vertex neighbours."""
    mesh = box_mesh([-1, -0.5, 0.2], [1.5, 0.5, 1.0], 3)
    stencil = build_stencil(mesh, gradient="linear")
    assert np.all(stencil.is_well_conditioned)
    assert np.sum(stencil.levels == LEVEL_VERTEX) == 24  # 4 corner panels on each of 6 faces
    mask = stencil.is_neighbour
    nbr_normals = mesh.normals[np.where(mask, stencil.neighbour_idx, 0)]
    cos = np.einsum("nkj,nj->nk", nbr_normals, mesh.normals)
    assert np.all(cos[mask] > 0.999)  # never across a sharp edge
    w = gradient_weights(mesh.centroids, mesh.normals, stencil)
    a = np.array([-0.4, 2.0, 0.9])
    g = surface_gradient(mesh.centroids @ a, w, stencil)
    np.testing.assert_allclose(g, _tangential(a, mesh.normals), rtol=0, atol=1e-11)


def test_linear_field_exact_on_a_curved_mesh_with_images():
    """Reference: on a cylinder, f = a·x with a along the axis has a·n = 0 on every panel, so the
    offsets' normal parts carry no data and the fit is exact although the mesh is curved; the
    half tube uses its y-images (f is symmetric under y → −y)."""
    mesh = half_tube()
    stencil = build_stencil(mesh, "y", gradient="linear")
    on_plane = np.any(stencil.neighbour_signs[..., 1] < 0, axis=1)
    assert on_plane.sum() == 2 * 8  # the panels along both long edges see their own images
    w = gradient_weights(mesh.centroids, mesh.normals, stencil)
    a = np.array([2.5, 0.0, 0.0])
    g = surface_gradient(mesh.centroids @ a - 1.0, w, stencil)
    np.testing.assert_allclose(g, _tangential(a, mesh.normals), rtol=0, atol=1e-11)


def test_linear_field_on_a_sphere_is_consistent_to_second_order():
    """Reference: the theory's fit projects the offsets into the panel plane, so for f = a·x on a
    curved mesh the normal offsets (≈ κ d²/2) add (a·n) Σ w (d·n) d' / A: not exact, but the
    area-weighted error falls like h² ∝ 1/N (fitted order), the max error (pole fans) like h."""
    ns, mean_err, max_err = [], [], []
    a = np.array([1.0, 0.0, 0.6])
    for n in (200, 578, 2000):
        mesh = sphere_mesh(n)
        stencil = build_stencil(mesh, "y", gradient="linear")
        w = gradient_weights(mesh.centroids, mesh.normals, stencil)
        err = np.linalg.norm(
            surface_gradient(mesh.centroids @ a, w, stencil) - _tangential(a, mesh.normals), axis=1
        )
        ns.append(mesh.n_panels)
        mean_err.append(np.sum(err * mesh.areas) / np.sum(mesh.areas))
        max_err.append(err.max())
    slope_mean = np.polyfit(np.log(ns), np.log(mean_err), 1)[0]
    slope_max = np.polyfit(np.log(ns), np.log(max_err), 1)[0]
    assert -1.25 < slope_mean < -0.8
    assert -0.7 < slope_max < -0.35
    assert mean_err[-1] < 5e-3


# --- stencils ------------------------------------------------------------------------------
def test_stencil_images_and_pole_triangles_on_the_half_sphere():
    """docs/theory.md section 5: edge neighbours within 60°, plus the image of a panel on the plane;
    every panel of the UV sphere (pole fans included) is served by level 0."""
    mesh = sphere_mesh(578)
    stencil = build_stencil(mesh, "y", gradient="linear")
    assert stencil.symmetry == ("y",)
    assert np.all(stencil.levels == LEVEL_EDGE) and np.all(stencil.is_well_conditioned)
    is_image = stencil.neighbour_signs[..., 1] < 0  # (N, K)
    # image neighbours are the panel itself, mirrored, and only for panels on the plane
    rows, cols = np.nonzero(is_image)
    np.testing.assert_array_equal(stencil.neighbour_idx[rows, cols], rows)
    on_plane = np.zeros(mesh.n_panels, bool)
    on_plane[rows] = True
    touches = np.array([np.sum(np.abs(mesh.nodes[p[p >= 0], 1]) < 1e-12) >= 2 for p in mesh.panels])
    np.testing.assert_array_equal(on_plane, touches)
    # padding convention
    pad = ~stencil.is_neighbour
    assert np.all(stencil.neighbour_signs[pad] == 1.0)
    assert np.all(gradient_weights(mesh.centroids, mesh.normals, stencil)[pad] == 0.0)


def test_stencil_images_at_two_planes():
    """A quarter box (y >= 0, z >= 0) with "yz": panels on the planes see their y- and z-images
    (the x-face corner panel both); image and widened stencils reproduce linear fields that are
    even in y and z, as the images require."""
    mesh = box_mesh([-1, 0, 0], [1, 0.6, 0.8], 3, drop=("y-", "z-"))
    stencil = build_stencil(mesh, "yz", gradient="linear")
    assert np.all(stencil.is_well_conditioned)
    patterns = {tuple(s) for s in stencil.neighbour_signs[stencil.is_neighbour]}
    assert (1.0, -1.0, 1.0) in patterns and (1.0, 1.0, -1.0) in patterns
    w = gradient_weights(mesh.centroids, mesh.normals, stencil)
    a = np.array([1.7, 0.0, 0.0])  # f = a·x is even in y and z, as the images require
    g = surface_gradient(mesh.centroids @ a, w, stencil)
    np.testing.assert_allclose(g, _tangential(a, mesh.normals), rtol=0, atol=1e-11)


def test_coarse_and_degenerate_meshes_never_give_nan(caplog):
    """A cube of six panels has nothing within 60° (level 3, still well-conditioned); a lone
    panel has no neighbours at all: logged, and its gradient is the finite minimum-norm zero."""
    cube = box_mesh([0, 0, 0], [1, 1, 1], 1)
    stencil = build_stencil(cube, gradient="linear")
    assert np.all(stencil.levels == LEVEL_ANY_ANGLE) and np.all(stencil.is_well_conditioned)
    w = gradient_weights(cube.centroids, cube.normals, stencil)
    assert np.all(np.isfinite(w))

    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])
    lone = PanelMesh(square, np.array([[0, 1, 2, 3]]))
    with caplog.at_level(logging.WARNING, logger="solver.surface"):
        stencil = build_stencil(lone, gradient="linear")
    assert "no well-conditioned" in caplog.text
    assert not stencil.is_well_conditioned[0]
    w = gradient_weights(lone.centroids, lone.normals, stencil)
    g = surface_gradient(np.array([3.0]), w, stencil)
    np.testing.assert_array_equal(g, np.zeros((1, 3)))


def test_sparse_operator_equals_direct_evaluation():
    """Reference: surface_gradient; G is the same linear map (and Gᵀ its reverse mode)."""
    rng = np.random.default_rng(3)
    for mesh, sym in ((sphere_mesh(200), "y"), (box_mesh([0, 0, 0], [1, 1, 2], 3), ())):
        stencil = build_stencil(mesh, sym, gradient="linear")
        w = gradient_weights(mesh.centroids, mesh.normals, stencil)
        op = gradient_operator(w, stencil, mesh.n_panels)
        assert op.shape == (3 * mesh.n_panels, mesh.n_panels)
        f = rng.standard_normal((2, mesh.n_panels))
        direct = surface_gradient(f, w, stencil)
        for k in range(2):
            np.testing.assert_allclose((op @ f[k]).reshape(-1, 3), direct[k], rtol=0, atol=1e-11)
        gbar = rng.standard_normal(3 * mesh.n_panels)
        assert np.isclose(gbar @ (op @ f[0]), (op.T @ gbar) @ f[0], rtol=1e-12)


# --- fields --------------------------------------------------------------------------------
def _fake_solution(mesh, mu, v_inf, symmetry=()):
    f = len(v_inf)
    return FlowSolution(
        mesh=mesh,
        symmetry=symmetry,
        wake=None,
        v_inf=np.asarray(v_inf, float),
        alphas_deg=np.zeros(f),
        betas_deg=np.zeros(f),
        speed=float(np.linalg.norm(v_inf[0])),
        mu=np.asarray(mu, float),
        mu_wake=np.zeros((f, 0)),
        lu=None,
    )


def test_stagnation_falls_back_to_the_projected_freestream():
    """With Φ ≡ 0 (|V| = 0 everywhere) s is V∞ projected on each panel, normalised; on the faces
    facing V∞ head-on (projection zero) it is some unit tangent: finite, unit, s ⟂ n, t = n × s."""
    mesh = box_mesh([0, 0, 0], [1, 1, 1], 2)
    v_inf = np.array([[2.0, 0.0, 0.0]])
    fields = surface_fields(_fake_solution(mesh, np.zeros((1, mesh.n_panels)), v_inf))
    np.testing.assert_array_equal(fields.cp, 1.0)
    s, t, n = fields.streamwise[0], fields.transverse[0], mesh.normals
    for arr in (s, t):
        assert np.all(np.isfinite(arr))
        np.testing.assert_allclose(np.linalg.norm(arr, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(np.sum(s * n, axis=1), 0.0, atol=1e-14)
    np.testing.assert_allclose(t, np.cross(n, s), atol=0)
    side = np.abs(n[:, 0]) < 0.5
    np.testing.assert_allclose(s[side], np.tile([1.0, 0, 0], (side.sum(), 1)), atol=1e-14)


@pytest.mark.parametrize("gradient", ["linear", "quadratic", "cubic"])
def test_fields_of_a_uniform_flow_potential(gradient):
    """Reference: Φ = V∞·x on a flat sheet (the sheet's exact tangential velocity): V = P V∞,
    Cp = 1 − |P V∞|²/U² constant, ∇Cp = 0; every fit reproduces a linear field on a plane."""
    mesh = flat_mesh(seed=2)
    v_inf = np.array([[1.0, 0.2, -0.1], [0.0, 1.0, 1.0]])
    mu = -(mesh.centroids @ v_inf.T).T
    fields = surface_fields(_fake_solution(mesh, mu, v_inf), gradient=gradient)
    for k in range(2):
        pv = _tangential(v_inf[k], mesh.normals)
        np.testing.assert_allclose(fields.velocity[k], pv, atol=1e-12)
        cp = 1 - np.sum(pv * pv, 1) / (v_inf[k] @ v_inf[k])
        np.testing.assert_allclose(fields.cp[k], cp, atol=1e-12)
        np.testing.assert_allclose(fields.grad_cp[k], 0.0, atol=1e-10)
        s = pv / np.linalg.norm(pv, axis=1)[:, None]
        np.testing.assert_allclose(fields.streamwise[k], s, atol=1e-12)


def test_surface_fields_validates_its_inputs():
    mesh = sphere_mesh(200)
    sol = _fake_solution(mesh, np.zeros((1, mesh.n_panels)), [[1.0, 0, 0]], ("y",))
    with pytest.raises(ValueError, match="symmetry"):
        surface_fields(sol, build_stencil(mesh, ()))
    with pytest.raises(ValueError, match="panels"):
        surface_fields(sol, build_stencil(sphere_mesh(578), "y"))
    with pytest.raises(ValueError, match="FlowSolution"):
        surface_fields(mesh)
    with pytest.raises(ValueError, match="corners"):
        panel_geometry(np.zeros((3, 3, 3)), np.zeros(3, bool))
    with pytest.raises(ValueError, match="shape"):
        gradient_weights(mesh.centroids[:10], mesh.normals[:10], build_stencil(mesh, "y", gradient="linear"))
    with pytest.raises(ValueError, match="neighbour_signs"):
        Stencil(np.zeros((2, 1), int), np.ones((2, 2, 3)), np.zeros(2), np.ones(2, bool))


# --- forces --------------------------------------------------------------------------------
@pytest.mark.parametrize("symmetry", [(), ("y",), ("y", "z")])
def test_buoyancy_of_a_linear_pressure_field(symmetry):
    """Reference: divergence theorem (Archimedes). For Cp = x,
    ∮ −Cp n dS = −Vol e_x and ∮ r × (−Cp n) dS = −Vol (r_c − r_ref) × e_x, exact on a box of
    rectangles (midpoint errors cancel on opposite faces); the same with the half/quarter box
    and its images."""
    lo, hi = np.array([0.5, -0.8, -0.6]), np.array([2.5, 0.8, 0.6])
    drop = tuple(f"{p}-" for p in symmetry)
    lo_part = lo.copy()
    for p in symmetry:
        lo_part["xyz".index(p)] = 0.0
    mesh = box_mesh(lo_part, hi, 4, drop=drop)
    vol, r_c = np.prod(hi - lo), 0.5 * (lo + hi)
    r_ref = np.array([0.3, 0.2, -0.1])
    cp = mesh.centroids[:, 0]
    forces = force_coefficients(mesh, cp, symmetry, [3.0, 0, 0], 2.0, 0.5, 4.0, r_ref)
    np.testing.assert_allclose(forces.F_over_q, [-vol, 0, 0], atol=1e-12)
    m_exact = -vol * np.cross(r_c - r_ref, [1.0, 0, 0])
    np.testing.assert_allclose(forces.M_over_q, m_exact, atol=1e-12)
    np.testing.assert_allclose(forces.CF, forces.F_over_q / 2.0)
    np.testing.assert_allclose(forces.CM, forces.M_over_q / (2.0 * np.array([4.0, 0.5, 4.0])))
    assert np.isclose(forces.CD, -vol / 2.0) and abs(forces.CL) < 1e-12


def test_images_equal_the_unfolded_body():
    """Reference: the full body (mesh.unfolded) carrying the mirrored Cp gives the same F and M
    as the half body with images (image normals and centroids mirrored), for any Cp and any
    moment reference, also off the plane."""
    mesh = sphere_mesh(200, centre=(0.3, 0.0, 0.4))
    full = mesh.unfolded("y")
    cp = np.random.default_rng(4).standard_normal(mesh.n_panels)
    args = ([1.0, 0.0, 0.2], 1.3, 0.7, 2.0, (0.5, 0.25, -0.3))
    half = force_coefficients(mesh, cp, "y", *args)
    whole = force_coefficients(full, np.tile(cp, 2), (), *args)
    np.testing.assert_allclose(half.F_over_q, whole.F_over_q, atol=1e-12)
    np.testing.assert_allclose(half.M_over_q, whole.M_over_q, atol=1e-12)


def test_wind_axes():
    """docs/theory.md 1: V∞ = U (cos α cos β, sin β, sin α cos β); L = (−sin α, 0, cos α), D ∥ V∞,
    Y = L × D (= +y at β = 0): orthonormal and right-handed, so CL²+CD²+CY² = |CF|²."""
    a, b = np.radians(8.0), np.radians(-5.0)
    v = 7.0 * np.array([np.cos(a) * np.cos(b), np.sin(b), np.sin(a) * np.cos(b)])
    d, y, l = wind_axes(v)
    np.testing.assert_allclose(l, [-np.sin(a), 0, np.cos(a)], atol=1e-15)
    np.testing.assert_allclose(np.array([d, y, l]) @ np.array([d, y, l]).T, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(np.cross(d, y), l, atol=1e-15)
    np.testing.assert_allclose(wind_axes([2.0, 0, 0])[1], [0, 1.0, 0])
    mesh = sphere_mesh(200, half=False)
    cp = np.random.default_rng(5).standard_normal(mesh.n_panels)
    f = force_coefficients(mesh, cp, (), v, 1.0, 1.0, 1.0)
    assert np.isclose(f.CL**2 + f.CD**2 + f.CY**2, f.CF @ f.CF)


def test_force_coefficients_validate_their_inputs():
    mesh = sphere_mesh(200)
    cp = np.zeros(mesh.n_panels)
    ok = dict(v_inf=[1.0, 0, 0], s_ref=1.0, c_ref=1.0, b_ref=1.0)
    for bad, match in (
        ({"s_ref": 0.0}, "s_ref"),
        ({"c_ref": -1.0}, "c_ref"),
        ({"b_ref": np.nan}, "b_ref"),
        ({"v_inf": [0.0, 1.0, 0.0]}, "lift"),
    ):
        with pytest.raises(ValueError, match=match):
            force_coefficients(mesh, cp, "y", **{**ok, **bad})
    with pytest.raises(ValueError, match="symmetry plane"):
        force_coefficients(mesh, cp, "y", **{**ok, "v_inf": [1.0, 0.1, 0]})
    with pytest.raises(ValueError, match="one value per panel"):
        force_coefficients(mesh, cp[:-1], "y", **ok)
    with pytest.raises(ValueError, match="moment_ref"):
        force_coefficients(mesh, cp, "y", **ok, moment_ref=(0, 0))
