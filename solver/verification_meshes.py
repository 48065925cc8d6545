"""Closed meshes of the kinds other panel codes are verified on, for accuracy studies.

The project's own cases are structured quads (and the sphere of :mod:`solver.primitives`);
these are the meshes a user brings from elsewhere (docs/theory.md section 10):

- :func:`latlong_ellipsoid_mesh`: latitude–longitude mesh of a sphere, spheroid or triaxial
  ellipsoid with its poles on the x axis (triangle fans at the poles);
- :func:`cube_sphere_mesh`: a cube's face grids projected on the sphere (quads only; eight
  vertices of valence 3 where three faces meet);
- :func:`icosphere_mesh`: a subdivided icosahedron (triangles only; twelve vertices of
  valence 5);
- :func:`mixed_sphere_mesh`: the cube sphere with a third of its quads split into triangles
  (triangles beside quads everywhere);
- :func:`jittered_sphere_mesh`: the cube sphere with every node moved tangentially by a
  random fraction of an edge and put back on the sphere.

All are full closed bodies centred at the origin with normals pointing out of the body, every
node on the exact surface (x/a)² + (y/b)² + (z/c)² = 1.
"""

from __future__ import annotations

import numpy as np

from .mesh import PanelMesh, merge_meshes


def _outward(nodes: np.ndarray, panels: np.ndarray) -> PanelMesh:
    """The mesh with every panel's normal pointing away from the origin (flipped one by one)."""
    mesh = PanelMesh(nodes, panels)
    inward = np.sum(mesh.normals * mesh.centroids, axis=1) < 0
    p = mesh.panels.copy()
    tri = mesh.is_triangle
    p[inward & tri] = p[inward & tri][:, [0, 2, 1, 3]]
    p[inward & ~tri] = p[inward & ~tri][:, [0, 3, 2, 1]]
    return PanelMesh(nodes, p)


def _check_axes(axes) -> np.ndarray:
    a = np.asarray(axes, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ValueError(f"axes must be three positive semi-axes (a, b, c) [m]; got {axes!r}.")
    return a


def latlong_ellipsoid_mesh(n_lat: int, n_lon: int, axes=(1.0, 1.0, 1.0)) -> PanelMesh:
    """Latitude–longitude mesh of the ellipsoid with semi-axes ``axes``, poles at x = ±a.

    ``n_lat`` bands of equal polar angle θ (measured from +x), ``n_lon`` meridians of equal
    longitude; the first and last bands are fans of ``n_lon`` triangles, the rest quads:
    ``n_lon · n_lat`` panels. Nodes at (a cos θ, b sin θ cos φ, c sin θ sin φ).
    """
    if n_lat < 2 or n_lon < 3:
        raise ValueError(f"need n_lat >= 2 and n_lon >= 3; got {n_lat} × {n_lon}.")
    a = _check_axes(axes)
    theta = np.linspace(0.0, np.pi, n_lat + 1)[1:-1]
    phi = np.linspace(0.0, 2.0 * np.pi, n_lon + 1)[:-1]
    tt, pp = np.meshgrid(theta, phi, indexing="ij")
    ring = np.stack([np.cos(tt), np.sin(tt) * np.cos(pp), np.sin(tt) * np.sin(pp)], axis=-1)
    nodes = np.vstack([[[1.0, 0.0, 0.0]], ring.reshape(-1, 3), [[-1.0, 0.0, 0.0]]]) * a
    south = len(nodes) - 1

    def node(r, j):
        return 1 + r * n_lon + (j % n_lon)

    j = np.arange(n_lon)
    panels = [np.stack([np.zeros(n_lon, int), node(0, j + 1), node(0, j), -np.ones(n_lon, int)], 1)]
    for r in range(n_lat - 2):
        panels.append(np.stack([node(r, j), node(r, j + 1), node(r + 1, j + 1), node(r + 1, j)], 1))
    panels.append(
        np.stack([node(n_lat - 2, j), node(n_lat - 2, j + 1), np.full(n_lon, south), -np.ones(n_lon, int)], 1)
    )
    return _outward(nodes, np.vstack(panels))


def _cube_face_grids(n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """The six faces of the cube [-1, 1]³ as (nodes (n+1, n+1, 3), quads (n², 4)) grids."""
    s = np.linspace(-1.0, 1.0, n + 1)
    uu, vv = np.meshgrid(s, s, indexing="ij")
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    quads = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1).reshape(-1, 4)
    faces = []
    for k in range(3):
        i, j = [m for m in range(3) if m != k]
        for side in (-1.0, 1.0):
            nodes = np.zeros((n + 1, n + 1, 3))
            nodes[..., i], nodes[..., j], nodes[..., k] = uu, vv, side
            faces.append((nodes.reshape(-1, 3), quads))
    return faces


def cube_sphere_mesh(n_per_face: int, radius: float = 1.0) -> PanelMesh:
    """The cube [-1, 1]³ with ``n_per_face`` × ``n_per_face`` quads per face, each node moved
    radially onto the sphere of ``radius`` (6 n² quads)."""
    if n_per_face < 1:
        raise ValueError(f"n_per_face must be at least 1; got {n_per_face}.")
    if not radius > 0:
        raise ValueError(f"radius must be positive; got {radius}.")
    parts = [PanelMesh(nodes, quads) for nodes, quads in _cube_face_grids(n_per_face)]
    cube = merge_meshes(parts, weld_tol=1e-9)
    nodes = radius * cube.nodes / np.linalg.norm(cube.nodes, axis=1)[:, None]
    return _outward(nodes, cube.panels)


def mixed_sphere_mesh(n_per_face: int, radius: float = 1.0) -> PanelMesh:
    """:func:`cube_sphere_mesh` with the quads whose face-grid indices satisfy
    (i + 2 j) mod 3 = 0 split into two triangles along a diagonal (about a third of them)."""
    base = cube_sphere_mesh(n_per_face, radius)
    n = n_per_face
    i, j = np.divmod(np.arange(n * n), n)
    split = np.tile((i + 2 * j) % 3 == 0, 6)
    p = base.panels
    tri_a = np.c_[p[split][:, [0, 1, 2]], -np.ones(split.sum(), int)]
    tri_b = np.c_[p[split][:, [0, 2, 3]], -np.ones(split.sum(), int)]
    return _outward(base.nodes, np.vstack([p[~split], tri_a, tri_b]))


def jittered_sphere_mesh(
    n_per_face: int, fraction: float = 0.2, seed: int = 0, radius: float = 1.0
) -> PanelMesh:
    """:func:`cube_sphere_mesh` with every node moved tangentially by ``fraction`` of the mean
    edge length in a random direction (seeded), then put back on the sphere."""
    if not 0.0 <= fraction < 0.5:
        raise ValueError(f"fraction must lie in [0, 0.5) so that no panel folds; got {fraction}.")
    base = cube_sphere_mesh(n_per_face, radius)
    edge = np.mean(np.linalg.norm(np.diff(base.nodes[base.edges], axis=1)[:, 0], axis=1))
    rng = np.random.default_rng(seed)
    x = base.nodes
    r_hat = x / np.linalg.norm(x, axis=1)[:, None]
    step = rng.standard_normal(x.shape)
    step -= np.sum(step * r_hat, axis=1)[:, None] * r_hat
    step *= (fraction * edge / np.linalg.norm(step, axis=1))[:, None]
    moved = x + step
    return _outward(radius * moved / np.linalg.norm(moved, axis=1)[:, None], base.panels)


def icosphere_mesh(subdivisions: int, radius: float = 1.0) -> PanelMesh:
    """An icosahedron with every triangle split into 4 ``subdivisions`` times, nodes projected
    on the sphere (20 · 4^subdivisions triangles)."""
    if subdivisions < 0:
        raise ValueError(f"subdivisions must be >= 0; got {subdivisions}.")
    t = 0.5 * (1.0 + np.sqrt(5.0))
    nodes = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t]]
    nodes += [[0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]
    faces = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4]]
    faces += [[11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8]]
    faces += [[3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    x = [np.array(v, float) / np.linalg.norm(v) for v in nodes]
    tris: list[tuple[int, int, int]] = [(a, b, c) for a, b, c in faces]
    for _ in range(subdivisions):
        tris = _split_triangles(tris, x)
    panels = np.c_[np.array(tris), -np.ones(len(tris), int)]
    return _outward(radius * np.array(x), panels)


def _split_triangles(tris: list[tuple[int, int, int]], x: list[np.ndarray]) -> list[tuple[int, int, int]]:
    """Each triangle into four through its edge midpoints (appended to ``x``, on the sphere)."""
    midpoint: dict[tuple[int, int], int] = {}

    def mid(a: int, b: int) -> int:
        key = (min(a, b), max(a, b))
        if key not in midpoint:
            m = x[a] + x[b]
            x.append(m / np.linalg.norm(m))
            midpoint[key] = len(x) - 1
        return midpoint[key]

    out = []
    for a, b, c in tris:
        ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
        out += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
    return out


def ellipsoid_mesh_from_sphere(sphere: PanelMesh, axes) -> PanelMesh:
    """A mesh of the unit sphere stretched to the ellipsoid with semi-axes ``axes``."""
    return sphere.with_nodes(sphere.nodes * _check_axes(axes))
