"""The streamwise frame of a panel: s = V/|V|, t = n × s, stagnation-safe (docs/theory.md section 5).

The biased functional F_b (Eq. 3.34) splits ∇Cp into ∇∥Cp = g·s and ∇⊥Cp = g·t, and the
Stratford number (Eq. 3.38) takes dC'p/dx along s. The surface fields, the functionals, the
Stratford constraint and their geometric derivatives all take s and t from
:func:`streamwise_frame`, so the four agree panel by panel.

Stagnation points: where |V| < ``STAGNATION_FRACTION`` × U the direction of V is noise, so s
is the freestream projected into the panel plane, ``V∞ − (V∞·n) n`` normalised; where that
vanishes too (a panel whose normal is parallel to V∞) it is ``n × e`` normalised, with e the
coordinate axis least aligned with n. The fallback does not depend on V, so ∂s/∂V = 0 there.

Complex-step safe: norms are ``sqrt(x·x)`` (no conjugate) and the switches select on real parts
only, so complex velocities or normals give the analytic continuation away from the switches.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

#: |V| below this fraction of U counts as a stagnation point (s falls back to the freestream).
STAGNATION_FRACTION = 1e-6
#: |P V∞|²/U² below this: the panel faces the freestream head-on (its projection is no direction).
HEAD_ON_TOLERANCE = 1e-12


class StreamwiseFrame(NamedTuple):
    """The frame of every panel (unpacks as ``s, t, is_moving, speeds``).

    s : (..., N, 3) unit flow directions
    t : (..., N, 3) n × s
    is_moving : (..., N) bool, |V| ≥ stagnation_fraction × U (s = V/|V| there)
    speeds : (..., N) |V| where moving, 1 elsewhere (a safe divisor for ∂s/∂V = (I − s sᵀ)/|V|)
    """

    s: np.ndarray
    t: np.ndarray
    is_moving: np.ndarray
    speeds: np.ndarray


def check_freestream(freestream) -> tuple[np.ndarray, float]:
    """(V∞ (3,) float [m/s], U = |V∞|) of one freestream; ValueError unless finite and non-zero."""
    f = np.asarray(freestream, dtype=float).reshape(-1)
    if f.shape != (3,) or not np.all(np.isfinite(f)):
        raise ValueError(f"freestream must be a finite 3-vector V∞ [m/s]; got {freestream!r}.")
    speed = float(np.sqrt(f @ f))
    if speed <= 0:
        raise ValueError("freestream must be non-zero: it sets U and the stagnation direction.")
    return f, speed


def streamwise_frame(
    velocity, normals, freestream, stagnation_fraction: float = STAGNATION_FRACTION
) -> StreamwiseFrame:
    """s, t, is_moving and speeds of every panel (see the module docstring).

    Parameters
    ----------
    velocity : (N, 3) or (F, N, 3) float or complex [m/s]
        Tangential surface velocity V_i (one block per freestream).
    normals : (N, 3) float or complex
        Unit normals into the fluid.
    freestream : (3,) or (F, 3) float [m/s]
        V∞ of each flow (one row per block of ``velocity``); sets U and the fallback direction.
    stagnation_fraction : float
        Panels with |V| < stagnation_fraction × U take s from the fallback.

    Returns
    -------
    StreamwiseFrame (arrays with the leading shape of ``velocity``).
    """
    V = np.asarray(velocity)
    n = np.asarray(normals)
    if V.ndim not in (2, 3) or V.shape[-1] != 3 or n.shape != V.shape[-2:]:
        raise ValueError(
            f"velocity must have shape (N, 3) or (F, N, 3) and normals (N, 3); got {V.shape}, {n.shape}."
        )
    rows = np.atleast_2d(np.asarray(freestream))
    if rows.shape != (1 if V.ndim == 2 else V.shape[0], 3):
        raise ValueError(f"freestream must have one 3-vector per velocity block; got shape {rows.shape}.")
    if not stagnation_fraction > 0:
        raise ValueError(f"stagnation_fraction must be positive; got {stagnation_fraction}.")
    f_hat, v_stag = [], []
    for row in rows:
        f, speed = check_freestream(row)
        f_hat.append(f / speed)
        v_stag.append(stagnation_fraction * speed)
    if V.ndim == 2:
        return _frame(V, n, f_hat[0], v_stag[0])
    blocks = [_frame(V[b], n, f_hat[b], v_stag[b]) for b in range(len(V))]
    return StreamwiseFrame(*(np.stack(parts) for parts in zip(*blocks)))


def _frame(V, n, f_hat, v_stag) -> StreamwiseFrame:
    """The frame of one freestream: V (N, 3), n (N, 3), f_hat = V∞/U (3,), v_stag [m/s]."""
    if not (np.iscomplexobj(V) or np.iscomplexobj(n)):  # the same arithmetic, compiled
        m = len(V)
        s, t = np.empty((m, 3)), np.empty((m, 3))
        is_moving, speeds = np.empty(m, dtype=np.bool_), np.empty(m)
        _frame_kernel(
            np.ascontiguousarray(V, dtype=float),
            np.ascontiguousarray(n, dtype=float),
            np.ascontiguousarray(f_hat, dtype=float),
            float(v_stag),
            s,
            t,
            is_moving,
            speeds,
        )
        return StreamwiseFrame(s, t, is_moving, speeds)
    q = np.sum(V * V, axis=1)  # |V|², analytic (no conjugate)
    is_moving = q.real > v_stag * v_stag
    speeds = np.sqrt(np.where(is_moving, q, 1.0))
    s_flow = V / speeds[:, None]
    # Stagnation fallback: the freestream projected into the panel plane ...
    ft = f_hat[None, :] - np.sum(n * f_hat[None, :], axis=1)[:, None] * n
    qt = np.sum(ft * ft, axis=1)
    has_ft = qt.real > HEAD_ON_TOLERANCE
    # ... or, where the normal is parallel to V∞, n × (the axis least aligned with n).
    axes = np.eye(3)[np.argmin(np.abs(n.real), axis=1)]
    alt = np.cross(n, axes)
    qa = np.sum(alt * alt, axis=1)
    s_ft = ft / np.sqrt(np.where(has_ft, qt, 1.0))[:, None]
    s_alt = alt / np.sqrt(np.where(qa.real > 0, qa, 1.0))[:, None]
    s_stag = np.where(has_ft[:, None], s_ft, s_alt)
    s = np.where(is_moving[:, None], s_flow, s_stag)
    return StreamwiseFrame(s, np.cross(n, s), is_moving, speeds)


@numba.njit(cache=True, nogil=True)
def _frame_kernel(V, n, f_hat, v_stag, s, t, is_moving, speeds):
    """:func:`_frame` for real inputs, panel by panel (NumPy's version is a dozen (N, 3)
    temporaries: 1-4 ms per call on the 1768-panel keel, four calls per slider move)."""
    for i in range(V.shape[0]):
        q = V[i, 0] * V[i, 0] + V[i, 1] * V[i, 1] + V[i, 2] * V[i, 2]
        moving = q > v_stag * v_stag
        is_moving[i] = moving
        if moving:
            speed = math.sqrt(q)
            speeds[i] = speed
            for a in range(3):
                s[i, a] = V[i, a] / speed
        else:
            speeds[i] = 1.0
            dot = n[i, 0] * f_hat[0] + n[i, 1] * f_hat[1] + n[i, 2] * f_hat[2]
            f0 = f_hat[0] - dot * n[i, 0]
            f1 = f_hat[1] - dot * n[i, 1]
            f2 = f_hat[2] - dot * n[i, 2]
            qt = f0 * f0 + f1 * f1 + f2 * f2
            if qt > HEAD_ON_TOLERANCE:
                r = math.sqrt(qt)
                s[i, 0], s[i, 1], s[i, 2] = f0 / r, f1 / r, f2 / r
            else:  # n × (the axis least aligned with n)
                ax = 0
                if abs(n[i, 1]) < abs(n[i, ax]):
                    ax = 1
                if abs(n[i, 2]) < abs(n[i, ax]):
                    ax = 2
                e = np.zeros(3)
                e[ax] = 1.0
                a0 = n[i, 1] * e[2] - n[i, 2] * e[1]
                a1 = n[i, 2] * e[0] - n[i, 0] * e[2]
                a2 = n[i, 0] * e[1] - n[i, 1] * e[0]
                qa = a0 * a0 + a1 * a1 + a2 * a2
                r = math.sqrt(qa) if qa > 0 else 1.0
                s[i, 0], s[i, 1], s[i, 2] = a0 / r, a1 / r, a2 / r
        t[i, 0] = n[i, 1] * s[i, 2] - n[i, 2] * s[i, 1]
        t[i, 1] = n[i, 2] * s[i, 0] - n[i, 0] * s[i, 2]
        t[i, 2] = n[i, 0] * s[i, 1] - n[i, 1] * s[i, 0]
