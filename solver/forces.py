"""Pressure forces and moments from panel Cp, with symmetry images (docs/theory.md section 5).

    F/q = Σ_images Σ_i −Cp_i (s∘n_i) S_i                     [m²]
    M/q = Σ_images Σ_i (s∘r_i − r_ref) × (−Cp_i (s∘n_i) S_i)  [m³]

where s runs over the identity and the reflections of the symmetry planes: an image panel has the
mirrored centroid s∘r and the mirrored normal s∘n (docs/theory.md section 3) and the same Cp. With n
pointing into the fluid, −Cp n S is the force the fluid exerts on the panel, per dynamic pressure q.

``surface="curved"`` integrates the same panel Cp over the curved patches through the nodes
instead (:mod:`solver.curved_panels`: Gauss points r_q and area vectors n_q dA_q on each patch),

    F/q = Σ_images Σ_i Σ_q −Cp_i (s∘n_q dA_q),   M/q likewise with the arms s∘r_q − r_ref.

The flat sum is the default (it integrates over the body the panel method solved for). On the
6:1 spheroid at α = 10° (40 × 24 lat-long, cubic fit) the exact Cp integrated the flat way
misses Munk's moment by −0.53 %, the curved way by −0.01 %; with the panel method's own Cp the
totals are +0.37 % (flat) and +0.49 % (curved), +0.03 % and −0.0003 % on the 80 × 48 mesh
(docs/mesh_convergence.md): the flat sum's geometric error partly cancels the Cp error.

Wind axes for V∞ = U (cos α cos β, sin β, sin α cos β) (docs/theory.md section 1):

    drag  D = V∞/|V∞|
    lift  L = (−sin α, 0, cos α)          (⟂ V∞, in the x–z plane)
    side  Y = L × D = (−cos α sin β, cos β, −sin α sin β)   (= +y for β = 0)

so (D, Y, L) is right-handed and CD² + CY² + CL² = |CF|². For a keel at leeway β on the waterline
plane (α = 0), CY is the side force perpendicular to the flow.

Moment coefficients are taken about the mesh axes by the right-hand rule, each made
dimensionless by S_ref times its reference length (docs/theory.md axes: x downstream, y starboard,
z up):

    CM[0] roll  = M_x / (q S_ref b_ref)   positive lifts the starboard (y > 0) side
    CM[1] pitch = M_y / (q S_ref c_ref)   positive nose up (x downstream, z up)
    CM[2] yaw   = M_z / (q S_ref b_ref)   positive turns the nose to port (−y)

(roll and yaw have the opposite sign of the flight-mechanics body axes, whose x points forward
and z down; pitch has the same sign.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .flow import check_freestream_in_planes
from .influence import image_signs
from .mesh import PanelMesh, check_panel_mesh, normalise_symmetry


@dataclass(frozen=True, eq=False)
class Forces:
    """Integrated pressure force and moment of one freestream.

    Attributes
    ----------
    F_over_q : (3,) float [m²]
        Force over dynamic pressure, whole body including images.
    M_over_q : (3,) float [m³]
        Moment about ``moment_ref`` over dynamic pressure, including images.
    CF : (3,) float
        ``F_over_q / s_ref`` (body axes x, y, z).
    CM : (3,) float
        ``M_over_q / (s_ref [b_ref, c_ref, b_ref])``: roll, pitch, yaw (module docstring).
    CL, CD, CY : float
        CF along the lift, drag and side directions.
    lift_dir, drag_dir, side_dir : (3,) float
        The wind axes L, D, Y (module docstring).
    s_ref : float [m²]
    c_ref, b_ref : float [m]
    moment_ref : (3,) float [m]
    """

    F_over_q: np.ndarray
    M_over_q: np.ndarray
    CF: np.ndarray
    CM: np.ndarray
    CL: float
    CD: float
    CY: float
    lift_dir: np.ndarray
    drag_dir: np.ndarray
    side_dir: np.ndarray
    s_ref: float
    c_ref: float
    b_ref: float
    moment_ref: np.ndarray


def wind_axes(v_inf) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Drag, side and lift unit vectors (D, Y, L), each (3,), for the freestream ``v_inf`` (3,).

    D = V∞/|V∞|, L = (−v_z, 0, v_x)/sqrt(v_x² + v_z²) = (−sin α, 0, cos α), Y = L × D.
    """
    v = np.asarray(v_inf, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"v_inf must be a finite (3,) velocity in m/s; got {v!r}.")
    speed = np.sqrt(v @ v)
    xz = np.hypot(v[0], v[2])
    if speed == 0 or xz <= 1e-12 * speed:
        raise ValueError(
            "the freestream has no component in the x–z plane (|β| = 90° or V∞ = 0): "
            "the lift direction (−sin α, 0, cos α) is undefined."
        )
    drag = v / speed
    lift = np.array([-v[2], 0.0, v[0]]) / xz
    side = np.cross(lift, drag)
    return drag, side, lift


def integrate_pressure(cp, centroids, normals, areas, symmetry=(), moment_ref=(0.0, 0.0, 0.0)):
    """F/q (3,) [m²] and M/q (3,) [m³] of a Cp distribution, images included (complex-safe).

    Pure function of its arrays (no absolute values or norms), so complex-stepping the geometry
    (:func:`solver.surface.panel_geometry`) or Cp gives the derivative.

    Parameters
    ----------
    cp : (N,) [-]
    centroids : (N, 3) [m]
    normals : (N, 3), unit, into the fluid
    areas : (N,) [m²]
    symmetry : str or tuple of str
    moment_ref : (3,) [m]
    """
    cp = np.asarray(cp)
    r = np.asarray(centroids)
    nrm = np.asarray(normals)
    s = np.asarray(areas)
    n = cp.shape[0] if cp.ndim == 1 else -1
    if cp.ndim != 1 or r.shape != (n, 3) or nrm.shape != (n, 3) or s.shape != (n,):
        raise ValueError(
            "cp (N,), centroids (N, 3), normals (N, 3) and areas (N,) must agree; got "
            f"{cp.shape}, {r.shape}, {nrm.shape}, {s.shape}."
        )
    r_ref = np.asarray(moment_ref)
    if r_ref.shape != (3,):
        raise ValueError(f"moment_ref must be a (3,) point in m; got shape {r_ref.shape}.")
    f = (-cp * s)[:, None] * nrm  # (N, 3): force per q on each panel
    force = np.zeros(3, dtype=np.result_type(f, r, r_ref))
    moment = np.zeros(3, dtype=force.dtype)
    for sign in image_signs(normalise_symmetry(symmetry)):
        fs = sign * f
        force = force + np.sum(fs, axis=0)
        moment = moment + np.sum(np.cross(sign * r - r_ref, fs), axis=0)
    return force, moment


def integrate_pressure_curved(cp, curved, symmetry=(), moment_ref=(0.0, 0.0, 0.0)):
    """F/q (3,) [m²] and M/q (3,) [m³] of a panel Cp over the curved patches ``curved``
    (:class:`solver.curved_panels.CurvedPanels` of the same mesh), images included."""
    cp = np.asarray(cp, dtype=float)
    if cp.shape != curved.points.shape[:1]:
        raise ValueError(
            f"cp must hold one value per panel ({curved.points.shape[0]}); got shape {cp.shape}."
        )
    r = curved.points.reshape(-1, 3)
    f = (-np.repeat(cp, curved.points.shape[1]))[:, None] * curved.area_vectors.reshape(-1, 3)
    r_ref = np.asarray(moment_ref, dtype=float)
    force, moment = np.zeros(3), np.zeros(3)
    for sign in image_signs(normalise_symmetry(symmetry)):
        fs = sign * f
        force = force + np.sum(fs, axis=0)
        moment = moment + np.sum(np.cross(sign * r - r_ref, fs), axis=0)
    return force, moment


#: how :func:`force_coefficients` integrates: over the flat panels or the curved patches
FORCE_SURFACES = ("flat", "curved")


def _positive(name: str, value) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a positive finite reference quantity; got {value!r}.")
    return v


def force_coefficients(
    mesh: PanelMesh,
    cp,
    symmetry,
    v_inf,
    s_ref: float,
    c_ref: float,
    b_ref: float,
    moment_ref=(0.0, 0.0, 0.0),
    surface: str = "flat",
) -> Forces:
    """Force and moment coefficients of one freestream's Cp on ``mesh`` (docs/theory.md section 5).

    Parameters
    ----------
    mesh : PanelMesh
        The modelled part of the body (its images are added for ``symmetry``).
    cp : (N,) float
        Pressure coefficient per panel, e.g. ``surface_fields(sol).cp[f]``.
    symmetry : str or tuple of str
        The planes the flow was solved with.
    v_inf : (3,) float [m/s]
        That freestream, ``sol.v_inf[f]``; must lie in the symmetry planes.
    s_ref : float [m²], c_ref : float [m] (pitch), b_ref : float [m] (roll and yaw)
    moment_ref : (3,) float [m]
    surface : "flat" (Σ −Cp n S over the panels) or "curved" (over the patches through the
        nodes; module docstring)

    Returns
    -------
    Forces
    """
    if surface not in FORCE_SURFACES:
        raise ValueError(f"surface must be one of {', '.join(FORCE_SURFACES)}; got {surface!r}.")
    check_panel_mesh(mesh)
    planes = normalise_symmetry(symmetry)
    cp = np.asarray(cp, dtype=float)
    if cp.shape != (mesh.n_panels,):
        raise ValueError(
            f"cp must hold one value per panel, shape ({mesh.n_panels},); got {cp.shape} "
            "(pass one freestream's row, e.g. fields.cp[0])."
        )
    if not np.all(np.isfinite(cp)):
        raise ValueError("cp contains NaN or inf: check the flow solution.")
    s_ref = _positive("s_ref", s_ref)
    c_ref = _positive("c_ref", c_ref)
    b_ref = _positive("b_ref", b_ref)
    r_ref = np.asarray(moment_ref, dtype=float)
    if r_ref.shape != (3,) or not np.all(np.isfinite(r_ref)):
        raise ValueError(f"moment_ref must be a finite (3,) point in m; got {moment_ref!r}.")
    drag, side, lift = wind_axes(v_inf)
    v = np.asarray(v_inf, dtype=float)
    check_freestream_in_planes(v, planes, float(np.sqrt(v @ v)))

    if surface == "curved":
        from .curved_panels import curved_panels

        force, moment = integrate_pressure_curved(cp, curved_panels(mesh, planes), planes, r_ref)
    else:
        force, moment = integrate_pressure(cp, mesh.centroids, mesh.normals, mesh.areas, planes, r_ref)
    cf = force / s_ref
    cm = moment / (s_ref * np.array([b_ref, c_ref, b_ref]))
    return Forces(
        F_over_q=force,
        M_over_q=moment,
        CF=cf,
        CM=cm,
        CL=float(cf @ lift),
        CD=float(cf @ drag),
        CY=float(cf @ side),
        lift_dir=lift,
        drag_dir=drag,
        side_dir=side,
        s_ref=s_ref,
        c_ref=c_ref,
        b_ref=b_ref,
        moment_ref=r_ref,
    )
