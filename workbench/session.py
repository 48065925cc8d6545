"""The interactive design session shared by the viewer and the API.

Holds the current case, the design settings (bias, angle weight, angles) and the control
points, and re-solves when any of them changes. Requests only record intent: one solver
thread takes the latest request (older ones are dropped), solves, and sends a
:class:`SessionState` to every listener. While an optimisation runs the session follows its
iterates (no re-solve: the worker already computed the fields) and refuses manual changes,
so sliders cannot fight the optimiser.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from solver.analysis import Evaluation, Evaluator
from solver.forces import force_coefficients
from solver.mesh import PanelMesh
from solver.self_intersection import PanelsIntersect
from static_cases import DEFAULT_CASE, Case
from workbench.design import DesignSettings, build_design_case, configured_problem
from workbench.service.records import FieldName, IterateRecord, Phase

log = logging.getLogger(__name__)


#: Rest after an interactive solve before its drag estimate starts. The estimate costs more
#: than the solve (1.5 dense LUs at 1768 panels, bulb_keel, measured here); started right
#: away it held every next slider event back by that much: benchmarks/bench_slider_latency.py
#: (events 0.2-0.4 s apart) measured 2.3 dense LUs per event with it, 0.95 without.
DRAG_IDLE_S = 1.0


@dataclass(frozen=True, eq=False)
class SessionState:
    """What the viewer draws and the API reports about the current shape.

    source : "solve" (interactive) or "run" (an optimisation iterate)
    case : the Case; settings : DesignSettings; k : (n_design,) control points [m]
    mesh : the deformed PanelMesh; fields : {"cp", "mu", "G", "density"} each (F, N)
    F, F_per_angle, G_M (F,), constraints (c,), constraint_names, max_violation, CL (F,) or None
    run_id, iteration, phase : set when the state comes from a run
    latency_s : request → state time of an interactive solve
    drag : tuple of solver.boundary_layer.DragSummary per angle (interactive solves), or None
    viscous : tuple of solver.boundary_layer.ViscousResult per angle (its per-panel fields and
        strips, for the viewer), with ``drag``
    """

    source: Literal["solve", "run"]
    case: Case
    settings: DesignSettings
    k: np.ndarray
    mesh: PanelMesh
    fields: dict[FieldName, np.ndarray]
    F: float
    F_per_angle: np.ndarray
    G_M: np.ndarray
    constraints: np.ndarray
    constraint_names: tuple[str, ...]
    max_violation: float
    CL: np.ndarray | None = None
    run_id: str | None = None
    iteration: int | None = None
    phase: Phase | None = None
    latency_s: float | None = None
    evaluation: Evaluation | None = field(default=None, repr=False)
    drag: tuple | None = None  # DragSummary per angle (solver.boundary_layer), interactive solves
    viscous: tuple | None = field(default=None, repr=False)  # ViscousResult per angle, with drag


class _OriginalLaminarEvaluator(Evaluator):
    """An :class:`Evaluator` that holds the expensive Stratford parameters of a reference shape.

    Two of them trace surface streamlines (docs/theory.md section 8): L_lam with
    ``LaminarLength("streamlines")`` (the hpv case), and Cp,min, x_m and Vmax with the recovery
    per streamline (every region panel traced upstream: about as long as a flow solve per
    angle). The interactive session does not trace on every slider move:

    * ``recovery="streamline"``: all parameters are those of the reference shape (the
      original, k = 0, until a request asks ``refresh_stratford``: then the shape of that
      request), held exactly as the optimiser's frozen phase holds them;
    * ``recovery="region"``: only L_lam is held; Cp,min, x_m and Vmax (cheap) are live.

    At the reference shape the result is exactly the uncached one. ``laminar_cache`` maps the
    design angles to the held values; ``REFRESH`` in it asks for the next solve's own ones.
    """

    REFRESH = "refresh"

    def __init__(self, problem, laminar_cache: dict, stencil=None):
        super().__init__(problem, stencil)
        self._laminar_cache = laminar_cache

    def _reference_parameters(self, mesh, fields):
        """The parameters of the reference shape at these angles (computed once)."""
        p = self.problem
        refresh = self._laminar_cache.pop(self.REFRESH, False)
        key = ("params", p.flow.alphas_deg)
        params = self._laminar_cache.get(key)
        if params is None or refresh:
            if refresh or np.array_equal(mesh.nodes, p.mesh.nodes):
                params = super().current_stratford_parameters(mesh, fields)
            else:  # first solve at these angles is a deformed shape: trace on the original
                params = Evaluator(p, self.stencil).evaluate(np.zeros(self.n_design)).stratford_params
            self._laminar_cache[key] = params
        return params

    def current_stratford_parameters(self, mesh, fields):
        p = self.problem
        if p.stratford is None:
            return super().current_stratford_parameters(mesh, fields)
        if p.stratford.recovery == "streamline":
            return self._reference_parameters(mesh, fields)
        if p.stratford.laminar.mode != "streamlines":
            return super().current_stratford_parameters(mesh, fields)
        l_lam = tuple(q.l_lam for q in self._reference_parameters(mesh, fields))
        return self.stratford_parameters(mesh, fields, l_lam)


class SessionLocked(RuntimeError):
    """A manual change while an optimisation drives the shape."""


class DesignSession:
    """Current case + settings + k, solved on a background thread (latest request wins)."""

    def __init__(
        self,
        case_name: str = DEFAULT_CASE,
        case_params: dict | None = None,
        *,
        cache_laminar_length: bool = True,
        settings: DesignSettings | None = None,
    ):
        # cache_laminar_length: L_lam of the original shape (see _OriginalLaminarEvaluator);
        # False traces the streamlines on every solve (exact, slower).
        self._cache_laminar_length = bool(cache_laminar_length)
        self._lock = threading.RLock()
        self._listeners: list = []
        self._request: dict[str, Any] | None = None
        self._wake = threading.Event()
        self._closed = False
        self._locked_by_run: str | None = None
        # counts what else drew the shape (a run taking over, an iterate shown): a solve that
        # was going meanwhile is not shown over it (see _apply)
        self._shape_version = 0
        self._answered = threading.Event()  # the first request has a state (or failed)
        self._evaluators: dict = {}
        self.state: SessionState | None = None
        #: the panels of the last requested shape that cross (drawn red), empty when clear
        self.crossing_panels = np.zeros(0, dtype=np.int64)
        self._case: Case
        self._settings: DesignSettings
        self._k: np.ndarray
        # settings: a whole DesignSettings instead (an own body's case file, docs/own_body.md)
        self._set_case_now(settings or DesignSettings(case_name, dict(case_params or {})), None)
        self._thread = threading.Thread(target=self._loop, daemon=True, name="session-solver")
        self._thread.start()

    # --- listeners -------------------------------------------------------------------------
    def subscribe(self, callback) -> None:
        with self._lock:
            self._listeners.append(callback)
            state = self.state
        if state is not None:
            callback(state)

    def _emit(self, state: SessionState) -> None:
        for cb in list(self._listeners):
            try:
                cb(state)
            except Exception:
                log.exception("session listener failed")

    # --- requests --------------------------------------------------------------------------
    @property
    def case(self) -> Case:
        return self._case

    @property
    def settings(self) -> DesignSettings:
        return self._settings

    @property
    def k(self) -> np.ndarray:
        return self._k.copy()

    @property
    def locked_by_run(self) -> str | None:
        return self._locked_by_run

    def request(
        self,
        *,
        k=None,
        control=None,
        bias=None,
        weight=None,
        alphas=None,
        case=None,
        case_params=None,
        reset=False,
        own_case=None,
        refresh_stratford=False,
    ) -> None:
        """Record a change; the solver thread picks up the latest one.

        ``control=(index, value)`` changes one control point; ``reset`` returns to k = 0;
        ``own_case`` (a case file as ``spec_to_dict`` gives it) switches to an own body.
        ``refresh_stratford`` recomputes the held Stratford parameters at the requested shape
        (see :class:`_OriginalLaminarEvaluator`; slider moves reuse them otherwise).
        """
        with self._lock:
            if self._locked_by_run is not None:
                raise SessionLocked(
                    f"an optimisation (run {self._locked_by_run}) is shaping the body: stop it first"
                )
            pending = dict(self._request or {})
            if case is not None or case_params is not None or own_case is not None:
                pending.pop("own_case" if own_case is None else "case", None)
                # a shape change still waiting belongs to the old case (its control indices and
                # design vector mean nothing on the new one): the case change replaces it
                for stale in ("k", "controls", "reset"):
                    pending.pop(stale, None)
            for key, value in (
                ("k", k),
                ("bias", bias),
                ("weight", weight),
                ("alphas", alphas),
                ("case", case),
                ("case_params", case_params),
                ("own_case", own_case),
            ):
                if value is not None:
                    pending[key] = value
            if control is not None:
                pending.setdefault("controls", {})[int(control[0])] = float(control[1])
            if reset:
                pending = {
                    "reset": True,
                    **{k_: v for k_, v in pending.items() if k_ in ("case", "own_case")},
                }
            if refresh_stratford:
                pending["refresh_stratford"] = True
            pending["t_request"] = time.perf_counter()
            self._request = pending
            self._wake.set()

    def well_conditioned_panels(self) -> np.ndarray | None:
        """(N,) bool of the current case's mesh: panels whose least-squares gradient stencil
        is well-conditioned (``solver.surface.Stencil.is_well_conditioned``); None before the
        first solve of the case."""
        base = self._evaluators.get("base")
        return None if base is None else np.asarray(base.stencil.is_well_conditioned, dtype=bool)

    def solve_now(self, **changes) -> SessionState:
        """Apply changes and solve synchronously (tests, the API)."""
        with self._lock:  # recorded and taken at once: the solver thread cannot take it between
            self.request(**changes)
            req, self._request = self._request, None
        assert req is not None  # request() always leaves one
        state = self._apply(req)
        return state

    def wait_until_shown(self, timeout_s: float) -> bool:
        """Wait until the session has a state to show (the first solve has ended); False when
        it has none after ``timeout_s`` (still solving, or the first solve failed)."""
        self._answered.wait(timeout_s)
        return self.state is not None

    def close(self) -> None:
        self._closed = True
        self._wake.set()

    # --- runs drive the shape ------------------------------------------------------------
    def follow_run(self, run_id: str, settings: DesignSettings) -> None:
        """An optimisation starts: lock manual changes and switch to its case/settings."""
        with self._lock:
            self._locked_by_run = run_id
            self._request = None  # what was asked before the run is superseded by it
            self._shape_version += 1
            if settings.case != self._settings.case or settings.case_params != self._settings.case_params:
                self._set_case_now(settings, None, emit=False)
            else:
                self._settings = settings

    def show_iterate(
        self, run_id: str, record: IterateRecord, settings: DesignSettings | None = None
    ) -> SessionState:
        """Draw an iterate (live from a run, or loaded from the store)."""
        with self._lock:
            if settings is not None and (
                settings.case != self._settings.case or settings.case_params != self._settings.case_params
            ):
                self._set_case_now(settings, None, emit=False)
            elif settings is not None:
                self._settings = settings
            self._shape_version += 1
            case = self._case
            k = case.problem.deformation.check_design(np.asarray(record.k, dtype=float))
            self._k = k
            mesh = case.problem.deformation.deformed(k)
            fields = {name: np.asarray(value, dtype=float) for name, value in record.panel_fields.items()}
            n_f = fields["cp"].shape[0] if "cp" in fields else 1
            F_per_angle = record.F_per_angle if record.F_per_angle is not None else (record.F,)
            state = SessionState(
                source="run",
                case=case,
                settings=self._settings,
                k=k,
                mesh=mesh,
                fields=fields,
                F=record.F,
                F_per_angle=np.asarray(F_per_angle),
                G_M=np.asarray(record.G_M),
                constraints=np.asarray(record.constraints),
                constraint_names=record.constraint_names,
                max_violation=record.max_violation,
                CL=self._lift(case, mesh, fields.get("cp"), n_f),
                run_id=run_id,
                iteration=record.iter,
                phase=record.phase,
            )
            self.state = state
        self._answered.set()
        self._emit(state)
        return state

    def release_run(self, run_id: str) -> None:
        with self._lock:
            if self._locked_by_run == run_id:
                self._locked_by_run = None

    # --- the solver thread -----------------------------------------------------------------
    def _loop(self) -> None:
        while not self._closed:
            self._wake.wait(0.5)
            self._wake.clear()
            with self._lock:
                req, self._request = self._request, None
            if req is None or self._closed:
                continue
            try:
                self._apply(req, drag_when_idle=True)
            except Exception as exc:  # keep the session alive; the viewer shows the message
                log.exception("interactive solve failed")
                self._answered.set()
                self._emit_error(str(exc))

    def _emit_error(self, message: str) -> None:
        for cb in list(self._listeners):
            handler = getattr(cb, "on_error", None)
            if handler is not None:
                handler(message)

    def _apply(self, req: dict[str, Any], drag_when_idle: bool = False) -> SessionState:
        """Solve the shape ``req`` asks for and show it, unless something else drew the shape
        meanwhile (then the state is returned but not shown). ``drag_when_idle``: estimate the
        drag only once no new request has come for ``DRAG_IDLE_S`` (the solver thread)."""
        with self._lock:
            t_req = req.get("t_request", time.perf_counter())
            settings = self._settings
            if "own_case" in req:
                settings = DesignSettings("", {}, own_case=req["own_case"])
                self._set_case_now(settings, None, emit=False)
                settings = self._settings
            elif "case" in req or "case_params" in req:
                settings = DesignSettings(req.get("case", settings.case), dict(req.get("case_params", {})))
                self._set_case_now(settings, None, emit=False)
                settings = self._settings
            k = self._k.copy()
            if req.get("reset"):
                k[:] = 0.0
                settings = replace(settings, bias_per_m=None, angle_weight=None, alphas_deg=None)
            if "k" in req:
                k = self._case.problem.deformation.check_design(req["k"])
            for i, v in req.get("controls", {}).items():
                if not 0 <= i < len(k):
                    raise ValueError(f"control point {i} does not exist (0..{len(k) - 1}).")
                k[i] = v
            if "bias" in req or "weight" in req or "alphas" in req:
                settings = replace(
                    settings,
                    bias_per_m=req.get("bias", settings.bias_per_m),
                    angle_weight=req.get("weight", settings.angle_weight),
                    alphas_deg=tuple(req["alphas"]) if "alphas" in req else settings.alphas_deg,
                )
            self._settings = settings
            self._k = k
            version = self._shape_version
            if req.get("refresh_stratford"):
                self._evaluators.setdefault("laminar", {})[_OriginalLaminarEvaluator.REFRESH] = True
        try:
            state = self._solve(settings, k, t_req)
        except PanelsIntersect as exc:  # an own body's shape whose panels cross: not solved
            self.crossing_panels = exc.panels
            raise
        self.crossing_panels = np.zeros(0, dtype=np.int64)
        with self._lock:
            if self._shape_version != version:  # a run took over, or an iterate was shown
                return state
            self.state = state
        self._answered.set()
        self._emit(state)
        if drag_when_idle and self._wake.wait(DRAG_IDLE_S):
            return state  # the slider moved on: that shape gets its own estimate
        return self._with_drag(state)

    def _with_drag(self, state: SessionState) -> SessionState:
        """The state again with its drag estimate, once no newer request waits (it costs up to
        one more solve: the shape is shown first). Listeners get it through ``on_drag(state)``
        where they have one; it is not a new shape, so it is not a new state event."""
        with self._lock:
            if self._request is not None or state.evaluation is None:
                return state
        drag = self._drag(state.case, state.evaluation)
        if drag is None:
            return state
        shown, state = state, replace(state, drag=drag[0], viscous=drag[1])
        with self._lock:
            if self.state is not shown:  # a run's iterate (or a newer solve) came in meanwhile
                return shown
            self.state = state
        for cb in list(self._listeners):
            handler = getattr(cb, "on_drag", None)
            if handler is not None:
                handler(state)
        return state

    def _evaluator(self, settings: DesignSettings) -> Evaluator:
        key = (settings.bias_per_m, settings.angle_weight, settings.alphas_deg, settings.gradient)
        ev = self._evaluators.get(key)
        if ev is None:
            problem = configured_problem(self._case, settings)
            base = self._evaluators.get("base")
            if base is not None and base.stencil.fit != problem.gradient:
                base = None  # a stencil is shared only between evaluators of the same fit
            # L_lam of the original shape, shared by every evaluator of this case (see
            # _OriginalLaminarEvaluator); cleared with the evaluators on a case change.
            cache = self._evaluators.setdefault("laminar", {})
            if self._cache_laminar_length:
                ev = _OriginalLaminarEvaluator(problem, cache, stencil=None if base is None else base.stencil)
            else:
                ev = Evaluator(problem, None if base is None else base.stencil)
            ev.use_incremental_solves()  # a slider moves one patch: reuse the last matrices
            self._evaluators.setdefault("base", ev)
            self._evaluators[key] = ev
        return ev

    def _solve(self, settings: DesignSettings, k: np.ndarray, t_req: float) -> SessionState:
        evaluator = self._evaluator(settings)
        ev = evaluator.evaluate(k)
        case = self._case
        n_f = ev.solution.n_freestreams
        fields: dict[FieldName, np.ndarray] = {
            "cp": ev.fields.cp,
            "mu": ev.solution.mu,
            "density": ev.densities,
            "G": ev.G_panels,
        }
        from solver.optimise import constraint_names

        cons = ev.constraints
        return SessionState(
            source="solve",
            case=case,
            settings=settings,
            k=k.copy(),
            mesh=ev.mesh,
            fields=fields,
            F=ev.F,
            F_per_angle=ev.F_per_angle,
            G_M=ev.G_M,
            constraints=cons,
            constraint_names=constraint_names(evaluator.problem, n_f),
            max_violation=float(max(np.max(-cons, initial=0.0), 0.0)),
            CL=self._lift(case, ev.mesh, ev.fields.cp, n_f, ev.solution.v_inf),
            latency_s=time.perf_counter() - t_req,
            evaluation=ev,
        )

    def _drag(self, case: Case, ev: Evaluation):
        """(summaries, results) of the boundary-layer estimate per angle, or None where it cannot
        be made."""
        from solver.boundary_layer import layers_of_evaluation

        try:
            return layers_of_evaluation(ev, case.problem.flow.nu_m2_s, case.s_ref_m2, case.body_symmetry)
        except ValueError as exc:  # the drag is extra information: the solve stands without it
            log.warning("no drag estimate: %s", exc)
            return None

    def _lift(self, case: Case, mesh: PanelMesh, cp, n_f, v_inf=None):
        """CL per angle for lifting cases (those with a wake); None otherwise."""
        p = case.problem
        if p.wake_builder is None or cp is None:
            return None
        from solver.flow import freestream_vector

        alphas, betas = configured_problem(case, self._settings).flow.angles()
        out = []
        for f in range(n_f):
            v = freestream_vector(alphas[f], betas[f], p.flow.speed_m_s) if v_inf is None else v_inf[f]
            # over the body itself (Case.body_symmetry): an image in the water surface or the
            # road is no part of it, and s_ref is the real body's (the keel's CY was doubled)
            forces = force_coefficients(
                mesh,
                cp[f],
                case.body_symmetry,
                v,
                case.s_ref_m2,
                case.c_ref_m,
                case.b_ref_m,
                case.moment_ref_m,
            )
            out.append(forces.CY if p.flow.angle_plane == "beta" else forces.CL)
        return np.array(out)

    def _set_case_now(self, settings: DesignSettings, k, emit: bool = True) -> None:
        case = build_design_case(settings)
        self._case = case
        self._settings = settings
        self._k = np.zeros(case.problem.deformation.n_design) if k is None else np.asarray(k)
        self._evaluators = {}
        if emit:
            self.request(k=self._k)
