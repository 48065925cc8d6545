"""The Stratford region near trailing edges and junction corners, where G does not converge.

Near a sharp trailing edge of included angle τ the potential flow turns into the trailing-edge
stagnation point like a corner flow of angle π − τ/2, so |V| → 0 as r^(τ/(2π − τ)) and the
pressure gradient grows without bound (as r^(−0.8) for the 15° of a NACA 4412); on the panels
along a wing–body or fin–bulb junction the discrete solution is the least accurate of the body
(the panels of both surfaces see each other at close range). G_i on the panels next to these
lines grows as the mesh is refined, and G_M, a soft maximum, follows it: on the wing–fuselage
case G_M(8°) went 0.54 → 0.74 → 1.01 from 1426 to 2861 and 5902 panels, and the keel's
0.49 → 0.56 → 0.88 at 4° (first-order fit; docs/mesh_convergence.md).
Stratford's criterion is about the pressure recovery ahead of these lines, not at them.

So the cases leave out of the Stratford region (G_M and the search for Cp,min) every panel
whose centroid lies within 3 % of the local chord of such a line, and taper G smoothly (C¹, a
smoothstep in the distance) from zero there to full weight at 15 % of the local chord
(``StratfordSettings.panel_weights``). The weights are fixed on the original mesh, like the
region itself: the panels near a junction stay near it when the fairing moves. What the taper
takes out is still shown: G is computed unweighted on those panels for the report
(``StratfordSettings.edge_idx``, ``Evaluation.G_edges``), so a design whose corner a
potential-flow criterion cannot judge says so instead of hiding it. Measured
(cubic fit, default → 4× the panels): G_M(8°) of the wing–fuselage case 0.339 → 0.340
(+0.4 %), G_M(4°) of the keel 0.226 → 0.223 (−1.5 %); the taper at the trailing edge is what
sets the value (0.54 → 0.34 at 8° on the wing–fuselage case), and a narrower one at the
junctions (2–8 % of the chord) leaves the wing–fuselage case unchanged to 0.5 % but moves the
keel's G_M(4°) by −9 % between the meshes.
"""

from __future__ import annotations

import numpy as np

#: (left out below, full weight above): distances to a trailing edge or junction line as
#: fractions of the local chord
EDGE_TAPER = (0.03, 0.15)


def distance_to_polylines(points: np.ndarray, polylines) -> np.ndarray:
    """(M,) [m] distance of each point (M, 3) to the nearest of the polylines ((k_j, 3) each)."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    best = np.full(len(p), np.inf)
    for line in polylines:
        a = np.asarray(line, dtype=float)
        if len(a) < 2:
            raise ValueError("a singular line needs at least two points.")
        seg = a[1:] - a[:-1]
        length2 = np.maximum(np.sum(seg * seg, axis=1), 1e-300)
        for start in range(0, len(p), 512):  # chunks keep the (points × segments) arrays small
            rel = p[start : start + 512, None, :] - a[None, :-1, :]
            t = np.clip(np.sum(rel * seg[None], axis=2) / length2[None], 0.0, 1.0)
            d2 = np.sum((rel - t[..., None] * seg[None]) ** 2, axis=2).min(axis=1)
            best[start : start + 512] = np.minimum(best[start : start + 512], np.sqrt(d2))
    return best


def _taper(distance_over_chord: np.ndarray, taper: tuple[float, float]) -> np.ndarray:
    lo, hi = taper
    t = np.clip((distance_over_chord - lo) / (hi - lo), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def stratford_region_near_edges(
    region_idx: np.ndarray,
    centroids: np.ndarray,
    local_chords: np.ndarray,
    trailing_edges=(),
    junctions=(),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The region without the panels next to the lines, the panel weights of G, and the
    region's panels that the taper leaves out or weights down (reported, not constrained:
    ``StratfordSettings.edge_idx``).

    Parameters
    ----------
    region_idx : (r,) int, the Stratford region of the case
    centroids : (N, 3) [m], the original mesh's centroids
    local_chords : (N,) [m], the chord the distances are measured in at each panel
    trailing_edges, junctions : sequences of polylines (k, 3) [m]

    Returns
    -------
    region_idx : (r',) int, the panels outside every line's left-out band
    panel_weights : (N,) float in [0, 1], the taper in the distance to the nearest line
    edge_idx : (e,) int, the panels of ``region_idx`` with a weight below 1
    """
    chords = np.asarray(local_chords, dtype=float)
    if chords.shape != (len(centroids),) or not np.all(chords > 0):
        raise ValueError("local_chords must hold one positive chord per panel.")
    weights = np.ones(len(centroids))
    inside = np.zeros(len(centroids), dtype=bool)
    lines = [*trailing_edges, *junctions]
    if lines:
        s = distance_to_polylines(centroids, lines) / chords
        weights = _taper(s, EDGE_TAPER)
        inside = s < EDGE_TAPER[0]
    region = np.asarray(region_idx, dtype=np.int64)
    kept = region[~inside[region]]
    if kept.size == 0:
        raise ValueError("every panel of the Stratford region lies next to a trailing edge or junction.")
    return kept, weights, region[weights[region] < 1.0]
