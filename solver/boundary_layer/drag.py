"""Friction and form drag of one flow from the boundary layer along its strips (docs/boundary_layer.md 12.5).

Per panel, the strip samples inside it (weighted by their share of arc length) give θ, H,
δ* = H θ, Cf and the state (the majority of laminar / turbulent / separated); panels no
strip crossed take the mean of their neighbours.

    friction:  D_f = Σ_attached ½ ρ (Cf Ue²)_p S_p (s_p · D̂)          (s_p the local flow direction)
    total:     D   = Σ_attached ½ ρ (R Cf Ue²)_p S_p (s_p · D̂)
    form:      D_form = D − D_f ≥ 0

R is the form factor of the stream tube each strip stands for: Squire & Young's (1938) wake
momentum deficit where the tube's attached layer ends, over the friction the tube collected
on its way there,

    R = U² θ∞ h |_end / ∫ ½ Cf Ue² h ds,    θ∞ = θ (Ue/U)^((H+5)/2),

h the strip's lateral spreading (a tube's width, up to a constant that cancels), so each
panel's friction is raised by the mean R of the strips through it (weighted by their wall
shear). Summed over tubes that tile the surface this is Σ U² θ∞ h Δn, Squire–Young's drag
of the whole body, without having to find the end line on the mesh: the momentum integral
d(Ue² θ h)/ds = ½ Cf Ue² h − H θ Ue Ue' h makes R − 1 the pressure (form) share of the
tube. R is taken no smaller than 1: a tube's form drag is not negative (Squire–Young falls
below the friction only where a layer ends accelerating, Ue > U, which is no end of a body).

Where the tube's layer ends:
- at a trailing edge or an open edge: its last sample;
- at a rear stagnation point (a closing body, a knife-edge tail in a symmetry plane): where
  the strip enters the panel holding that point (:func:`panel_entry_fraction`), where the
  inviscid speed collapses; that panel is marked separated, and the body is taken to end
  there (no lower bound);
- in the last panel of a strip that ends at a trailing edge, a separation is the inviscid
  trailing edge's (its stagnation is relieved by the displacement the panel method lacks):
  Squire–Young just before it, not a lower bound;
- separating earlier: at the separation point (located inside its step), with the separated
  region's pressure drag missing, so the total is a lower bound (``is_lower_bound``, "≥" in
  tables and the viewer).
A strip restarted at an attachment line (a junction, :mod:`.march`) is two tubes: the first
ends where the second begins.

Images: with ``body_symmetry`` the mesh is a part of the body (a half on y = 0); the drag is
that of the whole body (the images counted). Planes not in ``body_symmetry`` (a ground plane,
a waterline) are mirrors of the flow only.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numba
import numpy as np

from ..mesh import PanelMesh, normalise_symmetry
from .march import LAMINAR, SEPARATED, TURBULENT, UNKNOWN, StripLayer, solve_strip_layer
from .settings import ViscousSettings, check_positive
from .strips import StripSet, trace_strips
from .tracing import triangulate_flow
from .triangles import mesh_triangles
from .turbulent import H_AFTER_TRANSITION

logger = logging.getLogger(__name__)

#: relative weight of the samples a strip has after its layer separated (see panel_layer)
SEPARATED_WEIGHT = 1e-3


@dataclass(frozen=True, eq=False)
class PanelLayer:
    """Per-panel boundary-layer fields (N,) of one flow: θ [m], δ* [m], H, Cf, state (int8),
    the wall shear over density and the stream tubes' form factor R (module docstring)."""

    theta: np.ndarray
    delta_star: np.ndarray
    shape_factor: np.ndarray
    cf: np.ndarray
    state: np.ndarray
    tau_over_rho: np.ndarray  # ½ Cf Ue² [m²/s²]
    is_crossed: np.ndarray
    form_factor: np.ndarray  # R of the strips through the panel, weighted by their wall shear
    laminar_share: np.ndarray  # the arc-length share of the panel's samples that is laminar


@dataclass(frozen=True, eq=False)
class ViscousResult:
    """The boundary-layer drag estimate of one freestream.

    Attributes
    ----------
    cd_friction, cd_form, cd_total : float, on ``s_ref_m2`` (whole body)
    s_ref_m2 : float [m²]
    reynolds : float, U L / ν with L the body's length along the freestream
    laminar_fraction : float, share of the wetted area: Σ area × the laminar share of each
        panel's samples (continuous in the shape, unlike a count of laminar panels)
    separated_fraction : float, share of the wetted area in panels whose state is separated
    is_lower_bound : bool, some layer separates before the body ends (module docstring)
    transition_points, separation_points : (k, 3) float [m], one per strip that has one
    panels : PanelLayer
    layers : tuple of StripLayer
    untraced : tuple of (seed panel, reason): seeds that gave no usable strip
    warnings : tuple of str
    timings_s : dict
    trip_x_m : float [m], the streamwise station of the trip (inf: none)
    """

    cd_friction: float
    cd_form: float
    cd_total: float
    s_ref_m2: float
    reynolds: float
    laminar_fraction: float
    separated_fraction: float
    is_lower_bound: bool
    transition_points: np.ndarray
    separation_points: np.ndarray
    panels: PanelLayer
    layers: tuple[StripLayer, ...] = field(repr=False)
    untraced: tuple[tuple[int, str], ...] = ()
    warnings: tuple[str, ...] = ()
    timings_s: dict = field(default_factory=dict)
    trip_x_m: float = np.inf

    @property
    def n_strips(self) -> int:
        return len(self.layers)

    @property
    def seeds(self) -> np.ndarray:
        """(n_strips,) int: the seed panel of every strip (to trace another shape's the same way)."""
        return np.array([la.strip.seed_panel for la in self.layers], dtype=np.int64)

    def summary(self) -> dict:
        """JSON-ready numbers (no per-panel arrays)."""
        return {
            "CD_friction": self.cd_friction,
            "CD_form": self.cd_form,
            "CD_total": self.cd_total,
            "s_ref_m2": self.s_ref_m2,
            "reynolds": self.reynolds,
            "laminar_fraction": self.laminar_fraction,
            "separated_fraction": self.separated_fraction,
            "is_lower_bound": self.is_lower_bound,
            "n_strips": self.n_strips,
            "n_transition_points": int(len(self.transition_points)),
            "n_separation_points": int(len(self.separation_points)),
            "n_untraced": len(self.untraced),
            "warnings": list(self.warnings),
            "timings_s": {k: round(v, 6) for k, v in self.timings_s.items()},
        }


def estimate_viscous_drag(
    mesh: PanelMesh,
    velocity,
    v_inf,
    settings: ViscousSettings,
    *,
    s_ref_m2: float,
    symmetry=(),
    body_symmetry=None,
    seeds=None,
) -> ViscousResult:
    """Boundary layer and drag of one flow (module docstring).

    Parameters
    ----------
    mesh : PanelMesh, the wetted surface (the half body with symmetry planes)
    velocity : (N, 3) float [m/s], the panel method's surface velocity of this flow
    v_inf : (3,) float [m/s], its freestream
    settings : ViscousSettings
    s_ref_m2 : reference area of the coefficients [m²]
    symmetry : the flow's mirror planes; body_symmetry : those whose images are part of the
        body (default: all of ``symmetry``)
    seeds : panels to seed the strips from (``ViscousResult.seeds`` of another shape), or None
        (seed until the surface is covered); see :func:`.strips.trace_strips`
    """
    t0 = time.perf_counter()
    s_ref = check_positive("the reference area S_ref", s_ref_m2, "m²")
    v_inf = np.real(np.asarray(v_inf, dtype=float))
    speed = check_positive("the freestream speed", float(np.linalg.norm(v_inf)), "m/s")
    planes = normalise_symmetry(symmetry)
    body = planes if body_symmetry is None else normalise_symmetry(body_symmetry)
    velocity = np.real(np.asarray(velocity, dtype=float))
    tri = triangulate_flow(mesh, velocity, planes, settings.step_fraction)
    t1 = time.perf_counter()
    axis = v_inf / speed
    x = mesh.nodes @ axis
    length = float(x.max() - x.min())
    trip_x = np.inf if settings.trip_x_over_l is None else float(x.min() + settings.trip_x_over_l * length)
    solved: dict[int, StripLayer] = {}

    def entry(strip, k: int) -> float:
        return panel_entry_fraction(mesh, strip.panel_idx[k], strip.points[k - 1], strip.points[k])

    def attached(strip) -> np.ndarray:
        layer = solved[id(strip)] = solve_strip_layer(strip, settings, trip_x, entry)
        return layer.state != SEPARATED

    strip_set = trace_strips(mesh, tri, v_inf, max_strips=settings.max_strips, covers=attached, seeds=seeds)
    layers = tuple(solved[id(s)] for s in strip_set.strips)
    t2 = time.perf_counter()
    return result_of_layers(
        mesh,
        layers,
        strip_set,
        velocity,
        v_inf,
        settings,
        s_ref,
        body,
        {"fields_s": t1 - t0},
        t2 - t1,
        trip_x,
    )


def result_of_layers(
    mesh: PanelMesh,
    layers: tuple[StripLayer, ...],
    strip_set: StripSet,
    velocity: np.ndarray,
    v_inf: np.ndarray,
    settings: ViscousSettings,
    s_ref: float,
    body: tuple[str, ...],
    timings: dict,
    layers_s: float,
    trip_x: float = np.inf,
) -> ViscousResult:
    """The drag of the solved ``layers`` of one flow (module docstring): panel fields, the
    friction and total sums, warnings. ``body``: the planes whose images are body."""
    t3 = time.perf_counter()
    speed = float(np.linalg.norm(v_inf))
    axis = v_inf / speed
    x = mesh.nodes @ axis
    length = float(x.max() - x.min())
    panels = panel_layer(mesh, layers, strip_set, velocity, speed)
    directions = _unit_rows(velocity)
    n_images = 2 ** len(body)
    live = (panels.state == LAMINAR) | (panels.state == TURBULENT)
    shear_drag = np.where(live, 2.0 * panels.tau_over_rho * mesh.areas * (directions @ axis), 0.0)
    friction = n_images * float(np.sum(shear_drag)) / (speed**2 * s_ref)
    total = n_images * float(np.sum(shear_drag * panels.form_factor)) / (speed**2 * s_ref)
    if not (np.isfinite(friction) and np.isfinite(total)):
        broken = sum(not (np.all(np.isfinite(la.theta)) and np.all(np.isfinite(la.cf))) for la in layers)
        fastest = float(np.max(np.linalg.norm(velocity, axis=1))) / speed
        raise ValueError(
            f"the boundary-layer estimate is not finite on this shape (CD_total {total}): the layer "
            f"broke down on {broken} of {len(layers)} strips, and the surface speed reaches "
            f"{fastest:.3g} times the freestream; check the shape for a spike, a fold or a "
            "self-intersection."
        )
    area = mesh.areas
    wetted = float(area.sum())
    warnings = _warnings(strip_set, layers)
    for w in warnings:
        logger.warning(w)
    t4 = time.perf_counter()
    return ViscousResult(
        cd_friction=float(friction),
        cd_form=float(total - friction),
        cd_total=float(total),
        s_ref_m2=s_ref,
        reynolds=speed * length / settings.nu_m2_s,
        laminar_fraction=float(area @ panels.laminar_share / wetted),
        separated_fraction=float(area[panels.state == SEPARATED].sum() / wetted),
        is_lower_bound=any(la.separates_early for la in layers),
        transition_points=np.array(
            [la.transition_point for la in layers if la.transition_index >= 0]
        ).reshape(-1, 3),
        separation_points=np.array(
            [la.separation_point for la in layers if la.separation_index >= 0]
        ).reshape(-1, 3),
        panels=panels,
        layers=layers,
        untraced=strip_set.untraced,
        warnings=warnings,
        timings_s={
            **timings,
            "strips_and_layers_s": layers_s,
            "drag_s": t4 - t3,
            "total_s": sum(timings.values()) + layers_s + t4 - t3,
        },
        trip_x_m=float(trip_x),
    )


def _unit_rows(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=1)
    return v / np.where(n > 0, n, 1.0)[:, None]


def _warnings(strip_set: StripSet, layers) -> tuple[str, ...]:
    out = []
    if strip_set.untraced:
        reasons = sorted({r for _, r in strip_set.untraced})
        out.append(
            f"{len(strip_set.untraced)} seed streamline(s) gave no strip ({'; '.join(reasons)}); "
            f"first seed panel {strip_set.untraced[0][0]}: their panels take their neighbours' values."
        )
    n_sep = sum(la.separates_early for la in layers)
    if n_sep:
        out.append(
            f"{n_sep} of {len(layers)} strips separate before the body ends: the drag estimate "
            "is a lower bound (the separated region's pressure drag is missing)."
        )
    return tuple(out)


def panel_layer(mesh: PanelMesh, layers, strip_set: StripSet, velocity, speed: float) -> PanelLayer:
    """Arc-length-weighted panel means of the strip samples; neighbours fill uncrossed panels."""
    n = mesh.n_panels
    sums, sep, shear_r = _panel_sums(layers, n, speed)
    has = sums[0] > 0
    mean = np.zeros((6, n))
    mean[:, has] = sums[1:, has] / sums[0, has]
    sep_share = np.where(has, sep / np.where(has, sums[0], 1.0), 0.0)
    shares = np.vstack([mean[4], mean[5], sep_share])
    mean_shear_r = np.where(has, shear_r / np.where(has, sums[0], 1.0), 0.0)
    values = np.vstack([mean[:4], shares, mean_shear_r])
    values = _fill_from_neighbours(mesh, values, has)
    state = np.where(values[4:7].max(axis=0) > 0, np.argmax(values[4:7], axis=0) + 1, UNKNOWN).astype(np.int8)
    form_factor = np.where(values[3] > 0, values[7] / np.where(values[3] > 0, values[3], 1.0), 1.0)
    return PanelLayer(
        theta=values[0],
        delta_star=values[2],
        shape_factor=values[1],
        cf=np.where(
            state == SEPARATED, 0.0, 2.0 * values[3] / np.maximum(np.sum(velocity**2, axis=1), 1e-300)
        ),
        state=state,
        tau_over_rho=np.where(state == SEPARATED, 0.0, values[3]),
        is_crossed=has,
        form_factor=np.maximum(form_factor, 1.0),
        laminar_share=values[4],
    )


@dataclass(frozen=True, eq=False)
class SampleRows:
    """The rows the panel sums add up: every strip's samples (the first ``n_samples`` rows,
    strip after strip) and the samples that replace the steps a transition or the layer's end
    lies inside (:func:`_split_steps`).

    panel (R,) int; weight (R,) [m], the row's arc length (rows past a separation scaled by
    SEPARATED_WEIGHT); theta, shape, shear (½ Cf Ue²), state, form (the tube's R): its values.
    For the drag gradient (:mod:`.drag_vjp`), where each row's values come from:
    shear_source (R,) int, into [the samples' ½ Cf Ue² (n_samples), every layer's laminar
    and turbulent ½ Cf Ue² at its transition (2 L), and at its end (L)]; form_source (R,) int,
    the sample whose tube R the row carries; place_source (R,) int, −1 or into [every layer's
    transition s (L), its end's s (L)]: the point the row's length moves with, and
    weight_slope (R,): d weight / d that point. starts (L,) int: each strip's first row.
    """

    panel: np.ndarray
    weight: np.ndarray
    theta: np.ndarray
    shape: np.ndarray
    shear: np.ndarray
    state: np.ndarray
    form: np.ndarray
    n_samples: int
    shear_source: np.ndarray
    form_source: np.ndarray
    place_source: np.ndarray
    weight_slope: np.ndarray
    starts: np.ndarray


def sample_rows(layers, speed: float) -> SampleRows:
    """The rows of every strip's samples and split steps (:class:`SampleRows`)."""

    def joined(values) -> np.ndarray:  # every strip's samples in one row: one bincount a sum
        return np.concatenate([values(la) for la in layers])

    s = joined(lambda la: la.strip.arc_length)
    first = np.zeros(len(s), dtype=bool)
    starts = np.cumsum([0] + [la.strip.n_samples for la in layers[:-1]])
    first[starts] = True
    ds = np.where(first[1:], 0.0, np.diff(s))  # no step from one strip to the next
    w = np.zeros(len(s))
    w[:-1] += 0.5 * ds
    w[1:] += 0.5 * ds
    state = joined(lambda la: la.state)
    p = joined(lambda la: la.strip.panel_idx)
    ue = joined(lambda la: la.strip.speeds)
    theta = joined(lambda la: la.theta)
    shape = joined(lambda la: la.shape_factor)
    shear = 0.5 * joined(lambda la: la.cf) * ue * ue
    form = joined(lambda la: tube_form_factors(la, speed))
    n_joined = len(s)
    index = np.arange(n_joined)
    columns = [
        p,
        w,
        theta,
        shape,
        shear,
        state,
        form,
        index,
        index,
        np.full(n_joined, -1),
        np.zeros(n_joined),
    ]
    extra = _split_steps(layers, starts, s, w, p, theta, shape, shear, state, form)
    if extra is not None:
        columns = [np.concatenate([a, b]) for a, b in zip(columns, extra)]
    p, w, theta, shape, shear, state, form, shear_src, form_src, place_src, slope = columns
    # Past its separation a strip no longer follows a boundary layer: its samples mark a
    # panel separated only where no attached layer crosses it (a junction's horseshoe
    # separation must not take the attached fin behind it along).
    scale = np.where(state == SEPARATED, SEPARATED_WEIGHT, 1.0)
    return SampleRows(
        panel=p.astype(np.int64),
        weight=w * scale,
        theta=theta,
        shape=shape,
        shear=shear,
        state=state.astype(np.int8),
        form=form,
        n_samples=n_joined,
        shear_source=shear_src.astype(np.int64),
        form_source=form_src.astype(np.int64),
        place_source=place_src.astype(np.int64),
        weight_slope=slope * scale,
        starts=starts.astype(np.int64),
    )


def _panel_sums(layers, n: int, speed: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Arc-length-weighted panel sums of every strip's samples: (7, n) of weight, θ, H, δ*,
    ½CfUe², laminar, turbulent; (n,) separated; (n,) ½CfUe² R (module docstring).

    A transition or the layer's end inside a step splits it (:func:`_split_steps`), so the
    sums move continuously as those points move along the strip.
    """
    sums = np.zeros((7, n))
    if not layers:
        return sums, np.zeros(n), np.zeros(n)
    r = sample_rows(layers, speed)
    p, w, theta, shape, shear, state = r.panel, r.weight, r.theta, r.shape, r.shear, r.state
    for row, values in enumerate(
        (np.ones_like(w), theta, shape, shape * theta, shear, state == LAMINAR, state == TURBULENT)
    ):
        sums[row] = np.bincount(p, weights=w * values, minlength=n)
    separated = np.bincount(p, weights=w * (state == SEPARATED), minlength=n).astype(float)
    shear_r = np.bincount(p, weights=w * shear * r.form, minlength=n).astype(float)
    return sums, separated, shear_r


def _split_steps(layers, starts, s, w, p, theta, shape, shear, state, form):
    """Samples that take the place of the steps a transition or the layer's end lies inside.

    A step contributes to its two end samples half its length each (the trapezoid rule: each
    sample's value over the half of the step next to it, that half in the sample's panel).
    A transition at s_tr inside a step adds the laminar and the turbulent layer there as two
    more samples; the step is then laminar from its first sample to s_tr and turbulent from
    s_tr to its last. Where the layer leaves the surface at s_c inside a step, the layer there
    is one more sample, attached, and the stretch after s_c is the separated sample's. Each
    sample holds its value over the half of its stretch next to it, counted in the panel of
    the step's first sample before the step's middle and in that of its last beyond, so the
    panel sums move continuously as s_tr or s_c moves, across the step's ends too. At an end
    the boundary is s_c itself: the separated sample's panel gets no attached stretch (at a
    rear stagnation point s_c is where the strip enters that panel), else the panel's vote
    would flip to attached once s_c passed the middle and its friction would jump in. The ends'
    own half-steps are taken from ``w`` (in place). Returns the columns of
    :class:`SampleRows` before the separated rows are scaled (panel, weight, θ, H, ½CfUe²,
    state, R, shear source, form source, place source, weight slope), or None without such
    a step.
    """
    rows: list = []
    n_joined, n_layers = len(s), len(layers)

    def sample(g):
        return (theta[g], shape[g], shear[g], state[g], form[g], g, g)

    def split(g, pieces, place, boundary=None):
        """Step g − 1 → g as (start, end, d start, d end, values) stretches (each one sample's;
        the slopes are d/d ``place``), those before ``boundary`` (default: the step's middle)
        in the first sample's panel."""
        middle = 0.5 * (s[g - 1] + s[g]) if boundary is None else boundary
        d_middle = 0.0 if boundary is None else 1.0
        w[g - 1] -= 0.5 * (s[g] - s[g - 1])
        w[g] -= 0.5 * (s[g] - s[g - 1])
        for a, b, da, db, values in pieces:
            before = min(b, middle) - a
            d_before = (db if b < middle else d_middle) - da
            after = b - max(a, middle)
            d_after = db - (da if a > middle else d_middle)
            rows.append((p[g - 1], max(0.0, before), *values, place, d_before if before > 0 else 0.0))
            rows.append((p[g], max(0.0, after), *values, place, d_after if after > 0 else 0.0))

    for k, (la, start) in enumerate(zip(layers, starts)):
        i, f = la.transition_index, la.transition_fraction
        if i >= 1 and np.isfinite(f):
            g = start + i
            s0, s1 = s[g - 1], s[g]
            s_tr = s0 + f * (s1 - s0)
            _, _, th, h_lam, tau_lam, tau_turb = la.at_transition
            laminar = (th, h_lam, tau_lam, LAMINAR, form[g - 1], n_joined + k, g - 1)
            turbulent = (th, H_AFTER_TRANSITION, tau_turb, TURBULENT, form[g], n_joined + n_layers + k, g)
            split(
                g,
                (
                    (s0, 0.5 * (s0 + s_tr), 0.0, 0.5, sample(g - 1)),
                    (0.5 * (s0 + s_tr), s_tr, 0.5, 1.0, laminar),
                    (s_tr, 0.5 * (s_tr + s1), 1.0, 0.5, turbulent),
                    (0.5 * (s_tr + s1), s1, 0.5, 0.0, sample(g)),
                ),
                place=k,
            )
        j = la.separation_index
        if j >= 1 and j != i and np.isfinite(la.at_end[0]):
            g = start + j
            s0, s_c, s1 = s[g - 1], la.at_end[1], s[g]
            _, _, th, h_c, shear_c, _, _ = la.at_end
            attached = (th, h_c, shear_c, state[g - 1], form[g - 1], n_joined + 2 * n_layers + k, g - 1)
            split(
                g,
                (
                    (s0, 0.5 * (s0 + s_c), 0.0, 0.5, sample(g - 1)),
                    (0.5 * (s0 + s_c), s_c, 0.5, 1.0, attached),
                    (s_c, s1, 1.0, 0.0, sample(g)),
                ),
                place=n_layers + k,
                boundary=s_c,  # the attached layer stays out of the separated sample's panel
            )
    if not rows:
        return None
    cols = list(zip(*rows))
    return (
        np.array(cols[0], dtype=p.dtype),
        *(np.array(c, dtype=float) for c in cols[1:5]),
        np.array(cols[5], dtype=np.int8),
        np.array(cols[6], dtype=float),
        *(np.array(c, dtype=np.int64) for c in cols[7:10]),
        np.array(cols[10], dtype=float),
    )


def panel_entry_fraction(mesh: PanelMesh, panel: int, p0: np.ndarray, p1: np.ndarray) -> float:
    """Where in [0, 1] the step p0 → p1 enters ``panel`` (0 when p0 lies in it already): the
    entry of the segment into the panel's outline in its plane (Cyrus–Beck), which moves
    continuously with the step."""
    n_corners = 3 if mesh.is_triangle[panel] else 4
    return float(
        _entry_fraction(
            mesh.corners[panel], mesh.frames[panel], n_corners, np.asarray(p0, float), np.asarray(p1, float)
        )
    )


@numba.njit(cache=True)
def _entry_fraction(corners, frame, n_corners, p0, p1):
    # the entry is the last crossing into an edge's inner half-plane; exits are not looked
    # at, so a sample just outside a curved panel's plane outline still gets a nearby point
    uv = np.empty((n_corners, 2))
    for c in range(n_corners):
        for k in range(2):
            uv[c, k] = np.sum((corners[c] - corners[0]) * frame[k])
    a = np.array([np.sum((p0 - corners[0]) * frame[0]), np.sum((p0 - corners[0]) * frame[1])])
    b = np.array([np.sum((p1 - corners[0]) * frame[0]), np.sum((p1 - corners[0]) * frame[1])])
    signed_area = 0.0
    for c in range(n_corners):
        d = (c + 1) % n_corners
        signed_area += uv[c, 0] * uv[d, 1] - uv[d, 0] * uv[c, 1]
    orientation = 1.0 if signed_area >= 0.0 else -1.0
    size = np.sqrt(max(abs(signed_area), 1e-300))
    t_in = 0.0
    for c in range(n_corners):
        d = (c + 1) % n_corners
        ex, ey = uv[d, 0] - uv[c, 0], uv[d, 1] - uv[c, 1]
        nx, ny = -ey * orientation, ex * orientation  # inward normal of the edge
        num = nx * (a[0] - uv[c, 0]) + ny * (a[1] - uv[c, 1])  # >= 0: p0 inside its half-plane
        den = nx * (b[0] - a[0]) + ny * (b[1] - a[1])
        # a step along an edge, p0 a rounding error outside it, would enter "at infinity"
        if num > -1e-9 * size * np.sqrt(nx * nx + ny * ny):
            num = max(num, 0.0)
        if den > 0.0:
            t_in = max(t_in, -num / den)
    return min(max(t_in, 0.0), 1.0)


def tube_form_factors(layer: StripLayer, speed: float) -> np.ndarray:
    """(n,) R of the stream tube at every sample of ``layer``'s strip (module docstring).

    The strip is cut into tubes where a fresh layer starts (a laminar sample after a
    turbulent or separated one); each tube's R is Squire–Young's U² θ∞ h at its last
    attached sample over its friction ∫ ½ Cf Ue² h ds up to there, at least 1.
    """
    st = layer.strip
    out = np.empty(st.n_samples)
    _tube_form_factors(
        st.arc_length,
        st.speeds,
        st.spreading,
        layer.cf,
        layer.theta,
        layer.shape_factor,
        layer.state,
        layer.separation_index,
        layer.end_index,
        speed,
        layer.transition_index,
        layer.at_transition,
        layer.at_end,
        out,
    )
    return out


@numba.njit(cache=True)
def _tube_deficit(theta, ue, shape, h, speed):
    """U² θ∞ h = θ Ue² (Ue/U)^((H+1)/2) h: Squire–Young's wake momentum deficit of a tube."""
    return theta * ue * ue * (ue / speed) ** (0.5 * (shape + 1.0)) * h


@numba.njit(cache=True)
def _tube_form_factors(
    s,
    ue,
    h,
    cf,
    theta,
    shape,
    state,
    separation_index,
    end_index,
    speed,
    transition_index,
    at_transition,
    at_end,
    out,
):
    n = len(s)
    friction = np.empty(n)  # ∫ ½ Cf Ue² h ds from the strip's start (trapezoidal)
    deficit = np.empty(n)  # U² θ∞ h = θ Ue² (Ue/U)^((H+1)/2) h
    shear_prev = 0.0
    f = at_transition[0]
    for i in range(n):
        shear = 0.5 * cf[i] * ue[i] * ue[i] * h[i]
        if i == 0:
            friction[i] = 0.0
        elif i == transition_index and np.isfinite(f):
            # the step holds the transition: laminar, then turbulent trapezoid (as _panel_sums)
            h_tr = h[i - 1] + f * (h[i] - h[i - 1])
            step = s[i] - s[i - 1]
            laminar = 0.5 * (shear_prev + at_transition[4] * h_tr) * f * step
            turbulent = 0.5 * (at_transition[5] * h_tr + shear) * (1.0 - f) * step
            friction[i] = friction[i - 1] + laminar + turbulent
        else:
            friction[i] = friction[i - 1] + 0.5 * (shear + shear_prev) * (s[i] - s[i - 1])
        shear_prev = shear
        deficit[i] = _tube_deficit(theta[i], ue[i], shape[i], h[i], speed)
        out[i] = 1.0
    a = 0
    while a < n:
        b = a + 1  # the tube ends where a fresh layer starts
        while b < n and not (state[b] == LAMINAR and state[b - 1] != LAMINAR):
            b += 1
        e = -1
        for i in range(a, b):
            if state[i] != SEPARATED:
                e = i
        if e >= 0:
            holds_end = a <= separation_index < b
            if holds_end:
                e = min(e, end_index)
            end_friction, end_deficit = friction[e], deficit[e]
            located = np.isfinite(at_end[0]) and e + 1 == separation_index != transition_index
            if holds_end and located:
                # the layer leaves the surface inside the step after e (march.END_FIELDS)
                th_c, h_c, shear_c, ue_c, spread_c = at_end[2], at_end[3], at_end[4], at_end[5], at_end[6]
                shear_e = 0.5 * cf[e] * ue[e] * ue[e] * h[e]
                end_friction += 0.5 * (shear_e + shear_c * spread_c) * (at_end[1] - s[e])
                end_deficit = _tube_deficit(th_c, ue_c, h_c, spread_c, speed)
            tube_friction = end_friction - friction[a]
            if tube_friction > 0.0:
                r = max(1.0, (end_deficit - deficit[a]) / tube_friction)
                for i in range(a, b):
                    out[i] = r
        a = b


def fill_sweeps(mesh: PanelMesh, known: np.ndarray, sweeps: int = 100) -> list[tuple]:
    """How panels without samples are filled: per sweep (todo (k,) the panels filled, nbr (k, m)
    their neighbours, ok (k, m) which of them were known, count (k,)), each filled panel the
    mean of its known edge neighbours."""
    known = known.copy()
    nbr = mesh_triangles(mesh).topology.panel_neighbours  # shared by shapes of these panels
    out = []
    for _ in range(sweeps):
        if known.all():
            break
        ok = (nbr >= 0) & known[np.where(nbr >= 0, nbr, 0)]
        count = ok.sum(axis=1)
        todo = np.nonzero(~known & (count > 0))[0]
        if not len(todo):
            break
        out.append((todo, np.where(ok[todo], nbr[todo], 0), ok[todo].astype(float), count[todo]))
        known[todo] = True
    return out


def _fill_from_neighbours(mesh: PanelMesh, values: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Panels without samples take the mean of their known edge neighbours, sweep by sweep."""
    values = values.copy()
    for todo, nbr, ok, count in fill_sweeps(mesh, known):
        values[:, todo] = np.einsum("kpj,pj->kp", values[:, nbr], ok) / count
    return values
