"""The boundary-layer drag as a design quantity of :func:`solver.optimise.optimise`
(docs/boundary_layer.md section 12; docs/boundary_layer.md, "As a design quantity").

An optional term of the objective and/or an optional constraint on one quantity of the
estimate, averaged over the design angles:

    objective:   F_w / F_ref + weight · q / q_ref          q = CD_total
                 F_w / F_ref − weight · q / q_ref          q = laminar fraction (more is better)
    constraint:  CD_total <= limit,  or  laminar fraction >= limit

with q_ref the value at the start of the run.

The gradient (``gradient_method``):

- "adjoint" (default): reverse mode through the estimate along the strips of the current
  shape, held while the field along them changes, then the flow's adjoint
  (:mod:`solver.drag_gradient`): one transposed solve per design angle and one reverse sweep,
  whatever the number of control points. It is the exact derivative of that frozen-strip
  estimate (checked against its central differences in tests/test_drag_gradient.py), and a
  smooth one: the estimate traced anew at every shape jumps as strips and their samples
  move across panels, by far more than a millimetre's change of shape makes.
- "fd": central finite differences over the design vector, two flow solves and estimates
  per control point, the perturbed shapes traced from the seeds of the base shape's strips:
  168 analyses per gradient on the 720-panel fairing with 84 control points. The step
  ``step_m`` must be large enough to average over the jumps and small enough to stay local
  (5 mm on a metre-sized body).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .analysis import Evaluation, Evaluator
from .boundary_layer import ViscousResult, ViscousSettings, layers_of_evaluation
from .boundary_layer.frozen_paths import estimate_on_paths
from .drag_gradient import drag_gradient

DragQuantity = Literal["cd_total", "laminar_fraction"]
GradientMethod = Literal["adjoint", "fd"]


@dataclass(frozen=True)
class DragTerm:
    """What the optimiser does with the boundary-layer estimate (module docstring).

    quantity : "cd_total" or "laminar_fraction"
    weight : weight of the objective term (0: none)
    limit : bound of the constraint (None: none): CD_total <= limit, laminar fraction >= limit
    s_ref_m2 : reference area of CD [m²]; body_symmetry : the planes whose images are body
    settings : ViscousSettings (viscosity, transition model)
    step_m : finite-difference step on each control point [m] (``gradient_method`` "fd")
    gradient_method : "adjoint" (exact, along the frozen strips) or "fd" (module docstring)
    """

    s_ref_m2: float
    settings: ViscousSettings = field(default_factory=ViscousSettings)
    quantity: DragQuantity = "cd_total"
    weight: float = 0.0
    limit: float | None = None
    body_symmetry: tuple[str, ...] | None = None
    step_m: float = 5e-3
    gradient_method: GradientMethod = "adjoint"

    def __post_init__(self) -> None:
        if self.quantity not in ("cd_total", "laminar_fraction"):
            raise ValueError(f"quantity must be cd_total or laminar_fraction; got {self.quantity!r}.")
        if not (np.isfinite(self.weight) and self.weight >= 0):
            raise ValueError(f"the drag weight must be finite and >= 0; got {self.weight}.")
        if self.limit is not None and not (np.isfinite(self.limit) and self.limit > 0):
            raise ValueError(f"the drag limit must be positive and finite; got {self.limit}.")
        if not (np.isfinite(self.step_m) and self.step_m > 0):
            raise ValueError(f"the finite-difference step must be positive [m]; got {self.step_m}.")
        if self.gradient_method not in ("adjoint", "fd"):
            raise ValueError(f"gradient_method must be adjoint or fd; got {self.gradient_method!r}.")
        if self.weight == 0 and self.limit is None:
            raise ValueError("a DragTerm needs a weight > 0 or a limit (else leave it out).")

    @property
    def sign(self) -> float:
        """+1 where less is better (CD), −1 where more is (the laminar fraction)."""
        return 1.0 if self.quantity == "cd_total" else -1.0

    @property
    def constraint_names(self) -> tuple[str, ...]:
        """The name of the limit's row in an iterate's constraint list (none without a limit)."""
        if self.limit is None:
            return ()
        if self.quantity == "cd_total":
            return (f"mean CD_total <= {self.limit:g} (as 1 - CD_total/limit)",)
        return (f"mean laminar fraction >= {self.limit:g} (as fraction/limit - 1)",)

    def constraint_values(self, q: float) -> np.ndarray:
        """(0,) or (1,): the limit at quantity ``q`` as SLSQP sees it, feasible when >= 0:
        sign · (limit − q) / limit, the margin relative to the limit (so the optimiser's
        feasibility tolerance means the same share of any limit)."""
        if self.limit is None:
            return np.zeros(0)
        return np.array([self.sign * (self.limit - q) / self.limit])

    def value(self, evaluation: Evaluation, seeds=None, paths=None) -> float:
        """The quantity of ``evaluation``'s shape and flow, averaged over the design angles:
        along the strips ``paths`` (:meth:`paths_of` another shape) where given, else traced
        on this shape (from ``seeds``, see :meth:`finite_difference_gradient`)."""
        if paths is not None:
            return float(np.mean([getattr(r, self.quantity) for r in self.results_on(evaluation, paths)]))
        return self.value_and_seeds(evaluation, seeds)[0]

    def paths_of(self, evaluation: Evaluation) -> tuple[ViscousResult, ...] | None:
        """The strips the optimiser holds over one SLSQP run from ``evaluation``'s shape (its
        estimate per design angle), so that the objective it searches along is the smooth
        function the exact gradient differentiates; None for the finite-difference method,
        which traces every shape anew."""
        if self.gradient_method != "adjoint":
            return None
        return layers_of_evaluation(
            evaluation, self.settings.nu_m2_s, self.s_ref_m2, self.body_symmetry, self.settings
        )[1]

    def results_on(self, evaluation: Evaluation, paths) -> tuple[ViscousResult, ...]:
        """The estimate of ``evaluation``'s flow along the strips ``paths``, per design angle."""
        sol = evaluation.solution
        return tuple(
            estimate_on_paths(
                evaluation.mesh,
                evaluation.fields.velocity[f],
                sol.v_inf[f],
                self.settings,
                path,
                s_ref_m2=self.s_ref_m2,
                symmetry=sol.symmetry,
                body_symmetry=self.body_symmetry,
            )
            for f, path in enumerate(paths)
        )

    def value_and_seeds(self, evaluation: Evaluation, seeds=None) -> tuple[float, tuple]:
        """(the quantity, the strips' seed panels per design angle); ``seeds`` reuses those of
        another shape (see :meth:`gradient`)."""
        drag, results = layers_of_evaluation(
            evaluation, self.settings.nu_m2_s, self.s_ref_m2, self.body_symmetry, self.settings, seeds
        )
        return float(np.mean([getattr(d, self.quantity) for d in drag])), tuple(r.seeds for r in results)

    def gradient_analyses(self, n_design: int) -> int:
        """The flow analyses one gradient costs (0 for the adjoint: one transposed solve per
        design angle on the factorisation the evaluation holds)."""
        return 0 if self.gradient_method == "adjoint" else 2 * n_design

    def gradient(self, evaluator: Evaluator, evaluation: Evaluation, params=None, paths=None) -> np.ndarray:
        """d(value)/dk (module docstring): the adjoint's along ``paths`` (default: the strips
        of ``evaluation`` itself), or the finite differences under Stratford ``params``."""
        if self.gradient_method == "adjoint":
            return drag_gradient(
                evaluator,
                evaluation,
                self.settings,
                s_ref_m2=self.s_ref_m2,
                body_symmetry=self.body_symmetry,
                quantity=self.quantity,
                results=None if paths is None else self.results_on(evaluation, paths),
            )[1]
        return self.finite_difference_gradient(evaluator, evaluation, params)

    def finite_difference_gradient(
        self, evaluator: Evaluator, evaluation: Evaluation, params=None
    ) -> np.ndarray:
        """d(value)/dk by central differences (2 n_design analyses), under Stratford ``params``.

        Every perturbed shape is traced from the seed panels of ``evaluation``'s strips
        ("frozen strips"): re-seeding each shape anew moves strips by whole panels and makes
        the estimate jump by ~0.5 % between shapes millimetres apart, far more than the change
        the derivative is after. With the seeds held the strips move with the flow.
        """
        k = np.asarray(evaluation.k, dtype=float)
        _, seeds = self.value_and_seeds(evaluation)
        out = np.empty(len(k))
        for i in range(len(k)):
            q = []
            for sign in (1.0, -1.0):
                kk = k.copy()
                kk[i] += sign * self.step_m
                q.append(self.value(evaluator.evaluate(kk, params), seeds))
            out[i] = (q[0] - q[1]) / (2.0 * self.step_m)
        return out
