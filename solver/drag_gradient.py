"""The gradient of the boundary-layer drag estimate with respect to the control points
(docs/boundary_layer.md section 12.6; docs/boundary_layer.md, "Exact gradient").

Reverse mode along the frozen strips of the current shape (:mod:`.boundary_layer.drag_vjp`)
gives ∂q/∂V and ∂q/∂S, q = CD_total, CD_friction or the laminar fraction of each design
angle; the adjoint of the flow solution (:func:`solver.adjoint.output_gradients`) carries
the velocity's bars through the surface fit and the panel system to the control points, and
the areas' through the panel geometry. One transposed solve per design angle and one reverse
sweep of the estimate, whatever the number of control points: on the 720-panel fairing with
84 control points the finite-difference gradient took 168 analyses.

What it differentiates is the estimate with the strips' paths held while the field along
them and the surface under them change (:func:`.boundary_layer.frozen_paths.estimate_on_paths`:
the samples keep their triangles, barycentric coordinates and arc lengths), the panel areas
and the triangulation's geometry (the ∇λ of div_S V, the normals, the corner weights)
included. Measured against central differences of that function over the
control points, and against those of the estimate traced anew at every shape (which jump
with the strips): docs/boundary_layer.md.
"""

from __future__ import annotations

import numpy as np

from .adjoint import output_gradients
from .analysis import Evaluation, Evaluator
from .boundary_layer import ViscousResult, ViscousSettings, layers_of_evaluation
from .boundary_layer.drag_vjp import Quantity, drag_bars


def drag_gradient(
    evaluator: Evaluator,
    evaluation: Evaluation,
    settings: ViscousSettings,
    *,
    s_ref_m2: float,
    body_symmetry=None,
    quantity: Quantity = "cd_total",
    results: tuple[ViscousResult, ...] | None = None,
) -> tuple[float, np.ndarray]:
    """(q, dq/dk): the quantity averaged over the design angles of ``evaluation`` and its
    gradient (module docstring). ``results``: the estimates of ``evaluation`` already made
    (one per design angle), else they are made here."""
    sol = evaluation.solution
    if results is None:
        _, results = layers_of_evaluation(evaluation, settings.nu_m2_s, s_ref_m2, body_symmetry, settings)
    n_f, n = sol.n_freestreams, evaluation.mesh.n_panels
    v_part = np.zeros((1, n_f, n, 3))
    area_bar = np.zeros(n)
    node_bar = np.zeros((1, evaluation.mesh.n_nodes, 3))
    for f, result in enumerate(results):
        vb, ab, nb = drag_bars(
            evaluation.mesh,
            result,
            evaluation.fields.velocity[f],
            sol.v_inf[f],
            settings,
            symmetry=sol.symmetry,
            body_symmetry=body_symmetry,
            quantity=quantity,
        )
        v_part[0, f] = vb / n_f
        area_bar += ab / n_f
        node_bar[0] += nb / n_f
    moving = evaluator.deformation.moving_panel_idx

    def geometry(c_bar, n_bar, s_bar) -> np.ndarray:
        s_bar[0] += area_bar[moving]
        return node_bar

    total, _ = output_gradients(
        evaluator, evaluation, np.zeros((1, n_f, n)), np.zeros((1, n_f, n, 3)), v_part, geometry
    )
    value = float(np.mean([getattr(r, quantity) for r in results]))
    if not np.all(np.isfinite(total[0])):
        raise ValueError(
            f"the gradient of the drag estimate is not finite on this shape ({quantity} {value:.6g}): a "
            "layer broke down where the derivative reaches; check the shape for a spike or a fold, or "
            "use the finite-difference gradient (--drag-gradient fd)."
        )
    return value, total[0]
