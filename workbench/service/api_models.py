"""Request and response bodies of the REST API (pydantic models, shown in the OpenAPI docs).

The records the API shows (an iterate, a run) are defined once, in
:mod:`workbench.service.records`; this module adds the bodies only the API has.

Numbers are strict (``true`` is not 1, ``"0.5"`` is not 0.5) and finite (no NaN/Infinity);
ranges come from :mod:`workbench.design`, so the API, the viewer's sliders and the command
line stop at the same limits. Unknown fields are refused, so a misspelt ``max_iters`` is an
error instead of a silently ignored default.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field

from solver.gradient_fits import DEFAULT_GRADIENT, GRADIENT_FITS
from workbench.design import ANGLE_RANGE_DEG, BIAS_RANGE_PER_M, MAX_ITER_RANGE
from workbench.service.records import RunStatus, RunSummary

#: a finite JSON number (an integer is accepted where a float is expected)
Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]


def _integral(value: Any) -> Any:
    """JSON Schema's integer: 5 and 5.0 alike (a number whose fraction is zero); not true, not "5"."""
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


#: a whole number as OpenAPI's ``integer`` means it: 5.0 is 5; 5.5, true and "5" are refused
WholeNumber = Annotated[int, BeforeValidator(_integral), Field(strict=True)]
#: control points a request may carry at most (the largest case has a few hundred)
MAX_K0_LENGTH = 4096
#: the largest iterate index a query may name (runs have at most a few thousand)
MAX_ITER_INDEX = 2**31 - 1
#: default iteration limit of a run (as on the command line)
DEFAULT_MAX_ITER = 300  # SLSQP converges before it on every built-in case

#: allowed range of each bounded field: what a 422 quotes back
FIELD_RANGES = {
    "bias": BIAS_RANGE_PER_M,
    "weight": (0.0, 1.0),
    "alpha1_deg": ANGLE_RANGE_DEG,
    "alpha2_deg": ANGLE_RANGE_DEG,
    "max_iter": MAX_ITER_RANGE,
    "extra_iter": MAX_ITER_RANGE,
}


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


#: the fits of solver.gradient_fits, as the API's enum
GradientFit = Literal[GRADIENT_FITS]  # type: ignore[valid-type]


class RunRequest(_Strict):
    """A new optimisation of a built-in case with its default geometry, or of an own body's
    case file (``case_file`` with ``mesh_id``). Fields left out keep the case's own values.

    The case's geometry parameters cannot be set here: some (mesh sizes) have no upper bound
    in the case modules, and one request could then ask for a mesh that fills the memory.
    Runs the browser started with other parameters are listed and resumed as they are.
    """

    # its OpenAPI enum (the cases with control points) is added by api.exact_openapi
    case: str | None = Field(
        None, max_length=64, description="case name (GET /api/cases); leave it out with case_file"
    )
    case_file: dict | None = Field(
        None,
        description="an own body's case file (its TOML/JSON fields, docs/own_body.md) instead of "
        "a built-in case; its mesh is named by mesh_id",
    )
    mesh_id: str | None = Field(
        None, pattern="^[0-9a-f]{16}$", description="the id of an uploaded mesh (POST /api/meshes)"
    )
    bias: Number | None = Field(
        None, ge=BIAS_RANGE_PER_M[0], le=BIAS_RANGE_PER_M[1], description="bias b of F_b [1/m]"
    )
    weight: Number | None = Field(
        None, ge=0.0, le=1.0, description="angle weight w of F_w (0 on one-angle cases)"
    )
    alpha1_deg: Number | None = Field(
        None,
        ge=ANGLE_RANGE_DEG[0],
        le=ANGLE_RANGE_DEG[1],
        description="first design angle [deg] (locked at 0 on cases whose symmetry plane "
        "the freestream would cross)",
    )
    alpha2_deg: Number | None = Field(
        None,
        ge=ANGLE_RANGE_DEG[0],
        le=ANGLE_RANGE_DEG[1],
        description="second design angle [deg] (two-angle cases only)",
    )
    max_iter: WholeNumber = Field(
        DEFAULT_MAX_ITER,
        ge=MAX_ITER_RANGE[0],
        le=MAX_ITER_RANGE[1],
        description="iteration limit",
    )
    k0: list[Number] | None = Field(
        None,
        max_length=MAX_K0_LENGTH,
        description="start point: one value per control point [m] (default: the original shape, all zeros)",
    )
    gradient: GradientFit = Field(
        DEFAULT_GRADIENT,
        description="surface-gradient fit of V, Cp and ∇Cp: cubic (default), quadratic or the "
        "first-order linear of the dissertation",
    )


class MeshUploaded(BaseModel):
    """An uploaded mesh that passed the checks (workbench/service/mesh_uploads.py)."""

    id: str = Field(description="the mesh id for a case file's run request (`mesh_id`)")
    sha256: str
    path: str
    format: str
    symmetry: str
    panels: int
    nodes: int
    quads: int
    triangles: int
    groups: list[str]
    warnings: list[str] = Field(description="what is legal but harms accuracy (sliver panels)")
    timings_s: dict[str, float]


class ResumeRequest(_Strict):
    """Optional body of a resume."""

    extra_iter: WholeNumber | None = Field(
        None,
        ge=MAX_ITER_RANGE[0],
        le=MAX_ITER_RANGE[1],
        description="iterations more (default: what is left of the run's limit, or 10 when it was reached)",
    )


class RunCreated(BaseModel):
    id: str


class RunAccepted(BaseModel):
    id: str
    status: RunStatus
    message: str


class RunView(RunSummary):
    pass  # the API's name of a run summary (its OpenAPI schema is "RunView")


class CaseView(BaseModel):
    name: str
    title: str
    panels: int
    control_points: int
    patches: list[dict]
    alphas_deg: list[float]
    angle_plane: str
    angles_adjustable: bool
    symmetry: str
    bias_per_m: float
    angle_weight: float
    g_crit: float | None
    default_params: dict


class ErrorBody(BaseModel):
    detail: str


class FieldError(BaseModel):
    field: str
    message: str
    allowed: list | None = None


class ValidationErrorBody(BaseModel):
    detail: str = Field(description="the first problem, in words")
    errors: list[FieldError]


class ConflictBody(BaseModel):
    detail: str
    running_id: str | None = None
