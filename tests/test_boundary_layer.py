"""Integral boundary layer along surface streamlines (docs/boundary_layer.md section 12).

References, each named in its test: Blasius' flat plate (θ = 0.664 x/√Re_x, Cf = 0.664/√Re_x),
Schlichting's turbulent flat plate (Cf = 0.0592 Re_x^−0.2, Boundary-Layer Theory, 7th ed.,
Eq. 21.12), Thwaites' integral evaluated by quadrature for the potential flow about a
circular cylinder and, in Rott & Crabtree's axisymmetric form, about a sphere and a prolate
spheroid, Terrill's (1960) numerical separation angle on the cylinder, x_sep/R = 1.823 or
104.5° (quoted in White, Viscous Fluid Flow, in the exercise on Thwaites' method for the
cylinder), the stagnation values of Thwaites' method
(0.075 ν/Ue' plane, 0.05625 ν/Ue' axisymmetric) and Hoerner's form factor of streamlined
bodies of revolution (Fluid-Dynamic Drag, 1965, ch. 6: CD_wet = Cf (1 + 1.5 (d/l)^1.5 +
7 (d/l)^3), Cf = 0.455/(log10 Re)^2.58).
"""

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from solver.boundary_layer import ViscousSettings, estimate_viscous_drag
from solver.boundary_layer.march import LAMINAR, TURBULENT, solve_strip_layer
from solver.boundary_layer.strips import Strip
from solver.flow import solve_flow
from solver.mesh import PanelMesh, welded
from solver.primitives import sphere_mesh
from solver.surface import build_stencil, surface_fields
from static_cases.structured import half_body_mesh

X_HAT = np.array([1.0, 0.0, 0.0])


def uniform_strip(length, speed, n=3000):
    """A straight strip with a constant edge speed: a flat plate from its leading edge."""
    s = length * np.linspace(0.0, 1.0, n) ** 2
    z = np.zeros(n)
    return Strip(
        np.column_stack([s, z, z]), np.zeros(n, int), s, np.full(n, speed), z, z, s, np.full(n, 0.05),
        "blocked", "blocked", 0, 0,
    )  # fmt: skip


def ellipsoid_speed_factor(a, b, c):
    """1 + k of an ellipsoid moving along its a axis (Lamb, Hydrodynamics §114):
    α0 = abc ∫ dλ / ((a² + λ) Δ), k = α0 / (2 − α0); the surface speed is (1 + k) U |P x̂|."""
    delta = lambda l: np.sqrt((a * a + l) * (b * b + l) * (c * c + l))  # noqa: E731
    alpha0 = a * b * c * quad(lambda l: 1.0 / ((a * a + l) * delta(l)), 0, np.inf, limit=200)[0]
    return 1.0 + alpha0 / (2.0 - alpha0)


def exact_ellipsoid_velocity(mesh, factor, speed=1.0):
    n = mesh.normals
    return factor * speed * (X_HAT[None] - (n @ X_HAT)[:, None] * n)


def ellipsoid_half(a, b, c, n_x, n_girth):
    """Half ellipsoid y >= 0 (semi-axes a along x, b along y, c along z), cosine-spaced in x."""
    tau = np.linspace(0.0, np.pi, n_x + 1)
    x, f = -a * np.cos(tau), np.sin(tau)
    t = np.linspace(0.0, np.pi, n_girth + 1)
    rings = np.stack(
        [
            np.column_stack([np.full_like(t, xi), b * fi * np.sin(t), -c * fi * np.cos(t)])
            for xi, fi in zip(x, f)
        ]
    )
    rings[:, [0, -1], 1] = 0.0
    return half_body_mesh(rings)[0]


# --- flat plate ---------------------------------------------------------------------------
def test_laminar_flat_plate_matches_blasius_within_two_percent():
    """Blasius: θ = 0.664 x/√Re_x, Cf = 0.664/√Re_x. Thwaites gives θ = √0.45 x/√Re_x (+1.0 %)
    and Cf = 0.44/√0.45/√Re_x (−1.2 %)."""
    nu, speed = 1.5e-5, 10.0
    layer = solve_strip_layer(
        uniform_strip(2.0, speed), ViscousSettings(nu_m2_s=nu, transition="en", n_crit=1e9)
    )
    s = layer.strip.arc_length
    re_x = speed * s / nu
    sel = (re_x > 1e4) & (re_x < 1e6)
    assert np.all(layer.state[sel] == LAMINAR)
    np.testing.assert_allclose(layer.theta[sel], 0.664 * s[sel] / np.sqrt(re_x[sel]), rtol=0.02)
    np.testing.assert_allclose(layer.cf[sel], 0.664 / np.sqrt(re_x[sel]), rtol=0.02)


def test_thin_flat_body_follows_blasius_along_its_mid_span_strip():
    """A 3-D flat ellipsoid (thickness 1 % of its chord) aligned with the flow, with its exact
    potential-flow surface velocity: θ and Cf along the strips next to mid-span within 2 % of
    Blasius with the local Ue and x the arc length from the attachment point."""
    a, b, c = 1.0, 2.0, 0.01
    mesh = ellipsoid_half(a, b, c, 80, 24)
    nu = 1e-6
    velocity = exact_ellipsoid_velocity(mesh, ellipsoid_speed_factor(a, b, c))
    result = estimate_viscous_drag(
        mesh,
        velocity,
        X_HAT,
        ViscousSettings(nu_m2_s=nu, transition="en", n_crit=50),
        s_ref_m2=1.0,
        symmetry="y",
    )
    checked = 0
    for layer in result.layers:
        st = layer.strip
        if st.points[:, 1].max() > 0.15 or st.points[0, 0] > -0.99:
            continue
        sel = (st.points[:, 0] > -0.6) & (st.points[:, 0] < 0.6)
        re_x = st.speeds[sel] * st.arc_length[sel] / nu
        np.testing.assert_allclose(layer.theta[sel], 0.664 * st.arc_length[sel] / np.sqrt(re_x), rtol=0.02)
        np.testing.assert_allclose(layer.cf[sel], 0.664 / np.sqrt(re_x), rtol=0.02)
        checked += 1
    assert checked >= 2


def test_turbulent_flat_plate_against_schlichting():
    """Schlichting's Cf = 0.0592 Re_x^−0.2 (Boundary-Layer Theory, Eq. 21.12): Head's method
    with Ludwieg–Tillmann from a trip at the leading edge. Measured: −6.8 % at Re_x = 1e6,
    −3.7 % at 3e6, −0.9 % at 1e7, +3.1 % at 1e8 (Head + LT fall below the 1/7 law at the low
    end of the range): within 5 % from 2e6 to 1e8, within 7.5 % at 1e6."""
    nu, speed = 1.5e-5, 10.0
    layer = solve_strip_layer(
        uniform_strip(150.0, speed), ViscousSettings(nu_m2_s=nu, trip_arc_length_m=1e-9)
    )
    s = layer.strip.arc_length
    re_x = speed * s / nu
    for target, tol in ((1e6, 0.075), (2e6, 0.05), (1e7, 0.05), (3e7, 0.05), (1e8, 0.05)):
        i = np.searchsorted(re_x, target)
        assert layer.cf[i] == pytest.approx(0.0592 * re_x[i] ** -0.2, rel=tol), target


def test_stream_tube_form_factor_on_a_flat_plate_is_the_momentum_identity():
    """With Ue = U and no spreading, Squire–Young's θ∞ is θ and the momentum integral makes θ
    the friction collected, so a tube's form factor R (drag.py) is 1: exactly for Head's
    method (dθ/ds = Cf/2), and 0.45 / (2 l(0)) = 0.45/0.44 for Thwaites' (its θ² = 0.45 ν s/U
    and its wall shear l(0) = 0.22 are not quite consistent)."""
    from solver.boundary_layer.drag import tube_form_factors

    nu, speed = 1.5e-5, 10.0
    turbulent = solve_strip_layer(
        uniform_strip(15.0, speed), ViscousSettings(nu_m2_s=nu, trip_arc_length_m=1e-9)
    )
    assert tube_form_factors(turbulent, speed)[-1] == pytest.approx(1.0, abs=0.005)
    laminar = solve_strip_layer(
        uniform_strip(0.5, speed), ViscousSettings(nu_m2_s=nu, transition="en", n_crit=50)
    )
    assert laminar.state[-1] == LAMINAR
    assert tube_form_factors(laminar, speed)[-1] == pytest.approx(0.45 / 0.44, rel=0.005)


def test_en_envelope_and_michel_on_a_flat_plate():
    """On Blasius' layer the Drela–Giles envelope reaches ñ = 9 at Re_x ≈ 2.3e6 (measured
    2.34e6; Drela & Giles 1987 place e^9 near Re_x = 2.5–3e6 with H = 2.59) and Michel's
    criterion Re_θ = 1.174 (1 + 22400/Re_x) Re_x^0.46 is met where Thwaites' Re_θ = 0.671 √Re_x
    crosses it (solved here by bisection)."""
    nu, speed = 1.5e-5, 10.0
    strip = uniform_strip(20.0, speed)
    re_x = speed * strip.arc_length / nu
    en = solve_strip_layer(strip, ViscousSettings(nu_m2_s=nu, transition="en"))
    assert en.transition_reason == "e^N"
    assert 1.8e6 < re_x[en.transition_index] < 3.0e6
    michel = solve_strip_layer(strip, ViscousSettings(nu_m2_s=nu, transition="michel"))
    crossing = brentq(lambda r: np.sqrt(0.45 * r) - 1.174 * (1 + 22400 / r) * r**0.46, 1e5, 1e8)
    assert michel.transition_reason == "michel"
    assert re_x[michel.transition_index] == pytest.approx(crossing, rel=0.01)


# --- laminar separation and the spreading metric -----------------------------------------
def cylinder_quarter(radius, half_span, n_phi, n_span):
    """The quarter y >= 0, z >= 0 of a closed circular cylinder along y (end cap at y = half_span)."""
    phi = np.linspace(0.0, np.pi, n_phi + 1)
    y = half_span * np.sin(0.5 * np.pi * np.linspace(0.0, 1.0, n_span + 1))
    m = n_phi + 1
    nodes = np.vstack(
        [np.column_stack([radius * np.cos(phi), np.full(m, yj), radius * np.sin(phi)]) for yj in y]
    )
    panels = [
        [j * m + i, (j + 1) * m + i, (j + 1) * m + i + 1, j * m + i + 1]
        for j in range(n_span)
        for i in range(n_phi)
    ]
    centre = len(nodes)
    nodes = np.vstack([nodes, [[0.0, half_span, 0.0]]])
    top = n_span * m
    panels += [[top + i, centre, top + i + 1, -1] for i in range(n_phi)]
    return PanelMesh(nodes, np.array(panels))


def test_cylinder_laminar_separation_angle():
    """Long circular cylinder (20 radii, quarter model), panel-method pressure, mid-span strips.
    Thwaites' λ_sep = −0.09 with Ue = 2U sin φ separates at 103.1° (quadrature below);
    Terrill's (1960) full boundary-layer solution at 104.5°. Measured 103.6–104.9° (mean
    104.2°) on 1500 panels: the mean within 1.5° of Thwaites' and 1° of Terrill's angle."""
    mesh = cylinder_quarter(1.0, 10.0, 60, 24)
    assert mesh.normals[30] @ [0, 0, 1] > 0.99  # outward at the top
    sol = solve_flow(mesh, [0.0], 0.0, 1.0, ("y", "z"), None)
    fields = surface_fields(sol, build_stencil(mesh, ("y", "z")))
    result = estimate_viscous_drag(
        mesh, fields.velocity[0], sol.v_inf[0], ViscousSettings(nu_m2_s=1e-5), s_ref_m2=40.0, symmetry="yz"
    )
    angles = []
    for layer in result.layers:
        st = layer.strip
        if st.points[:, 1].max() < 0.5 and layer.transition_reason == "laminar separation":
            p = st.points[layer.transition_index]
            angles.append(np.degrees(np.arctan2(p[2], -p[0])))
    lam = lambda f: 0.45 * np.cos(f) / np.sin(f) ** 6 * quad(lambda t: np.sin(t) ** 5, 0, f)[0]  # noqa: E731
    thwaites = np.degrees(brentq(lambda f: lam(f) + 0.09, 1.6, 2.5))
    assert thwaites == pytest.approx(103.1, abs=0.05)
    assert len(angles) >= 5
    assert abs(np.mean(angles) - thwaites) < 1.5
    assert abs(np.mean(angles) - 104.5) < 1.0


@pytest.fixture(scope="module")
def sphere_result():
    mesh = sphere_mesh(2312, radius=1.0, half=True)
    velocity = exact_ellipsoid_velocity(mesh, 1.5)
    return estimate_viscous_drag(
        mesh, velocity, X_HAT, ViscousSettings(nu_m2_s=1e-5), s_ref_m2=np.pi, symmetry="y"
    )


def polar_angle(points):
    return np.arccos(np.clip(-points[:, 0] / np.linalg.norm(points, axis=1), -1.0, 1.0))


def test_sphere_spreading_metric_is_the_meridian_spacing(sphere_result):
    """Neighbouring meridians of the sphere lie h ∝ sin φ apart: the metric from div_S V / Ue
    follows it (median error over the strips 0.7 % at 2312 panels, measured)."""
    errors = []
    for layer in sphere_result.layers:
        st = layer.strip
        phi = polar_angle(st.points)
        sel = (phi > 0.2) & (phi < 2.8)
        ratio = st.spreading[sel] / (np.sin(phi[sel]) / np.sin(phi[st.seed_index]))
        errors.append(np.median(np.abs(ratio - 1)))
    assert np.median(errors) < 0.02


def test_sphere_momentum_thickness_is_the_axisymmetric_thwaites_integral(sphere_result):
    """Rott & Crabtree: θ² = 0.45 ν/(r² Ue⁶) ∫ r² Ue⁵ ds with r = R sin φ, Ue = 1.5 U sin φ:
    θ² = 0.45 ν R / (1.5 U sin⁸φ) ∫ sin⁷. Measured: within 1.1 % (median 0.2 %) for
    17° < φ < 92°. Laminar separation (λ = −0.09) by quadrature at 103.6°; measured mean 104.3°."""
    nu, R, U = 1e-5, 1.0, 1.0
    worst, seps = 0.0, []
    for layer in sphere_result.layers:
        st = layer.strip
        phi = polar_angle(st.points)
        sel = (phi > 0.3) & (phi < 1.6) & (layer.state == LAMINAR)
        exact = np.sqrt(
            [
                0.45 * nu * R / (1.5 * U) / np.sin(p) ** 8 * quad(lambda t: np.sin(t) ** 7, 0, p)[0]
                for p in phi[sel]
            ]
        )
        worst = max(worst, float(np.max(np.abs(layer.theta[sel] / exact - 1))))
        if layer.transition_reason == "laminar separation":
            seps.append(np.degrees(phi[layer.transition_index]))
    assert worst < 0.02
    lam = lambda f: 0.45 * np.cos(f) / np.sin(f) ** 8 * quad(lambda t: np.sin(t) ** 7, 0, f)[0]  # noqa: E731
    reference = np.degrees(brentq(lambda f: lam(f) + 0.09, 1.6, 2.5))
    assert abs(np.mean(seps) - reference) < 1.5


def test_mangler_stagnation_value_on_the_sphere(sphere_result):
    """Thwaites at a stagnation point: θ² = 0.075 ν/Ue' on a plane (Hiemenz) stagnation line,
    0.05625 ν/Ue' at an axisymmetric one; the metric gives the latter, and the same strip
    integrated without it (h = const, planar) the former: their ratio is √(4/3)."""
    ratios, near = [], []
    for layer in sphere_result.layers[:20]:
        st = layer.strip
        planar_strip = Strip(
            st.points, st.panel_idx, st.arc_length, st.speeds, st.speed_slopes,
            st.speeds * np.gradient(np.log(st.speeds), st.arc_length),  # div_S V = Ue' when h is constant
            st.streamwise, st.widths, st.start_reason, st.end_reason, st.seed_panel, st.seed_index,
        )  # fmt: skip
        planar = solve_strip_layer(planar_strip, ViscousSettings(nu_m2_s=1e-5))
        phi = polar_angle(st.points)
        i = int(np.searchsorted(phi, 0.2))
        ratios.append(planar.theta[i] / layer.theta[i])
        near.append(
            layer.theta[i] ** 2
            / (0.45e-5 / 1.5 / np.sin(phi[i]) ** 8 * quad(lambda t: np.sin(t) ** 7, 0, phi[i])[0])
        )
    # the limit φ → 0 of the axisymmetric integral is the stagnation value 0.05625 ν/Ue'
    assert 0.45e-5 / 1.5 / np.sin(1e-3) ** 8 * quad(lambda t: np.sin(t) ** 7, 0, 1e-3)[0] == pytest.approx(
        0.05625e-5 / 1.5
    )
    assert np.median(near) == pytest.approx(1.0, rel=0.05)
    assert np.median(ratios) == pytest.approx(np.sqrt(4.0 / 3.0), rel=0.03)


# --- bodies of revolution and sections: drag -------------------------------------------------
@pytest.fixture(scope="module")
def spheroid_flow():
    a, b = 3.0, 0.5
    tau = np.linspace(0.0, np.pi, 41)
    g = np.linspace(-np.pi / 2, np.pi / 2, 17)
    rings = np.stack(
        [
            np.column_stack(
                [np.full_like(g, -a * np.cos(t)), b * np.sin(t) * np.cos(g), b * np.sin(t) * np.sin(g)]
            )
            for t in tau
        ]
    )
    rings[:, [0, -1], 1] = 0.0
    mesh = half_body_mesh(rings)[0]
    sol = solve_flow(mesh, [0.0], 0.0, 1.0, ("y",), None)
    return mesh, surface_fields(sol, build_stencil(mesh, ("y",))), sol


def test_spheroid_laminar_theta_is_the_axisymmetric_integral(spheroid_flow):
    """6:1 prolate spheroid with its exact surface speed (1 + k) U |P x̂| (Lamb): θ along the
    strips against Rott & Crabtree's quadrature in r(x) = b sin t, Ue(x), within 3 % over
    0.05 < x/L < 0.5 (the metric matters: the planar integral differs by up to ~20 % there)."""
    mesh, _, _ = spheroid_flow
    a, b, nu = 3.0, 0.5, 6.0 / 2e6
    factor = ellipsoid_speed_factor(a, b, b)
    settings = ViscousSettings(nu_m2_s=nu, transition="en", n_crit=50)
    velocity = exact_ellipsoid_velocity(mesh, factor)
    result = estimate_viscous_drag(mesh, velocity, X_HAT, settings, s_ref_m2=1.0, symmetry="y")
    ds = lambda t: np.sqrt((a * np.sin(t)) ** 2 + (b * np.cos(t)) ** 2)  # noqa: E731
    ue = lambda t: factor * a * np.sin(t) / ds(t)  # noqa: E731
    r = lambda t: b * np.sin(t)  # noqa: E731

    def theta_exact(t):
        integral = quad(lambda u: r(u) ** 2 * ue(u) ** 5 * ds(u), 0, t)[0]
        return np.sqrt(0.45 * nu * integral / (r(t) ** 2 * ue(t) ** 6))

    checked = 0
    for layer in result.layers[:10]:
        st = layer.strip
        xl = (st.points[:, 0] + a) / (2 * a)
        sel = np.nonzero((xl > 0.05) & (xl < 0.5) & (layer.state == LAMINAR))[0][::5]
        t = np.arccos(np.clip(-st.points[sel, 0] / a, -1, 1))
        exact = np.array([theta_exact(ti) for ti in t])
        np.testing.assert_allclose(layer.theta[sel], exact, rtol=0.03)
        checked += 1
    assert checked == 10


def test_spheroid_turbulent_drag_against_hoerner(spheroid_flow):
    """6:1 spheroid at Re_L = 1e7, tripped at 5 % length (turbulent), panel-method velocity:
    CD on the wetted area against Hoerner's 0.455/(log Re)^2.58 (1 + 1.5 (d/l)^1.5 + 7 (d/l)^3)
    = 0.00341. Measured 0.00328 (−4 %), friction 0.00299; within 10 %."""
    mesh, fields, sol = spheroid_flow
    wetted = 2.0 * mesh.areas.sum()
    result = estimate_viscous_drag(
        mesh, fields.velocity[0], sol.v_inf[0], ViscousSettings(nu_m2_s=6.0 / 1e7, trip_x_over_l=0.05),
        s_ref_m2=wetted, symmetry="y",
    )  # fmt: skip
    d_over_l = 1.0 / 6.0
    hoerner = 0.455 / np.log10(1e7) ** 2.58 * (1 + 1.5 * d_over_l**1.5 + 7 * d_over_l**3)
    assert result.cd_total == pytest.approx(hoerner, rel=0.10)
    assert result.cd_friction < result.cd_total
    assert result.reynolds == pytest.approx(1e7, rel=1e-6)


def test_naca0012_section_drag_at_re_3e6():
    """NACA 0012 on a rectangular wing of aspect ratio 16 (half model), α = 0, Re = 3e6, e^N
    (N = 9), free transition. The section drag is the estimate's total (friction times the
    stream tubes' Squire–Young form factor) over the mid-span panels, per unit span.

    Reference asserted: Sheldahl & Klimas, "Aerodynamic Characteristics of Seven Airfoil
    Sections Through 180 Degrees Angle of Attack", Sandia SAND80-2114 (1981), NACA 0012 drag
    table: cd = 0.0064 at α = 0 for both Re = 2e6 and 5e6 (so 0.0064 at 3e6), as tabulated in
    L. Lazauskas' copy of that table (cyberiad.net/library/airfoils/foildata/n0012cd.htm).
    Their note: synthesised from experiments and computations (for wind-turbine analysis), so
    it is not a clean free-transition wind-tunnel value. The free-transition measurements the
    issue names (Ladson, NASA TM-4074, 1988, Langley LTPT tables; Abbott & von Doenhoff,
    Theory of Wing Sections, App. IV) could not be read here (only TM-4074's first page was
    available), so no figure from them is quoted. XFOIL as emulated by NeuralFoil 0.3.3 (Sharpe
    & Hansman, trained on XFOIL runs; `docs/boundary_layer.md` gives the command): cd = 0.0051,
    upper transition x/c = 0.50 (the transition reference below).
    Measured: cd 0.0059 (−8 % on Sheldahl & Klimas, +15 % on the XFOIL emulation), friction
    0.0050, x_tr/c 0.470. Asserted: cd within 15 % of 0.0064 and x_tr within 0.1 c of 0.50."""
    from solver.wake import build_wake, detect_trailing_edges
    from solver.wing import wing_mesh

    mesh = wing_mesh(span=8.0, chord=1.0, naca="0012", n_chord=40, n_span=16, half=True)
    wake = build_wake(mesh, detect_trailing_edges(mesh, freestream_dir=(1, 0, 0)), symmetry=("y",))
    sol = solve_flow(mesh, [0.0], 0.0, 1.0, ("y",), wake)
    fields = surface_fields(sol, build_stencil(mesh, ("y",), wake=wake))
    result = estimate_viscous_drag(
        mesh, fields.velocity[0], sol.v_inf[0], ViscousSettings(nu_m2_s=1.0 / 3e6, transition="en"),
        s_ref_m2=8.0, symmetry="y",
    )  # fmt: skip
    pl = result.panels
    band = (mesh.centroids[:, 1] > 0.5) & (mesh.centroids[:, 1] < 2.5)
    corners_y = mesh.nodes[mesh.corner_idx[band], 1]
    width = corners_y.max() - corners_y.min()
    flow_x = fields.velocity[0][:, 0] / np.linalg.norm(fields.velocity[0], axis=1)
    live = (pl.state == LAMINAR) | (pl.state == TURBULENT)
    shear_drag = np.where(live & band, 2.0 * pl.tau_over_rho * mesh.areas * flow_x, 0.0)  # D / (½ ρ U²)
    cd_friction = shear_drag.sum() / width
    cd = (shear_drag * pl.form_factor).sum() / width
    assert cd == pytest.approx(0.0064, rel=0.15)  # Sheldahl & Klimas (1981), docstring
    assert (
        1.0 < cd / cd_friction < 1.4
    )  # a 12 % section's form factor (Hoerner: 1 + 2 t/c + 60 (t/c)^4 = 1.25)
    upper = [
        la.strip.points[la.transition_index, 0]
        for la in result.layers
        if 0.5 < la.strip.points[:, 1].mean() < 2.5
        and la.transition_index >= 0
        and la.strip.points[la.strip.n_samples // 2, 2] > 0
    ]
    assert len(upper) >= 2
    assert np.mean(upper) == pytest.approx(0.50, abs=0.10)


# --- refusals ---------------------------------------------------------------------------------
@pytest.mark.parametrize("nu", [0.0, -1e-5, float("nan"), float("inf")])
def test_viscosity_must_be_positive_and_finite(nu):
    with pytest.raises(ValueError, match="kinematic viscosity") as err:
        ViscousSettings(nu_m2_s=nu)
    assert "\n" not in str(err.value)


def test_zero_flow_and_bad_speed_are_refused():
    mesh = sphere_mesh(200, half=True)
    with pytest.raises(ValueError, match="no flow to trace"):
        estimate_viscous_drag(
            mesh, np.zeros((mesh.n_panels, 3)), X_HAT, ViscousSettings(), s_ref_m2=1.0, symmetry="y"
        )
    with pytest.raises(ValueError, match="freestream speed"):
        estimate_viscous_drag(
            mesh, np.zeros((mesh.n_panels, 3)), 0 * X_HAT, ViscousSettings(), s_ref_m2=1.0, symmetry="y"
        )
    with pytest.raises(ValueError, match="reference area"):
        estimate_viscous_drag(
            mesh, np.zeros((mesh.n_panels, 3)), X_HAT, ViscousSettings(), s_ref_m2=-1.0, symmetry="y"
        )


def test_closed_streamlines_are_reported_not_dropped():
    """A swirl about the x axis on a sphere (V = Ω x̂ × r, tangent everywhere): every streamline
    is a closed circle; none can become a strip, and the result says so."""
    mesh = welded(sphere_mesh(1156, half=False), 1e-9)  # one closed surface
    assert len(mesh.open_edge_idx) == 0
    swirl = np.cross(X_HAT, mesh.centroids)
    result = estimate_viscous_drag(mesh, swirl, X_HAT, ViscousSettings(), s_ref_m2=1.0)
    assert result.n_strips == 0
    assert len(result.untraced) > 0
    assert any("closed loop" in w for w in result.warnings)
