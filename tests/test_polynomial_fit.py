"""The second-order surface fits (solver.polynomial_fit, solver.surface_reconstruction) and
their reverse mode (solver.polynomial_fit_derivatives).

References: a polynomial fit reproduces polynomial data of its degree exactly (quadratic fields
on an irregular plane for both fits, a cubic one for the cubic fit); the sagitta of a flat
panel on a sphere (the distance from its centroid to the sphere along its normal); the complex
step of the forward functions for every reverse-mode product (⟨x̄, dx/dε⟩ = ⟨ȳ, dy/dε⟩) and
central differences for the complex step itself; invariance of the fit under the frame's
reference tangent.
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest
from test_surface import box_mesh, flat_mesh

from solver.deformation import Deformation
from solver.mesh import PanelMesh
from solver.polynomial_fit import MAX_NEIGHBOURS, MAX_NOISE_GAIN, noise_gains, polynomial_weights
from solver.polynomial_fit_derivatives import fit_geometry_vjp
from solver.postprocess_derivatives import fit_weights_vjp, panel_geometry_vjp
from solver.primitives import sphere_mesh
from solver.problem import DesignProblem, FlowConditions
from solver.surface import (
    build_stencil,
    fit_weights,
    gradient_weights,
    panel_geometry,
    surface_gradient,
)
from solver.surface_reconstruction import surface_heights
from solver.verification_meshes import cube_sphere_mesh, latlong_ellipsoid_mesh

H = 1e-30


def _weights(mesh, stencil, nodes=None):
    x = mesh.nodes if nodes is None else nodes
    c, n, _ = panel_geometry(x[mesh.corner_idx], mesh.is_triangle)
    return polynomial_weights(x, c, n, stencil)


# --- the fit ------------------------------------------------------------------------------------
@pytest.mark.parametrize("gradient", ["quadratic", "cubic"])
def test_polynomial_data_of_the_fit_degree_is_reproduced_on_an_irregular_plane(gradient):
    """Reference: exactness. On a plane the surface heights are zero, the values sit at the
    centroids, and a fit of degree p reproduces any polynomial of degree ≤ p of the in-plane
    coordinates: g = P (a + H (c − x0)) for f = a·x + ½ (x − x0)ᵀ H (x − x0), and for the cubic
    fit also the gradient of a cubic term."""
    mesh = flat_mesh(seed=3, n=8)
    stencil = build_stencil(mesh, gradient=gradient)
    degree = 3 if gradient == "cubic" else 2
    full = stencil.polynomial.orders == degree
    assert full.mean() > 0.7  # near the sheet's edges the cubic drops to a quadratic (noise gain)
    eta = surface_heights(mesh.nodes, mesh.centroids, mesh.normals, stencil.polynomial.surface)
    assert np.max(np.abs(eta)) < 1e-15  # the tilted plane's nodes are coplanar to rounding
    w = fit_weights(mesh.nodes, mesh.centroids, mesh.normals, stencil)
    c, n = mesh.centroids, mesh.normals
    a = np.array([0.7, -1.3, 2.1])
    h = np.array([[1.0, 0.4, -0.2], [0.4, -2.0, 0.3], [-0.2, 0.3, 0.5]])
    x0 = np.array([0.3, 0.2, 0.1])
    d = c - x0
    f = c @ a + 0.5 * np.einsum("na,ab,nb->n", d, h, d)
    exact = a + d @ h
    exact -= np.sum(exact * n, axis=1)[:, None] * n
    g = surface_gradient(f, w, stencil)
    assert np.max(np.abs(g[full] - exact[full])) < 1e-9 * np.max(np.abs(exact))
    t = np.array([0.6, 0.8, -0.1])
    cubic = (d @ t) ** 3
    g3 = surface_gradient(cubic, w, stencil)
    e3 = 3.0 * (d @ t)[:, None] ** 2 * t
    e3 -= np.sum(e3 * n, axis=1)[:, None] * n
    err = np.max(np.abs(g3[full] - e3[full])) / np.max(np.abs(e3))
    if degree == 3:
        assert err < 1e-9
    else:
        assert err > 1e-4  # the quadratic fit cannot represent it: the test can tell


def test_surface_heights_are_the_sagitta_of_the_panels_on_a_sphere():
    """Reference: the distance from a flat panel's centroid to the unit sphere along its normal
    (|c + η n| = 1); the reconstruction through the nodes recovers it with an error that falls
    faster than the sagitta itself (fitted orders, cube sphere 7, 13, 26 per face)."""
    errors, sagittas, h = [], [], []
    for n in (7, 13, 26):
        mesh = cube_sphere_mesh(n)
        stencil = build_stencil(mesh)
        eta = surface_heights(mesh.nodes, mesh.centroids, mesh.normals, stencil.polynomial.surface)
        c, nrm = mesh.centroids, mesh.normals
        b = np.sum(c * nrm, axis=1)
        exact = -b + np.sqrt(b * b - np.sum(c * c, axis=1) + 1.0)
        assert np.all(exact > 0) and np.all(stencil.polynomial.surface.is_fitted)
        errors.append(np.max(np.abs(eta - exact)))
        sagittas.append(exact.max())
        h.append(np.sqrt(4 * np.pi / mesh.n_panels))
    order_error = np.polyfit(np.log(h), np.log(errors), 1)[0]
    order_sagitta = np.polyfit(np.log(h), np.log(sagittas), 1)[0]
    assert 1.8 < order_sagitta < 2.2
    assert order_error > order_sagitta + 0.8, (errors, order_error)
    assert errors[1] < 0.03 * sagittas[1]


def test_weights_do_not_depend_on_the_frame_tangent():
    """The fit is invariant under rotations of (e1, e2) in the panel plane, so the reference
    tangents that fix the frame (and carry no derivative) do not change W."""
    mesh = sphere_mesh(200, half=True)
    stencil = build_stencil(mesh, "y")
    fit = stencil.polynomial
    n = mesh.normals
    turned = np.cross(n, fit.reference_tangents) + 0.3 * fit.reference_tangents
    other = dataclasses.replace(
        stencil,
        polynomial=dataclasses.replace(
            fit,
            reference_tangents=turned,
            surface=dataclasses.replace(fit.surface, reference_tangents=turned),
        ),
    )
    np.testing.assert_allclose(_weights(mesh, other), _weights(mesh, stencil), rtol=0, atol=1e-12)


@pytest.mark.parametrize("gradient", ["quadratic", "cubic"])
def test_the_numba_loop_equals_the_numpy_fit(gradient):
    """Real inputs take a numba loop, complex ones (the complex step) the vectorised numpy fit:
    the same numbers, the heights and the weights, images and pole fans included."""
    mesh = sphere_mesh(578, half=True)
    stencil = build_stencil(mesh, "y", gradient=gradient)
    rings = stencil.polynomial.surface
    x, c, n = mesh.nodes, mesh.centroids, mesh.normals
    eta = surface_heights(x, c, n, rings)
    eta_c = surface_heights(x + 0j, c + 0j, n + 0j, rings)
    np.testing.assert_allclose(eta, eta_c.real, rtol=0, atol=1e-15)
    w = polynomial_weights(x, c, n, stencil)
    w_c = polynomial_weights(x + 0j, c + 0j, n + 0j, stencil)
    np.testing.assert_allclose(w, w_c.real, rtol=0, atol=1e-11 * np.abs(w).max())


def test_complex_step_of_the_weights_matches_central_differences():
    """Reference: central differences; the chain nodes → geometry → heights → W is analytic."""
    mesh = sphere_mesh(200, half=True)
    stencil = build_stencil(mesh, "y")
    dx = np.random.default_rng(1).standard_normal(mesh.nodes.shape)
    cs = np.imag(_weights(mesh, stencil, mesh.nodes + 1j * H * dx)) / H
    fd = (
        _weights(mesh, stencil, mesh.nodes + 1e-6 * dx) - _weights(mesh, stencil, mesh.nodes - 1e-6 * dx)
    ) / 2e-6
    assert np.max(np.abs(cs)) > 0
    np.testing.assert_allclose(cs, fd, rtol=0, atol=1e-7 * np.max(np.abs(cs)))


# --- reverse mode -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "mesh, symmetry",
    [
        (sphere_mesh(200, half=True), ("y",)),  # images, pole-fan triangles, some quadratic panels
        (latlong_ellipsoid_mesh(16, 12, (3.0, 0.5, 0.5)), ()),  # a slender body's noses
    ],
    ids=["half-sphere", "spheroid"],
)
def test_reverse_mode_matches_the_complex_step(mesh, symmetry):
    stencil = build_stencil(mesh, symmetry)
    rng = np.random.default_rng(2)
    rows = np.sort(rng.choice(mesh.n_panels, 40, replace=False))
    w_bar = rng.normal(size=(2, len(rows), stencil.max_neighbours, 3))
    d_nodes = rng.normal(size=mesh.nodes.shape)
    dw = np.imag(_weights(mesh, stencil, mesh.nodes + 1j * H * d_nodes)) / H
    c_bar, n_bar, node_bar = fit_weights_vjp(mesh.nodes, mesh.centroids, mesh.normals, stencil, rows, w_bar)
    mask = stencil.is_neighbour[rows][..., None]
    for b in range(2):
        corner = panel_geometry_vjp(
            mesh.corners, mesh.is_triangle, c_bar[b : b + 1], n_bar[b : b + 1], np.zeros((1, mesh.n_panels))
        )[0]
        total = node_bar[b].copy()
        np.add.at(total, mesh.corner_idx.ravel(), corner.reshape(-1, 3))
        assert np.sum(total * d_nodes) == pytest.approx(np.sum(w_bar[b] * mask * dw[rows]), rel=1e-10)
    # the reconstruction's node bars reach only the rings of the panels listed
    _, _, none = fit_geometry_vjp(
        mesh.nodes, mesh.centroids, mesh.normals, stencil, rows, w_bar, height_panels=np.zeros(0, int)
    )
    assert np.all(none == 0.0) and np.any(node_bar != 0.0)


def test_the_linear_fit_has_no_node_bar():
    mesh = sphere_mesh(200, half=True)
    stencil = build_stencil(mesh, "y", gradient="linear")
    w_bar = np.ones((1, 3, stencil.max_neighbours, 3))
    _, _, node_bar = fit_weights_vjp(mesh.nodes, mesh.centroids, mesh.normals, stencil, np.arange(3), w_bar)
    assert node_bar is None


# --- stencils -----------------------------------------------------------------------------------
def test_stencils_are_two_rings_within_60_degrees_and_pole_fans_are_capped():
    """Every neighbour shares a node with the panel or with one of its vertex neighbours, and
    lies within 60° of its normal; away from the poles a regular quad has the 24 of a 5 × 5
    block; a pole fan's two rings (~90 panels here) keep the nearest MAX_NEIGHBOURS, and every
    tie at the cut-off (mirror-invariant)."""
    mesh = latlong_ellipsoid_mesh(24, 40)
    stencil = build_stencil(mesh)
    corners = [set(r.tolist()) for r in mesh.corner_idx]

    def vertex_neighbours(i):
        return {j for j in range(mesh.n_panels) if corners[i] & corners[j]}

    for i in range(0, mesh.n_panels, 97):
        reach = set().union(*(vertex_neighbours(j) for j in vertex_neighbours(i)))
        nbrs = stencil.neighbour_idx[i][stencil.is_neighbour[i]]
        assert set(nbrs.tolist()) <= reach - {i}
        assert np.all(mesh.normals[nbrs] @ mesh.normals[i] >= 0.5)
    counts = stencil.is_neighbour.sum(axis=1)
    band = np.arange(mesh.n_panels) // 40
    fan = mesh.is_triangle
    assert MAX_NEIGHBOURS <= counts[fan].min() and counts[fan].max() < MAX_NEIGHBOURS + 8
    assert np.all(counts[(band >= 3) & (band <= 20)] == 24)
    assert np.all(stencil.polynomial.orders == 3) and np.all(stencil.levels == 2)


def test_a_fan_of_64_slivers_on_a_flattened_pole_gets_a_well_conditioned_fit(caplog):
    """On the 3:2:1 ellipsoid's lat-long 64² mesh the nearest MAX_NEIGHBOURS of the 48 pole
    slivers next to the flattened pole reach too little across them even with 4 rings (the
    damped fit, max |ΔCp| 0.109 there: docs/mesh_convergence.md); with twice as many, kept only
    where they help, every panel is well-conditioned, and only those panels have more."""
    mesh = latlong_ellipsoid_mesh(64, 64, (1.5, 1.0, 0.5))
    with caplog.at_level(logging.WARNING, logger="solver.polynomial_fit"):
        stencil = build_stencil(mesh, gradient="cubic")
    assert np.all(stencil.is_well_conditioned)
    assert "no well-conditioned" not in caplog.text
    counts = stencil.is_neighbour.sum(axis=1)
    more = counts > MAX_NEIGHBOURS + 8
    assert 0 < more.sum() <= 64 and np.all(mesh.is_triangle[more])
    assert counts.max() <= 2 * MAX_NEIGHBOURS + 8


def test_orders_drop_where_the_fit_would_amplify_noise():
    """On the box's edges and corners the stencils are one-sided (the 60° rule keeps them on
    their face); wherever a panel keeps an order above 1, its noise gain is within the limit."""
    mesh = box_mesh([0, 0, 0], [1, 2, 3], 4)
    stencil = build_stencil(mesh)
    gains = noise_gains(mesh, stencil)
    higher = stencil.polynomial.orders > 1
    assert higher.mean() > 0.5
    assert np.all(gains[higher] <= MAX_NOISE_GAIN)


def test_degenerate_meshes_never_give_nan(caplog):
    """A cube of six panels (nothing within 60°) and a lone panel: finite weights; the lone
    panel's gradient is the damped minimum-norm zero and it is logged."""
    cube = box_mesh([0, 0, 0], [1, 1, 1], 1)
    assert np.all(np.isfinite(_weights(cube, build_stencil(cube))))
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])
    lone = PanelMesh(square, np.array([[0, 1, 2, 3]]))
    with caplog.at_level(logging.WARNING, logger="solver.polynomial_fit"):
        stencil = build_stencil(lone)
    assert "no well-conditioned" in caplog.text and not stencil.is_well_conditioned[0]
    g = surface_gradient(np.array([3.0]), _weights(lone, stencil), stencil)
    np.testing.assert_array_equal(g, np.zeros((1, 3)))


def test_inputs_are_validated():
    mesh = sphere_mesh(200, half=True)
    cubic = build_stencil(mesh, "y")
    with pytest.raises(ValueError, match="gradient must be one of"):
        build_stencil(mesh, "y", gradient="spline")
    with pytest.raises(ValueError, match="first-order fit"):
        gradient_weights(mesh.centroids, mesh.normals, cubic)
    with pytest.raises(ValueError, match="nodes"):
        fit_weights(None, mesh.centroids, mesh.normals, cubic)
    with pytest.raises(ValueError, match="shape"):
        polynomial_weights(mesh.nodes, mesh.centroids[:5], mesh.normals[:5], cubic)
    with pytest.raises(ValueError, match="quadratic or cubic stencil"):
        fit_geometry_vjp(
            mesh.nodes,
            mesh.centroids,
            mesh.normals,
            build_stencil(mesh, "y", gradient="linear"),
            np.arange(2),
            np.zeros((1, 2, 1, 3)),
        )
    with pytest.raises(ValueError, match="gradient must be one of"):
        DesignProblem(mesh, ("y",), Deformation(mesh, ()), FlowConditions(), gradient="spline")


def test_stretched_wing_panels_keep_a_well_posed_fit():
    """A wing of aspect ratio 16 with 40 chordwise panels (panels of aspect ratio up to 160 at
    the leading edge). With one isotropic length scale the cubic's normal matrix had
    λ_min/λ_max ~1e-14 on the root strip and its 196 panels fell back to the damped fit
    (|V| 0.02 instead of 0.97); with the principal-axis scales only the tip cap, where the
    stencil lies on one line, is damped, and |V| agrees with the first-order fit to within its
    own first-order error (measured 6.3 % at most away from the edges and the tip)."""
    from solver.flow import solve_flow
    from solver.surface import surface_fields
    from solver.wake import build_wake, detect_trailing_edges
    from solver.wing import wing_mesh

    mesh = wing_mesh(span=8.0, chord=1.0, naca="0012", n_chord=40, n_span=16, half=True)
    wake = build_wake(mesh, detect_trailing_edges(mesh, freestream_dir=(1, 0, 0)), symmetry=("y",))
    sol = solve_flow(mesh, [0.0], 0.0, 1.0, ("y",), wake)
    cubic = build_stencil(mesh, ("y",), wake=wake, gradient="cubic")
    linear = build_stencil(mesh, ("y",), wake=wake, gradient="linear")
    v3 = np.linalg.norm(surface_fields(sol, cubic).velocity[0], axis=1)
    v1 = np.linalg.norm(surface_fields(sol, linear).velocity[0], axis=1)
    c = mesh.centroids
    inner = (c[:, 0] > 0.05) & (c[:, 0] < 0.95) & (c[:, 1] < 7.0)
    assert np.max(np.abs(v3[inner] / v1[inner] - 1.0)) < 0.10
    assert np.all(np.abs(c[~cubic.is_well_conditioned, 1] - 4.0) < 1e-9)  # the tip cap only
