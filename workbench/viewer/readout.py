"""The numbers of the current shape as markdown for the viewer's readout panel.

F (the cost F_w, Eqs. 3.32, 3.34, 4.6) and its per-angle parts, G_M per design angle against
G_crit (Eqs. 3.35–3.40), every constraint with its value (feasible when >= 0, the solver's
convention), CL (or CY for a keel, whose design angles are leeway) where the case has a wake,
where the state came from, the boundary-layer drag estimate (docs/boundary_layer.md section 12) of
an interactive solve, and its latency. Plain strings: viser's
``add_markdown`` renders them; the list of constraints is separate (it can be long).
"""

from __future__ import annotations

import numpy as np

from solver.stratford import reported_edges
from workbench.service.run_store import FEASIBILITY_TOL  # a constraint counts as met above −this, as in runs
from workbench.viewer.number_format import NOISE_FLOOR, fmt_number


def _fmt(value: float, digits: int = 4) -> str:
    return fmt_number(float(value), digits, floor=NOISE_FLOOR)


def stratford_parameters_label(state) -> str:
    """Which Stratford parameters G and G_M were computed with (Eqs. 3.35–3.39): a run's
    iterate says its phase (free: those of the shape; frozen: held while SLSQP converges);
    an interactive solve uses the shape's own, with L_lam of the original shape."""
    if state.source == "run" and state.phase:
        return f"Stratford parameters {state.phase} (run {state.run_id})"
    return "Stratford parameters of this shape (L\\_lam of the original)"


def stratford_line(state, g_crit: float | None) -> str:
    """Soft max G_M (the constrained quantity, Eq. 3.40) beside the panel maximum of G, each
    named, per design angle, with G_crit and which parameters were used."""
    g_m = np.atleast_1d(np.asarray(state.G_M, dtype=float))
    if not len(g_m):
        return ""
    g_panels = np.atleast_2d(np.asarray(state.fields["G"], dtype=float))
    parts = []
    for i, g in enumerate(g_m):
        met = "" if g_crit is None else (" ✗ violated" if g > g_crit + FEASIBILITY_TOL else " ✓ met")
        at = f" at α{i + 1}" if len(g_m) > 1 else ""
        peak = float(np.nanmax(g_panels[i], initial=0.0)) if i < len(g_panels) else float("nan")
        parts.append(f"soft max G\\_M {_fmt(g, 4)}{met}{at} (max G on a panel {_fmt(peak, 3)})")
    crit = "" if g_crit is None else f"G\\_crit {_fmt(g_crit, 3)} bounds G\\_M · "
    text = crit + " · ".join(parts) + "  \n" + stratford_parameters_label(state)
    edges = edge_line(state, g_crit)
    return text + ("  \n" + edges if edges else "")


def edge_line(state, g_crit: float | None) -> str:
    """The largest G next to the trailing edges and junctions, which the case leaves out of
    G_M because potential flow cannot resolve it there (static_cases.singular_edges): shown
    so that the corner is not hidden; empty where the case has no such panels or the state
    has no evaluation (a stored run's iterate)."""
    g_edges = reported_edges(getattr(getattr(state, "evaluation", None), "G_edges", ()))
    if g_edges is None:
        return ""
    values = " / ".join(_fmt(g, 3) for g in g_edges)
    above = g_crit is not None and max(g_edges) > g_crit
    verdict = " ⚠ above G\\_crit: a separation risk this criterion cannot judge" if above else ""
    return (
        f"next to trailing edges and junctions (left out of G\\_M, not mesh-converged): max G {values}"
        + verdict
    )


def state_markdown(
    state,
    alphas_deg,
    g_crit: float | None = None,
    lift_label: str = "CL",
    draw_s: float | None = None,
    caveats: tuple[str, ...] = (),
) -> str:
    """Markdown for one :class:`workbench.session.SessionState`.

    Parameters
    ----------
    state : SessionState
    alphas_deg : the design angles [deg] of the state's settings (one per row of its fields)
    g_crit : G_crit of the case, or None without a Stratford constraint
    lift_label : "CL" (incidence cases) or "CY" (leeway: side force)
    draw_s : float [s] or None, time the viewer took to turn the state into a scene frame
    caveats : lines that qualify a number shown (e.g. which panels Cp,min leaves out)
    """
    alphas = [float(a) for a in alphas_deg]
    lines = []
    if state.source == "run":
        lines.append(f"**Run {state.run_id}**, iterate {state.iteration}")
    lines.append(f"**F = {_fmt(state.F, 6)}**")
    per_angle = np.atleast_1d(np.asarray(state.F_per_angle, dtype=float))
    if len(per_angle) > 1:
        lines.append(
            " · ".join(
                f"F(α{i + 1} = {_fmt(a, 3)}°) = {_fmt(v, 5)}"
                for i, (a, v) in enumerate(zip(alphas, per_angle))
            )
        )
    lines.append(stratford_line(state, g_crit))
    if state.CL is not None:
        lines.append(
            f"{lift_label}: "
            + " · ".join(
                f"{_fmt(c, 4)}" + (f" at α{i + 1}" if len(state.CL) > 1 else "")
                for i, c in enumerate(np.atleast_1d(state.CL))
            )
        )
    lines.append(drag_line(getattr(state, "drag", None), len(alphas) > 1))
    lines.append(constraints_summary(state))
    lines.extend(f"⚠ {c}" for c in caveats if c)
    if state.source == "solve" and state.latency_s is not None:
        draw = "" if draw_s is None else f" + draw {1e3 * draw_s:.0f} ms"
        lines.append(f"latency: solve {1e3 * state.latency_s:.0f} ms{draw}")
    return "  \n".join(line for line in lines if line)


def drag_line(drag, several_angles: bool) -> str:
    """CD friction / form / total of the boundary-layer estimate (docs/boundary_layer.md section 12),
    laminar share of the wetted area, and "≥" where some layer separates early; "" without."""
    if not drag:
        return ""
    parts = []
    for i, d in enumerate(drag):
        bound = "≥ " if d.is_lower_bound else ""
        where = f" at α{i + 1}" if several_angles else ""
        parts.append(
            f"{bound}{_fmt(d.cd_total, 4)} (friction {_fmt(d.cd_friction, 3)}, form {_fmt(d.cd_form, 3)}, "
            f"laminar {100 * d.laminar_fraction:.0f} %){where}"
        )
    return "CD (boundary layer): " + " · ".join(parts)


def _escaped(text: str) -> str:
    """Markdown-safe text: "G_M … h_min" on one paragraph would otherwise turn italic."""
    text = str(text).replace("<=", "≤").replace(">=", "≥")
    return "".join("\\" + c if c in "_*`[]<>" else c for c in text)


def constraints_summary(state) -> str:
    """One line: how many constraints are met and the worst violation."""
    values = np.atleast_1d(np.asarray(state.constraints, dtype=float))
    if len(values) == 0:
        return "no constraints"
    n_bad = int(np.sum(values < -FEASIBILITY_TOL))
    return (
        f"constraints: {len(values) - n_bad}/{len(values)} met, worst violation "
        f"{_fmt(state.max_violation, 3)}"
    )


def constraints_markdown(state) -> str:
    """Every constraint (the most violated first) with its value; met when >= 0."""
    values = np.atleast_1d(np.asarray(state.constraints, dtype=float))
    names = list(state.constraint_names) or [f"constraint {i}" for i in range(len(values))]
    if len(values) == 0:
        return "no constraints"
    order = np.argsort(values, kind="stable")  # the most violated (most negative) first
    rows = [
        f"{'✗' if values[i] < -FEASIBILITY_TOL else '✓'} {_escaped(names[i])}: {_fmt(values[i], 3)}"
        for i in order
    ]
    return "  \n".join(rows)
