"""A sweep request of the API: its body (pydantic), and its axes checked against the case.

Each axis value is checked as a single run request would be (the same 422 naming the field:
``weight`` on a one-angle case, ``alpha1_deg`` on a case whose angles are locked), then the
whole grid as the command line checks it. As for runs, the case's geometry parameters cannot
be set here (a mesh size has no upper bound that fits every machine).
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from solver.gradient_fits import DEFAULT_GRADIENT
from workbench.design import ANGLE_RANGE_DEG, BIAS_RANGE_PER_M, MAX_ITER_RANGE
from workbench.service.api_models import DEFAULT_MAX_ITER, GradientFit, RunRequest, _Strict
from workbench.service.run_requests import settings_from_request
from workbench.service.sweep_axes import ORIGINAL_START, SweepAxes

#: values one axis of a request may have at most (the grid's size is checked as a whole too)
MAX_AXIS_VALUES = 64


def _bounded(bounds: tuple[float, float]):
    """A finite JSON number within ``bounds`` (as the run request's fields)."""
    return Annotated[float, Field(strict=True, allow_inf_nan=False, ge=bounds[0], le=bounds[1])]


BiasValue = _bounded(BIAS_RANGE_PER_M)
WeightValue = _bounded((0.0, 1.0))
AngleValue = _bounded(ANGLE_RANGE_DEG)


def _values(what: str):
    return Field(None, min_length=1, max_length=MAX_AXIS_VALUES, description=f"values of {what}")


def _workers():
    return Field(None, strict=True, ge=1, le=64, description="local worker processes (default: the cores)")


class SweepRequest(_Strict):
    """A parameter study of a built-in case: every combination of the axes given (an axis
    left out keeps the case's value), each member an ordinary run."""

    case: str = Field(max_length=64, description="case name (GET /api/cases)")
    bias: list[BiasValue] | None = _values("the bias b of F_b [1/m]")  # type: ignore[valid-type]
    weight: list[WeightValue] | None = _values("the angle weight w (0 on one-angle cases)")  # type: ignore[valid-type]
    alpha1_deg: list[AngleValue] | None = _values("the first design angle [deg]")  # type: ignore[valid-type]
    alpha2_deg: list[AngleValue] | None = _values("the second design angle [deg]")  # type: ignore[valid-type]
    starts: list[Annotated[str, Field(max_length=64)]] = Field(
        [ORIGINAL_START],
        min_length=1,
        max_length=MAX_AXIS_VALUES,
        description="start shapes: 'original', a start shape the case names (wing_fuselage: "
        "'indented') and/or ids of stored runs (their last iterate)",
    )
    gradient: GradientFit = Field(
        DEFAULT_GRADIENT, description="surface-gradient fit of every member (as for a run)"
    )
    max_iter: int = Field(
        DEFAULT_MAX_ITER, strict=True, ge=MAX_ITER_RANGE[0], le=MAX_ITER_RANGE[1], description="per member"
    )
    workers: int | None = _workers()


class SweepResumeRequest(_Strict):
    """Optional body of a sweep's resume."""

    workers: int | None = _workers()


def axes_from_request(req: SweepRequest) -> SweepAxes:
    """The request's axes; 422 naming the field for a value its case refuses."""
    design: dict[str, list[float]] = {}
    for field, axis in (
        ("bias", "bias"),
        ("weight", "weight"),
        ("alpha1_deg", "alpha1"),
        ("alpha2_deg", "alpha2"),
    ):
        values = getattr(req, field)
        if values is None:
            continue
        for value in values:  # one run request per value: the run's own checks and messages
            settings_from_request(RunRequest.model_validate({"case": req.case, field: value}))
        design[axis] = list(values)
    if req.bias is None and req.weight is None and req.alpha1_deg is None and req.alpha2_deg is None:
        settings_from_request(RunRequest.model_validate({"case": req.case}))  # the case itself
    return SweepAxes(req.case, design, {}, list(req.starts), gradient=req.gradient)
