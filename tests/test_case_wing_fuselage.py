"""Wing–fuselage junction case (dissertation Section 4.3): mesh, fairing patch, wake and flow.

References
----------
- Divergence theorem: the signed volume of the closed body (half model and its image) is
  positive with outward normals (docs/theory.md section 2) and equals the analytic volume of the
  body of revolution plus the exposed wing, ∫ π r² dx + 2 ∫ A_section dy, to the faceting error.
- The junction is the exact intersection of the wing with the cylinder: root nodes satisfy
  y² + z² = R² and lie on the ruled wing surface.
- Helmbold's lift slope of a finite wing, CLα = a0 / (sqrt(1 + (a0/πA)²) + a0/πA)
  (Helmbold 1942), with the thick-section slope a0 = 2π (1 + 0.77 t/c) (Katz & Plotkin,
  Low-Speed Aerodynamics, 2nd ed. 2001, Eq. 6.61).
- Thin-airfoil zero-lift angle α_L0 = −(1/π) ∫_0^π (dz_c/dx)(cos θ − 1) dθ (Abbott & von
  Doenhoff 1959, Eq. 4.23).
- Kutta–Joukowski lift of the wake (Trefftz plane) and the pressure-integrated lift are two
  independent measures of the same force (docs/theory.md section 5).
- Fuselage upwash: in potential cross-flow past a circle the vertical velocity at its side is
  2 U sin α, so the wing root sees a larger incidence than the outer wing (dissertation
  Section 4.3): its suction peak is deeper.
- Discrete Gauss identity: the solid angles of a closed polyhedron seen from a point inside it
  add up to 4π (docs/theory.md section 2), so with A_jj = 1/2 every row of the influence matrix of
  the unfolded body sums to 1 exactly when panel j is flat; it fails on twisted quads.
"""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import quad

from solver.analysis import Evaluator
from solver.deformation import taper_two_sided
from solver.flow import solve_flow
from solver.forces import integrate_pressure
from solver.influence import assemble_influence, solid_angles
from solver.mesh_checks import aspect_ratios, check_mesh, signed_volumes
from solver.streamlines import laminar_length, trace_streamline
from solver.surface import build_stencil, surface_fields
from solver.wake import trailing_edge_from_nodes, trefftz_lift
from static_cases import build_case
from static_cases import wing_fuselage as wf
from static_cases.junction_mesh import build_junction_mesh, triangulated

P = wf.Params()


@pytest.fixture(scope="module")
def case():
    return wf.build(P)


@pytest.fixture(scope="module")
def jm(case):
    return case.extra["junction_mesh"]


@pytest.fixture(scope="module")
def solution(case):
    pr = case.problem
    return solve_flow(
        pr.mesh,
        alphas_deg=pr.flow.alphas_deg,
        speed=pr.flow.speed_m_s,
        symmetry=pr.symmetry,
        wake=pr.wake_for(pr.mesh.nodes),
    )


@pytest.fixture(scope="module")
def evaluation(case):
    logging.getLogger("solver.surface").setLevel(logging.ERROR)  # the flat tip's TE corner
    ev = Evaluator(case.problem)
    return ev, ev.evaluate(np.zeros(ev.n_design))


@pytest.fixture(scope="module")
def region_evaluation(case):
    """The original under ``recovery="region"`` (one suction peak for the region): the set-up
    the laminar-length defaults were derived with (see the module docstring of the case)."""
    logging.getLogger("solver.surface").setLevel(logging.ERROR)
    pr = case.problem
    ev = Evaluator(replace(pr, stratford=replace(pr.stratford, recovery="region")))
    return ev, ev.evaluate(np.zeros(ev.n_design))


def _section_area_unit(g) -> float:
    xi = 0.5 * (1.0 - np.cos(np.linspace(0.0, np.pi, 2001)))
    xu, zu = g.section(xi, True)
    xl, zl = g.section(xi, False)
    return float(np.trapezoid(zu, xu) - np.trapezoid(zl, xl))


# --- mesh ------------------------------------------------------------------------------------
def test_mesh_is_watertight_except_on_the_symmetry_plane(case):
    mesh = case.problem.mesh
    check_mesh(mesh, ("y",))  # raises on open edges off y = 0, bad orientation, slivers of area
    assert mesh.edge_panel_counts.max() == 2
    open_nodes = mesh.edges[mesh.open_edge_idx]
    assert len(open_nodes) > 0 and np.all(mesh.nodes[open_nodes, 1] == 0.0)
    assert set(mesh.group_names) == {"fuselage", "wing", "tip"}
    # the unfolded body is closed: every edge used twice, zero total vector area
    full = mesh.unfolded(("y",))
    assert full.edge_panel_counts.min() == 2 and full.edge_panel_counts.max() == 2
    assert np.linalg.norm(full.area_vectors.sum(axis=0)) < 1e-12 * full.areas.sum()


def test_normals_point_out_and_the_volume_is_the_analytic_one(case, jm):
    g = jm.geometry
    volume = signed_volumes(case.problem.mesh, ("y",))
    assert volume.shape == (1,) and volume[0] > 0
    v_fus = quad(lambda x: np.pi * g.radius(x) ** 2, 0.0, g.fuselage_length_m, limit=200)[0]
    # exposed wing, both sides: section area ∝ c², from the junction (y ≈ R) to the tip
    a_unit = _section_area_unit(g)
    y_root = float(np.mean(case.problem.mesh.nodes[jm.root_node_idx, 1]))
    v_wing = 2.0 * quad(lambda y: a_unit * g.chord(y) ** 2, y_root, g.semi_span_m)[0]
    assert volume[0] == pytest.approx(v_fus + v_wing, rel=0.02)


def test_panel_count_and_aspect_ratios():
    case = wf.build(P)
    mesh = case.problem.mesh
    # the dissertation's 1150 (Section 4.3), counted before the fuselage quads that the patch
    # can move are split into two planar triangles each
    assert 0.85 * 1150 <= P.resolution.n_panels <= 1.15 * 1150
    quads = build_junction_mesh(P.geometry, P.resolution).mesh
    assert quads.n_panels == P.resolution.n_panels
    n_split = mesh.n_panels - quads.n_panels
    assert n_split > 0
    assert np.sum(mesh.is_triangle) == np.sum(quads.is_triangle) + 2 * n_split
    fus = mesh.group_idx == 0
    moving = case.problem.deformation.moving_panel_idx
    assert np.all(mesh.is_triangle[moving[fus[moving]]])  # no fuselage quad can move
    assert aspect_ratios(mesh).max() < 15.0
    assert np.all(mesh.areas > 0)


def test_junction_is_the_exact_intersection_and_shared(case, jm):
    g, mesh = jm.geometry, case.problem.mesh
    root = mesh.nodes[jm.root_node_idx]
    R = g.fuselage_radius_m
    np.testing.assert_allclose(root[:, 1] ** 2 + root[:, 2] ** 2, R * R, rtol=0, atol=1e-12)
    on_wing = g.wing_point(jm.section_xi, jm.section_upper, root[:, 1])
    np.testing.assert_allclose(root, on_wing, rtol=0, atol=1e-12)
    # each root edge is used by one wing panel and one fuselage panel
    groups = mesh.group_idx
    ring = np.append(jm.root_node_idx, jm.root_node_idx[0])
    lookup = {tuple(e): i for i, e in enumerate(mesh.edges.tolist())}
    for a, b in zip(ring[:-1], ring[1:]):
        e = lookup[(min(a, b), max(a, b))]
        assert sorted(groups[mesh.edge_panels[e]].tolist()) == [0, 1]


def test_twisted_fuselage_quads_are_not_flat_panels_and_the_split_makes_them_flat(case):
    """Σ_i A_ji = 1 on the unfolded closed body (solver.influence takes the diagonal from this
    closure identity). On a flat panel the closure diagonal equals the flat-panel limit 1/2; a
    twisted quad's centroid lies off its two triangles, and its diagonal differs from 1/2 by
    the amount the flat value would have broken the identity (over 1 % just behind the root
    leading edge, where it made a false suction column)."""
    quads = build_junction_mesh(P.geometry, P.resolution).mesh
    a = assemble_influence(quads, ("y",))
    np.testing.assert_allclose(a.sum(axis=1), 1.0, atol=1e-12)
    deviation = np.abs(np.diag(a) - 0.5)
    near_root_le = (quads.group_idx == 0) & (
        np.abs(quads.centroids[:, 0] - P.geometry.le_x(P.fuselage_radius_m)) < 0.1 * P.wing_root_chord_m
    )
    assert deviation[near_root_le].max() > 0.01  # the twisted quads behind the root LE
    # the case's mesh: flat on every panel that can move, at k = 0 and after a random shape
    pr = case.problem
    d = pr.deformation
    moving = d.moving_panel_idx
    k = np.random.default_rng(5).uniform(*d.bounds())
    for mesh in (pr.mesh, d.deformed(k)):
        diag = np.diag(assemble_influence(mesh, ("y",)))[moving]
        # flat-panel limit 1/2 plus what the panel's own mirror image subtends
        mirrored = mesh.centroids[moving] * np.array([1.0, -1.0, 1.0])
        own_image = np.array(
            [
                solid_angles(x[None], mesh.corners[[j]], mesh.is_triangle[[j]])[0, 0]
                for x, j in zip(mirrored, moving)
            ]
        ) / (4 * np.pi)
        assert np.abs(diag - 0.5 - own_image).max() < 1e-10


def test_triangulated_keeps_nodes_orientation_and_indices():
    quads = build_junction_mesh(P.geometry, P.resolution).mesh
    idx = np.nonzero(~quads.is_triangle & (quads.group_idx == 0))[0][:25]
    tri, source = triangulated(quads, np.concatenate([idx, idx[:3]]))  # repeats are ignored
    assert tri.n_panels == quads.n_panels + len(idx)
    assert np.array_equal(source[: quads.n_panels], np.arange(quads.n_panels))
    assert np.array_equal(source[quads.n_panels :], np.sort(idx))
    assert np.array_equal(tri.nodes, quads.nodes)
    assert np.all(tri.is_triangle[idx]) and np.all(tri.is_triangle[quads.n_panels :])
    # both halves together have the quad's vector area, and normals on the quad's side
    pair = np.concatenate([np.sort(idx), np.arange(quads.n_panels, tri.n_panels)])
    halves = tri.area_vectors[np.sort(idx)] + tri.area_vectors[quads.n_panels :]
    np.testing.assert_allclose(halves, quads.area_vectors[np.sort(idx)], rtol=0, atol=1e-14)
    assert np.all(np.sum(tri.normals[pair] * quads.normals[source[pair]], axis=1) > 0.99)
    check_mesh(tri, ("y",))
    with pytest.raises(ValueError, match="panel_idx"):
        triangulated(quads, [quads.n_panels])


def test_panel_sides(case, jm):
    mesh, side = case.problem.mesh, jm.panel_side
    assert side.shape == (mesh.n_panels,)
    nc = P.n_chordwise
    assert np.all(side[jm.wing_panel_idx[nc:]] == 1) and np.all(side[jm.wing_panel_idx[:nc]] == -1)
    assert np.all(side[mesh.group_idx == 2] == 0)
    upper_nodes = np.zeros(mesh.n_nodes, bool)
    upper_nodes[jm.fuselage_upper_idx.ravel()] = True
    lower_nodes = np.zeros(mesh.n_nodes, bool)
    lower_nodes[jm.fuselage_lower_idx.ravel()] = True
    corners = mesh.panels
    for s_, nodes in ((1, upper_nodes), (-1, lower_nodes)):
        p_idx = np.nonzero((mesh.group_idx == 0) & (side == s_))[0]
        c = corners[p_idx]
        assert np.all(np.where(c >= 0, nodes[np.maximum(c, 0)], True))


def test_fuselage_and_wing_nodes_lie_on_the_analytic_surfaces(case, jm):
    g, x = jm.geometry, case.problem.mesh.nodes
    fus = np.unique(np.concatenate([jm.fuselage_upper_idx.ravel(), jm.fuselage_lower_idx.ravel()]))
    p = x[fus]
    r = np.hypot(p[:, 1], p[:, 2] - g.centre_z(p[:, 0]))
    np.testing.assert_allclose(r, g.radius(p[:, 0]), rtol=0, atol=1e-12)
    w = jm.wing_node_idx
    y = x[w, 1]
    expected = g.wing_point(jm.section_xi[:, None], jm.section_upper[:, None], y)
    np.testing.assert_allclose(x[w], expected, rtol=0, atol=1e-12)


# --- fairing patch ---------------------------------------------------------------------------
def test_patch_layout_and_deformation_vectors(case, jm):
    d = case.problem.deformation
    (patch,) = d.patches
    assert (patch.n_u, patch.n_v) == (4, 12)  # 4 spanwise (u) × 12 around (v)
    lo, hi = d.bounds()
    assert np.all(lo == -0.4) and np.all(hi == 0.4)
    u, v = patch.uv.T
    band = P.fairing_seam_band
    tau_v = np.where(
        v < band,
        taper_two_sided(0.5 * v / band),
        np.where(v > 1 - band, taper_two_sided(0.5 * (1 - v) / band), 1.0),
    )
    # |d| = Eq. 4.5 across the junction times the seam taper: unit on the junction loop
    np.testing.assert_allclose(
        np.linalg.norm(patch.vectors, axis=1), taper_two_sided(u) * tau_v, rtol=0, atol=1e-12
    )
    # on the junction, d is the wing generator: the LE line at the LE, the TE line at the TE
    g = jm.geometry
    pos = {int(n): i for i, n in enumerate(patch.node_idx)}
    nc = P.n_chordwise
    le, te = jm.root_node_idx[nc], jm.root_node_idx[0]
    le_line = g.wing_point(0.0, True, g.semi_span_m) - g.wing_point(0.0, True, 0.0)
    te_line = g.wing_point(1.0, True, g.semi_span_m) - g.wing_point(1.0, True, 0.0)
    for node, line in ((le, le_line), (te, te_line)):
        dn = patch.vectors[pos[int(node)]]
        cos = abs(dn @ line) / (np.linalg.norm(dn) * np.linalg.norm(line))
        assert cos == pytest.approx(1.0, abs=1e-12)
    # patch nodes on both the fuselage and the wing, none on the symmetry plane
    x = case.problem.mesh.nodes[patch.node_idx]
    assert np.all(x[:, 1] > 0.3)
    assert np.any(u < 0.5) and np.any(u > 0.5)


def test_k_zero_leaves_the_mesh_unchanged(case):
    d = case.problem.deformation
    assert np.array_equal(d.deformed_nodes(np.zeros(d.n_design)), case.problem.mesh.nodes)


def test_border_nodes_stay_fixed_and_the_mesh_stays_valid_under_random_k(case):
    mesh, d = case.problem.mesh, case.problem.deformation
    (patch,) = d.patches
    in_patch = np.zeros(mesh.n_nodes, bool)
    in_patch[patch.node_idx] = True
    e = mesh.edges
    border = np.unique(
        np.concatenate(
            [e[in_patch[e[:, 0]] & ~in_patch[e[:, 1]], 1], e[in_patch[e[:, 1]] & ~in_patch[e[:, 0]], 0]]
        )
    )
    groups = mesh.group_idx[np.nonzero(np.isin(mesh.corner_idx, border).any(axis=1))[0]]
    assert {0, 1} <= set(groups.tolist())  # the border runs over the fuselage and the wing
    d.check_symmetry_planes(("y",))
    lo, hi = d.bounds()
    rng = np.random.default_rng(7)
    for _ in range(3):
        k = rng.uniform(lo, hi)
        disp = d.displacements(k)
        assert np.all(disp[border] == 0.0)
        assert np.all(disp[~in_patch] == 0.0)
        assert np.all(disp[mesh.nodes[:, 1] == 0.0, 1] == 0.0)
        moved = d.deformed(k)
        check_mesh(moved, ("y",))
        assert np.all(np.sum(moved.normals * mesh.normals, axis=1) > 0.0)


def test_wing_nodes_slide_along_the_wing(case, jm):
    """d is tangent to the ruled wing surface: moved wing nodes are still on it exactly."""
    g, d = jm.geometry, case.problem.deformation
    k = np.random.default_rng(3).uniform(*d.bounds())
    x = d.deformed_nodes(k)[jm.wing_node_idx]  # (2 nc, ns + 1, 3), root row included
    expected = g.wing_point(jm.section_xi[:, None], jm.section_upper[:, None], x[..., 1])
    np.testing.assert_allclose(x, expected, rtol=0, atol=1e-12)
    assert np.max(np.abs(x[:, 0, 1] - case.problem.mesh.nodes[jm.root_node_idx, 1])) > 0.01


# --- wake ------------------------------------------------------------------------------------
def test_wake_strips_start_on_mesh_nodes_and_copy_the_root_strip(case, jm):
    mesh = case.problem.mesh
    wake = case.problem.wake_for(mesh.nodes)
    assert np.array_equal(wake.corners[:, 0], mesh.nodes[wake.te_nodes[:, 0]])
    assert np.array_equal(wake.corners[:, 1], mesh.nodes[wake.te_nodes[:, 1]])
    a, b = ~wake.is_wake_b, wake.is_wake_b
    assert a.sum() == P.n_spanwise and b.sum() == P.n_fuselage_behind
    # wake A: the team's trailing-edge classification of the same node chain agrees
    te = trailing_edge_from_nodes(mesh, jm.te_node_idx)
    order = np.argsort(mesh.nodes[te.edge_nodes[:, 0], 1])
    assert np.array_equal(te.upper_idx[order], wake.upper_idx[a])
    assert np.array_equal(te.lower_idx[order], wake.lower_idx[a])
    assert np.array_equal(te.edge_nodes[order], wake.te_nodes[a])
    strip_dir = wake.corners[a, 3] - wake.corners[a, 0]
    strip_dir /= np.linalg.norm(strip_dir, axis=1)[:, None]
    assert np.degrees(np.arccos(np.min(np.sum(strip_dir * te.directions[order], axis=1)))) < 1.0
    # wake B: the strength of the root strip (no vorticity shed by the fuselage) ...
    assert np.all(wake.upper_idx[b] == jm.upper_te_panel_idx[0])
    assert np.all(wake.lower_idx[b] == jm.lower_te_panel_idx[0])
    # ... starting on the fuselage's attachment line, from the root TE node to the tail tip
    assert np.array_equal(wake.te_nodes[b, 0], jm.attachment_node_idx[:-1])
    assert np.array_equal(wake.te_nodes[b, 1], jm.attachment_node_idx[1:])
    beside = np.isin(mesh.corner_idx, jm.attachment_node_idx[1:-1]).any(axis=1)
    assert np.all(mesh.group_idx[beside] == 0)  # fuselage panels only
    # one flat sheet along the bisector, normals up, ~30 chords long, no gaps between strips
    g = jm.geometry
    c = wake.corners.reshape(-1, 3)
    np.testing.assert_allclose(c[:, 2], g.wake_plane_z(c[:, 0], c[:, 1]), rtol=0, atol=1e-9)
    assert np.all(wake.normals[:, 2] > 0.9)
    length = np.linalg.norm(wake.corners[a, 3] - wake.corners[a, 0], axis=1)
    np.testing.assert_allclose(length, 30 * P.wing_root_chord_m)
    side_a = np.concatenate([wake.corners[:, [0, 3]], wake.corners[:, [1, 2]]])
    keys = {tuple(np.round(s.ravel(), 9)) for s in side_a}
    assert len(keys) == wake.n_panels + 1  # every inner side is shared by two strips


def test_wake_rebuilt_from_moved_nodes_starts_at_the_moved_trailing_edge(case):
    pr = case.problem
    d = pr.deformation
    k = np.random.default_rng(11).uniform(*d.bounds())
    nodes = d.deformed_nodes(k)
    w0, w1 = pr.wake_for(pr.mesh.nodes), pr.wake_for(nodes)
    assert np.array_equal(w1.corners[:, 0], nodes[w1.te_nodes[:, 0]])
    assert np.array_equal(w1.corners[:, 1], nodes[w1.te_nodes[:, 1]])
    moved = np.linalg.norm(nodes[w1.te_nodes] - pr.mesh.nodes[w1.te_nodes], axis=-1).max()
    assert moved > 0.01  # the root TE node and the attachment line are in the patch
    # fixed strip directions and lengths
    np.testing.assert_allclose(
        w1.corners[:, 3] - w1.corners[:, 0], w0.corners[:, 3] - w0.corners[:, 0], rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(
        w1.corners[:, 2] - w1.corners[:, 1], w0.corners[:, 2] - w0.corners[:, 1], rtol=0, atol=1e-12
    )


# --- flow ------------------------------------------------------------------------------------
def test_lift_at_the_two_design_angles(case, jm, solution):
    assert np.all(np.isfinite(solution.mu)) and np.all(np.isfinite(solution.mu_wake))
    cl = trefftz_lift(solution, case.s_ref_m2).CL
    assert 0.0 < cl[0] < cl[1]
    # Helmbold's slope for the aspect ratio of the reference planform (centre line to tip)
    g = jm.geometry
    m, p, t = g.camber_thickness
    aspect = (2.0 * P.wing_semi_span_m) ** 2 / case.s_ref_m2
    a0 = 2.0 * np.pi * (1.0 + 0.77 * t)
    k = a0 / (np.pi * aspect)
    slope = a0 / (np.sqrt(1.0 + k * k) + k)  # per radian
    measured = (cl[1] - cl[0]) / np.radians(P.alpha2_deg - P.alpha1_deg)
    assert measured == pytest.approx(slope, rel=0.10)
    # thin-airfoil zero-lift angle of the section
    theta_p = np.arccos(1.0 - 2.0 * p)
    dzc = lambda th: g.camber(0.5 * (1.0 - np.cos(th)))[1]  # noqa: E731
    alpha_l0 = -quad(lambda th: dzc(th) * (np.cos(th) - 1.0), 0, np.pi, points=[theta_p])[0] / np.pi
    assert -cl[0] / measured == pytest.approx(alpha_l0, rel=0.20)


def test_pressure_lift_matches_the_trefftz_lift(case, evaluation, solution):
    """Needs the wake-B attachment line as a stencil barrier (without it CL_p(8°) ≈ 0.83)."""
    _, ev = evaluation
    pr = case.problem
    mesh = pr.mesh
    cl_t = trefftz_lift(solution, case.s_ref_m2).CL
    for f, alpha in enumerate(pr.flow.alphas_deg):
        force, _ = integrate_pressure(ev.fields.cp[f], mesh.centroids, mesh.normals, mesh.areas, "y")
        a = np.radians(alpha)
        cl_p = (-np.sin(a) * force[0] + np.cos(a) * force[2]) / case.s_ref_m2
        assert cl_p == pytest.approx(cl_t[f], rel=0.05)


def test_no_stencil_crosses_the_wake_attachment_line(case, jm, evaluation, solution):
    ev, e = evaluation
    mesh = case.problem.mesh
    att = jm.attachment_node_idx[1:-1]
    beside = np.nonzero(np.isin(mesh.corner_idx, att).any(axis=1))[0]
    g = jm.geometry
    above = mesh.centroids[beside, 2] > g.wake_plane_z(*mesh.centroids[beside, :2].T)
    side = dict(zip(beside.tolist(), above.tolist()))
    st = ev.stencil
    for i in beside:
        for j in st.neighbour_idx[i][st.is_neighbour[i]]:
            if int(j) in side:
                assert side[int(j)] == side[int(i)]
    # the fuselage flow along the line is ordinary (suction well below the wing's)
    assert e.fields.cp[:, beside].min() > -1.0
    # and without the barrier the jump μ_wake reads as a huge velocity there
    plain = surface_fields(solution, build_stencil(mesh, ("y",)))
    assert plain.cp[:, beside].min() < -20.0


def test_fuselage_upwash_deepens_the_root_suction_peak(case, jm, evaluation):
    _, e = evaluation
    nc = P.n_chordwise
    upper = jm.wing_panel_idx[nc:]  # upper surface panels, LE to TE, per strip
    cp8 = e.fields.cp[1]
    root_peak = cp8[upper[:, 0]].min()
    mid = np.argmin(np.abs(jm.span_fraction - 0.5))
    assert root_peak < cp8[upper[:, mid]].min() - 0.3
    assert root_peak < e.fields.cp[0][upper[:, 0]].min()  # and deeper at 8° than at 0°


def test_stratford_number_on_the_fairing(case, jm, region_evaluation):
    _, e = region_evaluation
    region = case.problem.stratford.region_idx
    moving = case.problem.deformation.moving_panel_idx
    upper = moving[jm.panel_side[moving] == 1]  # the fairing above the wing ...
    # ... without the panels within 3 % of the local chord of the trailing edge or the junction,
    # and G tapered to full weight at 15 % (static_cases.singular_edges)
    weights = case.problem.stratford.panel_weights
    assert np.all(np.isin(region, upper)) and 0.6 * len(upper) < len(region) < len(upper)
    left_out = np.setdiff1d(upper, region)
    assert np.all(weights[left_out] == 0.0) and np.all(weights[region] > 0.0)
    assert 0.2 * len(region) < np.sum(weights[region] == 1.0) < len(region)
    # the recovery starts are those of the upper surface: at 8° the root's suction peak at its
    # leading edge, at 0° the wing's mid-chord minimum (not the lower surface's nose)
    g = jm.geometry
    c = case.problem.mesh.centroids
    x_le_root = float(g.le_x(P.fuselage_radius_m))
    par0, par8 = e.stratford_params
    assert abs(par8.x_m - x_le_root) < 0.05 * P.wing_root_chord_m
    assert 0.2 < (par0.x_m - x_le_root) / P.wing_root_chord_m < 0.4
    both = wf.build(wf.Params(stratford_surface="both"))
    assert len(region) < len(both.problem.stratford.region_idx) < len(moving)
    cp0 = e.fields.cp[0]
    i_both = moving[np.argmin(cp0[moving])]
    assert jm.panel_side[i_both] == -1 and c[i_both, 0] - x_le_root < 0.05 * P.wing_root_chord_m
    g_m = e.G_M
    assert g_m.shape == (2,) and np.all(np.isfinite(g_m)) and np.all((g_m > 0.1) & (g_m < 1.0))
    for r in e.stratford:
        g = np.real(r.g_panels)
        assert np.all(g[np.setdiff1d(np.arange(len(g)), region)] == 0.0)
        assert r.is_recovery[region].sum() > 0.2 * len(region)


def test_the_corner_the_taper_leaves_out_is_reported_not_hidden(case, evaluation):
    """G next to the trailing edge and the junction is left out of G_M (it does not converge
    with the mesh), but computed unweighted there and reported: on the original it is above
    G_crit at both angles (the corner the dissertation's CFD sees separate at 8°), while G_M
    is below. The report must not change the constraint: G_M is the same without it."""
    ev, e = evaluation
    st = case.problem.stratford
    weights = st.panel_weights
    full = wf.build(wf.Params(stratford_edges="full")).problem.stratford.region_idx
    # the reported panels: every panel of the untapered region that the taper weights down
    np.testing.assert_array_equal(np.sort(st.edge_idx), np.sort(full[weights[full] < 1.0]))
    assert len(np.setdiff1d(st.edge_idx, st.region_idx)) > 0  # the left-out band is among them
    assert e.G_edges.shape == (2,) and np.all(e.G_edges > st.g_crit) and np.all(e.G_M < st.g_crit)
    for r, g_edge in zip(e.stratford, e.G_edges):
        assert g_edge == pytest.approx(np.max(np.real(r.g_unweighted)[st.edge_idx]))
    quiet = Evaluator(replace(case.problem, stratford=replace(st, edge_idx=None)), ev.stencil)
    q = quiet.evaluate(np.zeros(ev.n_design))  # its own parameters: the edge panels not traced
    np.testing.assert_allclose(q.G_M, e.G_M, rtol=1e-12)
    assert np.all(np.isnan(q.G_edges))


def test_laminar_length_defaults_are_the_streamline_integrals(case, jm, region_evaluation):
    """The dissertation's procedure (Section 4.3): ∫ (V/Vmax)⁵ ds at α = 8°, fuselage and wing."""
    _, e = region_evaluation
    g, pr = jm.geometry, case.problem
    par = e.stratford_params[1]
    R = P.fuselage_radius_m
    mid = g.root_points(np.array([0.5]), np.array([True]))[0]
    seed_fus = g.fuselage_point(mid[0], g.fuselage_theta(mid[None])[0] + P.fairing_reach_girth_m / R)
    seed_wing = g.wing_point(0.5, True, R + P.fairing_reach_wing_m)
    lines = [
        trace_streamline(pr.mesh, e.fields.velocity[1], seed, speed=pr.flow.speed_m_s, symmetry=pr.symmetry)
        for seed in (seed_fus, seed_wing)
    ]
    values = [laminar_length(lines[0], par.x_m, par.v_max)]
    # the wing streamline starts at the leading edge already downstream of the region's x_m (the
    # root's suction peak): integrate it to its own recovery start, its speed maximum. That
    # integral is one or two tracer steps through the leading edge's acceleration, from where
    # the trace leaves the attachment line: 0.012-0.018 m as the step goes from 0.2 to 0.05
    # panel diameters (measured), and a rounding change in the velocities moves it within that
    # range. The median over those resolutions is the stable number the default is checked on.
    assert lines[1].points[:, 0].min() > par.x_m
    wing_values = []
    for step in (0.2, 0.15, 0.1, 0.07, 0.05):
        wing = trace_streamline(
            pr.mesh,
            e.fields.velocity[1],
            seed_wing,
            speed=pr.flow.speed_m_s,
            symmetry=pr.symmetry,
            step_fraction=step,
        )
        near = wing.arc_length <= wing.arc_length[0] + 0.25 * P.wing_root_chord_m
        j = int(np.argmax(np.where(near, wing.speeds, -np.inf)))
        q = (wing.speeds / par.v_max) ** 5
        wing_values.append(float(np.sum(0.5 * (q[:j] + q[1 : j + 1]) * np.diff(wing.arc_length[: j + 1]))))
    values.append(float(np.median(wing_values)))
    assert values[0] > max(wing_values)  # maximum at the fuselage, minimum at the wing
    assert P.laminar_length_fuselage_m == pytest.approx(values[0], rel=0.15)
    assert P.laminar_length_wing_m == pytest.approx(values[1], rel=0.25)


def test_traced_laminar_lengths_fall_from_the_fuselage_to_the_wing_at_each_angle(case):
    """The default L_lam (``laminar="traced"``, Section 4.3: linear from the fuselage (max) to
    the wing (min)), traced for each design angle: the law's weights go from the fuselage
    group at y <= R to the wing group at y >= R + reach, and the two angles' lengths differ."""
    pr = case.problem
    st = pr.stratford
    w = np.asarray(st.laminar.panel_weights)
    y = pr.mesh.centroids[:, 1]
    R, reach = P.fuselage_radius_m, P.fairing_reach_wing_m
    np.testing.assert_allclose(w[y <= R], [[1.0, 0.0]] * int(np.sum(y <= R)), atol=1e-12)
    np.testing.assert_allclose(w[y >= R + reach], [[0.0, 1.0]] * int(np.sum(y >= R + reach)), atol=1e-12)
    e = Evaluator(pr).evaluate(np.zeros(pr.deformation.n_design))
    ends = []
    for params in e.stratford_params:
        l_lam = params.laminar_lengths(pr.mesh.n_panels)
        fus, wing = l_lam[y <= R].max(), l_lam[y >= R + reach].max()
        assert np.ptp(l_lam[y <= R]) < 1e-12 and np.ptp(l_lam[y >= R + reach]) < 1e-12
        assert fus > wing > 0.0
        ends.append((fus, wing))
    assert abs(ends[0][0] - ends[1][0]) > 0.1  # 0° and 8° have their own lengths [m]


# --- case definition -------------------------------------------------------------------------
def test_case_definition_follows_the_dissertation(case):
    pr = case.problem
    assert pr.symmetry == ("y",)
    assert pr.flow.alphas_deg == (0.0, 8.0) and pr.flow.angle_plane == "alpha"
    assert pr.cost.angle_weight == P.angle_weight
    st = pr.stratford
    assert (st.g_crit, st.a0, st.heaviside) == (0.5, 50.0, None)
    assert st.laminar.mode == "blend" and len(st.laminar.seed_groups_m) == 2  # fuselage, wing
    fixed = build_case("wing_fuselage", {"laminar": "fixed"}).problem.stratford.laminar
    assert fixed.mode == "linear" and fixed.values_m[0] > fixed.values_m[1]
    planform = P.wing_semi_span_m * (P.wing_root_chord_m + P.wing_tip_chord_m)
    assert case.s_ref_m2 == pytest.approx(planform)  # both sides, stretched to y = 0
    assert pr.deformation.n_design == 48
    again = build_case("wing_fuselage", {"n_spanwise": 12})
    # four strips fewer on the wing (the fuselage and its split quads are the same)
    assert again.problem.mesh.n_panels == pr.mesh.n_panels - 4 * 2 * P.n_chordwise


@pytest.mark.parametrize(
    "values, match",
    [
        ({"naca": "0012"}, "cambered"),
        ({"naca": "44x2"}, "4-digit"),
        ({"fuselage_radius_m": -0.5}, "positive"),
        ({"n_spanwise": 2}, "at least 4"),
        ({"n_spanwise": 12.5}, "integer"),
        ({"angle_weight": 1.5}, r"\[0, 1\]"),
        ({"wing_tip_chord_m": 2.0}, "taper"),
        ({"fairing_reach_wing_m": 0.5}, "fold"),
        ({"fairing_reach_girth_m": 0.9}, "symmetry plane"),
        ({"alpha2_deg": 25.0}, "attached"),
        ({"wing_le_x_m": 0.5}, "mid-body"),
        ({"fuselage_length_m": 12.0}, "wake plane"),  # a long cylinder behind the wing
        ({"speed_m_s": float("nan")}, "finite"),
        ({"stratford_surface": "lower"}, "upper"),
    ],
)
def test_invalid_parameters_are_refused_with_a_reason(values, match):
    with pytest.raises(ValueError, match=match):
        wf.build(wf.Params(**values))
