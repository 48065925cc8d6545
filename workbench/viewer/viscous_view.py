"""The boundary layer in the viewer (docs/boundary_layer.md section 12): its per-panel fields as
colours, its transition and separation lines in the scene, and Cf along the cut.

The estimate belongs to an interactive solve: the session adds it to the state right after
the shape (``SessionState.viscous``, one :class:`solver.boundary_layer.ViscousResult` per
design angle). A run's iterate has no flow velocities stored, so it has none: its panels
are drawn "no data" grey and the note says how to get the estimate (load the iterate and
move a slider, or look at the run's before/after drag in its end line).

Lines (drawn on the panel sides, lifted off the surface by a fraction of the panel size so
they are never hidden in it):

- transition: the sides between a laminar and a turbulent panel;
- separation: the sides between an attached (laminar or turbulent) and a separated panel.
"""

from __future__ import annotations

import numpy as np

from solver.boundary_layer.march import LAMINAR, SEPARATED, TURBULENT, UNKNOWN
from solver.mesh import PanelMesh
from workbench.drag_report import angle_label
from workbench.viewer import display_geometry as dg
from workbench.viewer.charts import CutSamples, placeholder

#: colour-dropdown keys of the boundary-layer fields -> (PanelLayer attribute, scale factor)
VISCOUS_KEYS = {
    "bl_cf": ("cf", 1.0),
    "bl_theta": ("theta", 1000.0),  # shown in mm
    "bl_H": ("shape_factor", 1.0),
    "bl_state": ("state", 1.0),
}
#: the state field's fixed colour range: 1 laminar, 2 turbulent, 3 separated
STATE_RANGE = (1.0, 3.0)
STATE_TITLE = "state: 1 laminar · 2 turbulent · 3 separated"
_TRANSITION_RGB = (30, 160, 60)
_SEPARATION_RGB = (200, 30, 30)
_CF_COLOUR = "#2e7d32"


def is_viscous(key: str) -> bool:
    return key in VISCOUS_KEYS


def viscous_result(state, f: int):
    """The state's ViscousResult of design angle ``f``, or None (not estimated)."""
    results = getattr(state, "viscous", None)
    if not results or f >= len(results) or results[f].panels.cf.shape != (state.mesh.n_panels,):
        return None
    return results[f]


def panel_values(state, key: str, f: int) -> np.ndarray:
    """(N,) float: the field ``key`` of angle ``f`` (a flow field, or a boundary-layer one;
    NaN everywhere where the boundary layer has not been estimated for this state)."""
    if not is_viscous(key):
        return np.asarray(state.fields[key][f], dtype=float)
    result = viscous_result(state, f)
    if result is None:
        return np.full(state.mesh.n_panels, np.nan)
    attr, scale = VISCOUS_KEYS[key]
    values = scale * np.asarray(getattr(result.panels, attr), dtype=float)
    if key == "bl_state":
        values = np.where(result.panels.state == UNKNOWN, np.nan, values)
    if key in ("bl_cf", "bl_H"):  # Cf is 0 and H a cap in separated panels: no layer there
        values = np.where(result.panels.state == SEPARATED, np.nan, values)
    return values


def fixed_range(key: str, values) -> tuple[float, float] | None:
    """The colour range a field keeps whatever its values: the state's categories, or (0, 1)
    where nothing is there to fit a range to (all NaN); None: fit it."""
    if key == "bl_state":
        return STATE_RANGE
    if not np.any(np.isfinite(values)):
        return (0.0, 1.0)
    return None


def missing_note(state, key: str, f: int) -> str:
    """Why a boundary-layer field is grey, or "" when it is shown."""
    if not is_viscous(key) or viscous_result(state, f) is not None:
        return ""
    if state.source == "run":
        return (
            "The boundary layer is estimated for interactive shapes only: this is a run's iterate "
            "(its drag before → after is in the run's end line). Move a slider to estimate it here."
        )
    return "Estimating the boundary layer of this shape …"


def state_boundary_segments(mesh: PanelMesh, state, lift_m: float) -> tuple[np.ndarray, np.ndarray]:
    """((t, 2, 3), (s, 2, 3)) [m]: the panel sides on the transition and the separation lines,
    each side once, moved ``lift_m`` off the surface along the mean normal of its two panels."""
    state = np.asarray(state)
    live = (state == LAMINAR) | (state == TURBULENT)
    ci, nodes, nbr = mesh.corner_idx, mesh.nodes, mesh.panel_neighbours
    transition, separation = [], []
    for k in range(4):
        has_side = np.ones(mesh.n_panels, bool) if k < 3 else ~mesh.is_triangle
        nxt = np.where(mesh.is_triangle & (k == 2), ci[:, 0], ci[:, (k + 1) % 4])
        q = nbr[:, k]
        qs = np.where(q >= 0, q, 0)
        own = has_side & (q > np.arange(mesh.n_panels))  # each inner side once
        normal = mesh.normals + mesh.normals[qs]
        normal /= np.maximum(np.linalg.norm(normal, axis=1), 1e-300)[:, None]
        seg = np.stack([nodes[ci[:, k]], nodes[nxt]], axis=1) + lift_m * normal[:, None, :]
        is_tr = own & (
            ((state == LAMINAR) & (state[qs] == TURBULENT)) | ((state == TURBULENT) & (state[qs] == LAMINAR))
        )
        is_sep = own & ((live & (state[qs] == SEPARATED)) | ((state == SEPARATED) & live[qs]))
        transition.append(seg[is_tr])
        separation.append(seg[is_sep])
    return np.concatenate(transition).reshape(-1, 2, 3), np.concatenate(separation).reshape(-1, 2, 3)


class BoundaryLayerLines:
    """The transition and separation lines in the scene (nodes ``<name>/transition`` and
    ``<name>/separation``), written only by the viewer's draw thread."""

    def __init__(self, scene, name: str = "/boundary_layer") -> None:
        self._scene = scene
        self.name = name
        self._handles: dict[str, object] = {}
        self._shown: tuple | None = None  # (the ViscousResult drawn, its planes)

    def show(self, mesh: PanelMesh, result, symmetry, visible: bool) -> tuple[int, int]:
        """Draw the lines of ``result`` (a ViscousResult or None: none) with the images of
        ``symmetry``; (transition, separation) side counts drawn (images excluded)."""
        if result is None or not visible:
            self.clear()
            return (0, 0)
        key = (result, tuple(symmetry))
        tr, sep = state_boundary_segments(mesh, result.panels.state, 0.004 * max(mesh.size, 1e-9))
        if self._shown is not None and self._shown[0] is result and self._shown[1] == key[1]:
            return (len(tr), len(sep))
        self.clear()
        for label, segments, rgb in (
            ("transition", tr, _TRANSITION_RGB),
            ("separation", sep, _SEPARATION_RGB),
        ):
            if len(segments):
                self._handles[label] = self._scene.add_line_segments(
                    f"{self.name}/{label}",
                    dg.mirrored_segments(segments, symmetry, True),
                    rgb,
                    thickness=4.0,
                    thickness_units="screen",
                )
        self._shown = key
        return (len(tr), len(sep))

    def clear(self) -> None:
        for handle in self._handles.values():
            handle.remove()  # type: ignore[attr-defined]
        self._handles.clear()
        self._shown = None


def cf_cut_data(samples: CutSamples | None, state, f: int) -> tuple[np.ndarray, ...]:
    """(arc length [m], Cf) along the cut's panels for the Cf chart; a placeholder without."""
    result = None if samples is None else viscous_result(state, f)
    if result is None or samples is None:
        return placeholder(2)
    cf = np.where(result.panels.state == SEPARATED, np.nan, result.panels.cf)
    return samples.arc_length_m.copy(), np.asarray(cf, dtype=float)[samples.panel_idx]


def cf_chart_options() -> dict:
    """uPlot options of Cf along the cut (the same x as the Cp chart above it)."""
    return {
        "series": ({"label": "s [m]"}, {"label": "Cf (boundary layer)", "stroke": _CF_COLOUR, "width": 2}),
        "scales": {"x": {"time": False, "auto": True}, "y": {"auto": True}},
        "axes": ({"label": "arc length s [m]"}, {"label": "Cf"}),
    }


def drag_change_line(drag: dict | None) -> str:
    """The run's boundary-layer drag, original → final, per design angle ("" without)."""
    if not drag:
        return ""
    parts = []
    for b, a, c in zip(drag["original"], drag["final"], drag["change_percent"]):
        bound = "≥ " if a["is_lower_bound"] or b["is_lower_bound"] else ""
        change = "" if c["CD_total"] is None else f" ({c['CD_total']:+.1f} %)"
        parts.append(f"{angle_label(b)}: {bound}{b['cd_total']:.4g} → {bound}{a['cd_total']:.4g}{change}")
    return "CD (boundary layer) " + " · ".join(parts)
