"""The sphere: the verification case (dissertation Section 4.1, docs/theory.md section 10).

R = 1 m, the half y >= 0 on a symmetry plane, V∞ = (1, 0, 0) m/s, 578 panels by default
(the dissertation's mesh; 2m² panels with m = 17, see :func:`solver.primitives.sphere_mesh`).
There is no deformation patch: the case exists to show the exact solution Φ = 1.5 U x,
Cp = 1 − 9/4 sin²θ next to the panel method's answer. It has no Stratford constraint; its F
changes by +0.5 % from 578 to 2312 panels (docs/mesh_convergence.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from solver.deformation import Deformation
from solver.primitives import sphere_mesh
from solver.problem import CostSettings, DesignProblem, FlowConditions

from .case import Case, CutLine, DisplayHints
from .params import Range, check_params


@dataclass(frozen=True)
class Params:
    """Sphere parameters (units in the names)."""

    n_panels: int = 578
    radius_m: float = 1.0
    speed_m_s: float = 1.0

    RANGES: ClassVar[dict[str, Range]] = {
        "n_panels": Range(8, 20000),
        "radius_m": Range(1e-3, 1e3),
        "speed_m_s": Range(1e-3, 1e3),
    }

    def __post_init__(self) -> None:
        check_params(self)


def build(params: Params = Params()) -> Case:
    mesh = sphere_mesh(params.n_panels, radius=params.radius_m, half=True)
    problem = DesignProblem(
        mesh=mesh,
        symmetry=("y",),
        deformation=Deformation(mesh, ()),
        flow=FlowConditions(alphas_deg=(0.0,), speed_m_s=params.speed_m_s, nu_m2_s=1.5e-5),
        cost=CostSettings(),
    )
    r = params.radius_m
    theta = np.linspace(0.0, np.pi, 61)
    meridian = np.stack([r * np.cos(theta), np.zeros_like(theta), r * np.sin(theta)], axis=1)
    return Case(
        name="sphere",
        title="Sphere (verification)",
        problem=problem,
        display=DisplayHints(camera_position_m=(2.5 * r, 3.5 * r, 1.8 * r), look_at_m=(0, 0, 0)),
        reference_length_m=2 * r,
        reference_speed_m_s=params.speed_m_s,
        s_ref_m2=np.pi * r * r,
        c_ref_m=2 * r,
        b_ref_m=2 * r,
        cut_lines=(CutLine(meridian, "meridian in the x–z plane (exact Cp = 1 − 9/4 sin²θ)"),),
        params=params,
        notes="No patch: the exact solution is Φ = 1.5 U x on the surface.",
    )
