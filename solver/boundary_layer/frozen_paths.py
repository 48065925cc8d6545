"""The drag estimate of a new velocity field along the strips of an earlier one ("frozen paths").

The exact drag gradient (:mod:`.drag_gradient`) differentiates the estimate with the strips'
paths held: every sample keeps its triangle, its barycentric coordinates and its arc length,
and only the field read there (the edge speed Ue, div_S V and the smoothed dUe/ds) follows the
new velocity. This module evaluates that same function, so the gradient can be checked
against its finite differences, and the difference between the frozen-path derivative and
the derivative of the re-traced estimate can be measured (docs/boundary_layer.md, "Exact
gradient").
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from ..mesh import PanelMesh, normalise_symmetry
from .drag import ViscousResult, panel_entry_fraction, result_of_layers
from .march import ends_at_rear_stagnation, solve_strip_layer
from .settings import ViscousSettings, check_positive
from .strip_samples import smoothed_slopes
from .strips import Strip, StripSet
from .tracing import SurfaceTriangulation, sample_fields, triangulate_flow

#: Ue is kept at least this fraction of its largest value on the strip (as when traced)
SPEED_FLOOR = 1e-6


def resample_strip(strip: Strip, tri: SurfaceTriangulation) -> Strip:
    """``strip`` with Ue, div_S V and dUe/ds read from ``tri``'s field at its samples."""
    if strip.triangles is None or strip.barycentric is None:
        raise ValueError("this strip carries no sample positions (made by hand?): trace it first.")
    n = strip.n_samples
    speeds, divergence, slopes = np.empty(n), np.empty(n), np.empty(n)
    sample_fields(
        strip.triangles,
        strip.barycentric,
        tri.corner_velocity,
        tri.corner_divergence,
        tri.tri_normals,
        speeds,
        divergence,
    )
    speeds = np.maximum(speeds, SPEED_FLOOR * max(float(speeds.max()), 1e-300))
    smoothed_slopes(strip.arc_length, speeds, strip.widths, slopes)
    return replace(strip, speeds=speeds, speed_slopes=slopes, divergence=divergence)


def estimate_on_paths(
    mesh: PanelMesh,
    velocity,
    v_inf,
    settings: ViscousSettings,
    paths: ViscousResult,
    *,
    s_ref_m2: float,
    symmetry=(),
    body_symmetry=None,
) -> ViscousResult:
    """The estimate of ``velocity`` (N, 3) with the strips of ``paths`` (module docstring).

    ``mesh`` may be a moved shape of the panels ``paths`` was traced on: the samples keep their
    arc lengths, a trip its streamwise station, and a layer that the rear-stagnation rule ended
    in its last panel on the paths keeps its entry fraction there; the panel areas, the field
    and the triangulation's geometry are the new mesh's.
    """
    t0 = time.perf_counter()
    s_ref = check_positive("the reference area S_ref", s_ref_m2, "m²")
    v_inf = np.real(np.asarray(v_inf, dtype=float))
    check_positive("the freestream speed", float(np.linalg.norm(v_inf)), "m/s")
    planes = normalise_symmetry(symmetry)
    body = planes if body_symmetry is None else normalise_symmetry(body_symmetry)
    velocity = np.real(np.asarray(velocity, dtype=float))
    tri = triangulate_flow(mesh, velocity, planes, settings.step_fraction)
    t1 = time.perf_counter()
    trip_x = paths.trip_x_m  # held, like the arc lengths: the station the paths were tripped at

    def held_entry(layer):
        """Where the strip enters its last panel, as a fraction of that step: held as on the
        paths where the rear-stagnation rule placed the end there (it is the path's, like the
        arc lengths), else found on the new mesh."""
        held = layer.record is not None and ends_at_rear_stagnation(
            layer.strip, layer.record.separation_index
        )

        def entry(strip, k: int) -> float:
            if held:
                return float(layer.at_end[0])
            return panel_entry_fraction(mesh, strip.panel_idx[k], strip.points[k - 1], strip.points[k])

        return entry

    layers = tuple(
        solve_strip_layer(resample_strip(la.strip, tri), settings, trip_x, held_entry(la))
        for la in paths.layers
    )
    crossed = np.zeros(mesh.n_panels, dtype=bool)
    for la in layers:
        crossed[la.strip.panel_idx] = True
    strip_set = StripSet(tuple(la.strip for la in layers), paths.untraced, crossed)
    return result_of_layers(
        mesh, layers, strip_set, velocity, v_inf, settings, s_ref, body, {"fields_s": t1 - t0},
        time.perf_counter() - t1, trip_x,
    )  # fmt: skip
