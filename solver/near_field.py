"""Near field of the fast solve: exact panel solid angles where the quadrature is not good enough.

A target j and a panel i (or one of its images s) form a near pair when the target lies within
``NEAR_RADIUS`` panel diameters of the panel's centroid, |s ∘ x_j − c_i| < η d_i. For those
pairs the FMM's quadrature value K_q (:mod:`solver.far_field`) is replaced by the exact
Ω(s ∘ x_j; P_i)/4π of the dense kernel (:func:`solver.influence.panel_half_solid_angle`,
the same arithmetic): the sparse correction C = exact − K_q is added to every FMM product.

The own panel and its own images are always near pairs with an exact value of zero: the
closure diagonal A_jj = 1 − Σ_{i≠j} A_ji of :mod:`solver.influence` absorbs them, and is set
separately from the off-diagonal row sums (:mod:`solver.fast_solve`).

Radius. With the 2 × 2 Gauss and 3-point rules, against the dense matrix (wing, 2 460 panels
with its wake; half wing, 2 430 panels with its image and wake; μ for α = 4°):

    η                      3        4        6        8
    max |Δμ| / max |μ|     1.6e-5   2.3e-6   9.2e-7   3.6e-7     (wing)
                           3.4e-5   8.1e-6   1.5e-6   3.4e-7     (half wing)

The circulation of a lifting body amplifies the operator error (1.2e-6 of |b| at η = 3) about
twenty-fold; η = 8 keeps μ within 1e-6. A 3 × 3 Gauss rule reached that at η = 3 but doubles
the FMM's sources, and the FMM, not the sparse near field, is what costs time.

The pairs are built in blocks of targets, so that only the sparse matrices (12 bytes per pair)
outlive a block.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import scipy.sparse
from scipy.spatial import cKDTree

from .far_field import QuadratureDipoles
from .influence import image_signs, panel_half_solid_angle
from .mesh import PanelMesh

#: Near-pair radius in diameters of the source panel (see the module docstring).
NEAR_RADIUS = 8.0
#: Pairs processed at once (bounds the temporaries to a few hundred MB).
PAIRS_PER_BLOCK = 4_000_000
#: Targets sampled at random for the mean number of near pairs per target (the block size).
SAMPLE_TARGETS = 512


@dataclass(frozen=True, eq=False)
class NearField:
    """The sparse parts of the fast operator.

    Attributes
    ----------
    correction : CSR (N, N), exact − quadrature value of every near pair, images summed
    close_exact : CSR (N, N), exact values of the pairs closer than ``close_radius``
        (off the diagonal; the incomplete factorisation's pattern)
    near_exact : CSR (N, N) float32, exact value of every near pair, images summed, on the
        index arrays of ``correction`` (shared, not copied): the near operator the
        preconditioner smooths with (:class:`solver.fast_solve.FastSystem`); single precision
        because it only preconditions
    n_pairs : int, near (target, panel, image) triples
    """

    correction: scipy.sparse.csr_matrix
    close_exact: scipy.sparse.csr_matrix
    near_exact: scipy.sparse.csr_matrix
    n_pairs: int


class _PanelClasses:
    """Panels grouped by diameter within a factor of two, one k-d tree and radius per group."""

    def __init__(self, mesh: PanelMesh, radius: float):
        d = np.maximum(mesh.diameters, 1e-300)
        level = np.floor(2.0 * np.log2(d / d.max())).astype(np.int64)  # factor √2 per class
        self.radius = radius
        self.diameters = d
        self.groups = []
        for v in np.unique(level):
            idx = np.nonzero(level == v)[0]
            self.groups.append((idx, cKDTree(mesh.centroids[idx]), radius * float(d[idx].max())))

    def pairs(self, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(target row in ``targets``, panel, distance / diameter) of the pairs within the radius."""
        tree = cKDTree(targets)
        rows, cols, ratio = [], [], []
        for idx, panels, r_max in self.groups:
            found = tree.sparse_distance_matrix(panels, r_max, output_type="ndarray")
            i = idx[found["j"]]
            r = found["v"] / self.diameters[i]
            keep = r < self.radius
            rows.append(found["i"][keep])
            cols.append(i[keep])
            ratio.append(r[keep])
        return np.concatenate(rows), np.concatenate(cols), np.concatenate(ratio)


def build_near_field(
    mesh: PanelMesh,
    symmetry: tuple[str, ...],
    dipoles: QuadratureDipoles,
    radius: float = NEAR_RADIUS,
    close_radius: float = 2.0,
) -> NearField:
    """The correction and the close exact entries (see :class:`NearField`)."""
    n = mesh.n_panels
    signs = image_signs(symmetry)
    classes = _PanelClasses(mesh, radius)
    centroids = mesh.centroids
    corners = np.ascontiguousarray(mesh.corners)
    kernel_args = (
        np.ascontiguousarray(corners[:, :, 0].T),
        np.ascontiguousarray(corners[:, :, 1].T),
        np.ascontiguousarray(corners[:, :, 2].T),
        mesh.is_triangle.astype(float),
        np.ascontiguousarray(signs),
        np.ascontiguousarray(dipoles.points),
        np.ascontiguousarray(dipoles.dipoles),
    )
    correction, close, near_exact, n_pairs = [], [], [], 0
    # Targets per block from the pairs per target: the larger of a random sample's mean and the
    # last block's. A guess from the area within the radius is 9x low for a wing's elongated
    # panels (a first block so sized took every pair of a 40 000-panel wing at once: 3.3 GB of
    # temporaries for a 0.5 GB result), and a first block of the mesh's first panels measures
    # only its own corner (a sphere's pole: blocks then grew to the whole 200 000-panel mesh).
    sample = np.random.default_rng(0).choice(n, min(n, SAMPLE_TARGETS), replace=False)
    mean_per_target = max(
        1.0, sum(len(classes.pairs(centroids[sample] * sign)[0]) for sign in signs) / len(sample)
    )
    per_target = mean_per_target
    start = 0
    while start < n:
        size = max(256, int(PAIRS_PER_BLOCK / per_target))
        stop = min(n, start + size)
        block = np.arange(start, stop)
        rows, cols, imgs, ratio = [], [], [], []
        for s, sign in enumerate(signs):
            r, c, q = classes.pairs(centroids[block] * sign)
            rows.append(r)
            cols.append(c)
            ratio.append(q)
            imgs.append(np.full(len(r), s))
            if s > 0:  # own images far from their plane: still near pairs (exact value zero)
                own = np.linalg.norm(centroids[block] * sign - centroids[block], axis=1)
                far = own >= radius * classes.diameters[block]
                rows.append(np.nonzero(far)[0])
                cols.append(block[far])
                ratio.append(own[far] / classes.diameters[block[far]])
                imgs.append(np.full(int(far.sum()), s))
        r_all = np.concatenate(rows) + start
        c_all = np.concatenate(cols)
        q_all = np.concatenate(ratio)
        exact = np.empty(len(r_all))
        quad = np.empty(len(r_all))
        _near_entries(r_all, c_all, np.concatenate(imgs), centroids, *kernel_args, exact, quad)
        correction.append(
            scipy.sparse.csr_matrix((exact - quad, (r_all - start, c_all)), shape=(len(block), n))
        )
        # the same (row, column) list gives the same pattern, duplicates summed alike
        near_exact.append(
            scipy.sparse.csr_matrix((exact, (r_all - start, c_all)), shape=(len(block), n)).data.astype(
                np.float32
            )
        )
        c_keep = q_all < close_radius
        close.append(
            scipy.sparse.csr_matrix(
                (exact[c_keep], (r_all[c_keep] - start, c_all[c_keep])), shape=(len(block), n)
            )
        )
        n_pairs += len(r_all)
        per_target = max(mean_per_target, len(r_all) / len(block))
        start = stop
    stacked = scipy.sparse.vstack(correction, format="csr")
    return NearField(
        correction=stacked,
        close_exact=scipy.sparse.vstack(close, format="csr"),
        near_exact=scipy.sparse.csr_matrix(
            (np.concatenate(near_exact), stacked.indices, stacked.indptr), shape=stacked.shape, copy=False
        ),
        n_pairs=n_pairs,
    )


def estimate_near_pairs(
    mesh: PanelMesh, symmetry: tuple[str, ...], radius: float = NEAR_RADIUS, sample: int = 2000
) -> int:
    """The number of near pairs from a random sample of targets (for the memory estimate)."""
    n = mesh.n_panels
    rng = np.random.default_rng(0)
    idx = np.arange(n) if n <= sample else rng.choice(n, sample, replace=False)
    classes = _PanelClasses(mesh, radius)
    count = 0
    for sign in image_signs(symmetry):
        count += len(classes.pairs(mesh.centroids[idx] * sign)[0])
    return int(np.ceil(count * n / len(idx))) + (len(image_signs(symmetry)) - 1) * n


@numba.njit(cache=True, parallel=True, nogil=True, fastmath={"nsz", "arcp", "contract"})
def _near_entries(rows, cols, images, targets, cx, cy, cz, tri_pad, signs, qp, qd, exact, quad):
    """exact[p] = Ω(s ∘ x_j; P_i)/4π (0 for the own panel), quad[p] = K_q(s ∘ x_j; P_i)."""
    scale = 2.0 / (4.0 * math.pi)
    inv4pi = 1.0 / (4.0 * math.pi)
    for p in numba.prange(len(rows)):
        j, i, s = rows[p], cols[p], images[p]
        x = targets[j, 0] * signs[s, 0]
        y = targets[j, 1] * signs[s, 1]
        z = targets[j, 2] * signs[s, 2]
        if i == j:
            exact[p] = 0.0
        else:
            exact[p] = scale * panel_half_solid_angle(x, y, z, cx, cy, cz, tri_pad, i)
        acc = 0.0
        for q in range(qp.shape[1]):
            rx = qp[i, q, 0] - x
            ry = qp[i, q, 1] - y
            rz = qp[i, q, 2] - z
            r2 = rx * rx + ry * ry + rz * rz
            if r2 > 0.0:  # FMM3D drops a source that coincides with its target: so do we
                acc += (qd[i, q, 0] * rx + qd[i, q, 1] * ry + qd[i, q, 2] * rz) / (r2 * math.sqrt(r2))
        quad[p] = acc * inv4pi
