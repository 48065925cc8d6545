"""Streamline strips covering the wetted surface, with their spreading metric (docs/boundary_layer.md 12.1).

Every panel the flow moves over is crossed by at least one strip: panels are taken in order
of their distance from the middle of the body (streamwise), and each panel no strip has
crossed yet seeds a new one, traced upstream to its attachment point (or line) and
downstream to its end (a trailing edge, a rear stagnation point, an open edge).

Each strip carries, at every sample, the edge speed Ue = |V| of the interpolated field, a
smoothed dUe/ds (least-squares slope over ± one panel width), and div_S V, the surface
divergence of the same field. The lateral spreading h (the distance to the neighbouring
streamline, up to a constant) follows from continuity of the surface flow between two
neighbouring streamlines, d ln(h Ue)/ds = div_S V / Ue, so no neighbour has to be traced:
on a sphere in potential flow h ∝ sin φ, the distance between neighbouring meridians, and
Thwaites' and Head's equations with this h are their axisymmetric (Mangler) forms.

A strip whose ends are not reached within the step and length limits (a closed loop, or a
spiral) is not used; the result reports it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numba
import numpy as np

from ..mesh import PanelMesh
from .strip_samples import StripBuffers, trace_seed
from .tracing import END_REASONS, LOOP, MAX_LENGTH, MAX_STEPS, SurfaceTriangulation

#: |V| below this fraction of U is a stagnation point (where the trace stops)
STAGNATION_FRACTION = 0.01


@dataclass(frozen=True, eq=False)
class Strip:
    """One traced streamline, ordered from its attachment end downstream.

    Attributes
    ----------
    points : (n, 3) float [m]
    panel_idx : (n,) int, the panel of every sample
    arc_length : (n,) float [m], s from the upstream end
    speeds : (n,) float [m/s], Ue
    speed_slopes : (n,) float [1/s], smoothed dUe/ds
    divergence : (n,) float [1/s], div_S V
    streamwise : (n,) float [m], points · (V∞/|V∞|)
    widths : (n,) float [m], the size of each sample's panel (:func:`.triangles.panel_widths`)
    start_reason, end_reason : "stagnation" or "blocked"
    seed_panel : int
    seed_index : int, the sample at the seed
    triangles : (n,) int, barycentric : (n, 3) float: where each sample lies on the flow's
        triangulation (:class:`.tracing.SurfaceTriangulation`), so that another velocity field
        can be read along the same path (:mod:`.frozen_paths`); None for a strip made by hand
    """

    points: np.ndarray
    panel_idx: np.ndarray
    arc_length: np.ndarray
    speeds: np.ndarray
    speed_slopes: np.ndarray
    divergence: np.ndarray
    streamwise: np.ndarray
    widths: np.ndarray
    start_reason: str
    end_reason: str
    seed_panel: int
    seed_index: int
    triangles: np.ndarray | None = None
    barycentric: np.ndarray | None = None

    @property
    def n_samples(self) -> int:
        return len(self.arc_length)

    @cached_property
    def spreading(self) -> np.ndarray:
        """(n,) float: h/h(seed), the streamline spreading relative to its value at the seed."""
        out = np.empty(self.n_samples)
        relative_spreading(self.arc_length, self.speeds, self.divergence, self.seed_index, out)
        return out


@numba.njit(cache=True)
def relative_spreading(s, ue, div, seed_index, out):
    """h/h(seed) into out: ln(h Ue) = ∫ div_S V / Ue ds, each step exact for a linear Ue with
    div the step's mean."""
    n = len(s)
    log_h_ue = 0.0
    out[0] = -np.log(ue[0])  # ln h, up to a constant
    for i in range(n - 1):
        ds = s[i + 1] - s[i]
        u0, u1 = ue[i], ue[i + 1]
        if abs(u1 - u0) <= 1e-9 * (u0 + u1):
            inv = 2.0 * ds / (u0 + u1)
        else:
            inv = ds * np.log(u1 / u0) / (u1 - u0)
        log_h_ue += 0.5 * (div[i] + div[i + 1]) * inv
        out[i + 1] = log_h_ue - np.log(u1)
    at_seed = out[seed_index]
    for i in range(n):
        out[i] = np.exp(out[i] - at_seed)


@dataclass(frozen=True, eq=False)
class StripSet:
    """The strips of one flow.

    strips : tuple of Strip
    untraced : tuple of (seed panel, reason) for seeds that gave no usable strip
    is_crossed : (N,) bool, panels crossed (covered) by a usable strip
    """

    strips: tuple[Strip, ...]
    untraced: tuple[tuple[int, str], ...]
    is_crossed: np.ndarray = field(repr=False)

    @property
    def n_strips(self) -> int:
        return len(self.strips)


def trace_strips(
    mesh: PanelMesh,
    tri: SurfaceTriangulation,
    v_inf,
    *,
    max_strips: int = 4000,
    max_steps: int = 20000,
    covers=None,
    seeds=None,
) -> StripSet:
    """Strips covering every panel with |V| above the stagnation threshold (module docstring).

    ``covers(strip)`` -> (n,) bool: the samples that count as covering their panel (default
    all; the boundary layer passes its attached samples, so that a panel crossed only by
    strips already separated upstream still seeds a strip of its own).
    ``seeds``: trace exactly from these panels, in this order (the seeds of another shape's
    strips: the strips then move continuously with the flow, which finite differences of the
    drag need; :mod:`solver.drag_objective`), instead of seeding until every panel is covered.

    Raises ValueError when the surface speed is below ``STAGNATION_FRACTION`` U everywhere.
    """
    v_inf = np.asarray(v_inf, dtype=float)
    speed = float(np.linalg.norm(v_inf))
    if not (np.isfinite(speed) and speed > 0):
        raise ValueError(f"the freestream speed must be positive and finite; got {speed} m/s.")
    axis = v_inf / speed
    v_stop = STAGNATION_FRACTION * speed
    panel_speed = np.zeros(mesh.n_panels)
    np.maximum.at(panel_speed, tri.tri_panel, np.linalg.norm(tri.corner_velocity.mean(axis=1), axis=1))
    movable = panel_speed >= 2.0 * v_stop
    if not np.any(movable):
        raise ValueError(
            f"the surface speed is below {STAGNATION_FRACTION:g} U everywhere: there is no flow to "
            "trace (check the velocity field and the freestream)."
        )
    max_length = 4.0 * mesh.size
    x = mesh.centroids @ axis
    order = np.argsort(np.abs(x - 0.5 * (x.min() + x.max())), kind="stable")
    crossed = np.zeros(mesh.n_panels, dtype=bool)
    buffers = StripBuffers(max_steps)
    strips: list[Strip] = []
    untraced: list[tuple[int, str]] = []
    args = (
        axis,
        tri.corners,
        tri.tri_normals,
        tri.corner_velocity,
        tri.corner_divergence,
        tri.ring_ptr,
        tri.ring_idx,
        tri.steps,
        tri.plane_axes,
        tri.plane_sides,
        tri.centres,
        tri.radii,
        tri.tri_panel,
        tri.panel_widths,
        v_stop,
        max_steps,
        max_length,
        *buffers.outputs(),
    )
    frozen = seeds is not None
    for p in np.asarray(seeds, dtype=np.int64) if frozen else order:
        if (crossed[p] and not frozen) or not movable[p]:
            continue
        if len(strips) >= max_strips:
            break
        n_raw, why_start, why_end, n, seed_index = trace_seed(p, mesh.centroids[p], *args)
        crossed[p] = True
        if why_start == LOOP or why_end == LOOP:
            untraced.append((int(p), "closed loop"))
            continue
        if why_start in (MAX_STEPS, MAX_LENGTH) or why_end in (MAX_STEPS, MAX_LENGTH):
            untraced.append((int(p), "no end within the length limit (a spiral?)"))
            continue
        if n_raw < 3:
            untraced.append((int(p), "the seed lies at a stagnation point"))
            continue
        b = buffers
        strip = Strip(
            points=b.points[:n].copy(),
            panel_idx=b.panel[:n].copy(),
            arc_length=b.arc_length[:n].copy(),
            speeds=b.speed[:n].copy(),
            speed_slopes=b.slope[:n].copy(),
            divergence=b.divergence[:n].copy(),
            streamwise=b.streamwise[:n].copy(),
            widths=b.width[:n].copy(),
            triangles=b.tri[:n].copy(),
            barycentric=b.bary[:n].copy(),
            start_reason=END_REASONS[why_start],
            end_reason=END_REASONS[why_end],
            seed_panel=int(p),
            seed_index=int(seed_index),
        )
        crossed[strip.panel_idx if covers is None else strip.panel_idx[covers(strip)]] = True
        strips.append(strip)
    return StripSet(tuple(strips), tuple(untraced), crossed)
