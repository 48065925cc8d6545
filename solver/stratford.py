"""Stratford separation constraint: per-panel G, soft Heaviside, soft maximum G_M (docs/theory.md §8).

For each panel i of the region, with the frozen parameters Cp,min, x_m, Vmax, L_lam
(:class:`StratfordParameters`):

    C'p_i    = (Cp_i − Cp,min) / (1 − Cp,min)                               (Eq. 3.37)
    dC'p/dx  = ∇∥Cp_i / (1 − Cp,min),   ∇∥Cp_i = g_i·s_i,  s_i = V_i/|V_i|   (Eq. 3.38)
    x'_i     = L_lam,i + (x_i − x_m),   x_i = c_i·a  (centroid on the streamwise axis a)  (3.36)
    Re'_i    = Vmax x'_i / ν
    G_i      = C'p sqrt(x' dC'p/dx) (Re'/10⁶)^(−0.1)                           (Eq. 3.35)

Recovery-region rule: G_i = 0 unless the panel lies downstream of the recovery start
(x_i > x_m) with an adverse gradient (dC'p/dx > 0), C'p > 0 and x' > 0.
Optional soft Heaviside weight (test case 1): G_i ← G_i / (1 + exp((Cp_i − a1)/a2)) (Eq. 3.40),
evaluated as exp(−z)/(1 + exp(−z)) for z = (Cp_i − a1)/a2 > 0, the same function without
overflow. Optional fixed panel weights w_i ∈ [0, 1] (``StratfordSettings.panel_weights``):
G_i ← w_i G_i, a soft edge of the region (constants: they carry no derivative).
Soft maximum over the region (Eq. 3.39 with its lost minus sign restored):

    G_M = Σ G_i e^(−a0 (Gmax − G_i)) S_i / Σ e^(−a0 (Gmax − G_i)) S_i

Gmax is the largest real part of G_i: it multiplies numerator and denominator by the same
factor e^(−a0 Gmax), so it cancels exactly; it only keeps the exponentials ≤ 1. Every region
panel counts in the denominator, also those with G_i = 0 (Eq. 3.39 integrates over the patch).

What is frozen and what is differentiated
-----------------------------------------
Cp,min, x_m, Vmax and L_lam are recomputed during the first iterations
(:func:`compute_stratford_parameters`) and then frozen (Section 3.2.3). The constraint
functions take them as constants: :func:`stratford_constraint_and_partials` returns the exact
partial derivatives of G_M w.r.t. cp, grad_cp and velocity *with the parameters held fixed*,
and a complex-step pass through centroids, areas or normals differentiates only their direct
appearance in x_i, S_i and the stagnation fallback of s_i. The recovery-region mask, the
stagnation branch and Gmax are piecewise constant (selected on real parts), so they carry
no derivative. :func:`compute_stratford_parameters` itself uses only real parts, so a complex
input there cannot leak a derivative into the frozen parameters.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .functionals import FieldPartials
from .panel_fields import check_panel_field, region_indices, region_mask
from .problem import LaminarLength, RecoveryMode, StratfordSettings
from .streamline_recovery import BatchTracer
from .streamwise_frame import STAGNATION_FRACTION, check_freestream, streamwise_frame

# (Re'/10⁶)^(−0.1): the Reynolds-number scaling of Eq. 3.35.
_RE_REF = 1e6
_RE_EXPONENT = -0.1


# --- Stratford number (Eq. 3.35) ------------------------------------------------------------
def stratford_number_and_partials(cpc, dcpc, x_eff, v_max, nu):
    """G (Eq. 3.35) and ∂G/∂C'p, ∂G/∂(dC'p/dx), ∂G/∂x', and the mask where G is active.

    Unchecked arguments of :func:`stratford_number` (broadcast against each other; real or
    complex); the partials are 0 where G is inactive (C'p ≤ 0, dC'p/dx ≤ 0 or x' ≤ 0).
    """
    cpc, dcpc, x_eff, v_max = np.broadcast_arrays(cpc, dcpc, x_eff, v_max)
    active = (np.real(cpc) > 0) & (np.real(dcpc) > 0) & (np.real(x_eff) > 0)
    # Harmless stand-ins where inactive keep sqrt/power away from 0 and negatives.
    c = np.where(active, cpc, 1.0)
    d = np.where(active, dcpc, 1.0)
    x = np.where(active, x_eff, 1.0)
    re_factor = (v_max * x / (nu * _RE_REF)) ** _RE_EXPONENT
    root = np.sqrt(x * d)
    g = c * root * re_factor
    # G ∝ C'p · d^(1/2) · x'^(1/2 − 1/10): the three partials are G/C'p, G/(2d), 0.4 G/x'.
    dg_dc = np.where(active, root * re_factor, 0.0)
    dg_dd = np.where(active, 0.5 * c * np.sqrt(x / d) * re_factor, 0.0)
    dg_dx = np.where(active, (0.5 + _RE_EXPONENT) * g / x, 0.0)
    return np.where(active, g, 0.0), dg_dc, dg_dd, dg_dx, active


def stratford_number(cp_canonical, dcp_canonical_dx, x_effective, v_max, nu):
    """Stratford's turbulent separation number G (Eq. 3.35).

    G = C'p sqrt(x' dC'p/dx) (Re'/10⁶)^(−0.1),  Re' = Vmax x'/ν;
    G = 0 where C'p ≤ 0, dC'p/dx ≤ 0 or x' ≤ 0 (outside a pressure recovery).

    Parameters
    ----------
    cp_canonical : array_like, C'p [-]
    dcp_canonical_dx : array_like, dC'p/dx [1/m]
    x_effective : array_like, x' [m]
    v_max : array_like, Vmax [m/s] (> 0)
    nu : float, kinematic viscosity ν [m²/s] (> 0)

    All array arguments broadcast against each other (numpy rules); real or complex (the
    validity test uses real parts, so the function is complex-step safe).

    Returns
    -------
    ndarray of the broadcast shape (a 0-d array for scalar inputs), G [-].
    """
    v = np.asarray(v_max)
    if not (np.all(np.isfinite(v)) and np.all(np.real(v) > 0)):
        raise ValueError(f"v_max must be positive and finite [m/s]; got {v_max!r}.")
    if not (np.isfinite(nu) and nu > 0):
        raise ValueError(f"nu (kinematic viscosity) must be positive [m²/s]; got {nu!r}.")
    cpc, dcpc, x_eff = (np.asarray(a) for a in (cp_canonical, dcp_canonical_dx, x_effective))
    for name, a in zip(("cp_canonical", "dcp_canonical_dx", "x_effective"), (cpc, dcpc, x_eff)):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} contains NaN or inf.")
    return stratford_number_and_partials(cpc, dcpc, x_eff, v, float(nu))[0]


# --- frozen parameters ----------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class StratfordParameters:
    """Quantities of Eqs. 3.36–3.38 that are recomputed from the flow and then frozen (held
    constant, not differentiated) while SLSQP runs.

    Each is one number for the whole region (``recovery="region"``) or one per panel
    (``recovery="streamline"``: measured on each panel's own surface streamline, see
    :mod:`solver.streamline_recovery`).

    Attributes
    ----------
    cp_min : float or (N,) float
        Cp,min, the pressure minimum upstream of the panel [-] (< 1).
    x_m : float or (N,) float [m]
        Start of the pressure recovery on the streamwise axis a. Per panel it is the
        equivalent coordinate c_i·a − s_i (s_i the arc length along the streamline from the
        minimum to the panel), so that x_i − x_m = s_i at the shape it was measured on and the
        centroid still enters x' directly (Eq. 3.36) when the shape moves.
    v_max : float or (N,) float [m/s]
        Vmax = U sqrt(1 − Cp,min).
    l_lam : float or (N,) float [m]
        Laminar-history length L_lam (one value, or one per panel).
    recovery : "region" or "streamline", how cp_min and x_m were measured
    """

    cp_min: float | np.ndarray
    x_m: float | np.ndarray
    v_max: float | np.ndarray
    l_lam: float | np.ndarray
    recovery: RecoveryMode = "region"

    def __post_init__(self) -> None:
        sizes = set()
        for name in ("cp_min", "x_m", "v_max", "l_lam"):
            value = np.asarray(getattr(self, name))
            if np.iscomplexobj(value) or value.ndim > 1 or not np.all(np.isfinite(value)):
                raise ValueError(
                    f"StratfordParameters.{name} must be a finite real number or a (n_panels,) array of them."
                )
            if value.ndim == 0:
                object.__setattr__(self, name, float(value))
            else:
                sizes.add(len(value))
                value = np.array(value, dtype=float)
                value.flags.writeable = False
                object.__setattr__(self, name, value)
        if len(sizes) > 1:
            raise ValueError(f"the per-panel Stratford parameters differ in length: {sorted(sizes)}.")
        if not np.all(np.asarray(self.cp_min) < 1.0):
            raise ValueError(f"cp_min must be below 1 (1 − Cp,min divides); got {np.max(self.cp_min)}.")
        if not np.all(np.asarray(self.v_max) > 0):
            raise ValueError(f"v_max must be positive [m/s]; got {np.min(self.v_max)}.")
        if np.any(np.asarray(self.l_lam) < 0):
            raise ValueError("l_lam must be a non-negative real number or a (n_panels,) array of them [m].")

    def _per_panel(self, name: str, n_panels: int) -> np.ndarray:
        value = np.asarray(getattr(self, name))
        if value.ndim == 0:
            return np.full(n_panels, float(value))
        if len(value) != n_panels:
            raise ValueError(
                f"{name} has {len(value)} values but there are {n_panels} panels; "
                "recompute the parameters on this mesh."
            )
        return value

    def laminar_lengths(self, n_panels: int) -> np.ndarray:
        """(n_panels,) float [m]: L_lam of every panel."""
        return self._per_panel("l_lam", n_panels)

    def per_panel(self, n_panels: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(Cp,min, x_m, Vmax, L_lam), each (n_panels,) float."""
        return tuple(self._per_panel(n, n_panels) for n in ("cp_min", "x_m", "v_max", "l_lam"))  # type: ignore[return-value]

    def summary(self, region_idx=None) -> dict[str, float]:
        """Medians and ranges over the region (for records and reports): cp_min, cp_min_lo,
        cp_min_hi, x_m, v_max, l_lam (medians), l_lam_lo, l_lam_hi."""
        out: dict[str, float] = {}
        for name in ("cp_min", "x_m", "v_max", "l_lam"):
            v = np.asarray(getattr(self, name))
            if v.ndim == 1 and region_idx is not None:
                v = v[np.asarray(region_idx)]
            out[name] = float(np.median(v))
            if name in ("cp_min", "l_lam"):
                out[f"{name}_lo"], out[f"{name}_hi"] = float(np.min(v)), float(np.max(v))
        return out


def unit_streamwise_axis(axis) -> np.ndarray:
    """The streamwise axis a of Eq. 3.36 as a unit (3,) vector; ValueError if it has no length."""
    a = np.asarray(axis, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or not (a @ a) > 0:
        raise ValueError(f"streamwise_axis must be a non-zero 3-vector; got {axis!r}.")
    return a / np.sqrt(a @ a)


def linear_laminar_lengths(centroids, laminar: LaminarLength) -> np.ndarray:
    """(N,) float [m]: L_lam varying linearly across the span, clamped beyond the ends.

    L_lam = values_m[0] at span coordinate span_range_m[0] and values_m[1] at span_range_m[1]
    (test cases 2 and 3: from the fuselage or hull to the wing or fin), the span coordinate
    being centroid[:, span_axis]. Uses real parts: L_lam is a frozen parameter.
    """
    c = np.real(check_panel_field(centroids, "centroids", None, 3))
    s0, s1 = (float(v) for v in laminar.span_range_m)
    l0, l1 = (float(v) for v in laminar.values_m)
    if laminar.span_axis not in (0, 1, 2):
        raise ValueError(f"span_axis must be 0, 1 or 2; got {laminar.span_axis}.")
    if not (np.isfinite(s0) and np.isfinite(s1) and s0 != s1):
        raise ValueError(f"span_range_m must be two different finite coordinates; got {(s0, s1)}.")
    if not (l0 >= 0 and l1 >= 0 and np.isfinite(l0) and np.isfinite(l1)):
        raise ValueError(f"values_m must be non-negative lengths [m]; got {(l0, l1)}.")
    tau = np.clip((c[:, laminar.span_axis] - s0) / (s1 - s0), 0.0, 1.0)
    return l0 + tau * (l1 - l0)


def compute_stratford_parameters(
    centroids,
    cp,
    velocity,
    speed: float,
    settings: StratfordSettings,
    l_lam_values=None,
    *,
    mesh=None,
    symmetry=(),
) -> StratfordParameters:
    """Cp,min, x_m, Vmax and L_lam of the current flow (to be frozen while SLSQP runs).

    Parameters
    ----------
    centroids : (N, 3) [m], cp : (N,), velocity : (N, 3) [m/s]
        Current geometry and flow (real parts are used: the result is a constant).
    speed : float, U [m/s]
    settings : StratfordSettings
        ``region_idx``, ``streamwise_axis``, ``laminar``, ``recovery``.
    l_lam_values : float or (N,) [m], optional
        L_lam computed by the caller; overrides ``settings.laminar``.
    mesh : PanelMesh, optional
        Needed for ``recovery="streamline"`` and for ``settings.laminar.mode ==
        "streamlines"`` (surface streamlines traced with ``velocity``); ``symmetry`` gives
        its symmetry planes.

    Returns
    -------
    StratfordParameters. ``recovery="region"``: Cp,min = min over the region, x_m = its
    centroid on the streamwise axis, Vmax = U sqrt(1 − Cp,min). ``recovery="streamline"``:
    per region panel, the minimum upstream on its own streamline and x_m = c_i·a − s_i (see
    :class:`StratfordParameters`); L_lam of the "streamlines" laminar mode is then the mean
    over the seeds of ∫ (V/Vmax)⁵ ds up to each seed streamline's own minimum.
    """
    c = np.real(check_panel_field(centroids, "centroids", None, 3))
    cp = np.real(check_panel_field(cp, "cp", len(c), None))
    if not (np.isfinite(speed) and speed > 0):
        raise ValueError(f"speed U must be positive [m/s]; got {speed}.")
    idx = region_indices(settings.region_idx, len(c))
    axis = unit_streamwise_axis(settings.streamwise_axis)
    i_min = idx[np.argmin(cp[idx])]
    cp_min: float | np.ndarray = float(cp[i_min])
    if not cp_min < 1.0:
        raise ValueError(f"the minimum Cp in the region is {cp_min} ≥ 1: no pressure recovery.")
    x_m: float | np.ndarray = float(c[i_min] @ axis)
    lam = settings.laminar
    traced_laminar = lam.mode in ("streamlines", "blend") and l_lam_values is None
    if settings.recovery == "streamline" or traced_laminar:
        if mesh is None:
            raise ValueError(
                "recovery='streamline' and LaminarLength modes 'streamlines' and 'blend' trace "
                "surface streamlines: pass mesh= (and symmetry=), or use recovery='region' with "
                "l_lam_values."
            )
        V = np.real(check_panel_field(velocity, "velocity", len(c), 3))
        tracer = BatchTracer(mesh, V, speed=speed, symmetry=symmetry)
    if settings.recovery == "streamline":
        traced = evaluated_indices(settings, len(c))  # the region and the reported edge panels
        rec = tracer.upstream_recovery(traced, cp)
        cp_arr = cp.copy()  # outside them: C'p = 0 and not downstream, so G = 0
        x_arr = c @ axis
        cp_arr[traced] = np.minimum(rec.cp_min, _CP_MIN_CEILING)
        x_arr[traced] -= np.where(rec.runs_into_attachment, -NO_RECOVERY_M, rec.recovery_length)
        cp_min, x_m = np.minimum(cp_arr, _CP_MIN_CEILING), x_arr
    v_max = speed * np.sqrt(1.0 - np.asarray(cp_min))
    l_lam: float | np.ndarray
    if l_lam_values is not None:
        l_lam = np.real(np.asarray(l_lam_values))
        if l_lam.ndim == 1 and len(l_lam) != len(c):
            raise ValueError(f"l_lam_values must be a scalar or have {len(c)} values; got {len(l_lam)}.")
    elif lam.mode == "constant":
        l_lam = float(lam.value_m)
    elif lam.mode == "linear":
        l_lam = linear_laminar_lengths(c, lam)
    elif lam.mode == "panels":
        l_lam = np.asarray(lam.panel_values_m, dtype=float)
        if l_lam.shape != (len(c),):
            raise ValueError(
                f"LaminarLength mode 'panels' needs one value per panel ({len(c)}); got "
                f"{l_lam.shape[0] if l_lam.ndim == 1 else l_lam.shape}."
            )
    elif lam.mode == "blend":
        l_lam = blended_laminar_lengths(tracer, lam, c, cp, speed)
    else:
        if len(lam.seeds_m) == 0:
            raise ValueError("LaminarLength mode 'streamlines' needs at least one seed point.")
        seeds = np.asarray(lam.seeds_m, dtype=float)
        if settings.recovery == "streamline":
            l_lam = float(np.mean(seed_laminar_lengths(tracer, seeds, speed)))
        else:
            from .streamlines import average_laminar_length

            l_lam = average_laminar_length(
                mesh, V, seeds, float(x_m), float(v_max), speed=speed, symmetry=symmetry, axis=axis
            ).mean
    return StratfordParameters(cp_min, x_m, v_max, l_lam, settings.recovery)


#: x_m of a panel whose streamline runs into an attachment (no Stratford recovery there, see
#: :meth:`solver.streamline_recovery.BatchTracer.runs_into_attachment`): this far downstream
#: of the panel, so that it stays upstream of its recovery start (G = 0) whatever the shape.
NO_RECOVERY_M = 1.0e3

#: Cp,min is capped just below 1 (1 − Cp,min divides); only a stagnation panel reaches it,
#: and there C'p ≤ 0, so G = 0 either way.
_CP_MIN_CEILING = 1.0 - 1e-6


def seed_laminar_lengths(tracer: BatchTracer, seeds, speed: float) -> np.ndarray:
    """(s,) [m]: L_lam of each seed's whole streamline, ∫ (V/Vmax)⁵ ds from its upstream end
    (the stagnation point) to its own pressure minimum, where the interpolated speed peaks at
    Vmax (trapezoidal rule on the traced polyline)."""
    values = []
    for seed in np.asarray(seeds, dtype=float):
        line = tracer.trace(seed)
        j = int(np.argmax(line.speeds))
        q = (line.speeds[: j + 1] / line.speeds[j]) ** 5
        values.append(float(np.sum(0.5 * (q[1:] + q[:-1]) * np.diff(line.arc_length[: j + 1]))))
    return np.array(values)


def blended_laminar_lengths(tracer: BatchTracer, lam, centroids, cp, speed: float) -> np.ndarray:
    """(N,) [m]: L_lam of LaminarLength mode "blend", Σ_g w_ig L_g, with L_g the mean over the
    seeds of group g of the seed panel's own L_lam as the recovery per streamline measures it
    (:meth:`solver.streamline_recovery.BatchTracer.upstream_recovery`: ∫ (|V|/Vmax)⁵ ds from
    the attachment its boundary layer grew from to its pressure minimum upstream, Vmax that
    minimum's speed); each seed stands for the panel whose centroid is nearest."""
    weights = np.asarray(lam.panel_weights, dtype=float)
    if weights.shape[0] != len(centroids):
        raise ValueError(
            f"LaminarLength mode 'blend' needs one weight row per panel ({len(centroids)}); "
            f"got {weights.shape[0]}."
        )
    groups = []
    for seeds in lam.seed_groups_m:
        gap = np.linalg.norm(centroids[None, :, :] - np.asarray(seeds, float)[:, None, :], axis=2)
        rec = tracer.upstream_recovery(np.argmin(gap, axis=1), cp)
        groups.append(float(np.mean(rec.laminar_lengths(speed * np.sqrt(1.0 - rec.cp_min)))))
    return weights @ np.asarray(groups)


# --- the constraint -------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class StratfordResult:
    """G_M and the per-panel Stratford numbers of one freestream.

    Attributes
    ----------
    g_m : float or complex
        The soft maximum G_M (Eq. 3.39), constrained by G_M ≤ G_crit.
    g_panels : (N,) float or complex
        G_i entering the soft maximum (after the Heaviside weight; 0 outside the region or
        the recovery), for colouring.
    g_unweighted : (N,) float or complex
        G_i before the Heaviside weight (equal to g_panels without one).
    is_recovery : (N,) bool
        Panels of the region where the recovery rule lets G be non-zero.
    g_max : float
        The shift Gmax (largest real G_i of the region).
    partials : FieldPartials or None
        ∂G_M/∂cp, ∂G_M/∂grad_cp, ∂G_M/∂velocity with the parameters frozen (None from
        :func:`stratford_constraint`).
    """

    g_m: float | complex
    g_panels: np.ndarray
    g_unweighted: np.ndarray
    is_recovery: np.ndarray
    g_max: float
    partials: FieldPartials | None


def stratford_constraint_and_partials(
    cp,
    grad_cp,
    velocity,
    *,
    centroids,
    areas,
    normals,
    freestream,
    params: StratfordParameters,
    settings: StratfordSettings,
    nu: float,
    stagnation_fraction: float = STAGNATION_FRACTION,
) -> StratfordResult:
    """G_M (Eqs. 3.35–3.40) of one freestream with ∂G_M/∂(cp, grad_cp, velocity).

    Parameters
    ----------
    cp : (N,) [-], grad_cp : (N, 3) [1/m], velocity : (N, 3) [m/s]
        Per-panel flow fields (real or complex).
    centroids : (N, 3) [m], areas : (N,) [m²], normals : (N, 3)
        Geometry (real or complex: complex-step safe).
    freestream : (3,) [m/s]
        V∞ of this flow (U and the stagnation fallback of the flow direction).
    params : StratfordParameters
        Frozen Cp,min, x_m, Vmax, L_lam (held constant in the derivative).
    settings : StratfordSettings
        ``a0``, ``heaviside``, ``region_idx``, ``streamwise_axis`` (``g_crit`` is the bound the
        caller applies: G_M − G_crit ≤ 0).
    nu : float [m²/s]
        Kinematic viscosity.

    Returns
    -------
    StratfordResult with ``partials`` filled.
    """
    cp = check_panel_field(cp, "cp", None, None)
    n_panels = len(cp)
    g = check_panel_field(grad_cp, "grad_cp", n_panels, 3)
    V = check_panel_field(velocity, "velocity", n_panels, 3)
    c = check_panel_field(centroids, "centroids", n_panels, 3)
    S = check_panel_field(areas, "areas", n_panels, None)
    nrm = check_panel_field(normals, "normals", n_panels, 3)
    f, _ = check_freestream(freestream)
    if not isinstance(params, StratfordParameters):
        raise ValueError("params must be StratfordParameters (see compute_stratford_parameters).")
    if not (np.isfinite(nu) and nu > 0):
        raise ValueError(f"nu (kinematic viscosity) must be positive [m²/s]; got {nu!r}.")
    if not (np.isfinite(settings.a0) and settings.a0 >= 0):
        raise ValueError(f"a0 must be a non-negative number; got {settings.a0}.")
    idx = region_indices(settings.region_idx, n_panels)
    axis = unit_streamwise_axis(settings.streamwise_axis)
    cp_min, x_m, v_max, l_lam = params.per_panel(n_panels)

    # --- Eqs. 3.36–3.38 per panel, then the soft Heaviside weight (Eq. 3.40) ---
    denom = 1.0 - cp_min
    s, _, is_moving, speeds = streamwise_frame(V, nrm, f, stagnation_fraction)
    g_par = np.sum(g * s, axis=1)  # ∇∥Cp
    cpc = (cp - cp_min) / denom
    dcpc = g_par / denom
    x = c @ axis
    x_eff = l_lam + (x - x_m)
    downstream = np.real(x) > x_m
    # G is computed on the reported edge panels too, but only the region enters G_M
    gate = region_mask(evaluated_indices(settings, n_panels), n_panels) & downstream
    # Outside the region or upstream of x_m, feed a value that makes G = 0 (C'p ≤ 0).
    g_raw, dg_dc, dg_dd, _, active = stratford_number_and_partials(
        np.where(gate, cpc, 0.0), dcpc, x_eff, v_max, float(nu)
    )
    is_recovery = gate & active & region_mask(idx, n_panels)

    h, dh_dcp = _heaviside_weights(cp, settings.heaviside)
    w_panel = _panel_weights(settings, n_panels)
    h = h * w_panel  # the fixed panel weights act like the Heaviside weight (constant in Cp)
    dh_dcp = dh_dcp * w_panel
    G = h * g_raw

    # --- soft maximum (Eq. 3.39) ---
    a0 = float(settings.a0)
    Gr = G[idx]
    g_max = float(np.max(Gr.real))
    w = np.exp(a0 * (Gr - g_max)) * S[idx]
    D = np.sum(w)
    g_m = np.sum(Gr * w) / D

    # --- partials with the parameters frozen ---
    # ∂G_M/∂G_i = (w_i / D) (1 + a0 (G_i − G_M)).
    gamma = np.zeros(n_panels, dtype=np.result_type(w, g_m))
    gamma[idx] = w / D * (1.0 + a0 * (Gr - g_m))
    d_cp = gamma * (h * dg_dc / denom + g_raw * dh_dcp)
    k = gamma * h * dg_dd / denom  # ∂G_M/∂(∇∥Cp)
    d_g = k[:, None] * s
    # ∂(g·s)/∂V = (g − (g·s) s)/|V| where moving; s does not depend on V at stagnation.
    ds = np.where(is_moving[:, None], (g - g_par[:, None] * s) / speeds[:, None], 0.0)
    d_V = k[:, None] * ds
    dtype = np.result_type(d_cp, d_g, d_V)
    partials = FieldPartials(d_cp.astype(dtype), d_g.astype(dtype), d_V.astype(dtype))
    return StratfordResult(g_m.item(), G, g_raw, is_recovery, g_max, partials)


def evaluated_indices(settings: StratfordSettings, n_panels: int) -> np.ndarray:
    """The panels where G_i is computed: the region and the edge panels reported beside it
    (``StratfordSettings.edge_idx``), sorted and without repeats."""
    idx = region_indices(settings.region_idx, n_panels)
    if settings.edge_idx is None:
        return idx
    return np.union1d(idx, region_indices(settings.edge_idx, n_panels))


def edge_maximum(result: StratfordResult, settings: StratfordSettings) -> float:
    """The largest unweighted G_i on the edge panels (nan without ``edge_idx``): a report of
    what the taper leaves out of G_M, not a constraint."""
    if settings.edge_idx is None or len(settings.edge_idx) == 0:
        return float("nan")
    return float(np.max(np.real(result.g_unweighted)[np.asarray(settings.edge_idx)]))


def reported_edges(g_edges) -> list[float] | None:
    """The per-angle G next to singular lines (:func:`edge_maximum` of each angle) as a list,
    None where there is nothing to report (no such panels: nan; no constraint: empty)."""
    values = [float(v) for v in np.asarray(g_edges, dtype=float).ravel()]
    return values if values and all(np.isfinite(values)) else None


def _heaviside_weights(cp, heaviside: tuple[float, float] | None) -> tuple[np.ndarray, np.ndarray]:
    """The soft Heaviside weight h = 1/(1 + exp((Cp − a1)/a2)) (Eq. 3.40) and ∂h/∂Cp, (N,)
    each; ones and zeros without one."""
    if heaviside is None:
        return np.ones(len(cp)), np.zeros(len(cp))
    a1, a2 = (float(v) for v in heaviside)
    if not (np.isfinite(a1) and np.isfinite(a2) and a2 > 0):
        raise ValueError(f"heaviside (a1, a2) needs a finite a1 and a2 > 0; got {heaviside}.")
    # 1/(1 + e^z) without overflow: e^(−z)/(1 + e^(−z)) for z > 0 (branch on Re z).
    z = (cp - a1) / a2
    pos = np.real(z) > 0
    e = np.exp(np.where(pos, -z, z))
    h = np.where(pos, e / (1.0 + e), 1.0 / (1.0 + e))
    return h, -h * (1.0 - h) / a2


def _panel_weights(settings: StratfordSettings, n_panels: int) -> np.ndarray:
    """(N,) the settings' fixed panel weights, validated (ones without them)."""
    if settings.panel_weights is None:
        return np.ones(n_panels)
    w = np.asarray(settings.panel_weights, dtype=float)
    if w.shape != (n_panels,) or not np.all(np.isfinite(w)) or np.any(w < 0) or np.any(w > 1):
        raise ValueError(
            f"panel_weights must hold one weight in [0, 1] per panel ({n_panels}); got shape {w.shape}: "
            "compute them on this mesh."
        )
    return w


def stratford_constraint(cp, grad_cp, velocity, **kwargs) -> StratfordResult:
    """The values of :func:`stratford_constraint_and_partials` (same arguments); ``partials``
    is None."""
    return replace(stratford_constraint_and_partials(cp, grad_cp, velocity, **kwargs), partials=None)
