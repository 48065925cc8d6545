"""The boundary-layer drag as a design quantity of :func:`solver.optimise.optimise`
(docs/theory.md section 12; docs/boundary_layer.md, "As a design quantity").

An optional term of the objective and/or an optional constraint on one quantity of the
estimate, averaged over the design angles:

    objective:   F_w / F_ref + weight · q / q_ref          q = CD_total
                 F_w / F_ref − weight · q / q_ref          q = laminar fraction (more is better)
    constraint:  CD_total <= limit,  or  laminar fraction >= limit

with q_ref the value at the start of the run.

The gradient is by central finite differences over the design vector, two flow solves and
boundary-layer estimates per control point, the perturbed shapes traced along the strips of
the base shape (frozen strip seeds; the adjoint that gives dF/dk does not reach through the
strips). That is honest but expensive: on the 720-panel fairing with 84 control points a
gradient costs 168 analyses. The estimate is only piecewise smooth in k (transition and
separation move from sample to sample), so the step ``step_m`` must be large enough to
average over that and small enough to stay local (5 mm on a metre-sized body).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .analysis import Evaluation, Evaluator
from .boundary_layer import ViscousSettings, layers_of_evaluation

DragQuantity = Literal["cd_total", "laminar_fraction"]


@dataclass(frozen=True)
class DragTerm:
    """What the optimiser does with the boundary-layer estimate (module docstring).

    quantity : "cd_total" or "laminar_fraction"
    weight : weight of the objective term (0: none)
    limit : bound of the constraint (None: none): CD_total <= limit, laminar fraction >= limit
    s_ref_m2 : reference area of CD [m²]; body_symmetry : the planes whose images are body
    settings : ViscousSettings (viscosity, transition model)
    step_m : finite-difference step on each control point [m]
    """

    s_ref_m2: float
    settings: ViscousSettings = field(default_factory=ViscousSettings)
    quantity: DragQuantity = "cd_total"
    weight: float = 0.0
    limit: float | None = None
    body_symmetry: tuple[str, ...] | None = None
    step_m: float = 5e-3

    def __post_init__(self) -> None:
        if self.quantity not in ("cd_total", "laminar_fraction"):
            raise ValueError(f"quantity must be cd_total or laminar_fraction; got {self.quantity!r}.")
        if not (np.isfinite(self.weight) and self.weight >= 0):
            raise ValueError(f"the drag weight must be finite and >= 0; got {self.weight}.")
        if self.limit is not None and not (np.isfinite(self.limit) and self.limit > 0):
            raise ValueError(f"the drag limit must be positive and finite; got {self.limit}.")
        if not (np.isfinite(self.step_m) and self.step_m > 0):
            raise ValueError(f"the finite-difference step must be positive [m]; got {self.step_m}.")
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

    def value(self, evaluation: Evaluation, seeds=None) -> float:
        """The quantity of ``evaluation``'s shape and flow, averaged over the design angles."""
        return self.value_and_seeds(evaluation, seeds)[0]

    def value_and_seeds(self, evaluation: Evaluation, seeds=None) -> tuple[float, tuple]:
        """(the quantity, the strips' seed panels per design angle); ``seeds`` reuses those of
        another shape (see :meth:`gradient`)."""
        drag, results = layers_of_evaluation(
            evaluation, self.settings.nu_m2_s, self.s_ref_m2, self.body_symmetry, self.settings, seeds
        )
        return float(np.mean([getattr(d, self.quantity) for d in drag])), tuple(r.seeds for r in results)

    def gradient(self, evaluator: Evaluator, evaluation: Evaluation, params=None) -> np.ndarray:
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
