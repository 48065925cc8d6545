"""Reverse-mode derivatives of the post-processing (solver.postprocess_derivatives).

Reference for every vector–Jacobian product: the complex-step directional derivative of the
forward function it reverses (exact to rounding), through the identity
⟨x̄, dx/dε⟩ = ⟨ȳ, dy/dε⟩; for the gradient transpose, the sparse operator of
solver.surface.gradient_operator. The cases include symmetry-plane images in the stencil,
triangles, the biased cost, the Heaviside weight, a per-panel L_lam, a region and a stagnation
panel (where the flow direction depends on the normal). The weights here are the first-order
fit's; the reverse mode of the second-order fits is tested in tests/test_polynomial_fit.py.
"""

import numpy as np
import pytest

from solver.functionals import pressure_functional
from solver.postprocess_derivatives import (
    cost_geometry_partials,
    panel_geometry_vjp,
    stratford_geometry_partials,
    surface_gradient_vjp,
    weights_vjp,
)
from solver.primitives import sphere_mesh
from solver.problem import StratfordSettings
from solver.stratford import (
    StratfordParameters,
    stratford_constraint,
    stratford_constraint_and_partials,
)
from solver.surface import build_stencil, gradient_operator, gradient_weights, panel_geometry

H = 1e-30
U = 10.0
NU = 1.5e-5
X_HAT = np.array([1.0, 0.0, 0.0])


def half_sphere():
    mesh = sphere_mesh(200, half=True)
    return mesh, build_stencil(mesh, ("y",), gradient="linear")


def test_surface_gradient_vjp_equals_the_operator_transpose():
    mesh, stencil = half_sphere()
    w = gradient_weights(mesh.centroids, mesh.normals, stencil)
    rng = np.random.default_rng(0)
    g_bar = rng.normal(size=(3, mesh.n_panels, 3))
    op_t = gradient_operator(w, stencil, mesh.n_panels).T
    expected = np.stack([op_t @ gb.ravel() for gb in g_bar])
    np.testing.assert_allclose(
        surface_gradient_vjp(w, stencil, g_bar), expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max()
    )


def test_weights_vjp_matches_the_complex_step_of_the_weights():
    mesh, stencil = half_sphere()
    rng = np.random.default_rng(1)
    rows = np.sort(rng.choice(mesh.n_panels, 60, replace=False))
    w_bar = rng.normal(size=(2, len(rows), stencil.max_neighbours, 3))
    dc, dn = rng.normal(size=(mesh.n_panels, 3)), rng.normal(size=(mesh.n_panels, 3))
    c_bar, n_bar = weights_vjp(mesh.centroids, mesh.normals, stencil, rows, w_bar)
    dW = np.imag(gradient_weights(mesh.centroids + 1j * H * dc, mesh.normals + 1j * H * dn, stencil)) / H
    mask = stencil.is_neighbour[rows][None, :, :, None]
    for b in range(2):
        lhs = np.sum(w_bar[b] * mask[0] * dW[rows])
        rhs = np.sum(c_bar[b] * dc) + np.sum(n_bar[b] * dn)
        assert rhs == pytest.approx(lhs, rel=1e-10)
        # and each input on its own (both really enter W)
        dWc = np.imag(gradient_weights(mesh.centroids + 1j * H * dc, mesh.normals, stencil)) / H
        assert np.sum(c_bar[b] * dc) == pytest.approx(np.sum(w_bar[b] * mask[0] * dWc[rows]), rel=1e-10)
    # only the listed fits and their neighbours receive a centroid bar
    touched = np.unique(np.concatenate([rows, stencil.neighbour_idx[rows].ravel()]))
    untouched = np.setdiff1d(np.arange(mesh.n_panels), touched)
    assert np.all(c_bar[:, untouched] == 0) and np.all(n_bar[:, np.setdiff1d(untouched, rows)] == 0)


def test_panel_geometry_vjp_matches_the_complex_step_through_the_nodes():
    mesh = sphere_mesh(200, half=True)  # pole fans: triangles (repeated corner slot)
    assert mesh.is_triangle.any() and (~mesh.is_triangle).any()
    rng = np.random.default_rng(2)
    d_nodes = rng.normal(size=mesh.nodes.shape)
    c_bar = rng.normal(size=(2, mesh.n_panels, 3))
    n_bar = rng.normal(size=(2, mesh.n_panels, 3))
    s_bar = rng.normal(size=(2, mesh.n_panels))
    cc, nc, sc = panel_geometry((mesh.nodes + 1j * H * d_nodes)[mesh.corner_idx], mesh.is_triangle)
    dc, dn, dS = np.imag(cc) / H, np.imag(nc) / H, np.imag(sc) / H
    bars = panel_geometry_vjp(mesh.corners, mesh.is_triangle, c_bar, n_bar, s_bar)
    for b in range(2):
        node_bar = np.zeros_like(mesh.nodes)
        np.add.at(node_bar, mesh.corner_idx.ravel(), bars[b].reshape(-1, 3))
        lhs = np.sum(c_bar[b] * dc) + np.sum(n_bar[b] * dn) + np.sum(s_bar[b] * dS)
        assert np.sum(node_bar * d_nodes) == pytest.approx(lhs, rel=1e-11)


def tangential(v, n):
    return v - np.sum(v * n, axis=1)[:, None] * n


def random_flow(mesh, seed):
    """Tangential ∇Cp and V (|V| ~ U), Cp, with panel 0 turned into a stagnation panel."""
    rng = np.random.default_rng(seed)
    n = mesh.normals
    g = tangential(rng.normal(size=(mesh.n_panels, 3)), n)
    V = tangential(rng.normal(size=(mesh.n_panels, 3)), n)
    V *= (U * rng.uniform(0.5, 1.5, mesh.n_panels) / np.linalg.norm(V, axis=1))[:, None]
    V[0] = 0.0
    cp = 1.0 - np.sum(V * V, axis=1) / U**2
    return cp, g, V


@pytest.mark.parametrize("bias", [-0.1, 0.0])
def test_cost_geometry_partials_match_the_complex_step(bias):
    mesh = sphere_mesh(128)
    _, g, V = random_flow(mesh, 3)
    region = np.arange(0, mesh.n_panels, 2)
    kw = dict(velocity=V, freestream=U * X_HAT, bias=bias, epsilon=1e-3, region_idx=region)
    n_bar, s_bar = cost_geometry_partials(g, areas=mesh.areas, normals=mesh.normals, **kw)
    rng = np.random.default_rng(4)
    dn, dS = rng.normal(size=mesh.normals.shape), rng.normal(size=mesh.areas.shape)
    F = lambda n, S: pressure_functional(g, areas=S, normals=n, **kw)  # noqa: E731
    cs_n = np.imag(F(mesh.normals + 1j * H * dn, mesh.areas)) / H
    cs_S = np.imag(F(mesh.normals, mesh.areas + 1j * H * dS)) / H
    assert np.sum(s_bar * dS) == pytest.approx(cs_S, rel=1e-12)
    assert np.sum(n_bar * dn) == pytest.approx(cs_n, rel=1e-10, abs=1e-14)
    if bias:
        assert abs(cs_n) > 1e-3  # the normals enter F_b (t = n × s)
        # the stagnation panel (index 0, in the region) is where s itself depends on n
        assert np.any(n_bar[0] != 0)
    else:
        assert np.all(n_bar == 0)
    sub = np.array([0, 5, 17, 40])
    n_sub, s_sub = cost_geometry_partials(g, areas=mesh.areas, normals=mesh.normals, panel_idx=sub, **kw)
    np.testing.assert_allclose(n_sub, n_bar[sub], rtol=1e-14)
    np.testing.assert_allclose(s_sub, s_bar[sub], rtol=1e-14)


def noisy_stratford_case():
    """Sphere flow (V = 1.5 U (x̂ − (x̂·n) n), Cp = 1 − |V|²/U², ∇Cp along s) with noise, a
    stagnation panel where G is largest (so that the normals enter G_M), a per-panel L_lam,
    the Heaviside weight and a region."""
    mesh = sphere_mesh(128)
    n = mesh.normals
    rng = np.random.default_rng(5)
    V = 1.5 * U * (X_HAT[None] - (n @ X_HAT)[:, None] * n)
    sp = np.linalg.norm(V, axis=1)
    sin, cos = sp / (1.5 * U), -n[:, 0]
    cp = 1.0 - (sp / U) ** 2 + 1e-3 * rng.normal(size=len(sp))
    g = (-4.5 * sin * cos)[:, None] * V / sp[:, None] + 1e-2 * rng.normal(size=V.shape)
    params = StratfordParameters(-1.25, 0.0, 1.5 * U, np.linspace(0.2, 0.6, mesh.n_panels))
    settings = StratfordSettings(a0=130.0, heaviside=(0.2, 0.01), region_idx=np.arange(10, mesh.n_panels))
    geo = dict(centroids=mesh.centroids, areas=mesh.areas, normals=mesh.normals, freestream=U * X_HAT)
    first = stratford_constraint(cp, g, V, params=params, settings=settings, nu=NU, **geo)
    stag = int(np.argmax(first.g_panels))
    ft = X_HAT - (n[stag] @ X_HAT) * n[stag]
    s_stag = ft / np.linalg.norm(ft)
    g[stag] = (g[stag] @ V[stag] / sp[stag]) * (s_stag + 0.3 * np.cross(n[stag], s_stag))
    V[stag] = 0.0
    return mesh, cp, g, V, params, settings, stag


def test_stratford_geometry_partials_match_the_complex_step():
    mesh, cp, g, V, params, settings, stag = noisy_stratford_case()
    kw = dict(params=params, settings=settings, nu=NU, freestream=U * X_HAT)
    geo = dict(centroids=mesh.centroids, areas=mesh.areas, normals=mesh.normals)
    res = stratford_constraint_and_partials(cp, g, V, **geo, **kw)
    assert res.is_recovery[stag]
    c_bar, n_bar, s_bar = stratford_geometry_partials(res, cp, g, V, **geo, **kw)
    rng = np.random.default_rng(6)
    for name, bar in (("centroids", c_bar), ("normals", n_bar), ("areas", s_bar)):
        d = rng.normal(size=geo[name].shape)
        shifted = dict(geo, **{name: geo[name] + 1j * H * d})
        cs = np.imag(stratford_constraint(cp, g, V, **shifted, **kw).g_m) / H
        assert abs(cs) > 1e-6  # each geometric input really enters G_M
        assert np.sum(bar * d) == pytest.approx(cs, rel=1e-9)
    assert np.any(n_bar[stag] != 0) and np.all(np.delete(n_bar, stag, axis=0) == 0)
    sub = np.array([stag, 3, 50, 100])
    for full, part in zip(
        (c_bar, n_bar, s_bar), stratford_geometry_partials(res, cp, g, V, panel_idx=sub, **geo, **kw)
    ):
        np.testing.assert_allclose(part, full[sub], rtol=1e-14)


def test_input_validation():
    mesh, stencil = half_sphere()
    with pytest.raises(ValueError, match="weights_bar"):
        weights_vjp(mesh.centroids, mesh.normals, stencil, np.arange(3), np.zeros((1, 2, 4, 3)))
    with pytest.raises(ValueError, match="twice"):
        weights_vjp(
            mesh.centroids,
            mesh.normals,
            stencil,
            np.array([1, 1]),
            np.zeros((1, 2, stencil.max_neighbours, 3)),
        )
    with pytest.raises(ValueError, match="gradient_bar"):
        surface_gradient_vjp(np.zeros(stencil.neighbour_idx.shape + (3,)), stencil, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="panel_idx"):
        cost_geometry_partials(np.zeros((4, 3)), areas=np.ones(4), panel_idx=np.array([7]))
