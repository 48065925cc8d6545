"""The compiled stencil sum (solver.stencil_sums) against NumPy's gather and einsum."""

from __future__ import annotations

import numpy as np

from solver.primitives import sphere_mesh
from solver.stencil_sums import gradient_sums
from solver.surface import build_stencil, fit_weights_and_heights


def test_compiled_gradient_sum_equals_the_einsum():
    mesh = sphere_mesh(578)
    stencil = build_stencil(mesh, ("y",), gradient="cubic")
    weights, _ = fit_weights_and_heights(mesh.nodes, mesh.centroids, mesh.normals, stencil)
    values = np.random.default_rng(0).normal(size=(3, mesh.n_panels))
    n = mesh.n_panels
    safe = np.where(stencil.is_neighbour, stencil.neighbour_idx, np.arange(n)[:, None])
    reference = np.einsum("...nk,nka->...na", values[..., safe] - values[..., :, None], weights)
    got = gradient_sums(values, weights, stencil.neighbour_idx)
    assert got.shape == (3, n, 3)
    assert np.allclose(got, reference, rtol=1e-13, atol=1e-13 * np.abs(reference).max())
    assert np.allclose(
        gradient_sums(values[1], weights, stencil.neighbour_idx), reference[1], rtol=1e-13, atol=1e-12
    )
