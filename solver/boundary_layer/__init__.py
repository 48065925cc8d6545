"""Integral boundary layer along surface streamlines: transition, separation and drag.

docs/boundary_layer.md section 12. The panel method's surface velocity drives Thwaites' laminar
method, Michel's or the e^N transition criterion and Head's turbulent method along strips
of surface streamlines with their lateral spreading; friction comes from the wall shear,
the total (friction + form) drag from the Squire–Young momentum deficit where the layer
leaves the body.

    strips.py      strips traced from attachment, spreading metric      (tracing.py: compiled march;
                   strip_samples.py: one strip per compiled call; triangles.py: the mesh's
                   flow-independent triangulation, cached per mesh)
    laminar.py     Thwaites with the spreading metric
    transition.py  Michel, e^N (Drela–Giles envelope)
    turbulent.py   Head's entrainment method, Ludwieg–Tillmann
    march.py       one strip's layer: laminar → transition → turbulent → separation
    drag.py        panel fields, friction and Squire–Young drag of one flow
    summary.py     the drag of an Evaluation or a flow solution, per freestream
"""

from pathlib import Path

from .jit_cache import drop_stale_kernels

drop_stale_kernels(Path(__file__).parent)  # before any kernel module is imported

from .drag import PanelLayer, ViscousResult, estimate_viscous_drag  # noqa: E402
from .march import STATE_NAMES, StripLayer  # noqa: E402
from .settings import ViscousSettings  # noqa: E402
from .strips import Strip  # noqa: E402
from .summary import (  # noqa: E402
    DragSummary,
    drag_change_percent,
    drag_of_evaluation,
    drag_of_solution,
    layers_of_evaluation,
)

__all__ = [
    "STATE_NAMES",
    "DragSummary",
    "drag_change_percent",
    "drag_of_evaluation",
    "drag_of_solution",
    "PanelLayer",
    "Strip",
    "StripLayer",
    "ViscousResult",
    "ViscousSettings",
    "estimate_viscous_drag",
    "layers_of_evaluation",
]
