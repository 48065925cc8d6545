"""The keel's fairings one after the other, as the dissertation ran them (Section 4.4).

The dissertation optimised the hull–fin fairing first and then the fin–bulb fairing from that
result; the default case optimises both jointly (:mod:`static_cases.bulb_keel`,
``fairings="both"``). Here stage 1 is the case with ``fairings="hull_fin"``; stage 2 is the
case with ``fairings="fin_bulb"`` rebased on stage 1's optimised nodes (the same mesh
topology, so the fin–bulb patch, the Stratford and cost regions and L_lam per panel carry
over; the wake follows the nodes). Each stage runs :func:`solver.optimise.optimise` with its
defaults (the restart protocol: stage 2's phase 2 restarts from stage 1's shape).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from solver.deformation import Deformation
from solver.optimise import OptimisationResult, optimise
from solver.problem import DesignProblem

from . import bulb_keel


@dataclass(frozen=True, eq=False)
class SequenceResult:
    """The two stages: ``hull_fin`` and ``fin_bulb`` results and the stage-2 problem (its mesh
    is stage 1's optimised shape, its design vector the fin–bulb fairing's control points)."""

    hull_fin: OptimisationResult
    fin_bulb: OptimisationResult
    fin_bulb_problem: DesignProblem


def rebased(problem: DesignProblem, nodes) -> DesignProblem:
    """``problem`` with its mesh and deformation moved to ``nodes`` (same topology)."""
    mesh = problem.mesh.with_nodes(nodes)
    return replace(problem, mesh=mesh, deformation=Deformation(mesh, problem.deformation.patches))


def optimise_in_sequence(
    params: bulb_keel.Params | None = None, gradient: str | None = None, **options
) -> SequenceResult:
    """Hull–fin fairing first, then the fin–bulb fairing from its result; ``options`` go to
    both :func:`solver.optimise.optimise` calls (``max_iter`` counts per stage). ``params``:
    the keel's (default :class:`static_cases.bulb_keel.Params`; its ``fairings`` is ignored);
    ``gradient``: the surface-gradient fit (None: the problem's default)."""
    params = params or bulb_keel.Params()

    def problem_of(fairings: bulb_keel.FairingChoice):
        problem = bulb_keel.build(replace(params, fairings=fairings)).problem
        return problem if gradient is None else replace(problem, gradient=gradient)

    first = problem_of("hull_fin")
    stage1 = optimise(first, **options)
    second = problem_of("fin_bulb")
    second = rebased(second, first.deformation.deformed_nodes(stage1.k))
    return SequenceResult(stage1, optimise(second, **options), second)
