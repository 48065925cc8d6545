"""The bulb-keel case (static_cases/bulb_keel.py, static_cases/keel_mesh.py).

References: docs/theory.md sections 2 (a closed surface subtends 4π from inside: every row of
the influence matrix of the unfolded body sums to 1, exactly for planar panels), 3 (images:
the waterline z = 0 is a symmetry plane, the freestream must lie in it), 4 (wake A with
μ_wake = μ_upper − μ_lower and its normal to the upper side, wake B of constant strength), 5
(no least-squares stencil across a wake line), 6 (k = 0 is the original shape, border nodes
fixed, mirrored nodes share their control points) and 10 (test case 4.4: ~1780 panels,
14 × 6 control points per fairing, leeway 0° and 4°, Re ≥ 10⁷; the ±1 m bound is replaced
by 0.2 m, see static_cases/bulb_keel.py). Identities: the flow does not depend on where the
origin is (a translation changes the potential by a constant only); the
unfolded body is closed with outward normals (divergence theorem: positive volume equal to
that of the analytic surfaces within the chord error of the panels); a left–right symmetric
body at zero leeway has a left–right symmetric solution and no side force. Bounds: the side
force of the fin lies between Helmbold's low-aspect-ratio lift slope (with the hull as a
reflection plane) and the two-dimensional potential-flow slope of its section.
"""

from __future__ import annotations

import dataclasses
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial import cKDTree

from solver.flow import solve_flow
from solver.mesh_checks import aspect_ratios, check_mesh, mesh_warnings
from solver.surface import build_stencil, surface_fields
from solver.wing import NACA4_THICKNESS_COEFFS
from static_cases.bulb_keel import (
    FIN_BULB,
    HULL_FIN,
    MAX_BULB_INDENT,
    MAX_FIN_COMPRESSION,
    Params,
    build,
    side_force_measure,
)

TARGET_PANELS = 1780  # docs/theory.md section 10 (dissertation's mesh-convergence choice)


@pytest.fixture(scope="module")
def case():
    return build()


@pytest.fixture(scope="module")
def solution(case):
    p = case.problem
    alphas, betas = p.flow.angles()
    wake = p.wake_for(p.mesh.nodes)
    return solve_flow(p.mesh, alphas, betas, p.flow.speed_m_s, p.symmetry, wake)


def _panel_mirror(mesh) -> np.ndarray:
    c = mesh.centroids
    dist, idx = cKDTree(c).query(c * [1.0, -1.0, 1.0])
    assert dist.max() < 1e-12
    return idx


# --- mesh --------------------------------------------------------------------------------------
def test_mesh_open_only_on_the_waterline_and_watertight(case):
    mesh = case.problem.mesh
    assert case.problem.symmetry == ("z",)
    counts = mesh.edge_panel_counts
    assert set(np.unique(counts)) <= {1, 2}
    open_nodes = mesh.edges[mesh.open_edge_idx]
    assert len(open_nodes) > 0
    assert np.all(mesh.nodes[open_nodes, 2] == 0.0)  # exactly on the plane
    assert np.all(mesh.nodes[:, 2] <= 0.0)  # the body is the part below the waterline
    # consistent orientation: every interior edge is traversed once in each direction
    p = mesh.panels
    nxt = np.where((p[:, 3] < 0)[:, None], p[:, [1, 2, 0, 0]], p[:, [1, 2, 3, 0]])
    keep = np.ones(p.shape, bool)
    keep[p[:, 3] < 0, 3] = False
    directed = set(zip(p[keep].tolist(), nxt[keep].tolist()))
    assert len(directed) == keep.sum()  # no directed edge twice
    # the half below its plane, and the closed unfolded body
    check_mesh(mesh, ("z",))
    unfolded = mesh.unfolded(("z",))
    assert len(unfolded.open_edge_idx) == 0
    check_mesh(unfolded)
    assert mesh_warnings(mesh) == []
    assert mesh.group_names == ("hull", "fin", "bulb")
    assert all(len(mesh.panels_in_group(g)) > 0 for g in mesh.group_names)


def test_unfolded_volume_is_positive_and_that_of_the_surfaces(case):
    """Divergence theorem V = Σ c·S / 3 on the closed unfolded body, against the analytic
    volumes: canoe body ∫ π b t / 2 dx, bulb (2/3) π R² L (two half prolate spheroids), fin
    ∫ A(z) dz with the NACA section area A = 10 τ c² ∫ f (Abbott & von Doenhoff)."""
    mesh, g, km = case.problem.mesh, case.extra["geometry"], case.extra["keel_mesh"]
    u = mesh.unfolded(("z",))
    volume = float(np.sum(u.centroids * u.area_vectors) / 3.0)
    assert volume > 0
    a = NACA4_THICKNESS_COEFFS
    area_coeff = 10.0 * g.fin_thickness_frac * (2 * a[0] / 3 + a[1] / 2 + a[2] / 3 + a[3] / 4 + a[4] / 5)
    z_root = mesh.nodes[km.fin_node_idx[0], 2].mean()
    z_tip = mesh.nodes[km.fin_node_idx[-1], 2].mean()
    z = np.linspace(z_tip, z_root, 401)
    exact = (
        g.displacement_m3()
        + 2.0 / 3.0 * np.pi * g.bulb_radius_m**2 * g.bulb_length_m
        + np.trapezoid(area_coeff * g.fin_chord(z) ** 2, z)
    )
    # panels are chords of convex sections: slightly less than the analytic volume
    assert 0.97 < 0.5 * volume / exact < 1.0
    assert case.extra["volume_m3"] == pytest.approx(0.5 * volume, rel=1e-12)


def test_normals_point_into_the_water(case):
    mesh, g = case.problem.mesh, case.extra["geometry"]
    n, c = mesh.normals, mesh.centroids
    fin = mesh.panels_in_group("fin")
    side = np.sign(c[fin, 1])
    assert np.all(n[fin, 1] * side >= 0)
    bulb = mesh.panels_in_group("bulb")
    radial = c[bulb] - np.column_stack([c[bulb, 0], 0 * c[bulb, 0], np.full(len(bulb), g.bulb_axis_z_m)])
    assert np.all(np.sum(n[bulb] * radial, axis=1) > 0)
    hull = mesh.panels_in_group("hull")
    assert np.mean(n[hull, 2] < 0) > 0.5  # mostly facing down, none inward:
    assert np.all(g.hull_implicit(c[hull] + 1e-3 * n[hull]) > g.hull_implicit(c[hull] - 1e-3 * n[hull]))


def test_panel_count_and_aspect_ratio(case):
    mesh, km = case.problem.mesh, case.extra["keel_mesh"]
    # ~1780 panels as the solver sees them; the O-ring cells are two triangles each
    n_ring_cells = 2 * km.n_chord * (len(km.hull_ring_w) - 1 + len(km.bulb_ring_w) - 1)
    assert abs(mesh.n_panels - TARGET_PANELS) <= 0.05 * TARGET_PANELS
    assert np.sum(mesh.is_triangle) >= 2 * n_ring_cells
    ar = aspect_ratios(mesh)
    assert np.all(np.isfinite(ar)) and ar.max() < 8.0  # no slivers (6.9 at the hull stem)
    assert np.allclose(ar, case.extra["keel_mesh"].aspect_ratios)
    assert mesh.areas.min() > 1e-3 * np.median(mesh.areas)


def test_junction_nodes_lie_on_both_surfaces(case):
    """The hull conforms to the fin root and the bulb to the fin tip: the shared loops lie
    on the hull (bulb) surface and on the ruled fin surface."""
    mesh, g, km = case.problem.mesh, case.extra["geometry"], case.extra["keel_mesh"]
    root = mesh.nodes[km.fin_node_idx[0]]
    tip = mesh.nodes[km.fin_node_idx[-1]]
    assert np.abs(g.hull_implicit(root)).max() < 1e-9
    r_tip = np.hypot(tip[:, 1], tip[:, 2] - g.bulb_axis_z_m)
    assert np.abs(r_tip - g.bulb_section_radius(tip[:, 0])).max() < 1e-9
    for loop in (root, tip):
        on_fin = g.fin_points(km.loop_xi, km.loop_side, loop[:, 2])
        assert np.abs(on_fin - loop).max() < 1e-12
    # those loops belong to both blocks
    hull_nodes = np.unique(mesh.panels[mesh.panels_in_group("hull")])
    bulb_nodes = np.unique(mesh.panels[mesh.panels_in_group("bulb")])
    assert np.all(np.isin(km.fin_node_idx[0], hull_nodes))
    assert np.all(np.isin(km.fin_node_idx[-1], bulb_nodes))


# --- deformation -------------------------------------------------------------------------------
def test_patches_follow_the_dissertation(case):
    d, p = case.problem.deformation, Params()
    assert [q.name for q in d.patches] == [HULL_FIN, FIN_BULB]
    for q in d.patches:
        assert (q.n_u, q.n_v) == (14, 6) and (q.lower, q.upper) == (-p.bound_m, p.bound_m)
    assert d.n_design == 2 * 14 * 6
    lo, hi = d.bounds()
    assert np.all(lo == -p.bound_m) and np.all(hi == p.bound_m)
    # the bound keeps a fillet from squeezing the patch's fin rows past the fold (h < extent)
    # and an indent from sinking past the bulb's axis
    assert p.bound_m <= MAX_FIN_COMPRESSION * p.fairing_fin_extent_m
    assert p.bound_m <= MAX_BULB_INDENT * 0.5 * p.bulb_diameter_m
    d.check_symmetry_planes(("z",))  # nothing on the waterline moves


def _mesh_quality(case, k):
    """Worst panel turn (min n·n0), worst area ratio and worst fin-row spacing ratio."""
    p, km = case.problem, case.extra["keel_mesh"]
    x = p.deformation.deformed_nodes(k)
    moved = p.mesh.with_nodes(x)
    turn = np.sum(moved.normals * p.mesh.normals, axis=1).min()
    area = (moved.areas / p.mesh.areas).min()
    fin = km.fin_node_idx
    seg = np.linalg.norm(np.diff(x[fin], axis=0), axis=2)
    seg0 = np.linalg.norm(np.diff(p.mesh.nodes[fin], axis=0), axis=2)
    return turn, area, (seg / seg0).min()


def _fin_reach(case) -> float:
    """Shortest distance along a fin line from a junction to its patch's fixed fin row [m]."""
    km, x0 = case.extra["keel_mesh"], case.problem.mesh.nodes
    out = []
    for patch, junction in zip(case.problem.deformation.patches, (0, -1)):
        fixed = set(patch.node_idx[np.all(patch.vectors == 0.0, axis=1)].tolist())
        rows = [r for r in range(len(km.fin_node_idx)) if set(km.fin_node_idx[r]) <= fixed]
        border = rows[0] if junction == 0 else rows[-1]
        out.append(np.linalg.norm(x0[km.fin_node_idx[border]] - x0[km.fin_node_idx[junction]], axis=1).min())
    return float(min(out))


def test_every_design_in_the_box_is_a_valid_mesh(case):
    """|h| <= max |k| (the Bernstein basis is a partition of unity), so the box's corners are
    the worst cases: uniform ±bound (largest fillet and indent) and random sign patterns
    (steepest ripples). No panel may fold (area ratio or normal turned over), and the fin rows
    of a patch keep at least 1 − bound/reach of their spacing (they slide along the fin lines
    with the linear squeeze of the module docstring), which is positive."""
    d, p = case.problem.deformation, Params()
    reach = _fin_reach(case)
    assert p.fairing_fin_extent_m * 0.9 < reach
    rng = np.random.default_rng(11)
    corners = [np.full(d.n_design, p.bound_m), np.full(d.n_design, -p.bound_m)]
    corners += [p.bound_m * rng.choice([-1.0, 1.0], d.n_design) for _ in range(12)]
    for k in corners:
        turn, area, squeeze = _mesh_quality(case, k)
        assert turn > -0.5  # no panel turned by more than 120°
        assert area > 0.2
        assert squeeze >= 1.0 - p.bound_m / reach - 1e-9
    assert 1.0 - p.bound_m / reach >= 1.0 - MAX_FIN_COMPRESSION
    # the uniform fillet squeezes the fin rows by exactly that (they share one magnitude)
    _, _, squeeze = _mesh_quality(case, np.full(d.n_design, p.bound_m))
    assert squeeze == pytest.approx(1.0 - p.bound_m / reach, rel=1e-9)


def test_k_zero_is_the_original_shape(case):
    p = case.problem
    k0 = np.zeros(p.deformation.n_design)
    assert np.array_equal(p.deformation.deformed_nodes(k0), p.mesh.nodes)
    assert np.array_equal(
        p.wake_for(p.deformation.deformed_nodes(k0)).corners, p.wake_for(p.mesh.nodes).corners
    )


def test_random_k_keeps_the_shape_left_right_symmetric(case):
    p, mirror = case.problem, case.extra["mirror_node_idx"]
    x0 = p.mesh.nodes
    assert np.array_equal(mirror[mirror], np.arange(len(x0)))
    assert np.array_equal(x0[mirror] * [1.0, -1.0, 1.0], x0)
    rng = np.random.default_rng(4)
    for _ in range(3):
        x = p.deformation.deformed_nodes(rng.uniform(-0.2, 0.2, p.deformation.n_design))
        assert np.abs(x - x0).max() > 1e-3
        assert np.abs(x[mirror] * [1.0, -1.0, 1.0] - x).max() < 1e-12
    # mirrored nodes share (u, v) and carry mirrored vectors
    for patch in p.deformation.patches:
        pos = {n: i for i, n in enumerate(patch.node_idx)}
        partner = np.array([pos[m] for m in mirror[patch.node_idx]])
        assert np.array_equal(patch.uv[partner], patch.uv)
        assert np.array_equal(patch.vectors[partner] * [1.0, -1.0, 1.0], patch.vectors)


def test_border_and_outside_nodes_stay_fixed(case):
    """The O-ring's outer border (v = 0) and each patch's last fin row do not move, nor does
    anything outside the patches or on the waterline (docs/theory.md section 6)."""
    p, km = case.problem, case.extra["keel_mesh"]
    rng = np.random.default_rng(5)
    disp = p.deformation.displacements(rng.uniform(-0.2, 0.2, p.deformation.n_design))
    moving = np.zeros(p.mesh.n_nodes, bool)
    for patch, ring in zip(p.deformation.patches, (km.hull_ring_idx, km.bulb_ring_idx)):
        v = patch.uv[:, 1]
        assert set(patch.node_idx[v == 0.0].tolist()) == set(ring[-1].tolist())
        fixed = patch.node_idx[np.all(patch.vectors == 0.0, axis=1)]
        assert np.all(disp[fixed] == 0.0)
        fin_rows = [r for r in range(len(km.fin_node_idx)) if set(km.fin_node_idx[r]) <= set(fixed)]
        assert len(fin_rows) == 1  # the patch's fin border row
        assert np.all(np.isin(ring[-1], fixed))
        moving[patch.node_idx] = True
    assert np.all(disp[~moving] == 0.0)
    assert np.all(disp[p.mesh.nodes[:, 2] == 0.0] == 0.0)


def test_fin_keeps_its_shape_and_vectors_follow_the_span(case):
    """d along the fin's lines of constant chord fraction (the LE line at the LE, the TE at
    the TE): moved fin nodes stay on the same ruled fin surface, and they all take the
    junction's magnitude h(u, 1), so they only make room for the moved junction."""
    p, g, km = case.problem, case.extra["geometry"], case.extra["keel_mesh"]
    rng = np.random.default_rng(6)
    x = p.deformation.deformed_nodes(rng.uniform(-0.2, 0.2, p.deformation.n_design))
    fin = km.fin_node_idx
    xi = np.broadcast_to(km.loop_xi, fin.shape)
    side = np.broadcast_to(km.loop_side, fin.shape)
    moved = x[fin.ravel()]
    on_fin = g.fin_points(xi.ravel(), side.ravel(), moved[:, 2])
    assert np.abs(moved - on_fin).max() < 1e-12
    assert np.abs(x[fin] - p.mesh.nodes[fin]).max() > 1e-3
    hull_fin, fin_bulb = p.deformation.patches
    le = km.fin_node_idx[:, 0]
    le_dir = p.mesh.nodes[le[-1]] - p.mesh.nodes[le[0]]
    le_dir /= np.linalg.norm(le_dir)
    for patch, sign, ring in ((hull_fin, 1.0, km.hull_ring_idx), (fin_bulb, -1.0, km.bulb_ring_idx)):
        vec = dict(zip(patch.node_idx.tolist(), patch.vectors))
        d_le = vec[int(le[0 if sign > 0 else -1])]
        assert np.allclose(d_le / np.linalg.norm(d_le), sign * le_dir, atol=1e-12)
        d_te = vec[int(km.te_node_idx[0 if sign > 0 else -1])]
        assert np.allclose(d_te / np.linalg.norm(d_te), [0.0, 0.0, -sign], atol=1e-12)
        z_comp = patch.vectors[np.linalg.norm(patch.vectors, axis=1) > 0, 2]
        assert np.all(-sign * z_comp > 0)
        # full length at the junction (v = 1), where the Eq. 4.5 taper of the ring is one
        at_junction = np.isin(patch.node_idx, ring[0])
        assert np.all(patch.uv[at_junction, 1] == 1.0)
        assert np.allclose(np.linalg.norm(patch.vectors[at_junction], axis=1), 1.0)
        on_fin = np.isin(patch.node_idx, fin)
        assert np.all(patch.uv[on_fin, 1] == 1.0)
        # Eq. 4.5 on the ring: zero slope at the border, 16 (v/2)² (1 − v/2)²
        body = ~on_fin
        v = patch.uv[body, 1]
        assert np.allclose(
            np.linalg.norm(patch.vectors[body], axis=1), 16.0 * (v / 2) ** 2 * (1 - v / 2) ** 2, atol=1e-12
        )


# --- wake --------------------------------------------------------------------------------------
def test_wake_leaves_the_fin_te_at_mesh_nodes(case):
    p, km, g = case.problem, case.extra["keel_mesh"], case.extra["geometry"]
    mesh, wake = p.mesh, p.wake_for(p.mesh.nodes)
    a = ~wake.is_wake_b
    te = km.te_node_idx
    assert a.sum() == len(te) - 1
    assert np.array_equal(wake.te_nodes[a], np.stack([te[1:], te[:-1]], axis=1))
    assert np.array_equal(wake.corners[:, :2], mesh.nodes[wake.te_nodes])  # every strip
    # Kutta panels: upper = starboard (+y), lower = port, both on the TE edge
    n = mesh.normals
    assert np.all(n[wake.upper_idx[a], 1] > 0) and np.all(n[wake.lower_idx[a], 1] < 0)
    for w in np.nonzero(a)[0]:
        for panel in (wake.upper_idx[w], wake.lower_idx[w]):
            assert set(wake.te_nodes[w]) <= set(mesh.panels[panel].tolist())
    # flat in y = 0, normal +y (the upper side), 30 mean chords long
    assert np.all(wake.corners[:, :, 1] == 0.0)
    assert np.allclose(wake.normals, [0.0, 1.0, 0.0])
    x_end = g.fin_te_x_m + 30.0 * 0.5 * (g.fin_root_chord_m + g.fin_tip_chord_m)
    assert np.allclose(wake.corners[:, 2:, 0], x_end)


def test_wake_b_copies_the_root_and_tip_strips(case, solution):
    p, km = case.problem, case.extra["keel_mesh"]
    mesh, wake = p.mesh, solution.wake
    a = np.nonzero(~wake.is_wake_b)[0]
    root, tip = a[0], a[-1]
    b = np.nonzero(wake.is_wake_b)[0]
    on_hull = np.isin(wake.te_nodes[b], km.keel_chain_idx).all(axis=1)
    on_bulb = np.isin(wake.te_nodes[b], km.bulb_chain_idx).all(axis=1)
    assert np.all(on_hull ^ on_bulb)
    assert on_hull.sum() == len(km.keel_chain_idx) - 1
    assert on_bulb.sum() == len(km.bulb_chain_idx) - 1
    for strips, src in ((b[on_hull], root), (b[on_bulb], tip)):
        assert np.all(wake.upper_idx[strips] == wake.upper_idx[src])
        assert np.all(wake.lower_idx[strips] == wake.lower_idx[src])
        assert np.array_equal(
            solution.mu_wake[:, strips], np.repeat(solution.mu_wake[:, [src]], len(strips), axis=1)
        )
    # the sheet behind the hull closes on the waterline (its image continues it); behind the
    # bulb it starts at the fin-tip TE node and ends at the tail point
    assert mesh.nodes[km.keel_chain_idx[-1], 2] == 0.0
    assert km.keel_chain_idx[0] == km.te_node_idx[0] and km.bulb_chain_idx[0] == km.te_node_idx[-1]
    assert np.all(mesh.nodes[km.keel_chain_idx, 1] == 0.0)
    assert np.all(np.diff(mesh.nodes[km.keel_chain_idx, 2]) > 0)  # keel rises: no overlap
    assert np.all(np.diff(mesh.nodes[km.bulb_chain_idx, 2]) < 0)


def test_wake_follows_the_deformed_nodes(case):
    p = case.problem
    rng = np.random.default_rng(7)
    x = p.deformation.deformed_nodes(rng.uniform(-0.2, 0.2, p.deformation.n_design))
    wake = p.wake_for(x)
    assert np.array_equal(wake.corners[:, :2], x[wake.te_nodes])
    assert np.all(wake.corners[:, :, 1] == 0.0)
    base = p.wake_for(p.mesh.nodes)
    shift = x[wake.te_nodes] - p.mesh.nodes[wake.te_nodes]  # corners translate with nodes
    assert np.allclose(wake.corners[:, [3, 2]] - base.corners[:, [3, 2]], shift, atol=1e-14)


# --- flow --------------------------------------------------------------------------------------
def test_flow_is_leeway_in_the_waterline_plane(case):
    flow = case.problem.flow
    assert flow.angle_plane == "beta" and flow.alphas_deg == (0.0, 4.0)
    alphas, betas = flow.angles()
    assert np.all(alphas == 0.0) and np.array_equal(betas, [0.0, 4.0])
    assert flow.speed_m_s * case.reference_length_m / flow.nu_m2_s >= 1e7


def test_flow_solve_symmetry_and_side_force(case, solution):
    p = case.problem
    mu = solution.mu
    assert np.all(np.isfinite(mu)) and np.all(np.isfinite(solution.mu_wake))
    # β = 0: a left–right symmetric body has a left–right symmetric solution, no circulation
    mirror = _panel_mirror(p.mesh)
    scale = np.abs(mu[1]).max()
    assert np.abs(mu[0, mirror] - mu[0]).max() < 1e-9 * scale
    s = side_force_measure(solution.mu_wake, solution.wake)
    assert abs(s[0]) < 1e-9 * abs(s[1])
    # β = +4°: flow from port, starboard (+y) is the suction side: μ_wake < 0, force +y
    assert np.all(solution.mu_wake[1] < 0)
    assert s[1] < 0
    # the fin's share (wake A) between Helmbold's slope for the fin with the hull as a
    # reflection plane (A_eff = 2 b² / S; the bulb end plate raises it) and the 2-D slope of
    # a thick section in potential flow, 2π (1 + 0.77 τ)
    g, km = case.extra["geometry"], case.extra["keel_mesh"]
    z_root = p.mesh.nodes[km.fin_node_idx[0], 2].mean()
    z_tip = p.mesh.nodes[km.fin_node_idx[-1], 2].mean()
    span = z_root - z_tip
    s_fin = span * 0.5 * float(g.fin_chord(z_root) + g.fin_chord(z_tip))
    a = ~solution.wake.is_wake_b
    dz = solution.wake.corners[a, 2, 2] - solution.wake.corners[a, 3, 2]
    cy_fin = -2.0 * float(solution.mu_wake[1, a] @ dz) / (p.flow.speed_m_s * s_fin)
    beta = np.radians(4.0)
    aspect = 2.0 * span**2 / s_fin
    helmbold = 2 * np.pi * aspect / (2.0 + np.sqrt(aspect**2 + 4.0))
    two_d = 2 * np.pi * (1.0 + 0.77 * g.fin_thickness_frac)
    assert helmbold * beta < cy_fin < two_d * beta


def test_side_force_measure_matches_trefftz_lift(case, solution):
    with pytest.raises(ValueError, match="one strength per wake panel"):
        side_force_measure(solution.mu_wake[:, :-1], solution.wake)
    from solver.wake import trefftz_lift

    s = side_force_measure(solution.mu_wake, solution.wake)
    tl = trefftz_lift(solution, case.s_ref_m2)
    # Kutta–Joukowski of the unfolded body (image doubles it): F_y = −2 ρ U cos β Σ μ Δz
    cy = -2.0 * 2.0 * np.cos(np.radians(solution.betas_deg)) * s / (solution.speed * case.s_ref_m2)
    assert np.allclose(tl.force_coefficients[:, 1], cy, rtol=1e-12, atol=1e-14)


def test_case_runs_in_the_evaluator_and_its_gradients_match_central_differences(case):
    """The whole chain on this case (deformed nodes → wake on the moved TE, keel and bulb
    lines → μ → Cp, ∇Cp → F_w, G_M): the adjoint's gradient, which assumes the wake corners
    translate with their anchor nodes, equals central differences (SLSQP needs both)."""
    from solver.adjoint import compute_gradients
    from solver.analysis import Evaluator

    ev = Evaluator(case.problem)
    rng = np.random.default_rng(8)
    k = rng.uniform(-0.05, 0.05, ev.n_design)
    e = ev.evaluate(k)
    assert np.isfinite(e.F) and np.all(np.isfinite(e.G_M)) and e.G_M.shape == (2,)
    frozen = e.stratford_params
    grads = compute_gradients(ev, ev.evaluate(k, frozen))
    h = 1e-4  # the truncation error is below the rounding noise of the solve at 1e-5
    for i in (5, 120):  # one control point of each fairing
        step = np.zeros(ev.n_design)
        step[i] = h
        plus, minus = ev.evaluate(k + step, frozen), ev.evaluate(k - step, frozen)
        assert grads.dF_dk[i] == pytest.approx((plus.F - minus.F) / (2 * h), rel=1e-5, abs=1e-8)
        assert np.allclose(grads.dG_M_dk[:, i], (plus.G_M - minus.G_M) / (2 * h), rtol=1e-4, atol=1e-7)


# --- accuracy at the junctions ------------------------------------------------------------------
def test_fairing_panels_are_flat_so_the_closure_diagonal_is_the_flat_value(case):
    """docs/theory.md section 2: a collocation point on a flat panel, approached from inside, sees
    its own panel under 2π (A_jj = 1/2, plus the own image's share), and the closed unfolded
    body under 4π. solver.influence takes A_jj from the closure identity 1 − Σ_{i≠j} A_ji; on
    the fairings (triangulated O-rings, conical fin) it must equal the flat value, because
    their collocation points lie on their planar panels. For the former warped ring quads the
    two differed by up to 0.5 % (the cause of the Cp scatter there)."""
    from solver.influence import assemble_influence, solid_angles

    p = case.problem
    mesh = p.mesh
    fairings = p.cost.region_idx
    diag = np.diag(assemble_influence(mesh, p.symmetry))[fairings]
    own_image = np.array(
        [
            solid_angles(
                mesh.centroids[j] * [1.0, 1.0, -1.0], mesh.corners[j : j + 1], mesh.is_triangle[j : j + 1]
            )[0, 0]
            for j in fairings
        ]
    ) / (4.0 * np.pi)
    assert np.abs(diag - (0.5 + own_image)).max() < 1e-10
    assert np.all(mesh.is_triangle[p.stratford.region_idx])  # the O-ring cells


def test_fairing_flow_does_not_depend_on_the_origin(case, solution):
    """Translating body and wake changes Φ by a constant only (V∞ · shift), so Cp must not
    change. With A's rows summing to 1 the discrete solution shifts μ by that constant exactly
    (the warped ring quads with A_jj = 1/2 broke this by ±0.3–0.6 in Cp)."""
    p = case.problem
    shift = np.array([-4.9, 0.0, 0.0])  # origin near the fin instead of the bow
    wake = solution.wake
    moved = solve_flow(
        p.mesh.with_nodes(p.mesh.nodes + shift),
        *p.flow.angles(),
        p.flow.speed_m_s,
        p.symmetry,
        dataclasses.replace(wake, corners=wake.corners + shift),
    )
    st = build_stencil(p.mesh, p.symmetry, wake=wake)
    cp0 = surface_fields(solution, st).cp
    cp1 = surface_fields(moved, st).cp
    region = p.cost.region_idx
    assert np.abs(cp1[:, region] - cp0[:, region]).max() < 1e-6
    mu_shift = moved.mu - solution.mu  # μ = −Φ: −V∞ · shift everywhere on the fairings
    expected = -(solution.v_inf @ shift)[:, None]
    assert np.abs(mu_shift[:, region] - expected).max() < 1e-8 * np.abs(expected).max()


def test_no_stencil_reaches_across_the_wake_b_lines(case):
    """Across the keel and bulb lines that wake B leaves, Φ jumps by −μ_wake (docs/theory.md
    section 4): the Evaluator's stencil takes no neighbour on the other side of the sheet
    at a node inside such a line (docs/theory.md section 5; solver.surface.build_stencil)."""
    from solver.analysis import Evaluator

    p, km = case.problem, case.extra["keel_mesh"]
    stencil = Evaluator(p).stencil
    c = p.mesh.centroids
    corners = [set(row.tolist()) for row in p.mesh.corner_idx]
    checked = 0
    for chain in (km.keel_chain_idx, km.bulb_chain_idx):
        inner = set(chain[1:-1].tolist())
        for i in range(p.mesh.n_panels):
            on_line = corners[i] & inner
            if not on_line or p.mesh.group_names[p.mesh.group_idx[i]] == "fin":
                continue
            for j in stencil.neighbour_idx[i][stencil.is_neighbour[i]]:
                if corners[j] & on_line:
                    checked += 1
                    assert np.sign(c[j, 1]) == np.sign(c[i, 1])
    assert checked > 50


# --- Stratford and L_lam -------------------------------------------------------------------------
def test_stratford_region_is_the_fairing_surfaces_and_l_lam_is_linear_across_them(case):
    """G over the moving hull and bulb panels (the fairings; the fin keeps its section),
    Cp,min and x_m from there; L_lam linear in the ring's radial fraction across each
    fairing, from the fin's value at the junction to the hull's (bulb's) at the border
    (Section 4.4.1: maxima at hull and bulb, minima at the fin)."""
    p = Params(laminar="fixed")  # the fixed law; the traced one: the test below
    case = build(p)
    km, mesh = case.extra["keel_mesh"], case.problem.mesh
    s, d = case.problem.stratford, case.problem.deformation
    assert (s.g_crit, s.a0, s.heaviside) == (0.39, 100.0, None)
    fin = mesh.group_names.index("fin")
    moving = d.moving_panel_idx
    fairings = moving[mesh.group_idx[moving] != fin]
    # without the panels next to the fin's trailing edge and its junctions, G tapered to full
    # weight at 15 % of the fin chord (static_cases.singular_edges)
    assert set(s.region_idx) < set(fairings) and len(s.region_idx) > 0.5 * len(fairings)
    assert np.all(s.panel_weights[np.setdiff1d(fairings, s.region_idx)] == 0.0)
    assert np.all(s.panel_weights[s.region_idx] > 0.0)
    assert set(case.problem.cost.region_idx) == set(moving)  # F over the whole patches
    lam = s.laminar
    assert lam.mode == "panels"
    l_lam = np.asarray(lam.panel_values_m)
    assert l_lam.shape == (mesh.n_panels,)
    for ring, w, body, group in (
        (km.hull_ring_idx, km.hull_ring_w, p.laminar_hull_m, "hull"),
        (km.bulb_ring_idx, km.bulb_ring_w, p.laminar_bulb_m, "bulb"),
    ):
        node_w = dict(zip(ring.ravel().tolist(), np.repeat(w, ring.shape[1])))
        cells = [i for i in s.region_idx if mesh.group_names[mesh.group_idx[i]] == group]
        w_bar = np.array([np.mean([node_w[n] for n in set(mesh.corner_idx[i].tolist())]) for i in cells])
        expected = p.laminar_fin_m + w_bar * (body - p.laminar_fin_m)
        assert np.allclose(l_lam[cells], expected, rtol=1e-12)
        assert p.laminar_fin_m < l_lam[cells].min() < l_lam[cells].max() < body
    # the frozen parameters carry the same law, and G uses it
    from solver.analysis import Evaluator

    # (one suction peak for the region, ``recovery="region"``: Cp,min and x_m are its panel's)
    region_peak = replace(case.problem, stratford=replace(s, recovery="region"))
    e = Evaluator(region_peak).evaluate(np.zeros(d.n_design))
    for f, params in enumerate(e.stratford_params):
        assert np.array_equal(params.laminar_lengths(mesh.n_panels), l_lam)
        i_min = s.region_idx[np.argmin(e.fields.cp[f][s.region_idx])]
        assert params.cp_min == e.fields.cp[f][i_min]
        assert params.x_m == pytest.approx(mesh.centroids[i_min, 0], abs=1e-12)
        g = np.real(e.stratford[f].g_panels)
        outside = np.setdiff1d(np.arange(mesh.n_panels), s.region_idx)
        assert np.all(g[outside] == 0.0)


def test_traced_laminar_lengths_are_largest_at_the_hull_and_bulb_and_smallest_at_the_fin(case):
    """The default L_lam (``laminar="traced"``): the same law across each fairing with the
    fin's, hull's and bulb's lengths traced per leeway angle (Section 4.4.1: maxima at the
    hull and bulb, minima at the fin), so the two angles differ; rows of the law sum to 1."""
    from solver.analysis import Evaluator
    from static_cases.bulb_keel import laminar_weights

    s, mesh = case.problem.stratford, case.problem.mesh
    assert s.laminar.mode == "blend" and len(s.laminar.seed_groups_m) == 3
    w = np.asarray(s.laminar.panel_weights)
    np.testing.assert_array_equal(w, laminar_weights(case.extra["keel_mesh"]))
    np.testing.assert_allclose(w.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    e = Evaluator(case.problem).evaluate(np.zeros(case.problem.deformation.n_design))
    per_angle = []
    for params in e.stratford_params:
        l_lam = params.laminar_lengths(mesh.n_panels)
        fin = l_lam[mesh.group_idx == mesh.group_names.index("fin")]
        assert np.ptp(fin) == 0.0  # the fin's one value
        region = s.region_idx
        for group in ("hull", "bulb"):
            cells = region[mesh.group_idx[region] == mesh.group_names.index(group)]
            assert fin[0] < l_lam[cells].min() - 1e-9 < l_lam[cells].max()
        per_angle.append(l_lam)
    # each angle its own: on the region the fin's length is 0.113 m at 0° and 0.193 m at 4°
    # (cubic fit; 0.116 / 0.193 first-order), the largest relative change of the law
    change = np.abs(per_angle[0] - per_angle[1]) / np.maximum(per_angle[0], per_angle[1])
    assert change.max() > 0.25


def test_one_fairing_at_a_time(case):
    only = build(Params(fairings=HULL_FIN))
    d = only.problem.deformation
    assert [q.name for q in d.patches] == [HULL_FIN] and d.n_design == 84
    s = only.problem.stratford
    mesh = only.problem.mesh
    assert np.all(mesh.group_idx[s.region_idx] == mesh.group_names.index("hull"))
    both = np.asarray(case.problem.stratford.laminar.panel_weights)
    assert np.array_equal(np.asarray(s.laminar.panel_weights), both)  # one law for all


@pytest.mark.parametrize(
    "change, words",
    [
        (dict(hull_length_m=-1.0), "hull_length_m must be positive"),
        (dict(n_chord=14.0), "n_chord must be an integer"),
        (dict(fin_span_m=float("nan")), "finite"),
        (dict(fairings="keel"), "fairings must be one of"),
        (dict(leeway_deg=(0.0, 4.0, 8.0)), "leeway_deg must be 2 finite numbers"),
        (dict(leeway_deg=(0.0, 30.0)), "beyond 20"),
        (dict(fin_root_le_x_m=2.0), "aft of the deepest hull section"),
        (dict(bulb_lead_m=0.0, bulb_max_diameter_x_frac=0.6), "ahead of the fin's trailing edge"),
        (dict(fin_thickness_frac=0.24, bulb_diameter_m=0.3), "too thick for the bulb"),
        (dict(fairing_fin_extent_m=0.7), "would meet on the fin"),
        (dict(bound_m=0.3), "fairing_fin_extent_m"),
        (dict(bound_m=0.2, bulb_diameter_m=0.4), "bulb radii"),
        (dict(slider_range_m=0.25), "must not exceed bound_m"),
        (dict(angle_weight=1.5), "angle_weight must lie in"),
        (dict(hull_beam_m=12.0), "longer than wide"),
        (dict(n_control_u=1), "2 × 2 control points"),
    ],
)
def test_params_validation(change, words):
    with pytest.raises(ValueError, match=words):
        Params(**change)


def test_build_rejects_layouts_that_do_not_fit():
    with pytest.raises(ValueError, match="hull_fairing_width_m"):
        build(Params(hull_fairing_width_m=0.05))
    with pytest.raises(ValueError, match="n_chord"):
        build(Params(n_chord=6))
    with pytest.raises(ValueError, match="bulb_keel.Params"):
        build(dataclasses.asdict(Params()))


def test_params_are_json_friendly():
    import json

    p = Params()
    again = Params(**json.loads(json.dumps(dataclasses.asdict(p))))
    assert again == p
