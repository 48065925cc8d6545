"""The closure diagonal from the winding number (solver.closure_identity) against the dense one.

Reference: the dense assembly's diagonal 1 − Σ_{i≠j} A_ji, summed over the row
(solver.influence). On a closed body the identity Σ_all Ω = 4π W gives the same number to
rounding; where the identity cannot be trusted (an open surface, one body inside another) the
function must say so (None), so that the fast path sums the rows instead.
"""

from __future__ import annotations

import numpy as np
import pytest

from solver.closure_identity import FLAT_WARP, closed_body_diagonal, winding_closure_holds
from solver.influence import assemble_influence
from solver.mesh import PanelMesh, merge_meshes
from solver.primitives import sphere_mesh
from solver.verification_meshes import jittered_sphere_mesh, mixed_sphere_mesh

#: Rounding of a row sum of ~1000 terms of size ≤ 1/2 (the reference's own error is this size).
AGREEMENT = 1e-11


def _dense_diagonal(mesh: PanelMesh, symmetry: tuple[str, ...]) -> np.ndarray:
    return np.diagonal(assemble_influence(mesh, symmetry)).copy()


def _warped(mesh: PanelMesh) -> np.ndarray:
    c = mesh.corners
    warp = np.einsum("ij,ij->i", 0.5 * (c[:, 1] + c[:, 3] - c[:, 0] - c[:, 2]), mesh.normals)
    return ~mesh.is_triangle & (np.abs(warp) >= FLAT_WARP * mesh.diameters)


@pytest.mark.parametrize("case", ["sphere", "hpv_fairing", "wing_fuselage", "bulb_keel"])
def test_equals_the_dense_closure_on_the_built_in_cases(case):
    """Half bodies on one or two planes (their own images absorbed), a wing root's flat
    parallelograms (centroid on the splitting diagonal), the keel's junction."""
    from static_cases import build_case

    problem = build_case(case).problem
    d = closed_body_diagonal(problem.mesh, problem.symmetry)
    assert d is not None
    dense = _dense_diagonal(problem.mesh, problem.symmetry)
    assert np.max(np.abs(d - dense)) < AGREEMENT


@pytest.mark.parametrize(
    "mesh",
    [jittered_sphere_mesh(6, 0.3, seed=2), mixed_sphere_mesh(6)],
    ids=["warped quads", "quads and triangles"],
)
def test_equals_the_dense_closure_on_warped_and_mixed_panels(mesh):
    d = closed_body_diagonal(mesh, ())
    assert d is not None
    assert np.max(np.abs(d - _dense_diagonal(mesh, ()))) < AGREEMENT


def test_warped_quads_take_the_kernel_branch():
    """The jittered sphere's quads are warped (their centroids off their triangles, on both
    sides), so the test above exercises ω mod 1 and not only the flat value."""
    mesh = jittered_sphere_mesh(6, 0.3, seed=2)
    warped = _warped(mesh)
    assert warped.sum() > 0.9 * mesh.n_panels
    d = _dense_diagonal(mesh, ())
    assert np.ptp(d[warped]) > 1e-3  # far from the flat 1/2: the branch matters


def test_two_separate_bodies_hold_and_agree():
    mesh = merge_meshes([sphere_mesh(200, half=False), sphere_mesh(200, half=False, centre=(4.0, 0.0, 0.0))])
    d = closed_body_diagonal(mesh, ())
    assert d is not None
    assert np.max(np.abs(d - _dense_diagonal(mesh, ()))) < AGREEMENT


def test_a_body_inside_another_is_refused():
    """A point on the inner sphere lies inside the outer one (W = 2 just inside it)."""
    inner = sphere_mesh(200, radius=0.5, half=False)
    mesh = merge_meshes([sphere_mesh(200, half=False), inner])
    assert not winding_closure_holds(mesh, ())
    assert closed_body_diagonal(mesh, ()) is None


def test_an_open_surface_is_refused():
    full = sphere_mesh(200, half=False)
    holed = PanelMesh(full.nodes, full.panels[1:])
    assert closed_body_diagonal(holed, ()) is None
    # a half body without its declared plane is open too
    assert closed_body_diagonal(sphere_mesh(200, half=True), ()) is None
    assert closed_body_diagonal(sphere_mesh(200, half=True), ("y",)) is not None


def test_the_fast_path_uses_it_on_a_closed_body_and_sums_rows_on_an_open_one():
    from solver.fast_solve import FastOperator

    closed = FastOperator(sphere_mesh(600, half=False), (), None)
    assert closed.closure == "winding"
    full = sphere_mesh(600, half=False)
    opened = FastOperator(PanelMesh(full.nodes, full.panels[1:]), (), None)
    assert opened.closure == "row_sums"
