"""Friction and form drag of one flow from the boundary layer along its strips (theory 12.5).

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
- at a rear stagnation point (a closing body, a knife-edge tail in a symmetry plane): the
  last sample before the panel holding that point, where the inviscid speed collapses; that
  panel is marked separated, and the body is taken to end there (no lower bound);
- in the last panel of a strip that ends at a trailing edge, a separation is the inviscid
  trailing edge's (its stagnation is relieved by the displacement the panel method lacks):
  Squire–Young just before it, not a lower bound;
- separating earlier: at the separation line, with the separated region's pressure drag
  missing, so the total is a lower bound (``is_lower_bound``, "≥" in tables and the viewer).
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


@dataclass(frozen=True, eq=False)
class ViscousResult:
    """The boundary-layer drag estimate of one freestream.

    Attributes
    ----------
    cd_friction, cd_form, cd_total : float, on ``s_ref_m2`` (whole body)
    s_ref_m2 : float [m²]
    reynolds : float, U L / ν with L the body's length along the freestream
    laminar_fraction, separated_fraction : float, shares of the wetted area
    is_lower_bound : bool, some layer separates before the body ends (module docstring)
    transition_points, separation_points : (k, 3) float [m], one per strip that has one
    panels : PanelLayer
    layers : tuple of StripLayer
    untraced : tuple of (seed panel, reason): seeds that gave no usable strip
    warnings : tuple of str
    timings_s : dict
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

    def attached(strip) -> np.ndarray:
        layer = solved[id(strip)] = solve_strip_layer(strip, settings, trip_x)
        return layer.state != SEPARATED

    strip_set = trace_strips(mesh, tri, v_inf, max_strips=settings.max_strips, covers=attached, seeds=seeds)
    layers = tuple(solved[id(s)] for s in strip_set.strips)
    t2 = t3 = time.perf_counter()
    panels = panel_layer(mesh, layers, strip_set, velocity, speed)
    directions = _unit_rows(velocity)
    n_images = 2 ** len(body)
    live = (panels.state == LAMINAR) | (panels.state == TURBULENT)
    shear_drag = np.where(live, 2.0 * panels.tau_over_rho * mesh.areas * (directions @ axis), 0.0)
    friction = n_images * float(np.sum(shear_drag)) / (speed**2 * s_ref)
    total = n_images * float(np.sum(shear_drag * panels.form_factor)) / (speed**2 * s_ref)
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
        laminar_fraction=float(area[panels.state == LAMINAR].sum() / wetted),
        separated_fraction=float(area[panels.state == SEPARATED].sum() / wetted),
        is_lower_bound=any(la.separates_early for la in layers),
        transition_points=_points(layers, "transition_index"),
        separation_points=_points(layers, "separation_index"),
        panels=panels,
        layers=layers,
        untraced=strip_set.untraced,
        warnings=warnings,
        timings_s={
            "fields_s": t1 - t0,
            "strips_and_layers_s": t2 - t1,
            "drag_s": t4 - t3,
            "total_s": t4 - t0,
        },
    )


def _unit_rows(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=1)
    return v / np.where(n > 0, n, 1.0)[:, None]


def _points(layers, attr: str) -> np.ndarray:
    pts = [la.strip.points[getattr(la, attr)] for la in layers if getattr(la, attr) >= 0]
    return np.array(pts).reshape(-1, 3)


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
    )


def _panel_sums(layers, n: int, speed: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Arc-length-weighted panel sums of every strip's samples: (7, n) of weight, θ, H, δ*,
    ½CfUe², laminar, turbulent; (n,) separated; (n,) ½CfUe² R (module docstring)."""
    sums = np.zeros((7, n))
    if not layers:
        return sums, np.zeros(n), np.zeros(n)

    def joined(values) -> np.ndarray:  # every strip's samples in one row: one bincount a sum
        return np.concatenate([values(la) for la in layers])

    s = joined(lambda la: la.strip.arc_length)
    first = np.zeros(len(s), dtype=bool)
    first[np.cumsum([0] + [la.strip.n_samples for la in layers[:-1]])] = True
    ds = np.where(first[1:], 0.0, np.diff(s))  # no step from one strip to the next
    w = np.zeros(len(s))
    w[:-1] += 0.5 * ds
    w[1:] += 0.5 * ds
    state = joined(lambda la: la.state)
    # Past its separation a strip no longer follows a boundary layer: its samples mark a
    # panel separated only where no attached layer crosses it (a junction's horseshoe
    # separation must not take the attached fin behind it along).
    w = np.where(state == SEPARATED, SEPARATED_WEIGHT * w, w)
    p = joined(lambda la: la.strip.panel_idx)
    ue = joined(lambda la: la.strip.speeds)
    theta = joined(lambda la: la.theta)
    shape = joined(lambda la: la.shape_factor)
    shear = 0.5 * joined(lambda la: la.cf) * ue * ue
    for row, values in enumerate(
        (np.ones_like(w), theta, shape, shape * theta, shear, state == LAMINAR, state == TURBULENT)
    ):
        sums[row] = np.bincount(p, weights=w * values, minlength=n)
    separated = np.bincount(p, weights=w * (state == SEPARATED), minlength=n).astype(float)
    form = joined(lambda la: tube_form_factors(la, speed))
    shear_r = np.bincount(p, weights=w * shear * form, minlength=n).astype(float)
    return sums, separated, shear_r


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
        out,
    )
    return out


@numba.njit(cache=True)
def _tube_form_factors(s, ue, h, cf, theta, shape, state, separation_index, end_index, speed, out):
    n = len(s)
    friction = np.empty(n)  # ∫ ½ Cf Ue² h ds from the strip's start (trapezoidal)
    deficit = np.empty(n)  # U² θ∞ h = θ Ue² (Ue/U)^((H+1)/2) h
    shear_prev = 0.0
    for i in range(n):
        shear = 0.5 * cf[i] * ue[i] * ue[i] * h[i]
        friction[i] = 0.0 if i == 0 else friction[i - 1] + 0.5 * (shear + shear_prev) * (s[i] - s[i - 1])
        shear_prev = shear
        deficit[i] = theta[i] * ue[i] * ue[i] * (ue[i] / speed) ** (0.5 * (shape[i] + 1.0)) * h[i]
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
            if a <= separation_index < b:
                e = min(e, end_index)
            tube_friction = friction[e] - friction[a]
            if tube_friction > 0.0:
                r = max(1.0, (deficit[e] - deficit[a]) / tube_friction)
                for i in range(a, b):
                    out[i] = r
        a = b


def _fill_from_neighbours(mesh: PanelMesh, values: np.ndarray, known: np.ndarray, sweeps: int = 100):
    """Panels without samples take the mean of their known edge neighbours, sweep by sweep."""
    values = values.copy()
    known = known.copy()
    nbr = mesh_triangles(mesh).topology.panel_neighbours  # shared by shapes of these panels
    for _ in range(sweeps):
        if known.all():
            break
        ok = (nbr >= 0) & known[np.where(nbr >= 0, nbr, 0)]
        count = ok.sum(axis=1)
        todo = ~known & (count > 0)
        if not todo.any():
            break
        safe = np.where(ok, nbr, 0)
        acc = np.einsum("kpj,pj->kp", values[:, safe], ok.astype(float))
        values[:, todo] = acc[:, todo] / count[todo]
        known = known | todo
    return values
