"""The strips' tracer (solver/boundary_layer/tracing.py, triangles.py): its projection onto a
one-ring skips triangles by a bound, and its flow-independent part is cached per mesh.

References: the exhaustive search (the closest point of every triangle of the ring, the first
at the least distance), which the culled search must reproduce exactly; and the triangulation
built anew for a mesh, which the cached one must equal.
"""

import numpy as np

from solver.boundary_layer.tracing import _closest_on_triangle, _project, triangulate_flow
from solver.boundary_layer.triangles import mesh_triangles
from solver.primitives import sphere_mesh
from static_cases import build_case


def _exhaustive(q, ring, corners):
    best, best_d2, bary = -1, np.inf, None
    for t in ring:
        d2, u, v, w = _closest_on_triangle(q, corners[t, 0], corners[t, 1], corners[t, 2])
        if d2 < best_d2:
            best, best_d2, bary = t, d2, (u, v, w)
    return best, bary


def test_culled_projection_is_the_exhaustive_search():
    """Points a march step or so away from a triangle, on and off the surface (the keel:
    quads split in two, a fin–hull corner, a waterline plane)."""
    case = build_case("bulb_keel")
    mesh = case.problem.mesh
    tri = triangulate_flow(mesh, np.tile([1.0, 0.0, 0.0], (mesh.n_panels, 1)), case.problem.symmetry)
    rng = np.random.default_rng(11)
    bary, point = np.empty(3), np.empty(3)
    skipped = 0
    for t in rng.integers(0, len(tri.tris), 3000):
        ring = tri.ring_idx[tri.ring_ptr[t] : tri.ring_ptr[t + 1]]
        lateral = rng.normal(size=3)
        q = tri.centres[t] + rng.uniform(0.0, 1.2) * tri.radii[t] * lateral / np.linalg.norm(lateral)
        args = (tri.ring_ptr[t], tri.ring_ptr[t + 1], tri.ring_idx, tri.corners, tri.tri_normals)
        found = _project(q, t, *args, tri.centres, tri.radii, bary, point)
        expected, expected_bary = _exhaustive(q, ring, tri.corners)
        assert found == expected
        assert tuple(bary) == expected_bary
        # how many the bound skipped, from how close the bounding discs come
        d_hint = np.sqrt(_closest_on_triangle(q, *tri.corners[t])[0])
        skipped += int(np.sum(np.linalg.norm(tri.centres[ring] - q, axis=1) > d_hint + tri.radii[ring]))
    assert skipped > 0  # the test reaches the skipping branch


def test_one_panel_list_shares_its_connectivity_and_each_shape_has_its_geometry():
    mesh = sphere_mesh(200, half=True)
    moved = mesh.with_nodes(mesh.nodes * np.array([1.2, 1.0, 1.0]))
    first, again, other = mesh_triangles(mesh), mesh_triangles(mesh), mesh_triangles(moved)
    assert again is first
    assert other.topology is first.topology
    assert np.allclose(other.corners[..., 0], 1.2 * first.corners[..., 0])
    velocity = np.random.default_rng(2).normal(size=(moved.n_panels, 3))
    cached = triangulate_flow(moved, velocity, ("y",))
    fresh = triangulate_flow(moved.with_nodes(moved.nodes), velocity, ("y",))  # a new mesh object
    for name in ("corner_velocity", "corner_divergence", "steps", "ring_idx", "radii"):
        assert np.array_equal(getattr(cached, name), getattr(fresh, name)), name
    assert not first.corners.flags.writeable  # shared by every later flow: read-only
