"""A run request checked against its case: the DesignSettings it asks for, or a 422 naming the
field for what the case refuses (the pydantic model has already checked types and ranges)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from static_cases import CASE_NAMES, Case
from workbench.design import DesignSettings, angles_adjustable, cached_own_case
from workbench.service.api_models import RunRequest
from workbench.service.case_cache import cached_case
from workbench.service.errors import unprocessable
from workbench.service.own_requests import own_case_file

if TYPE_CHECKING:
    from workbench.service.dependencies import AppState


def settings_from_request(req: RunRequest, state: AppState | None = None) -> DesignSettings:
    """The settings of a run request; 422 naming the field for what the case refuses."""
    if req.case_file is not None:
        if req.case is not None:
            raise unprocessable("case", "give case (a built-in case) or case_file (your own body), not both")
        own_case = own_case_file(req, state)
        case = cached_own_case(own_case)
        return _checked_settings(req, case, own_case)
    if req.mesh_id is not None:
        raise unprocessable("mesh_id", "mesh_id belongs to a case_file: send the case file with it")
    if req.case not in CASE_NAMES:
        raise unprocessable(
            "case", f"unknown case {req.case!r}; the cases are {', '.join(CASE_NAMES)}", allowed=CASE_NAMES
        )
    return _checked_settings(req, cached_case(req.case, None), None)


def _checked_settings(req: RunRequest, case: Case, own_case: dict | None) -> DesignSettings:
    n_angles = len(case.problem.flow.alphas_deg)
    if case.problem.deformation.n_design == 0:
        raise unprocessable(
            "case_file.patch" if own_case is not None else "case",
            f"case {case.name!r} has no control points to optimise"
            + (": define a patch (patch.kind, patch.panels/group/box)" if own_case is not None else ""),
        )
    alphas = _design_angles(req, case)
    if req.weight not in (None, 0.0) and n_angles < 2:
        raise unprocessable(
            "weight",
            f"case {case.name!r} has one design angle: the angle weight must be 0; got {req.weight:g}",
            allowed=[0, 0],
        )
    if req.k0 is not None:
        _check_start_point(req.k0, case)
    try:
        return DesignSettings(
            case.name, {}, req.bias, req.weight, alphas, own_case=own_case, gradient=req.gradient
        )
    except ValueError as exc:
        raise unprocessable("body", str(exc)) from None


def _design_angles(req: RunRequest, case: Case) -> tuple[float, ...] | None:
    """The design angles a request sets (None: the case's), refused where the case locks them."""
    if req.alpha1_deg is None and req.alpha2_deg is None:
        return None
    problem = case.problem
    if req.alpha2_deg is not None and len(problem.flow.alphas_deg) < 2:
        raise unprocessable("alpha2_deg", f"case {case.name!r} has one design angle: leave alpha2_deg out")
    if not angles_adjustable(case):
        for name, value in (("alpha1_deg", req.alpha1_deg), ("alpha2_deg", req.alpha2_deg)):
            if value is not None and value != 0.0:
                raise unprocessable(
                    name,
                    f"the design angles of case {case.name!r} are locked at 0 (a "
                    f"freestream at an angle would cross its symmetry plane "
                    f"{''.join(problem.symmetry)}); got {name}={value:g}",
                    allowed=[0, 0],
                )
    base = list(problem.flow.alphas_deg)
    for i, value in enumerate((req.alpha1_deg, req.alpha2_deg)):
        if value is not None:
            base[i] = value
    return tuple(base)


def _check_start_point(k0: list[float], case: Case) -> None:
    """One value per control point, each within its bounds (the optimiser would clip silently)."""
    deformation = case.problem.deformation
    n_design = deformation.n_design
    if len(k0) != n_design:
        raise unprocessable(
            "k0",
            f"k0 must have {n_design} values, one per control point of case {case.name!r}; got {len(k0)}",
        )
    lower, upper = deformation.bounds()
    outside = np.flatnonzero((np.asarray(k0) < lower) | (np.asarray(k0) > upper))
    if outside.size:
        i = int(outside[0])
        raise unprocessable(
            f"k0[{i}]",
            f"k0[{i}] = {k0[i]:g} m is outside the bounds of control point "
            f"{i}, [{lower[i]:g}, {upper[i]:g}] m ({outside.size} value(s) outside)",
            allowed=[_finite_or_none(lower[i]), _finite_or_none(upper[i])],
        )


def _finite_or_none(value: float) -> float | None:
    """A bound for JSON: ±inf (unbounded) as null."""
    return float(value) if np.isfinite(value) else None
