"""Evaluate a design problem at one design vector: shape, flow, fields, cost and constraints.

    k → nodes (Eq. 3.27) → wake → μ (Eq. 3.22) → V, Cp, ∇Cp (Eqs. 3.23–3.25)
      → F_w (Eqs. 3.32, 3.34, 4.6),  G_M per design angle (Eqs. 3.35–3.40),  h at points

The :class:`Evaluator` keeps what does not change with k (the least-squares stencil, which
depends on the topology only, the constraint rows and the region indices), so that every
evaluation of an optimisation uses the same discrete functional — the one the adjoint in
:mod:`solver.adjoint` differentiates.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from .flow import FlowSolution, solve_flow
from .functionals import AngleWeightedResult, angle_weighted, pressure_functional_and_partials
from .mesh import PanelMesh
from .problem import DesignProblem, StratfordSettings
from .self_intersection import PanelsIntersect, find_intersections
from .stratford import (
    StratfordParameters,
    StratfordResult,
    compute_stratford_parameters,
    edge_maximum,
    stratford_constraint_and_partials,
)
from .surface import Stencil, SurfaceFields, build_stencil, surface_fields
from .wake import Wake

if TYPE_CHECKING:
    from .dense_update import DenseUpdater
    from .fit_update import FitUpdater

#: Nearest a half-body node may come to its symmetry plane, as a fraction of where it started.
PLANE_CLEARANCE = 0.02


@dataclass(frozen=True, eq=False)
class Evaluation:
    """Everything computed at one design vector.

    Attributes
    ----------
    k : (n_design,) float [m], the control points
    mesh : PanelMesh, the deformed shape
    wake : Wake or None, the wake on the deformed trailing edge
    solution : FlowSolution, μ for each design angle
    fields : SurfaceFields, V, Cp, ∇Cp per angle
    cost : AngleWeightedResult, F_w with per-angle values and partials
    densities : (F, N) float [1/m], per-panel cost density of each angle
    stratford : tuple of StratfordResult per angle, or None
    stratford_params : tuple of StratfordParameters per angle (frozen or current), or None
    geometric : (c,) float [m], h(u_c, v_c) − h_min,c (feasible: >= 0)
    constraints : every inequality constraint value, feasible when >= 0: G_crit − G_M per
        design angle (with a Stratford constraint), then ``geometric``
    timings_s : dict of stage timings
    G_edges : (F,) float, per design angle the largest unweighted G_i next to the trailing
        edges and junctions that the case leaves out of G_M (``StratfordSettings.edge_idx``;
        nan without such panels, empty without a Stratford constraint): not constrained and
        not mesh-converged, reported so that a separating corner is not hidden
    """

    k: np.ndarray
    mesh: PanelMesh
    wake: Wake | None
    solution: FlowSolution
    fields: SurfaceFields
    cost: AngleWeightedResult
    densities: np.ndarray
    stratford: tuple[StratfordResult, ...] | None
    stratford_params: tuple[StratfordParameters, ...] | None
    geometric: np.ndarray
    constraints: np.ndarray
    timings_s: dict = field(default_factory=dict)
    G_edges: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def F(self) -> float:
        """F_w, the cost."""
        return float(np.real(self.cost.value))

    @property
    def F_per_angle(self) -> np.ndarray:
        """(F,) float: the functional F (or F_b) of each design angle."""
        return np.real(np.array(self.cost.values, dtype=complex)).astype(float)

    @property
    def G_panels(self) -> np.ndarray:
        """(F, N) float: per-panel Stratford number G_i of each design angle (zeros without one)."""
        if self.stratford is None:
            return np.zeros_like(self.fields.cp)
        return np.array([np.real(r.g_panels) for r in self.stratford])

    @property
    def G_M(self) -> np.ndarray:
        """(F,) float: G_M of each design angle (empty without a Stratford constraint)."""
        return _soft_maxima(self.stratford)

    @property
    def G_M_max(self) -> float:
        g = self.G_M
        return float(g.max()) if len(g) else float("nan")


def _soft_maxima(stratford: tuple[StratfordResult, ...] | None) -> np.ndarray:
    """(F,) float: G_M of each design angle (empty without a Stratford constraint)."""
    if stratford is None:
        return np.zeros(0)
    return np.array([float(np.real(r.g_m)) for r in stratford])


class Evaluator:
    """Evaluates one :class:`DesignProblem` at any design vector (see module docstring)."""

    def __init__(self, problem: DesignProblem, stencil: Stencil | None = None):
        """``stencil``: one built on the same mesh and planes, to share it between evaluators
        of one case (it depends on the topology only)."""
        self.problem = problem
        self.deformation = problem.deformation
        self.alphas_deg, self.betas_deg = problem.flow.angles()
        if stencil is not None:
            if stencil.n_panels != problem.mesh.n_panels or stencil.symmetry != problem.symmetry:
                raise ValueError("the shared stencil was built on another mesh or other planes.")
            if stencil.fit != problem.gradient:
                raise ValueError(
                    f"the shared stencil is for the {stencil.fit} fit but the problem uses the "
                    f"{problem.gradient} one: build it with gradient={problem.gradient!r}."
                )
            self.__dict__["stencil"] = stencil  # fills the cached property below
        self.dense_updater: DenseUpdater | None = None
        #: the surface fit redone where the shape moved (with the incremental solves)
        self.fit_updater: FitUpdater | None = None
        #: the flow solver path ("auto", "dense" or "fmm"; see solver.flow.solve_flow)
        self.solver = "auto"

    def use_incremental_solves(self) -> None:
        """Solve each shape from the last one's matrices (:mod:`solver.dense_update`): for
        interactive moves, where consecutive shapes differ in one patch."""
        from .dense_update import DenseUpdater
        from .fit_update import FitUpdater

        self.dense_updater = DenseUpdater()
        self.fit_updater = FitUpdater(self.stencil, self.problem.mesh.panels)

    # --- fixed for the whole optimisation ------------------------------------------------
    @cached_property
    def stencil(self) -> Stencil:
        """Least-squares neighbours from the original mesh (topology only; fixed in k)."""
        p = self.problem
        # wake lines are barriers: across a wake-B attachment line Φ jumps by μ_wake
        return build_stencil(p.mesh, p.symmetry, wake=p.wake_for(p.mesh.nodes), gradient=p.gradient)

    @cached_property
    def constraint_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """(R (c, n_design), h_min (c,)): the geometric constraints R k − h_min >= 0."""
        rows, h_min = [], []
        for cp in self.problem.constraints:
            rows.append(self.deformation.magnitude_rows(cp.patch, cp.uv))
            h_min.append(np.broadcast_to(np.asarray(cp.h_min_m, dtype=float), (len(rows[-1]),)))
        if not rows:
            return np.zeros((0, self.deformation.n_design)), np.zeros(0)
        return np.vstack(rows), np.concatenate(h_min)

    @cached_property
    def plane_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """(R (q, n_design), r (q,)): half-body nodes stay on their side of each symmetry plane.

        A node at distance d0 from a plane may come no closer than ``PLANE_CLEARANCE`` d0:
        ``sign(d0) (J k)_axis + (1 − PLANE_CLEARANCE) |d0| >= 0``, linear in k. Without this
        a large step folds the body through its own image, and the panel method of a body
        overlapping its image is meaningless. Nodes on the plane are kept in it by
        :meth:`Deformation.check_symmetry_planes` instead.
        """
        p = self.problem
        jac = self.deformation.jacobian.tocsr()
        moving = self.deformation.moving_node_idx
        tol = 1e-9 * max(p.mesh.size, 1.0)
        rows, rhs = [], []
        for plane in p.symmetry:
            axis = 1 if plane == "y" else 2
            d0 = p.mesh.nodes[moving, axis]
            off = np.abs(d0) > tol
            idx = moving[off]
            r = jac[3 * idx + axis].toarray() * np.sign(d0[off])[:, None]
            rows.append(r)
            rhs.append((1.0 - PLANE_CLEARANCE) * np.abs(d0[off]))
        if not rows:
            return np.zeros((0, self.n_design)), np.zeros(0)
        return np.vstack(rows), np.concatenate(rhs)

    @property
    def n_design(self) -> int:
        return self.deformation.n_design

    # --- one evaluation --------------------------------------------------------------------
    def evaluate(self, k, stratford_params: tuple[StratfordParameters, ...] | None = None) -> Evaluation:
        """Shape, flow and every output at k.

        ``stratford_params`` frozen parameters per angle; None recomputes them from this
        flow (the free phase of Section 3.2.3).
        """
        p = self.problem
        k = self.deformation.check_design(k)
        t0 = time.perf_counter()
        nodes = self.deformation.deformed_nodes(k)
        mesh = p.mesh.with_nodes(nodes)
        if p.check_intersections and np.any(k):
            self.refuse_crossing_panels(mesh)
        wake = p.wake_for(nodes)
        solution = solve_flow(
            mesh,
            self.alphas_deg,
            self.betas_deg,
            p.flow.speed_m_s,
            p.symmetry,
            wake,
            solver=self.solver,
            dense_updater=self.dense_updater,
        )
        t1 = time.perf_counter()
        fit = None
        if self.fit_updater is not None:
            fit = self.fit_updater.weights_and_heights(mesh.nodes, mesh.centroids, mesh.normals)
        fields = surface_fields(solution, self.stencil, fit=fit)
        cost, densities = self._cost(mesh, fields)
        strat, params, g_edges = None, None, np.zeros(0)
        if p.stratford is not None:
            if stratford_params is None:
                params = self.current_stratford_parameters(mesh, fields)
            else:
                params = tuple(stratford_params)
            strat = tuple(self._stratford(mesh, fields, f, params[f]) for f in range(len(self.alphas_deg)))
            g_edges = np.array([edge_maximum(r, p.stratford) for r in strat])
        rows, h_min = self.constraint_rows
        geometric = rows @ k - h_min
        constraints = geometric
        if p.stratford is not None:
            constraints = np.concatenate([p.stratford.g_crit - _soft_maxima(strat), geometric])
        t2 = time.perf_counter()
        timings = dict(solution.timings_s)
        timings.update(flow_s=t1 - t0, post_s=t2 - t1, total_s=t2 - t0)
        return Evaluation(
            k=k,
            mesh=mesh,
            wake=wake,
            solution=solution,
            fields=fields,
            cost=cost,
            densities=densities,
            stratford=strat,
            stratford_params=params,
            geometric=geometric,
            constraints=constraints,
            timings_s=timings,
            G_edges=g_edges,
        )

    def refuse_crossing_panels(self, mesh: PanelMesh) -> None:
        """PanelsIntersect when the moving panels of ``mesh`` cross the surface, its images
        or each other: the panel method of such a shape is meaningless (docs/own_body.md)."""
        found = find_intersections(
            mesh, self.problem.symmetry, panels_to_test=self.deformation.moving_panel_idx
        )
        if found.any:
            raise PanelsIntersect(found.describe(), found.panels)

    def current_stratford_parameters(
        self, mesh: PanelMesh, fields: SurfaceFields
    ) -> tuple[StratfordParameters, ...]:
        """Cp,min, x_m, Vmax and L_lam of each angle's current flow (Section 3.2.3)."""
        return self.stratford_parameters(mesh, fields)

    def stratford_parameters(
        self, mesh: PanelMesh, fields: SurfaceFields, l_lam_per_angle: tuple | None = None
    ) -> tuple[StratfordParameters, ...]:
        """Cp,min, x_m and Vmax of each angle's flow, with L_lam from the laminar mode or, when
        ``l_lam_per_angle`` is given, that angle's value (a float or (N,) [m]) of it."""
        p = self.problem
        settings = self._stratford_settings()
        return tuple(
            compute_stratford_parameters(
                mesh.centroids,
                fields.cp[f],
                fields.velocity[f],
                p.flow.speed_m_s,
                settings,
                l_lam_values=None if l_lam_per_angle is None else l_lam_per_angle[f],
                mesh=mesh,
                symmetry=p.symmetry,
            )
            for f in range(len(self.alphas_deg))
        )

    # --- the outputs as functions of fields and geometry -----------------------------------
    def _cost(self, mesh: PanelMesh, fields: SurfaceFields) -> tuple[AngleWeightedResult, np.ndarray]:
        """F_w with its per-angle parts, and the (F, N) cost densities of every angle."""
        c = self.problem.cost
        results = [
            pressure_functional_and_partials(fields.grad_cp[f], **self.cost_arguments(mesh, fields, f))
            for f in range(fields.n_freestreams)
        ]
        densities = np.array([np.real(r.densities) for r in results])
        return angle_weighted(results, c.angle_weight if len(results) > 1 else 0.0), densities

    def _stratford(
        self, mesh: PanelMesh, fields: SurfaceFields, f: int, params: StratfordParameters
    ) -> StratfordResult:
        """G_M of angle f under ``params``, with its partials (Eqs. 3.35–3.40)."""
        return stratford_constraint_and_partials(
            fields.cp[f],
            fields.grad_cp[f],
            fields.velocity[f],
            **self.stratford_arguments(mesh, fields, f, params),
        )

    # --- the arguments of the outputs (the adjoint differentiates the same ones) -------------
    def cost_arguments(self, mesh: PanelMesh, fields: SurfaceFields, f: int) -> dict[str, Any]:
        """Keyword arguments of angle f's functional (Eq. 3.32 or 3.34) on ``mesh`` and ``fields``,
        for :func:`~solver.functionals.pressure_functional_and_partials` (after ∇Cp) and
        :func:`~solver.postprocess_derivatives.cost_geometry_partials`."""
        c = self.problem.cost
        return {
            "areas": mesh.areas,
            "velocity": fields.velocity[f],
            "normals": mesh.normals,
            "freestream": fields.v_inf[f],
            "bias": c.bias_per_m,
            "epsilon": c.epsilon,
            "region_idx": c.region_idx,
        }

    def stratford_arguments(
        self, mesh: PanelMesh, fields: SurfaceFields, f: int, params: StratfordParameters
    ) -> dict[str, Any]:
        """Keyword arguments of angle f's G_M (Eqs. 3.35–3.40) under ``params``, for
        :func:`~solver.stratford.stratford_constraint_and_partials` (after Cp, ∇Cp, V) and
        :func:`~solver.postprocess_derivatives.stratford_geometry_partials`."""
        return {
            "centroids": mesh.centroids,
            "areas": mesh.areas,
            "normals": mesh.normals,
            "freestream": fields.v_inf[f],
            "params": params,
            "settings": self._stratford_settings(),
            "nu": self.problem.flow.nu_m2_s,
        }

    def _stratford_settings(self) -> StratfordSettings:
        if self.problem.stratford is None:
            raise ValueError("the problem has no Stratford constraint: there is no G_M to evaluate.")
        return self.problem.stratford
