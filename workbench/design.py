"""The design settings a user changes (bias, angle weight, design angles, control points) and
how they turn a built-in case into the DesignProblem that is solved or optimised.

Shared by the viewer, the REST API, the background worker and the headless command, so that
the same settings give the same problem everywhere.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Literal

import numpy as np

from solver.gradient_fits import DEFAULT_GRADIENT, GRADIENT_FITS
from solver.problem import DesignProblem
from static_cases import CASE_NAMES, Case, build_case, case_module, params_to_dict
from static_cases.case_file import CaseSpec, spec_from_dict, spec_to_dict
from static_cases.own_body import build_own_case

#: Limits of the settings (the API answers 422 outside them, the viewer's sliders stop there).
BIAS_RANGE_PER_M = (-2.0, 2.0)
ANGLE_RANGE_DEG = (-20.0, 20.0)
MAX_ITER_RANGE = (1, 1000)


@dataclass(frozen=True)
class DesignSettings:
    """What defines one analysis or run of a case.

    case : case name; case_params : dict of the case's Params values (defaults for the rest)
    own_case : the case file of a designer's own body (``spec_to_dict``, its mesh path
        absolute) instead of a built-in case; ``case`` is then its name (docs/own_body.md)
    bias_per_m : b of F_b; None keeps the case's value
    angle_weight : w of F_w; None keeps the case's value
    alphas_deg : design angles (α1, α2) (leeway for the keel); None keeps the case's
    gradient : the surface-gradient fit of V, Cp and ∇Cp ("cubic", the default, "quadratic"
        or the first-order "linear" of the dissertation; docs/theory.md section 5). Stored with
        every run, so a run resumes and redraws with the fit it was made with.
    """

    case: str
    case_params: dict = field(default_factory=dict)
    bias_per_m: float | None = None
    angle_weight: float | None = None
    alphas_deg: tuple[float, ...] | None = None
    own_case: dict | None = None
    gradient: str = DEFAULT_GRADIENT

    def __post_init__(self) -> None:
        if self.gradient not in GRADIENT_FITS:
            raise ValueError(f"gradient must be one of {', '.join(GRADIENT_FITS)}; got {self.gradient!r}.")
        if self.own_case is not None:
            name = spec_from_dict(self.own_case).name  # refuses a wrong case file, naming the field
            object.__setattr__(self, "case", name)
        elif self.case not in CASE_NAMES:
            raise ValueError(f"unknown case {self.case!r}; the cases are {', '.join(CASE_NAMES)}.")
        _check_range("bias", self.bias_per_m, BIAS_RANGE_PER_M)
        _check_range("weight", self.angle_weight, (0.0, 1.0))
        if self.alphas_deg is not None:
            object.__setattr__(self, "alphas_deg", tuple(float(a) for a in self.alphas_deg))
            for i, a in enumerate(self.alphas_deg):
                _check_range(f"alpha{i + 1}_deg", a, ANGLE_RANGE_DEG)

    def to_dict(self) -> dict:
        return {
            "case": self.case,
            "case_params": dict(self.case_params),
            "bias": self.bias_per_m,
            "weight": self.angle_weight,
            "alphas_deg": None if self.alphas_deg is None else list(self.alphas_deg),
            "gradient": self.gradient,
            **({} if self.own_case is None else {"own_case": self.own_case}),
        }

    @classmethod
    def from_dict(cls, d: dict) -> DesignSettings:
        """The settings of a record; one written before the record had a ``gradient`` was made
        with the first-order fit and every Stratford panel at full weight, and is read so."""
        alphas = d.get("alphas_deg")
        case_params = dict(d.get("case_params") or {})
        gradient = d.get("gradient")
        if gradient is None:
            gradient = DISSERTATION_GRADIENT
            if d.get("own_case") is None:
                case_params = {**dissertation_case_params(d["case"]), **case_params}
        return cls(
            case=d["case"],
            case_params=case_params,
            bias_per_m=d.get("bias"),
            angle_weight=d.get("weight"),
            alphas_deg=None if alphas is None else tuple(alphas),
            own_case=d.get("own_case"),
            gradient=gradient,
        )


#: the dissertation's surface-gradient fit (first order, Eq. 3.23); also that of every record
#: written before the settings named a fit (there was no other then)
DISSERTATION_GRADIENT = "linear"


def dissertation_case_params(case_name: str) -> dict:
    """The case parameters of the dissertation's set-up: every Stratford panel at full weight
    (``stratford_edges="full"``) where the case tapers G next to trailing edges and junctions."""
    if case_name not in CASE_NAMES:
        return {}
    fields = getattr(case_module(case_name).Params, "__dataclass_fields__", {})
    return {"stratford_edges": "full"} if "stratford_edges" in fields else {}


def dissertation_settings(case_name: str, case_params: dict | None = None, **settings) -> DesignSettings:
    """A built-in case set up as the dissertation computed it: the first-order fit and the
    Stratford region at full weight up to the trailing edges and junctions. The defaults are
    the second-order fit with those edges tapered (mesh-converged; docs/mesh_convergence.md);
    this set-up is the one in which the original wing root separates at 8° as in its CFD."""
    params = {**dissertation_case_params(case_name), **(case_params or {})}
    return DesignSettings(case_name, params, gradient=DISSERTATION_GRADIENT, **settings)


def _check_range(name, value, bounds) -> None:
    if value is None:
        return
    lo, hi = bounds
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{name} must be a number in [{lo:g}, {hi:g}]; got {value!r}.")
    if not lo <= value <= hi:
        raise ValueError(f"{name} must lie in [{lo:g}, {hi:g}]; got {value:g}.")


def configured_problem(case: Case, settings: DesignSettings) -> DesignProblem:
    """The case's problem with the settings' bias, weight and angles applied."""
    p = case.problem
    cost, flow = p.cost, p.flow
    if settings.bias_per_m is not None:
        cost = dataclasses.replace(cost, bias_per_m=float(settings.bias_per_m))
    if settings.angle_weight is not None:
        cost = dataclasses.replace(cost, angle_weight=float(settings.angle_weight))
    if settings.alphas_deg is not None:
        n = len(flow.alphas_deg)
        alphas = tuple(settings.alphas_deg[:n]) + tuple(flow.alphas_deg[len(settings.alphas_deg) :])
        if any(a != 0 for a in alphas) and _angles_locked(p):
            raise ValueError(
                f"case {case.name!r} has a symmetry plane that the design angle would cross "
                f"({', '.join(p.symmetry)}): its angles must stay 0."
            )
        flow = dataclasses.replace(flow, alphas_deg=alphas)
    if len(flow.alphas_deg) < 2 and cost.angle_weight not in (0, 0.0):
        raise ValueError(f"case {case.name!r} has one design angle: the weight must be 0.")
    return dataclasses.replace(p, cost=cost, flow=flow, gradient=settings.gradient)


def case_drag_term(case: Case, weight: float, gradient_method: Literal["adjoint", "fd"] = "adjoint"):
    """The drag objective term W · CD/CD0 of ``case`` (:class:`solver.drag_objective.DragTerm`
    on its S_ref, viscosity and body symmetry), as ``workbench optimise --drag-weight`` uses it."""
    from solver.boundary_layer import ViscousSettings
    from solver.drag_objective import DragTerm

    return DragTerm(
        case.s_ref_m2,
        ViscousSettings(nu_m2_s=case.problem.flow.nu_m2_s),
        weight=weight,
        body_symmetry=case.body_symmetry,
        gradient_method=gradient_method,
    )


def _angles_locked(problem: DesignProblem) -> bool:
    """True when every design angle must be zero (the freestream would leave a plane)."""
    plane = "z" if problem.flow.angle_plane == "alpha" else "y"
    return plane in problem.symmetry


def angles_adjustable(case: Case) -> bool:
    return not _angles_locked(case.problem)


def case_summary(case: Case) -> dict:
    """Name, title, sizes and default parameters (for `cases` listings and the API)."""
    p = case.problem
    return {
        "name": case.name,
        "title": case.title,
        "panels": p.mesh.n_panels,
        "control_points": p.deformation.n_design,
        "patches": [{"name": q.name, "n_u": q.n_u, "n_v": q.n_v} for q in p.deformation.patches],
        "alphas_deg": list(p.flow.alphas_deg),
        "angle_plane": p.flow.angle_plane,
        "symmetry": "".join(p.symmetry),
        "bias_per_m": p.cost.bias_per_m,
        "angle_weight": p.cost.angle_weight,
        "g_crit": None if p.stratford is None else p.stratford.g_crit,
        "default_params": params_to_dict(case.params) if case.params is not None else {},
    }


def build_design_case(settings: DesignSettings) -> Case:
    if settings.own_case is not None:
        return cached_own_case(settings.own_case)
    return build_case(settings.case, settings.case_params)


def own_settings(spec: CaseSpec) -> DesignSettings:
    """The settings of an own case (its design values are in the case file itself)."""
    return DesignSettings(spec.name, {}, own_case=spec_to_dict(spec))


def cached_own_case(own_case: dict) -> Case:
    """The case of a case file, built once per case file and mesh file version: the mesh's
    modification time and size are in the key, so a changed mesh is read (and refused by
    its hash) again."""
    spec = spec_from_dict(own_case)
    try:
        stat = os.stat(spec.mesh_path)
        version = (stat.st_mtime_ns, stat.st_size)
    except OSError:
        version = (0, 0)  # missing: the build says so
    return _own_case(json.dumps(own_case, sort_keys=True), version)


@lru_cache(maxsize=8)
def _own_case(own_case_json: str, _mesh_version: tuple[int, int]) -> Case:
    return build_own_case(spec_from_dict(json.loads(own_case_json)))


def as_design_vector(case: Case, k) -> np.ndarray:
    """k as the case's design vector (clear error on the wrong length)."""
    return case.problem.deformation.check_design(
        np.zeros(case.problem.deformation.n_design) if k is None else k
    )
