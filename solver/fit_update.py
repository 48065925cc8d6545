"""The second-order fit's weights and heights of the last shape, redone only where it moved.

A slider move changes the nodes of one patch; the polynomial fit (:mod:`solver.polynomial_fit`)
of a panel whose inputs did not change gives the same numbers again. Its inputs, bit for bit:

- the height η_j (the reconstruction through panel j's ring nodes): the ring nodes, and the
  centroid and normal of panel j, hence its corner nodes;
- the value position s_j = c_j + β η_j n_j: the same;
- the weights W_i: s_i and the normal of panel i, and s at every stencil neighbour of i.

:class:`FitUpdater` keeps the last nodes, η and W; for a new shape it finds the moved nodes,
the panels whose η inputs moved, then those whose W inputs moved, and runs the compiled fits
on those rows alone, into copies of the kept arrays (the kept ones may live on in an
:class:`solver.surface.SurfaceFields` of the last shape). The result equals a fresh fit exactly
(tested): the same kernels on the same inputs. On the 1768-panel keel a control point moves
254 panels and its fits touch about a third of the rows, and the fit took half of a slider
move's post-processing. The linear fit is cheap and vectorised: it is always redone in full.
"""

from __future__ import annotations

import numpy as np

from .polynomial_fit import fit_points, weights_at_points
from .surface import Stencil, fit_weights_and_heights
from .surface_reconstruction import surface_heights


class FitUpdater:
    """(W, η) of a stencil's fit for successive shapes of one mesh (module docstring)."""

    def __init__(self, stencil: Stencil, panels: np.ndarray):
        self.stencil = stencil
        self._panels = np.asarray(panels)
        self._nodes: np.ndarray | None = None
        self._weights: np.ndarray | None = None
        self._heights: np.ndarray | None = None
        #: rows of W and η recomputed by the last call (the whole mesh on the first)
        self.last_rows = (0, 0)

    def weights_and_heights(self, nodes, centroids, normals) -> tuple[np.ndarray, np.ndarray | None]:
        """(W (N, K, 3), η (N,) or None for the linear fit) at these nodes, as
        :func:`solver.surface.fit_weights_and_heights` gives them."""
        st = self.stencil
        nodes = np.asarray(nodes, dtype=float)
        fresh = (
            st.fit == "linear"
            or self._nodes is None
            or self._nodes.shape != nodes.shape
            or self._weights is None
            or self._heights is None
        )
        if fresh:
            weights, heights = fit_weights_and_heights(nodes, centroids, normals, st)
            self.last_rows = (st.n_panels, st.n_panels)
        else:
            assert self._weights is not None and self._heights is not None and self._nodes is not None
            assert st.polynomial is not None  # every fit but the linear one has it
            eta_rows, w_rows = self._changed_rows(np.any(nodes != self._nodes, axis=1))
            heights = self._heights.copy()
            if len(eta_rows):
                surface_heights(nodes, centroids, normals, st.polynomial.surface, eta_rows, heights)
            weights = self._weights.copy()
            if len(w_rows):
                points = fit_points(nodes, centroids, normals, st, heights)
                weights_at_points(points, normals, st, w_rows, weights)
            self.last_rows = (len(eta_rows), len(w_rows))
        self._nodes, self._weights, self._heights = nodes.copy(), weights, heights
        return weights, heights

    def _changed_rows(self, node_moved: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(panels whose η must be redone, panels whose W must be redone)."""
        st = self.stencil
        corners = self._panels
        corner_moved = np.any(np.where(corners >= 0, node_moved[np.maximum(corners, 0)], False), axis=1)
        assert st.polynomial is not None
        ring = st.polynomial.surface.node_idx
        ring_moved = np.any(np.where(ring >= 0, node_moved[np.maximum(ring, 0)], False), axis=1)
        s_moved = corner_moved | ring_moved
        nbr = st.neighbour_idx
        nbr_moved = np.any(np.where(nbr >= 0, s_moved[np.maximum(nbr, 0)], False), axis=1)
        return np.nonzero(s_moved)[0], np.nonzero(s_moved | nbr_moved)[0]
