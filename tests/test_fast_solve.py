"""The fast path (GMRES, FMM far field, exact near field) against the dense LU of the same system.

Reference: the dense solve of solver.flow (one LU of the assembled matrix), on small meshes
where both fit: μ to 1e-6 of its largest value, force and moment coefficients to 1e-5. Each
case also checks that the FMM carries most target–panel pairs, so that the comparison tests
the far field and not only the exact near field.
"""

import numpy as np
import pytest

from solver.far_field import FarField, quadrature_dipoles
from solver.fast_solve import FastOperator
from solver.flow import assemble_system, solve_flow
from solver.forces import force_coefficients
from solver.influence import image_signs
from solver.primitives import sphere_mesh
from solver.surface import build_stencil, surface_fields
from solver.wake import build_wake, detect_trailing_edges
from solver.wing import wing_mesh

SPAN, CHORD = 6.0, 1.0


def sphere_case():
    return sphere_mesh(1200, half=False), (), None, [0.0, 5.0]


def wing_case():
    mesh = wing_mesh(SPAN, CHORD, "0012", n_chord=16, n_span=36)
    return mesh, (), build_wake(mesh, detect_trailing_edges(mesh), length=30 * CHORD), [4.0]


def half_wing_case():
    mesh = wing_mesh(SPAN, CHORD, "4412", n_chord=16, n_span=60, half=True)
    wake = build_wake(mesh, detect_trailing_edges(mesh), length=30 * CHORD, symmetry="y")
    return mesh, ("y",), wake, [0.0, 6.0]


@pytest.mark.parametrize(
    "make", [sphere_case, wing_case, half_wing_case], ids=["sphere", "wing-wake", "half-wing-image"]
)
def test_fast_path_matches_dense(make):
    mesh, symmetry, wake, alphas = make()
    dense = solve_flow(mesh, alphas, symmetry=symmetry, wake=wake, solver="dense")
    fast = solve_flow(mesh, alphas, symmetry=symmetry, wake=wake, solver="fmm")
    assert fast.timings_s["solver"] == "fmm" and dense.timings_s["solver"] == "dense"
    # most pairs go through the FMM (else this would only test the exact near field)
    all_pairs = mesh.n_panels**2 * len(image_signs(symmetry))
    assert fast.timings_s["near_pairs"] < 0.6 * all_pairs
    assert max(fast.timings_s["residual"], 0) <= fast.timings_s["rtol"]
    scale = np.abs(dense.mu).max()
    assert np.abs(fast.mu - dense.mu).max() <= 1e-6 * scale
    stencil = build_stencil(mesh, symmetry, wake=wake)
    cp_dense = surface_fields(dense, stencil).cp
    cp_fast = surface_fields(fast, stencil).cp
    s_ref = SPAN * CHORD if wake is not None else np.pi
    for f in range(len(alphas)):
        a = force_coefficients(mesh, cp_dense[f], symmetry, dense.v_inf[f], s_ref, CHORD, SPAN)
        b = force_coefficients(mesh, cp_fast[f], symmetry, dense.v_inf[f], s_ref, CHORD, SPAN)
        np.testing.assert_allclose(b.CF, a.CF, rtol=0, atol=1e-5)
        np.testing.assert_allclose(b.CM, a.CM, rtol=0, atol=1e-5)


def test_far_field_sums_match_direct_quadrature():
    """FMM3D's sums (both precisions, and the transposed product) against the direct sums, to
    the precision requested of FMM3D (relative to the largest value)."""
    mesh = sphere_mesh(300, half=True)
    symmetry = ("y",)
    far = FarField(mesh, symmetry)
    q = quadrature_dipoles(mesh)
    points, dipoles, owner = q.flat()
    x = mesh.centroids
    direct = np.zeros((mesh.n_panels, mesh.n_panels))
    for s in image_signs(symmetry):
        r = points[None] * s - x[:, None]
        d = np.linalg.norm(r, axis=2)
        k = np.einsum("tqa,qa->tq", r, dipoles * s) / (4 * np.pi * d**3)
        np.add.at(direct.T, owner, k.T)
    rng = np.random.default_rng(0)
    mu = rng.standard_normal((2, mesh.n_panels))
    for eps in (1e-3, 1e-7):
        got = far.apply(mu, eps)
        assert np.abs(got - mu @ direct.T).max() <= eps * np.abs(mu @ direct.T).max()
        got_t = far.apply_transposed(mu, eps)
        assert np.abs(got_t - mu @ direct).max() <= eps * np.abs(mu @ direct).max()


def test_fast_operator_equals_dense_matrix_and_its_transpose():
    """A μ and Aᵀ λ of the fast operator against the assembled folded matrix (accurate sums)."""
    mesh, symmetry, wake, _ = half_wing_case()
    a = assemble_system(mesh, symmetry, wake)
    op = FastOperator(mesh, symmetry, wake)
    rng = np.random.default_rng(1)
    v = rng.standard_normal((2, mesh.n_panels))
    np.testing.assert_allclose(op.apply(v, accurate=True), v @ a.T, rtol=0, atol=1e-7 * np.abs(v @ a.T).max())
    np.testing.assert_allclose(
        op.apply_transposed(v, accurate=True), v @ a, rtol=0, atol=1e-7 * np.abs(v @ a).max()
    )
    np.testing.assert_allclose(
        op.diagonal[:50], np.diag(assemble_system(mesh, symmetry, None))[:50], atol=1e-8
    )


def test_auto_picks_dense_for_small_meshes():
    mesh = sphere_mesh(200, half=True)
    sol = solve_flow(mesh, [0.0], symmetry=("y",))
    assert sol.timings_s["solver"] == "dense" and sol.lu is not None


@pytest.mark.slow
def test_adjoint_gradients_through_the_fast_path():
    """A 1 900-panel half wing with its wake and image: the adjoint of the fast path (Aᵀ λ = g by
    GMRES with the transposed FMM) against central differences of the fast path itself, and
    against the dense path's adjoint."""
    from solver.adjoint import compute_gradients
    from solver.analysis import Evaluator
    from solver.deformation import Deformation, Patch, taper_one_sided
    from solver.problem import CostSettings, DesignProblem, FlowConditions

    mesh = wing_mesh(4.0, 1.0, "2412", n_chord=30, n_span=64, half=True)
    wake = build_wake(mesh, detect_trailing_edges(mesh), symmetry=("y",))
    sel = np.nonzero(mesh.nodes[:, 1] < 1.2)[0]
    x = mesh.nodes[sel]
    uv = np.stack([np.clip(x[:, 0], 0.0, 1.0), x[:, 1] / 1.2], 1)
    vectors = np.zeros((len(sel), 3))
    vectors[:, 2] = taper_one_sided(1.0 - uv[:, 1], "low")
    problem = DesignProblem(
        mesh,
        ("y",),
        Deformation(mesh, (Patch("root", sel, uv, vectors, 4, 3),)),
        FlowConditions((0.0, 6.0), 10.0, 1.5e-5),
        CostSettings(angle_weight=0.6),
        wake_builder=wake.with_nodes,
    )
    fast, dense = Evaluator(problem), Evaluator(problem)
    fast.solver, dense.solver = "fmm", "dense"
    k0 = 0.02 * np.random.default_rng(0).standard_normal(fast.n_design)
    ev = fast.evaluate(k0)
    assert ev.solution.timings_s["solver"] == "fmm"
    grad = compute_gradients(fast, ev)
    grad_dense = compute_gradients(dense, dense.evaluate(k0))
    scale = np.abs(grad_dense.dF_dk).max()
    np.testing.assert_allclose(grad.dF_dk, grad_dense.dF_dk, rtol=1e-4, atol=1e-6 * scale)

    def central(c: int, h: float) -> float:
        kp, km = k0.copy(), k0.copy()
        kp[c] += h
        km[c] -= h
        return (fast.evaluate(kp).F - fast.evaluate(km).F) / (2 * h)

    for c in (0, 5):
        # a sanity check only: with the cubic fit, central differences of control point 0 at
        # h = 1e-3 are 0.7 % off the adjoint (truncation: 7.063, 7.040, 7.005, 6.997 at h = 2,
        # 1, 0.5, 0.25e-3 against 6.9925, dense path); Richardson on 5e-4/2.5e-4 is 2.6e-4
        # off. The exactness of the fast adjoint is the dense-adjoint comparison above (1e-4)
        fd = (4.0 * central(c, 2.5e-4) - central(c, 5e-4)) / 3.0
        assert abs(grad.dF_dk[c] - fd) <= 3e-3 * abs(fd) + 1e-5 * scale
