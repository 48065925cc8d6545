"""The SQP driver: SLSQP with exact gradients, iterate records, stop requests, resume.

    min_k F_w(k)  s.t.  G_crit − G_M(k; α_f) >= 0,  h(u_c, v_c) − h_min,c >= 0,  lb <= k <= ub

(Eq. 3.26). scipy's SLSQP is the counterpart of the dissertation's fmincon SQP. Cost and
constraint gradients come from the discrete adjoint (:mod:`solver.adjoint`); the geometric
constraints are linear with constant Jacobians. SLSQP calls the function and the gradient
at the same points, so evaluations are cached by design vector: the gradient reuses the
function's flow solution and LU factorisation.

Stratford freezing (Section 3.2.3), two protocols:

* ``protocol="restart"`` (default, the dissertation's): phase 1 ("free") runs SLSQP in
  chunks of ``SETTLE_CHUNK`` iterations, recomputing x_m, Cp,min, Vmax and L_lam at the
  start of each chunk (SLSQP is restarted because it assumes a fixed function), until the
  shape is near an optimum and the parameters have settled: over one chunk the largest
  relative parameter change (:func:`parameter_change`) is below ``settle_tol`` *and* F fell
  by less than ``settle_tol`` (relative); or a chunk makes no step; or phase 1 reaches
  ``max_free_iterations`` or half of ``max_iter``. ``max_iter`` counts the iterates after
  the start, of both phases: the restart at the original shape is recorded as an iterate (it is
  a shape the run shows) and takes one of them, so that a run's iterate numbers, its limit and
  a resume all count the same records. With fewer than two iterates left after phase 1 (the
  restart and one step) phase 2 goes on from phase 1's last shape instead.
  Phase 2 ("frozen") restarts SLSQP *from the original shape* with the settled parameters
  held and runs to convergence.
* ``protocol="continue"``: the first ``n_free_iterations`` iterations recompute the
  parameters every iterate, then they are frozen and SLSQP runs on from there.

The result reports the final shape's G_M with the frozen parameters (the constraint SLSQP
met) and with its own live parameters (``G_M_live``).

Structure: :func:`optimise` checks its arguments and hands one run to ``_Run``, which keeps
what changes in one ``_RunState`` (the parameters in use, the iterates, F_ref) and reads as
the story above (``execute``: start point, ``free_phase``, ``freeze``, ``frozen_phase``);
``_ScaledProblem`` is SLSQP's view of one frozen-parameter problem.

Optionally (``drag``, :class:`solver.drag_objective.DragTerm`) the boundary-layer drag or
laminar fraction joins the objective as a weighted term and/or bounds a constraint. Its
gradient is by default the exact one along the strips of each SLSQP run's start, which the
term is evaluated on over that run; the frozen phase then runs in chunks of at most
DRAG_PATH_CHUNK iterations, the strips traced anew after each (``frozen_phase``; the
finite-difference method traces every shape anew and runs in one piece).
"""

from __future__ import annotations

import contextlib
import logging
import time
import warnings
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import scipy.optimize

from .adjoint import Gradients, compute_gradients
from .analysis import Evaluation, Evaluator
from .drag_objective import DragTerm
from .problem import DesignProblem
from .self_intersection import PanelsIntersect
from .stratford import StratfordParameters

log = logging.getLogger(__name__)

#: Constraint violations below this count as feasible (G_M is dimensionless, about 0.35;
#: h is in metres: 0.5 mm).
FEASIBILITY_TOL = 5e-4
#: default design-variable scale as a fraction of the body size (see optimise)
DESIGN_SCALE_FRACTION = 0.01

#: How a run ended (see :class:`OptimisationResult`).
OptimisationStatus = Literal["converged", "iteration_limit", "stopped", "infeasible", "failed"]
#: Whether an iterate's Stratford parameters were recomputed at it ("free") or held ("frozen").
Phase = Literal["free", "frozen"]
#: How the Stratford parameters are frozen (see the module docstring).
FreezeProtocol = Literal["restart", "continue"]
#: Phase 1 of the restart protocol ends when the parameters change by less than this
#: (relative, :func:`parameter_change`) over two consecutive chunks.
SETTLE_TOL = 0.02
#: SLSQP iterations between parameter updates in phase 1 of the restart protocol
SETTLE_CHUNK = 10


@dataclass(frozen=True, eq=False)
class Iterate:
    """One accepted SQP iterate, with what is needed to draw it.

    Attributes
    ----------
    index : int, 0 for the start point
    k : (n_design,) float [m]
    F : float, the cost F_w
    F_per_angle : (F,) float
    G_M : (F,) float, soft-maximum Stratford number per design angle (empty without one)
    constraints : (c,) float, every inequality constraint value, feasible when >= 0
        (first G_crit − G_M per angle, then h − h_min per constraint point)
    constraint_names : tuple of str
    max_violation : float, the worst violation (0 when feasible; bounds included)
    wall_s : float, seconds since the start of the run
    phase : "free" or "frozen" (Stratford parameters)
    cp, mu, G, density : (F, N) float, per-panel Cp, doublet strength, Stratford number and
        cost density (|∇Cp| or its biased form) [1/m]
    params_summary : per design angle, the medians and ranges of the Stratford parameters
        the iterate was evaluated with (:meth:`StratfordParameters.summary`); () without one
    G_edges : (F,) float, the largest G next to trailing edges and junctions that the case
        leaves out of G_M (:attr:`solver.analysis.Evaluation.G_edges`; empty where unknown)
    """

    index: int
    k: np.ndarray
    F: float
    F_per_angle: np.ndarray
    G_M: np.ndarray
    constraints: np.ndarray
    constraint_names: tuple[str, ...]
    max_violation: float
    wall_s: float
    phase: Phase
    cp: np.ndarray = field(repr=False)
    mu: np.ndarray = field(repr=False)
    G: np.ndarray = field(repr=False)
    density: np.ndarray = field(repr=False)
    params_summary: tuple[dict[str, float], ...] = ()
    G_edges: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def is_feasible(self) -> bool:
        return self.max_violation <= FEASIBILITY_TOL


@dataclass(frozen=True, eq=False)
class OptimisationResult:
    """How a run ended.

    status : "converged", "iteration_limit", "stopped", "infeasible" or "failed"
    message : human-readable reason (the optimiser's own message where it gave one)
    k : (n_design,) the final design vector (the last accepted iterate)
    iterates : every accepted iterate, the start point first
    best_feasible : index into ``iterates`` of the lowest-F feasible iterate, or None
    stratford_params : the frozen parameters at the end (None without a Stratford constraint)
    wall_s : total run time
    G_M_live : (F,) the final shape's G_M with its own live parameters (empty without one)
    live_params : those live parameters (None without a Stratford constraint)
    protocol : the freezing protocol the run followed
    """

    status: OptimisationStatus
    message: str
    k: np.ndarray
    iterates: tuple[Iterate, ...]
    best_feasible: int | None
    stratford_params: tuple[StratfordParameters, ...] | None
    wall_s: float
    G_M_live: np.ndarray = field(default_factory=lambda: np.zeros(0))
    live_params: tuple[StratfordParameters, ...] | None = None
    protocol: FreezeProtocol = "restart"

    @property
    def n_iter(self) -> int:
        return max(len(self.iterates) - 1, 0)

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    @property
    def final(self) -> Iterate:
        return self.iterates[-1]


class StopRequested(Exception):
    """Raised where a stop request is polled (before an analysis or gradient, after an
    accepted iteration) to end the run cleanly at the last accepted iterate."""


class _CachedProblem:
    """Function and gradient values of one (frozen-parameter) problem, cached by k."""

    def __init__(
        self,
        evaluator: Evaluator,
        params,
        cache_size: int = 4,
        analysing=contextlib.nullcontext,
        drag: DragTerm | None = None,
        drag_paths=None,
    ):
        self.evaluator = evaluator
        # entered around every analysis and gradient (_Run.analysing): SLSQP's line search
        # makes several per iteration, and a stop request must not wait for the iteration
        self._analysing = analysing
        self.params = params
        self.drag = drag
        self.drag_paths = drag_paths  # the strips the drag term is held on (DragTerm.paths_of)
        self._drag_values: dict[bytes, float] = {}
        self._drag_grads: dict[bytes, np.ndarray] = {}
        self._evals: OrderedDict[bytes, Evaluation] = OrderedDict()
        self._grads: OrderedDict[bytes, Gradients] = OrderedDict()
        self.cache_size = cache_size
        self.n_analyses = 0
        self.n_gradients = 0

    def evaluation(self, k) -> Evaluation:
        key = np.asarray(k, dtype=float).tobytes()
        ev = self._evals.get(key)
        if ev is None:
            with self._analysing():
                ev = self.evaluator.evaluate(np.array(k, dtype=float), self.params)
            self.n_analyses += 1
            self._evals[key] = ev
            if len(self._evals) > self.cache_size:
                self._evals.popitem(last=False)
        return ev

    def seed(self, k, evaluation: Evaluation) -> None:
        """File an evaluation already made under these parameters (it is not solved again)."""
        self._evals[np.asarray(k, dtype=float).tobytes()] = evaluation

    def gradients(self, k) -> Gradients:
        key = np.asarray(k, dtype=float).tobytes()
        g = self._grads.get(key)
        if g is None:
            ev = self.evaluation(k)
            with self._analysing():
                g = compute_gradients(self.evaluator, ev)
            self.n_gradients += 1
            self._grads[key] = g
            if len(self._grads) > self.cache_size:
                self._grads.popitem(last=False)
        return g

    def drag_value(self, k) -> float:
        """The DragTerm's quantity at k (cached by k)."""
        assert self.drag is not None
        key = np.asarray(k, dtype=float).tobytes()
        if key not in self._drag_values:
            evaluation = self.evaluation(k)
            with self._analysing():  # a stop may end the boundary-layer march too
                self._drag_values[key] = self.drag.value(evaluation, paths=self.drag_paths)
        return self._drag_values[key]

    def drag_gradient(self, k) -> np.ndarray:
        """Its gradient d q/dk (cached by k)."""
        assert self.drag is not None
        key = np.asarray(k, dtype=float).tobytes()
        if key not in self._drag_grads:
            evaluation = self.evaluation(k)
            with self._analysing():  # finite differences: 2 analyses per control point
                self._drag_grads[key] = self.drag.gradient(
                    self.evaluator, evaluation, self.params, paths=self.drag_paths
                )
            self.n_analyses += self.drag.gradient_analyses(len(self._drag_grads[key]))
        return self._drag_grads[key]


#: the longest SLSQP run on one set of drag strips before they are traced anew ...
DRAG_PATH_CHUNK = 40
#: ... and a run on fresh strips that converges within this many iterations ends the phase
DRAG_PATH_SETTLED = 2


def constraint_names(problem: DesignProblem, n_angles: int) -> tuple[str, ...]:
    """Names of the inequality constraints, in the order of :attr:`Iterate.constraints`."""
    names = []
    if problem.stratford is not None:
        names += [f"G_M(angle {a + 1}) <= {problem.stratford.g_crit:g}" for a in range(n_angles)]
    for cp in problem.constraints:
        names += [f"h({cp.patch}, point {c}) >= h_min" for c in range(len(np.atleast_2d(cp.uv)))]
    return tuple(names)


def optimise(
    problem: DesignProblem,
    *,
    k0=None,
    max_iter: int = 50,
    ftol: float = 1e-6,
    callback: Callable[[Iterate], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    stratford_params: tuple[StratfordParameters, ...] | None = None,
    n_free_iterations: int | None = None,
    evaluator: Evaluator | None = None,
    design_scale_m: float | None = None,
    on_frozen: Callable[[tuple[StratfordParameters, ...]], None] | None = None,
    interruptible: Callable[[], contextlib.AbstractContextManager] | None = None,
    drag: DragTerm | None = None,
    protocol: FreezeProtocol = "restart",
    settle_tol: float = SETTLE_TOL,
    max_free_iterations: int = 80,
    restart_from=None,
) -> OptimisationResult:
    """Minimise F_w under the Stratford and geometric constraints with SLSQP.

    Parameters
    ----------
    problem : DesignProblem
    k0 : (n_design,) start point (default zeros: the original shape); a resumed run passes
        the last iterate of the run it continues
    max_iter : iterates at most after the start point (iterate 0); the restart protocol's
        restart record is one of them
    ftol : SLSQP's convergence tolerance on the cost
    callback : called with every accepted :class:`Iterate` (the start point included)
    should_stop : polled before every analysis and gradient (several per SLSQP iteration, in
        its line search); True ends the run with status "stopped" at the last accepted iterate
    stratford_params : frozen Stratford parameters to start with (a resumed run passes the
        previous run's); None computes them at k0
    n_free_iterations : iterations with recomputed Stratford parameters (default: the
        problem's ``stratford.n_free_iterations``; 0 when ``stratford_params`` is given)
    evaluator : reuse an Evaluator (its stencil) across runs
    on_frozen : called with the Stratford parameters when they are frozen (so that a run that
        is interrupted later can resume with them)
    design_scale_m : the control-point size SLSQP sees as 1 (default
        ``DESIGN_SCALE_FRACTION`` × the body's bounding-box diagonal)
    interruptible : a context-manager factory entered around every analysis and gradient;
        inside it (and only there: never while an iterate is being recorded) the caller may
        raise :class:`StopRequested` asynchronously to stop within an analysis
    drag : a :class:`solver.drag_objective.DragTerm`: the boundary-layer CD_total or laminar
        fraction as a weighted objective term and/or a constraint (its gradient exact along
        frozen strips by default, held over each SLSQP run; see that module)
    protocol : "restart" (phase 1 until the parameters settle, phase 2 from the original
        shape with them frozen) or "continue" (see the module docstring)
    settle_tol : the relative parameter change below which phase 1 counts as settled
    max_free_iterations : phase 1's iteration limit (restart protocol; phase 1 also stops at
        half of ``max_iter``, which counts the iterates of both phases)
    restart_from : (n_design,) where phase 2 of the restart protocol starts (default k0); a
        run resumed in its phase 1 passes the original start, not its last iterate
    """
    if protocol not in ("restart", "continue"):
        raise ValueError(f"protocol must be 'restart' or 'continue'; got {protocol!r}.")
    if not (np.isfinite(settle_tol) and settle_tol > 0):
        raise ValueError(f"settle_tol must be a positive number; got {settle_tol}.")
    if max_iter < 0:
        raise ValueError(f"max_iter must be >= 0; got {max_iter}.")
    evaluator = evaluator or Evaluator(problem)
    if evaluator.n_design == 0:
        raise ValueError("the problem has no control points: add a deformation patch.")
    if n_free_iterations is None:
        n_free_iterations = (
            problem.stratford.n_free_iterations
            if problem.stratford is not None and stratford_params is None
            else 0
        )
    settings = _RunSettings(
        max_iter,
        ftol,
        n_free_iterations,
        callback,
        should_stop,
        on_frozen,
        interruptible or contextlib.nullcontext,
        drag,
        protocol,
        float(settle_tol),
        int(max_free_iterations),
        None if restart_from is None else evaluator.deformation.check_design(restart_from),
    )
    run = _Run(problem, evaluator, _scaling(problem, evaluator, design_scale_m), settings)
    k = np.zeros(evaluator.n_design) if k0 is None else k0
    k = np.clip(evaluator.deformation.check_design(k), run.lower, run.upper)
    return run.execute(k, stratford_params)


# --- one run -------------------------------------------------------------------------------
@dataclass(frozen=True)
class _RunSettings:
    """The options of :func:`optimise` that one run follows (see its docstring)."""

    max_iter: int
    ftol: float
    n_free_iterations: int
    callback: Callable[[Iterate], None] | None
    should_stop: Callable[[], bool] | None
    on_frozen: Callable[[tuple[StratfordParameters, ...]], None] | None
    interruptible: Callable[[], contextlib.AbstractContextManager] = contextlib.nullcontext
    drag: DragTerm | None = None
    protocol: FreezeProtocol = "restart"
    settle_tol: float = SETTLE_TOL
    max_free_iterations: int = 80
    restart_from: np.ndarray | None = None


def parameter_change(a: tuple[StratfordParameters, ...], b: tuple[StratfordParameters, ...]) -> float:
    """The largest relative change between two sets of Stratford parameters (per angle, per
    panel): |ΔCp,min| / (1 − Cp,min), |Δx_m| and |ΔL_lam| over the scale L_lam + 0.1 m, as
    medians over the panels, the largest over the angles and the three."""
    worst = 0.0
    for p, q in zip(a, b):
        cp_p, cp_q = np.asarray(p.cp_min), np.asarray(q.cp_min)
        lam_p, lam_q = np.asarray(p.l_lam), np.asarray(q.l_lam)
        length = np.abs(lam_p) + 0.1
        changes = (
            np.abs(cp_q - cp_p) / (1.0 - cp_p),
            np.abs(np.asarray(q.x_m) - np.asarray(p.x_m)) / length,
            np.abs(lam_q - lam_p) / length,
        )
        worst = max(worst, *(float(np.median(c)) for c in changes))
    return worst


@dataclass(frozen=True)
class _Scaling:
    """SLSQP works in scaled variables x = k / scale and on F / F_ref.

    Its first step is a steepest-descent step of unit length in x, so the scale sets the
    size of the first shape change (a few centimetres on a 2.5 m fairing) instead of metres.

    scale : (n_design,) float [m], the control-point size that x counts as 1
    s0 : float [m], the base scale; the linear constraints are divided by it
    """

    scale: np.ndarray
    s0: float


def _scaling(problem: DesignProblem, evaluator: Evaluator, design_scale_m: float | None) -> _Scaling:
    """Per control point, the scale grows with the square root of how weakly it moves the
    surface (the column norm of the deformation Jacobian J): interior Bernstein control points
    of a degree-11 patch move the nodes far less than the end ones, and equalising (part of)
    that balances the BFGS start (measured on the fairing: F after 50 iterations 1.26 -> 1.20)."""
    s0 = float(design_scale_m) if design_scale_m else DESIGN_SCALE_FRACTION * problem.mesh.size
    node_jacobian = evaluator.deformation.jacobian
    col = np.sqrt(np.asarray(node_jacobian.multiply(node_jacobian).sum(axis=0))).ravel()
    return _Scaling(s0 * np.sqrt(col.max() / np.maximum(col, 1e-12 * max(col.max(), 1e-300))), s0)


def _linear_constraint(rows: np.ndarray, rhs: np.ndarray, scaling: _Scaling) -> dict:
    """SLSQP's (R k + r) / s0 >= 0 in the scaled variables (a constant Jacobian)."""
    scale, s0 = scaling.scale, scaling.s0
    return {
        "type": "ineq",
        "fun": lambda x: (rows @ (x * scale) + rhs) / s0,
        "jac": lambda x: rows * (scale / s0),
    }


class _ScaledProblem:
    """The SLSQP view of one frozen-parameter problem: objective, gradient and the Stratford
    constraint in the scaled variables of :class:`_Scaling`, over evaluations cached by k."""

    def __init__(self, cached: _CachedProblem, scaling: _Scaling, f_ref: float, q_ref: float | None = None):
        self.cached, self.scale, self.f_ref, self.q_ref = cached, scaling.scale, f_ref, q_ref

    def _drag_weight(self) -> float:
        """The objective's factor on the drag quantity q (0 without a drag term)."""
        drag = self.cached.drag
        if drag is None or drag.weight == 0 or self.q_ref is None:
            return 0.0
        return drag.sign * drag.weight / self.q_ref

    def objective(self, x) -> float:
        k = x * self.scale
        value = self.cached.evaluation(k).F / self.f_ref
        w = self._drag_weight()
        return value + w * self.cached.drag_value(k) if w else value

    def objective_gradient(self, x) -> np.ndarray:
        k = x * self.scale
        grad = self.cached.gradients(k).dF_dk / self.f_ref
        w = self._drag_weight()
        if w:
            grad = grad + w * self.cached.drag_gradient(k)
        return grad * self.scale

    def drag_constraint(self) -> dict:
        """limit − CD_total >= 0 (or laminar fraction − limit >= 0), relative to the limit."""
        cached, scale = self.cached, self.scale
        assert cached.drag is not None and cached.drag.limit is not None
        drag, limit, sign = cached.drag, cached.drag.limit, cached.drag.sign
        return {
            "type": "ineq",
            "fun": lambda x: drag.constraint_values(cached.drag_value(x * scale)),
            "jac": lambda x: -sign * cached.drag_gradient(x * scale) * scale / limit,
        }

    def stratford_constraint(self, g_crit: float) -> dict:
        """G_crit − G_M(α_f) >= 0, one row per design angle."""
        cached, scale = self.cached, self.scale
        return {
            "type": "ineq",
            "fun": lambda x: g_crit - cached.evaluation(x * scale).G_M,
            "jac": lambda x: -cached.gradients(x * scale).dG_M_dk * scale,
        }


@dataclass
class _RunState:
    """What changes during a run.

    params : the Stratford parameters in use (None without a Stratford constraint)
    iterates : every accepted iterate so far, the start point first
    f_ref : |F| at the first SLSQP start point, the cost SLSQP sees as 1 (set once)
    settle_history : the parameter change after each phase-1 chunk (restart protocol)
    phase2_start : index of phase 2's first iterate (the original shape again)
    """

    params: tuple[StratfordParameters, ...] | None = None
    iterates: list[Iterate] = field(default_factory=list)
    f_ref: float | None = None
    q_ref: float | None = None  # the drag term's quantity at the first start point
    settle_history: list[float] = field(default_factory=list)
    phase2_start: int = 0


class _Run:
    """One optimisation: the setup fixed for the run, one :class:`_RunState`, the two phases."""

    def __init__(
        self, problem: DesignProblem, evaluator: Evaluator, scaling: _Scaling, settings: _RunSettings
    ):
        self.problem, self.evaluator, self.scaling, self.settings = problem, evaluator, scaling, settings
        self.has_stratford = problem.stratford is not None
        self.lower, self.upper = evaluator.deformation.bounds()
        self.plane_rows, self.plane_rhs = evaluator.plane_rows
        rows, h_min = evaluator.constraint_rows
        self.linear_constraints = [
            _linear_constraint(r, rhs, scaling)
            for r, rhs in ((rows, -h_min), (self.plane_rows, self.plane_rhs))
            if len(rhs)
        ]
        drag_names = settings.drag.constraint_names if settings.drag is not None else ()
        self.names = constraint_names(problem, len(evaluator.alphas_deg)) + drag_names
        self.start = time.perf_counter()
        self.state = _RunState()

    # --- the story of a run ----------------------------------------------------------------
    def execute(self, k: np.ndarray, stratford_params) -> OptimisationResult:
        """Record the start point, run the free phase, freeze, run the frozen phase."""
        n_free = self.settings.n_free_iterations
        # With stratford_params None the evaluation computes the current parameters and uses
        # them, so it is exactly the evaluation under those parameters: it seeds the next
        # SLSQP run instead of being computed again.
        ev0 = self.evaluator.evaluate(k, stratford_params)
        self.state.params = ev0.stratford_params if self.has_stratford else None
        restart = (
            self.settings.protocol == "restart"
            and self.has_stratford
            and n_free > 0
            and self.settings.max_iter > 0
        )
        status: OptimisationStatus
        current: Evaluation | None
        try:
            self.record(ev0, "free" if n_free > 0 else "frozen")
            self.check_stop()
            if restart:
                current = self.settle(ev0, SETTLE_CHUNK)
                self.freeze(current)
                if self.settings.max_iter - self.n_iter >= 2:  # room for the restart and a step
                    # phase 2: SLSQP again from the original shape with the settled parameters
                    origin = k if self.settings.restart_from is None else self.settings.restart_from
                    with self.analysing():
                        current = self.evaluator.evaluate(origin, self.state.params)
                    self.state.params = current.stratford_params
                    self.record(current, "frozen")
                    self.check_stop()
                    self.state.phase2_start = self.n_iter
                # else phase 2 goes on from phase 1's last shape: a restart would be the run's
                # last iterate, a shape no step of phase 2 improved
            else:
                current = self.free_phase(ev0, min(n_free, self.settings.max_iter))
                if self.has_stratford and n_free > 0:
                    if current is None:
                        with self.analysing():
                            current = self.evaluator.evaluate(self.k)
                    self.freeze(current)
            status, message = self.frozen_phase(current)
        except StopRequested:
            status, message = "stopped", f"stopped on request after {self.n_iter} iterations"
        except PanelsIntersect as exc:
            status = "failed"
            message = (
                f"{exc} at a shape the optimiser tried after iterate {self.n_iter}: the run stops "
                "there (its flow would be meaningless); the iterates so far are kept — tighter "
                "bounds or fewer control points keep the shape clear"
            )
        except (ValueError, np.linalg.LinAlgError, FloatingPointError) as exc:
            log.exception("optimisation failed")
            status, message = "failed", f"failed: {exc}"
        return self.result(status, message)

    def settle(self, current: Evaluation, chunk: int) -> Evaluation:
        """Phase 1 of the restart protocol: SLSQP in chunks of ``chunk`` iterations, the
        parameters recomputed before each, until they settle (see the module docstring).
        Returns the evaluation at the last iterate under its own flow's parameters."""
        # phase 1 takes at most half of the iteration budget (and max_free_iterations)
        limit = min(self.settings.max_free_iterations, max(self.settings.max_iter // 2, 1))
        while self.n_iter < limit:
            self.state.params = current.stratford_params
            n = min(chunk, limit - self.n_iter)
            accepted = self.slsqp(n, "free", current)[1]
            if accepted == 0:
                break  # SLSQP accepted no step under these parameters: they are settled
            with self.analysing():
                live = self.evaluator.evaluate(self.k)
            change = parameter_change(current.stratford_params or (), live.stratford_params or ())
            f_drop = (current.F - live.F) / max(abs(current.F), 1e-300)
            self.state.settle_history.append(change)
            log.info(
                "phase 1: %d iterations, parameter change %.3g, F drop %.3g", self.n_iter, change, f_drop
            )
            current = live
            if change < self.settings.settle_tol and f_drop < self.settings.settle_tol:
                break
        return current

    def free_phase(self, current: Evaluation | None, n_iter: int) -> Evaluation | None:
        """Recompute the Stratford parameters every iteration (one SLSQP step per restart).

        ``current`` is the evaluation at the last iterate under its own flow's parameters;
        returns that of the end of the phase, or None when the last step moved k (it is
        then still to be made).
        """
        done = 0
        while done < n_iter:
            if current is None:
                with self.analysing():
                    current = self.evaluator.evaluate(self.k)
            self.state.params = current.stratford_params if self.has_stratford else None
            accepted = self.slsqp(1, "free", current)[1]
            if accepted == 0:
                break  # SLSQP accepted no step: nothing left to gain in this phase
            current = None
            done += accepted
        return current

    def freeze(self, current: Evaluation) -> None:
        """Hold the parameters of ``current``'s own flow from now on."""
        self.state.params = current.stratford_params
        if self.settings.on_frozen is not None and current.stratford_params is not None:
            self.settings.on_frozen(current.stratford_params)

    def frozen_phase(self, current: Evaluation | None) -> tuple[OptimisationStatus, str]:
        """SLSQP to convergence with the parameters held."""
        max_iter = self.settings.max_iter
        remaining = max_iter - self.n_iter
        if remaining <= 0:
            return "iteration_limit", f"reached the iteration limit ({max_iter})"
        if current is None or current.stratford_params is not self.state.params:
            with self.analysing():
                current = self.evaluator.evaluate(self.k, self.state.params)
        drag = self.settings.drag
        if drag is None or drag.gradient_method != "adjoint":
            res = self.slsqp(remaining, "frozen", current)[0]
            return _status_from(res, self.n_iter, max_iter)
        # The drag term is held on the strips of each run's start: SLSQP runs of at most
        # DRAG_PATH_CHUNK iterations, the strips traced anew at each one's end, until a run
        # from fresh strips converges within DRAG_PATH_SETTLED iterations (docs/boundary_layer.md,
        # "As a design quantity").
        while True:
            before = self.n_iter
            res, accepted = self.slsqp(min(remaining, DRAG_PATH_CHUNK), "frozen", current)
            remaining = max_iter - self.n_iter
            converged = getattr(res, "status", None) == 0
            if (
                (converged and accepted <= DRAG_PATH_SETTLED)
                or remaining <= 0
                or not (converged or getattr(res, "status", None) == 9)
            ):
                return _status_from(res, self.n_iter, max_iter)
            with self.analysing():
                current = self.evaluator.evaluate(self.k, self.state.params)
            if self.n_iter == before:
                return _status_from(res, self.n_iter, max_iter)

    def result(self, status: OptimisationStatus, message: str) -> OptimisationResult:
        iterates = self.state.iterates
        final = iterates[-1]
        best = _best_feasible(iterates[self.state.phase2_start :], self.state.phase2_start)
        live_params, g_m_live = None, np.zeros(0)
        # the final shape's own parameters (a full streamline trace): not after a failure, nor
        # after a stop, which must end the run at once
        if self.has_stratford and status not in ("failed", "stopped"):
            live = self.evaluator.evaluate(final.k)
            live_params, g_m_live = live.stratford_params, live.G_M
        if status == "converged" and not final.is_feasible:
            status = "infeasible"
            message = f"converged to an infeasible point (worst violation {final.max_violation:.3g}); " + (
                "the best feasible iterate is kept" if best is not None else "no iterate was feasible"
            )
        return OptimisationResult(
            status=status,
            message=message,
            k=final.k.copy(),
            iterates=tuple(iterates),
            best_feasible=best,
            stratford_params=self.state.params,
            wall_s=time.perf_counter() - self.start,
            G_M_live=g_m_live,
            live_params=live_params,
            protocol=self.settings.protocol,
        )

    # --- pieces ----------------------------------------------------------------------------
    @property
    def k(self) -> np.ndarray:
        """The design vector of the last accepted iterate."""
        return self.state.iterates[-1].k

    @property
    def n_iter(self) -> int:
        """Iterations accepted so far (the start point is iterate 0)."""
        return len(self.state.iterates) - 1

    def check_stop(self) -> None:
        if self.settings.should_stop is not None and self.settings.should_stop():
            raise StopRequested

    @contextlib.contextmanager
    def analysing(self):
        """Around one analysis or gradient: a stop asked before it ends the run here, and
        inside it the caller's ``interruptible`` context may raise StopRequested at once
        (the worker's signal handler), so a stop does not wait for the analysis to end."""
        self.check_stop()
        with self.settings.interruptible():
            yield

    def slsqp(self, n_iter: int, phase: Phase, seed: Evaluation) -> tuple[scipy.optimize.OptimizeResult, int]:
        """SLSQP from the seed's k under the current parameters, ``n_iter`` iterations at most.

        Returns scipy's result and how many iterates it accepted (each one recorded).
        """
        scale = self.scaling.scale
        drag = self.settings.drag
        paths = None
        if drag is not None:
            with self.analysing():  # the strips held over this run (DragTerm.paths_of)
                paths = drag.paths_of(seed)
        cached = _CachedProblem(
            self.evaluator, self.state.params, analysing=self.analysing, drag=drag, drag_paths=paths
        )
        # SLSQP asks for x0 * scale, which may differ from the seed's k in the last bit: file
        # the seed's evaluation under that key so it is not solved again.
        x_start = np.asarray(seed.k) / scale
        cached.seed(x_start * scale, seed)
        if self.state.f_ref is None:
            self.state.f_ref = max(abs(seed.F), 1e-12)
        if drag is not None and self.state.q_ref is None:
            self.state.q_ref = max(abs(cached.drag_value(x_start * scale)), 1e-12)
        scaled = _ScaledProblem(cached, self.scaling, self.state.f_ref, self.state.q_ref)
        constraints = list(self.linear_constraints)
        if self.problem.stratford is not None:
            constraints.insert(0, scaled.stratford_constraint(self.problem.stratford.g_crit))
        if drag is not None and drag.limit is not None:
            constraints.append(scaled.drag_constraint())
        accepted = 0

        def on_iteration(xk):
            nonlocal accepted
            k = np.array(xk) * scale
            # the drag limit's row is the estimate traced at k, as reported everywhere (the
            # value SLSQP saw is held on this run's strips: they differ by ~0.1 %)
            self.record(cached.evaluation(k), phase)
            accepted += 1
            self.check_stop()

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            res = scipy.optimize.minimize(
                scaled.objective,
                x_start,
                jac=scaled.objective_gradient,
                method="SLSQP",
                bounds=list(zip(self.lower / scale, self.upper / scale)),
                constraints=constraints,
                callback=on_iteration,
                options={"maxiter": max(n_iter, 1), "ftol": self.settings.ftol},
            )
        return res, accepted

    @property
    def has_drag_limit(self) -> bool:
        return self.settings.drag is not None and self.settings.drag.limit is not None

    def record(self, ev: Evaluation, phase: Phase, drag_value: float | None = None) -> Iterate:
        """File ``ev`` as the next accepted iterate and hand it to the callback; with a drag
        limit its row follows the others (``drag_value``: the quantity at ``ev``, if known)."""
        constraints = ev.constraints
        if self.settings.drag is not None and self.has_drag_limit:
            if drag_value is None:
                with self.analysing():
                    drag_value = self.settings.drag.value(ev)
            constraints = np.concatenate([constraints, self.settings.drag.constraint_values(drag_value)])
        bound_violation = float(
            max(
                np.max(self.lower - ev.k, initial=0.0),
                np.max(ev.k - self.upper, initial=0.0),
                np.max(-(self.plane_rows @ ev.k + self.plane_rhs), initial=0.0),
            )
        )
        it = Iterate(
            index=len(self.state.iterates),
            k=ev.k.copy(),
            F=ev.F,
            F_per_angle=ev.F_per_angle,
            G_M=ev.G_M,
            G_edges=ev.G_edges,
            constraints=constraints,
            constraint_names=self.names,
            max_violation=float(max(np.max(-constraints, initial=0.0), bound_violation, 0.0)),
            wall_s=time.perf_counter() - self.start,
            phase=phase,
            cp=ev.fields.cp.copy(),
            mu=ev.solution.mu.copy(),
            G=ev.G_panels,
            density=ev.densities.copy(),
            params_summary=tuple(
                q.summary(self.problem.stratford.region_idx) for q in ev.stratford_params or ()
            )
            if self.problem.stratford is not None
            else (),
        )
        self.state.iterates.append(it)
        if self.settings.callback is not None:
            self.settings.callback(it)
        return it


def _status_from(res, n_iter: int, max_iter: int) -> tuple[OptimisationStatus, str]:
    # SLSQP exit modes: 0 success, 8/9 iteration limit, 4/5/6/7 ill-posed subproblems
    mode = getattr(res, "status", None)
    msg = str(getattr(res, "message", ""))
    if mode == 0:
        return "converged", f"converged: {msg}"
    if mode == 9 or n_iter >= max_iter:
        return "iteration_limit", f"reached the iteration limit ({max_iter}): {msg}"
    if mode == 4:
        return "infeasible", f"the constraints cannot all be met here: {msg}"
    return "failed", f"the optimiser stopped: {msg} (SLSQP mode {mode})"


def _best_feasible(iterates: list[Iterate], first: int = 0) -> int | None:
    """Index of the lowest-F feasible iterate (those of phase 2 only, ``first`` on, when the
    restart protocol ran: phase 1's constraint used parameters that were still moving)."""
    feasible = [it for it in iterates if it.is_feasible]
    if not feasible:
        return None
    return min(feasible, key=lambda it: it.F).index
