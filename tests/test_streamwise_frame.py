"""The streamwise frame s, t = n × s with its stagnation fallback (docs/theory.md section 5).

References: the identities of the frame (s, t, n orthonormal; s = V/|V| where the flow moves),
the projected freestream at a stagnation point, and one frame for every consumer: the surface
fields, the biased functional and the Stratford number use the same s panel by panel.
"""

import numpy as np
import pytest

from solver.functionals import cost_densities
from solver.primitives import sphere_mesh
from solver.streamwise_frame import STAGNATION_FRACTION, check_freestream, streamwise_frame


def _tangential_velocity(mesh, seed):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(mesh.n_panels, 3))
    return v - np.sum(v * mesh.normals, axis=1)[:, None] * mesh.normals


def test_frame_is_orthonormal_and_follows_the_flow():
    mesh = sphere_mesh(72)
    V, n = _tangential_velocity(mesh, 1), mesh.normals
    s, t, is_moving, speeds = streamwise_frame(V, n, [2.0, 0.0, 0.0])
    assert is_moving.all()
    np.testing.assert_allclose(s, V / np.linalg.norm(V, axis=1)[:, None], rtol=1e-14)
    np.testing.assert_allclose(speeds, np.linalg.norm(V, axis=1), rtol=1e-14)
    np.testing.assert_allclose(t, np.cross(n, s), atol=0)
    for a, b in ((s, t), (s, n), (t, n)):
        np.testing.assert_allclose(np.sum(a * b, axis=1), 0.0, atol=1e-14)


def test_stagnation_threshold_and_fallbacks():
    """Below STAGNATION_FRACTION U the projected freestream; on a head-on panel some unit tangent."""
    mesh = sphere_mesh(72)
    V, n = _tangential_velocity(mesh, 2), mesh.normals
    U = 3.0
    f = U * n[2]  # panel 2 faces the freestream head-on
    V[0] *= 0.5 * STAGNATION_FRACTION * U / np.linalg.norm(V[0])  # just below the threshold
    V[1] *= 2.0 * STAGNATION_FRACTION * U / np.linalg.norm(V[1])  # just above it
    V[2] = 0.0
    s, t, is_moving, speeds = streamwise_frame(V, n, f)
    assert not is_moving[0] and is_moving[1] and not is_moving[2]
    ft = f - (n[0] @ f) * n[0]
    np.testing.assert_allclose(s[0], ft / np.linalg.norm(ft), atol=1e-14)
    np.testing.assert_allclose(s[1], V[1] / np.linalg.norm(V[1]), atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(s, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(np.sum(s[2] * n[2]), 0.0, atol=1e-14)
    assert speeds[0] == 1.0 and speeds[2] == 1.0


def test_blocks_of_freestreams_equal_one_call_each():
    mesh = sphere_mesh(72)
    V = np.stack([_tangential_velocity(mesh, 3), _tangential_velocity(mesh, 4)])
    V[1, :5] = 0.0
    f = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 2.0]])
    both = streamwise_frame(V, mesh.normals, f)
    for b in range(2):
        one = streamwise_frame(V[b], mesh.normals, f[b])
        for x, y in zip(both, one):
            np.testing.assert_array_equal(x[b], y)


def test_biased_density_uses_the_frame():
    """F_b density sqrt((g·s − b)² + (g·t)² + ε²) with s, t of the frame, stagnation panels included."""
    mesh = sphere_mesh(72)
    V, n = _tangential_velocity(mesh, 5), mesh.normals
    V[:3] = 0.0
    g = _tangential_velocity(mesh, 6)
    f = np.array([1.0, 0.2, 0.0])
    s, t, _, _ = streamwise_frame(V, n, f)
    a, c = np.sum(g * s, 1) + 0.3, np.sum(g * t, 1)
    expected = np.sqrt(a * a + c * c + 1e-6)
    np.testing.assert_allclose(cost_densities(g, V, n, f, bias=-0.3, epsilon=1e-3), expected, rtol=1e-14)


def test_invalid_frames_are_refused():
    mesh = sphere_mesh(72)
    V = _tangential_velocity(mesh, 7)
    with pytest.raises(ValueError, match="non-zero"):
        streamwise_frame(V, mesh.normals, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="stagnation_fraction"):
        streamwise_frame(V, mesh.normals, [1.0, 0.0, 0.0], 0.0)
    with pytest.raises(ValueError, match="shape"):
        streamwise_frame(V[:, :2], mesh.normals, [1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="one 3-vector per velocity block"):
        streamwise_frame(np.stack([V, V]), mesh.normals, [1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="finite 3-vector"):
        check_freestream([1.0, np.nan, 0.0])


def test_compiled_frame_equals_the_numpy_one_on_every_branch():
    """Real inputs take a compiled loop; complex ones (the complex step) the NumPy arithmetic.
    Moving panels, stagnation panels with an in-plane freestream, and head-on stagnation
    panels (n parallel to V∞) must agree to rounding."""
    rng = np.random.default_rng(0)
    n = rng.normal(size=(400, 3))
    n[:4] = [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.6, 0.8, 0.0]]
    n /= np.linalg.norm(n, axis=1)[:, None]
    V = rng.normal(size=(2, 400, 3))
    V[:, :100] *= 1e-9  # below the stagnation threshold
    f = np.array([[30.0, 0.0, 0.0], [29.0, 2.0, 0.0]])
    compiled = streamwise_frame(V, n, f)
    reference = streamwise_frame(V + 0j, n, f)
    assert np.array_equal(compiled.is_moving, reference.is_moving)
    assert not compiled.is_moving[:, :100].any() and compiled.is_moving[:, 100:].all()
    for got, want in (
        (compiled.s, reference.s),
        (compiled.t, reference.t),
        (compiled.speeds, reference.speeds),
    ):
        np.testing.assert_allclose(got, want.real, rtol=0, atol=1e-15)
