"""Exact gradients of the cost and of every constraint with respect to the control points.

Discrete adjoint of the analysis in :mod:`solver.analysis` (docs/theory.md section 11). With the
folded system R(μ, X) = A(X) μ − b(X) = 0 per freestream and an output o(μ, X):

    do/dX = ∂o/∂X|_μ − Σ_f λ_fᵀ (∂A/∂X μ_f − ∂b_f/∂X),      Aᵀ λ_f = (∂o/∂μ_f)ᵀ,

and do/dk = (do/dX) J with the fixed deformation Jacobian J = ∂X/∂k (Eq. 3.27).

- ∂o/∂μ by reverse mode through the linear least-squares operator G (V = G Φ, ∇Cp = G Cp,
  Φ = −μ, Cp = 1 − |V|²/U²) from the exact field partials of the functionals.
- λ from the transposed LU factorisation that the analysis already holds (one solve for all
  outputs and freestreams together), or on the fast path from GMRES on Aᵀ
  (:mod:`solver.fast_solve`).
- λᵀ ∂A/∂X μ from the analytic solid-angle derivatives (:mod:`solver.influence_derivatives`),
  only over the rows and columns of moving panels, wake columns through the trailing-edge
  nodes included.
- ∂b/∂X: b_j = −V∞·x_j with x_j the mean of panel j's corners.
- ∂o/∂X|_μ (the post-processing: areas, normals, centroids, the least-squares weights, the
  streamwise coordinate of the Stratford number) by reverse mode as well
  (:mod:`solver.postprocess_derivatives`): the outputs see the weights W only through
  V = Σ W ΔΦ and ∇Cp = Σ W ΔCp, so W̄ = Σ_f (V̄_f ⊗ ΔΦ_f + ḡ_f ⊗ ΔCp_f) on the fits that the
  moving panels enter, then back through W(c, n) and the panel geometry, plus the explicit
  partials of F_w and G_M with respect to c, n and S.
- One scatter of all corner bars to the nodes and one product with J.

The cost is that of a few passes over the moving panels and their stencils, independent of the
number of control points.

The Stratford parameters x_m, Cp,min, Vmax and L_lam are held fixed (they are frozen after the
first iterations; during the free phase the gradient is that of the current frozen-parameter
functional, as in the dissertation's Section 3.2.3).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .analysis import Evaluation, Evaluator
from .influence import image_signs
from .influence_derivatives import contract_influence_gradient
from .postprocess_derivatives import (
    cost_geometry_partials,
    fit_weights_vjp,
    panel_geometry_vjp,
    stratford_geometry_partials,
    surface_gradient_vjp,
    weight_bars,
)
from .surface import Stencil


@dataclass(frozen=True)
class Gradients:
    """Exact derivatives at one design vector.

    Attributes
    ----------
    dF_dk : (n_design,) float, ∂F_w/∂k
    dG_M_dk : (F, n_design) float, ∂G_M(α_f)/∂k (zero rows without a Stratford constraint)
    timings_s : dict of stage timings
    """

    dF_dk: np.ndarray
    dG_M_dk: np.ndarray
    timings_s: dict = field(default_factory=dict)


def _affected_rows(
    stencil: Stencil, moving: np.ndarray, moving_nodes: np.ndarray, n_panels: int, n_nodes: int
):
    """Panels whose least-squares weights change when the ``moving`` panels (and nodes) move,
    and the panels whose value positions change (their own geometry or, for the quadratic and cubic fits,
    a node of their surface reconstruction moves): (rows, positioned)."""
    is_moving = np.zeros(n_panels, dtype=bool)
    is_moving[moving] = True
    if stencil.polynomial is not None:
        rings = stencil.polynomial.surface
        node_moves = np.zeros(n_nodes, dtype=bool)
        node_moves[moving_nodes] = True
        is_moving |= np.any((rings.node_idx >= 0) & node_moves[np.maximum(rings.node_idx, 0)], axis=1)
    idx = np.where(stencil.is_neighbour, stencil.neighbour_idx, np.arange(n_panels)[:, None])
    return np.nonzero(is_moving | is_moving[idx].any(axis=1))[0], np.nonzero(is_moving)[0]


def _output_partials(ev: Evaluation, n_out: int, n: int):
    """Field partials of every output and freestream: cp (O, F, N), grad_cp and V (O, F, N, 3).

    Output 0 is F_w (its partials already carry the angle weights), output 1 + f is G_M of
    freestream f (zero for the other freestreams).
    """
    n_f = ev.solution.n_freestreams
    cp = np.zeros((n_out, n_f, n))
    g = np.zeros((n_out, n_f, n, 3))
    v = np.zeros((n_out, n_f, n, 3))
    for f in range(n_f):
        part = ev.cost.partials[f]
        cp[0, f], g[0, f], v[0, f] = np.real(part.cp), np.real(part.grad_cp), np.real(part.velocity)
        if ev.stratford is not None:
            strat = ev.stratford[f].partials
            if strat is None:
                raise ValueError("the Stratford results carry no partials: evaluate with Evaluator.evaluate.")
            cp[1 + f, f] = np.real(strat.cp)
            g[1 + f, f] = np.real(strat.grad_cp)
            v[1 + f, f] = np.real(strat.velocity)
    return cp, g, v


def compute_gradients(evaluator: Evaluator, ev: Evaluation) -> Gradients:
    """∂F_w/∂k and ∂G_M/∂k at the evaluation ``ev`` (see the module docstring)."""
    p = evaluator.problem
    n, n_f = ev.mesh.n_panels, ev.solution.n_freestreams
    has_strat = ev.stratford is not None
    n_out = 1 + (n_f if has_strat else 0)
    cp_part, g_bar, v_part = _output_partials(ev, n_out, n)

    def explicit(c_bar, n_bar, s_bar) -> None:
        _functional_geometry_bars(evaluator, ev, c_bar, n_bar, s_bar)

    total, timings = output_gradients(evaluator, ev, cp_part, g_bar, v_part, explicit)
    dG = total[1:] if has_strat else np.zeros((n_f if p.stratford else 0, evaluator.n_design))
    return Gradients(dF_dk=total[0], dG_M_dk=dG, timings_s=timings)


def output_gradients(evaluator: Evaluator, ev: Evaluation, cp_part, g_bar, v_part, geometry_bars):
    """d(output)/dk (n_out, n_design) of outputs of the surface fields, and stage timings.

    cp_part (O, F, N), g_bar and v_part (O, F, N, 3): each output's partials with respect to
    Cp, ∇Cp and V of every freestream; ``geometry_bars(c_bar, n_bar, s_bar)`` adds in place
    its explicit partials with respect to the centroids, normals (O, n_moving, 3) and areas
    (O, n_moving) of the moving panels (the geometry it sees besides the fields), and
    returns those with respect to the mesh nodes (O, n_nodes, 3), or None.
    """
    mesh, sol, fields = ev.mesh, ev.solution, ev.fields
    stencil = evaluator.stencil
    deformation = evaluator.deformation
    n, n_f = mesh.n_panels, sol.n_freestreams
    n_out = cp_part.shape[0]
    t0 = time.perf_counter()

    # --- ∂o/∂μ for every output and freestream (reverse through Cp and G) ----------------
    # cp̄ = ∂o/∂Cp + Gᵀ ḡ,  V̄ = ∂o/∂V − (2/U²) V cp̄,  Φ̄ = Gᵀ V̄,  μ̄ = −Φ̄  (Φ = −μ)
    n_b = n_out * n_f
    u2 = np.sum(sol.v_inf * sol.v_inf, axis=1)  # (F,)
    cp_bar = cp_part + surface_gradient_vjp(fields.weights, stencil, g_bar.reshape(n_b, n, 3)).reshape(
        n_out, n_f, n
    )
    v_bar = v_part - (2.0 / u2)[None, :, None, None] * fields.velocity[None] * cp_bar[..., None]
    phi_bar = surface_gradient_vjp(fields.weights, stencil, v_bar.reshape(n_b, n, 3))
    phi_bar = phi_bar.reshape(n_out, n_f, n)
    # --- adjoint solve: Aᵀ λ = ∂o/∂μ, one transposed solve for all right-hand sides -----
    # (a G_M has no right-hand side for the other freestreams: solve only the non-zero ones)
    rhs = -phi_bar.reshape(n_b, n)
    nonzero = np.nonzero(np.any(rhs != 0.0, axis=1))[0]
    lam_rows = np.zeros((n_b, n))
    if len(nonzero):
        lam_rows[nonzero] = sol.solve_transposed(rhs[nonzero].T).T
    lam = lam_rows.reshape(n_out, n_f, n)
    t1 = time.perf_counter()

    # --- λᵀ (∂A/∂X μ − ∂b/∂X) on the panel corners ---------------------------------------
    moving_panels = deformation.moving_panel_idx
    n_mov = len(moving_panels)
    wake = ev.wake
    corners = mesh.corners
    is_tri = mesh.is_triangle
    strengths = sol.mu
    moving_cols = moving_panels
    if wake is not None and wake.n_panels:
        is_moving_node = np.zeros(mesh.n_nodes, dtype=bool)
        is_moving_node[deformation.moving_node_idx] = True
        cn = wake.corner_node_idx
        wake_moving = np.nonzero(((cn >= 0) & is_moving_node[np.maximum(cn, 0)]).any(axis=1))[0]
        corners = np.concatenate([corners, wake.corners])
        is_tri = np.concatenate([is_tri, wake.is_triangle])
        strengths = np.concatenate([sol.mu, sol.mu_wake], axis=1)
        moving_cols = np.concatenate([moving_panels, n + wake_moving])
    d_targets, d_corners = contract_influence_gradient(
        mesh.centroids,
        corners,
        is_tri,
        image_signs(sol.symmetry),
        lam,
        strengths,
        moving_panels,
        moving_cols,
        n,
    )
    # collocation points: x_j = mean of the distinct corners of panel j; b_j = −V∞·x_j
    # contributes +λ_j (−V∞) to ∂/∂x_j of −λᵀ(Aμ − b), and −∂(λᵀAμ)/∂x_j from the kernel.
    target_bar = -d_targets - np.einsum("ofj,fa->oja", lam[:, :, moving_panels], sol.v_inf)
    # corner bars of the moving panels, (n_out, n_mov, 4, 3); slot 4 of a triangle maps to
    # the node of slot 3 through corner_idx, and carries nothing from the collocation point.
    tri_mov = mesh.is_triangle[moving_panels]
    corner_bar = -d_corners[:, :n_mov]
    share = np.where(tri_mov, 1.0 / 3.0, 0.25)[None, :, None] * target_bar
    corner_bar[:, :, :3] += share[:, :, None, :]
    corner_bar[:, ~tri_mov, 3] += share[:, ~tri_mov]
    t2 = time.perf_counter()

    # --- ∂o/∂X at fixed μ: reverse mode through the post-processing ----------------------
    post_corner_bar, post_node_bar = _post_processing_bars(
        evaluator, ev, lam.shape[0], g_bar, v_bar, geometry_bars
    )
    corner_bar += post_corner_bar
    node_grad = np.zeros((mesh.n_nodes, 3 * n_out))
    if post_node_bar is not None:  # the polynomial fit's surface reconstruction sees the nodes
        node_grad += np.moveaxis(post_node_bar, 0, 1).reshape(mesh.n_nodes, 3 * n_out)
    np.add.at(
        node_grad,
        mesh.corner_idx[moving_panels].reshape(-1),
        np.moveaxis(corner_bar, 0, 2).reshape(4 * n_mov, 3 * n_out),
    )
    if len(moving_cols) > n_mov:  # wake columns: corners follow trailing-edge nodes
        if wake is None:
            raise RuntimeError("moving wake columns were found on a solution without a wake.")
        follow = wake.corner_node_idx[moving_cols[n_mov:] - n]
        take = follow >= 0
        vals = np.moveaxis(-d_corners[:, n_mov:], 0, 2)[take]  # (n_take, 3, n_out)
        np.add.at(node_grad, follow[take], vals.reshape(-1, 3 * n_out))
    per_output = node_grad.reshape(mesh.n_nodes, n_out, 3).transpose(1, 0, 2)
    total = (deformation.jacobian.T @ per_output.reshape(n_out, -1).T).T  # (n_out, n_k)
    t3 = time.perf_counter()
    return total, {
        "adjoint_solve_s": t1 - t0,
        "matrix_terms_s": t2 - t1,
        "post_terms_s": t3 - t2,
        "total_s": t3 - t0,
    }


def _functional_geometry_bars(evaluator: Evaluator, ev: Evaluation, c_bar, n_bar, s_bar) -> None:
    """The explicit partials of F_w (output 0) and of every G_M (output 1 + f) with respect to
    the moving panels' centroids, normals and areas, added in place."""
    mesh, sol, fields = ev.mesh, ev.solution, ev.fields
    moving = evaluator.deformation.moving_panel_idx
    for f, wt in enumerate(ev.cost.weights):
        nb, sb = cost_geometry_partials(
            fields.grad_cp[f], **evaluator.cost_arguments(mesh, fields, f), panel_idx=moving
        )
        n_bar[0] += wt * nb
        s_bar[0] += wt * sb
    params = ev.stratford_params
    if ev.stratford is not None and params is not None:
        for f in range(sol.n_freestreams):
            cb, nb, sb = stratford_geometry_partials(
                ev.stratford[f],
                fields.cp[f],
                fields.grad_cp[f],
                fields.velocity[f],
                **evaluator.stratford_arguments(mesh, fields, f, params[f]),
                panel_idx=moving,
            )
            c_bar[1 + f] += cb
            n_bar[1 + f] += nb
            s_bar[1 + f] += sb


def _post_processing_bars(
    evaluator: Evaluator, ev: Evaluation, n_out: int, g_bar: np.ndarray, v_bar: np.ndarray, geometry_bars
) -> tuple[np.ndarray, np.ndarray | None]:
    """∂o/∂(corners of the moving panels) (n_out, n_moving, 4, 3) with μ held fixed, and the
    part that reaches the nodes directly (n_out, n_nodes, 3; None for the linear fit).

    W̄ = Σ_f (V̄_f ⊗ ΔΦ_f + ḡ_f ⊗ ΔCp_f) on the fits that the moving panels enter, reverse
    through the weights, plus the outputs' explicit partials with respect to the centroids,
    normals and areas (``geometry_bars``), then reverse through the panel geometry.
    """
    mesh, sol, fields = ev.mesh, ev.solution, ev.fields
    stencil = evaluator.stencil
    n = mesh.n_panels
    moving = evaluator.deformation.moving_panel_idx
    rows, positioned = _affected_rows(stencil, moving, evaluator.deformation.moving_node_idx, n, mesh.n_nodes)
    w_bar = weight_bars(rows, stencil.neighbour_idx[rows], sol.potential, fields.cp, v_bar, g_bar)
    c_bar, n_bar, node_bar = fit_weights_vjp(
        mesh.nodes,
        mesh.centroids,
        mesh.normals,
        stencil,
        rows,
        w_bar,
        height_panels=positioned,
        heights=None if fields.heights is None else np.real(fields.heights),
    )
    # only the moving panels' own geometry changes: the explicit partials are needed there
    c_bar, n_bar = c_bar[:, moving], n_bar[:, moving]
    s_bar = np.zeros((n_out, len(moving)))
    direct = geometry_bars(c_bar, n_bar, s_bar)
    if direct is not None:
        node_bar = direct if node_bar is None else node_bar + direct
    corner_bar = panel_geometry_vjp(mesh.corners[moving], mesh.is_triangle[moving], c_bar, n_bar, s_bar)
    return corner_bar, node_bar
