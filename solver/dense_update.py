"""Dense solves for a shape that changed a little: reassemble what moved, solve on an old LU.

A slider move changes the nodes of one patch. Only the rows of the panels whose collocation
points moved and the columns of the panels whose corners moved change in the influence matrix
(docs/theory.md section 3), plus the closure diagonal (row sums, updated from the changed
columns alone) and the wake block's rows and, when the trailing edge moved, its columns.
:class:`DenseUpdater` keeps the current unfolded matrix and wake block, rewrites those rows and
columns (O(N × moved) kernel evaluations instead of O(N²)), and keeps the folded matrix A₀ it
last factorised with the set D of panels changed since. Each shape is then solved by
:class:`solver.lu_update.UpdatedLuSystem`: the exact difference ΔA = A₁ − A₀ in the rows and
columns D and GMRES on A₁ A₀⁻¹, one LU solve per iteration (the μ of a fresh LU to ~1e-12).
The current matrix is factorised again when the iterations exceed ``REFACTOR_ITERATIONS`` or
D grows past ``MAX_UPDATE_FRACTION`` of the panels (ΔA's product then costs as much as the LU
solve and its storage approaches a matrix).
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg

from .dense_update_kernels import fold_kept_columns, write_moved_columns
from .flow import fold_wake_columns
from .influence import assemble_influence, assemble_panel_influence
from .lu_update import UpdatedLuSystem
from .mesh import PanelMesh
from .wake import Wake

#: Iterations beyond which the current matrix is factorised for the next solves.
REFACTOR_ITERATIONS = 6
#: Share of the panels in D beyond which the current matrix is factorised before the solve
#: (ΔA's product then reads more than the matrix would; a hpv_fairing control point moves
#: 80-100 % of its panels, a wing_fuselage one about 48 %, a bulb_keel one 9-22 %).
MAX_UPDATE_FRACTION = 0.6
#: Share of the panels moved by one change beyond which the whole matrix is reassembled: their
#: rows and columns cost 2 × that share of the matrix's kernel evaluations, and the kept
#: columns D are then gathered again (wing_fuselage moves 48 %: 0.9 against 0.38 dense LUs).
REASSEMBLE_FRACTION = 0.35


class ChangedBlocks:
    """The panels D changed since A₀ (in the order they joined), A₀'s rows and columns D, and
    the current unfolded matrix's columns D, kept as they change: a column gather reads the
    whole C-ordered N × N matrix (30× a row gather, measured), so each is gathered once.

    The three blocks live in buffers whose capacity doubles, so that panels joining D do not
    copy the blocks each time (three N × |D| copies, 25 MB at |D| = 600 on the keel);
    ``base_rows``, ``base_columns`` and ``columns`` are views of the used part; assigning
    ``columns`` whole (a fresh gather) writes it into its buffer.
    """

    def __init__(self, base: np.ndarray):
        n = len(base)
        self.order = np.zeros(0, dtype=np.int64)
        self.position = np.full(n, -1, dtype=np.int64)
        self._rows_buffer = np.zeros((0, n))
        self._base_columns_buffer = np.zeros((n, 0))
        self._columns_buffer = np.zeros((n, 0))

    @property
    def base_rows(self) -> np.ndarray:
        return self._rows_buffer[: len(self.order)]

    @property
    def base_columns(self) -> np.ndarray:
        return self._base_columns_buffer[:, : len(self.order)]

    @property
    def columns(self) -> np.ndarray:
        return self._columns_buffer[:, : len(self.order)]

    @columns.setter
    def columns(self, value: np.ndarray) -> None:
        self._columns_buffer[:, : value.shape[1]] = value

    def add(self, panels: np.ndarray, base: np.ndarray, body: np.ndarray) -> None:
        """Let ``panels`` join D (those already in it are left as they are)."""
        new = panels[self.position[panels] < 0]
        if not len(new):
            return
        m = len(self.order)
        size = m + len(new)
        if size > len(self._rows_buffer):
            self._grow(max(size, 2 * len(self._rows_buffer)))
        self.position[new] = m + np.arange(len(new))
        self.order = np.concatenate([self.order, new])
        self._rows_buffer[m:size] = base[new]
        self._base_columns_buffer[:, m:size] = base[:, new]
        self._columns_buffer[:, m:size] = body[:, new]

    def _grow(self, capacity: int) -> None:
        m, n = len(self.order), len(self.position)
        capacity = min(capacity, n)
        rows = np.zeros((capacity, n))
        rows[:m] = self.base_rows
        base_columns = np.zeros((n, capacity))
        base_columns[:, :m] = self.base_columns
        columns = np.zeros((n, capacity))
        columns[:, :m] = self.columns
        self._rows_buffer, self._base_columns_buffer, self._columns_buffer = rows, base_columns, columns


class DenseUpdater:
    """The last shape's influence matrices, updated for the next shape (see the module docstring)."""

    def __init__(self):
        self._key = None
        self._mesh: PanelMesh | None = None
        self._wake: Wake | None = None
        self._body: np.ndarray | None = None  # unfolded, with the closure diagonal
        self._off_sums: np.ndarray | None = None  # Σ_{i≠j} body_ji per row j
        self._wake_block: np.ndarray | None = None
        self._base: np.ndarray | None = None  # the folded matrix A₀ that ``_lu`` factorises
        self._lu: tuple | None = None
        self._changed: ChangedBlocks | None = None  # D, the panels changed since A₀
        self._base_wake_corners: np.ndarray | None = None
        self._last_system: UpdatedLuSystem | None = None

    def system(
        self, mesh: PanelMesh, symmetry: tuple[str, ...], wake: Wake | None
    ) -> tuple[UpdatedLuSystem, dict]:
        """The folded system of this shape, and timings (assembly_s, factor_s) and what was redone."""
        t0 = time.perf_counter()
        key = (mesh.panels.tobytes(), symmetry, None if wake is None else wake.upper_idx.tobytes())
        fresh = key != self._key or self._mesh is None
        wake = wake if wake is not None and wake.n_panels else None
        moved = mesh.n_panels if fresh else self._moved_count(mesh)
        if fresh or moved > MAX_UPDATE_FRACTION * mesh.n_panels:  # factorised below in any case
            self._key = key
            self._reassemble(mesh, symmetry, wake)
            fresh = True
        elif moved > REASSEMBLE_FRACTION * mesh.n_panels:
            self._reassemble(mesh, symmetry, wake, self._moved(mesh))
        else:
            self._update(mesh, symmetry, wake)
        self._mesh, self._wake = mesh, wake
        t1 = time.perf_counter()
        changed_share = 1.0 if self._changed is None else len(self._changed.order) / mesh.n_panels
        if fresh or self._lu is None or changed_share > MAX_UPDATE_FRACTION:
            self._factorise()
        t2 = time.perf_counter()
        system = self._updated_system()
        timings = {
            "assembly_s": (t1 - t0) + (time.perf_counter() - t2),
            "factor_s": t2 - t1,
            "moved_panels": moved,
            "update_rank_panels": len(system.rows),
        }
        return system, timings

    def solve(
        self, mesh: PanelMesh, symmetry: tuple[str, ...], wake: Wake | None, rhs: np.ndarray
    ) -> tuple[np.ndarray, UpdatedLuSystem, dict]:
        """μ (N, F) for the right-hand sides ``rhs`` (N, F), the system (for adjoints), timings."""
        system, timings = self.system(mesh, symmetry, wake)
        t0 = time.perf_counter()
        last = self._last_system
        start = last.last if last is not None and last.lu is system.lu else None
        mu = system.solve(rhs, start=start)
        self._last_system = system
        timings["solve_s"] = time.perf_counter() - t0
        timings["iterations"] = list(system.iterations)
        assert self._changed is not None
        too_many = max(system.iterations, default=0) > REFACTOR_ITERATIONS
        if too_many or min(system.iterations, default=0) < 0:
            t1 = time.perf_counter()
            self._factorise()
            timings["factor_s"] += time.perf_counter() - t1
        return mu, system, timings

    # --- the matrices ------------------------------------------------------------------------
    @staticmethod
    def _wake_influence(targets: np.ndarray, wake: Wake | None, symmetry) -> np.ndarray | None:
        if wake is None:
            return None
        return assemble_panel_influence(targets, wake.corners, wake.is_triangle, symmetry)

    def _folded(self) -> np.ndarray:
        assert self._body is not None
        a = self._body.copy()
        if self._wake is not None and self._wake_block is not None:
            fold_wake_columns(a, self._wake_block, self._wake)
        return a

    def _folded_columns(self, block: np.ndarray, position: np.ndarray) -> np.ndarray:
        """The body columns ``block`` (N, m) of the panels p with ``position[p]`` = 0..m − 1
        (−1 elsewhere), folded in place: ± the wake strips on them."""
        if self._wake is not None and self._wake_block is not None:
            upper, lower = self._wake.upper_idx.astype(np.int64), self._wake.lower_idx.astype(np.int64)
            fold_kept_columns(block, np.ascontiguousarray(self._wake_block), upper, lower, position)
        return block

    def _folded_diagonal(self) -> np.ndarray:
        assert self._body is not None
        diagonal = np.diagonal(self._body).copy()
        if self._wake is not None and self._wake_block is not None:
            strips = np.arange(self._wake.n_panels)
            for idx, sign in ((self._wake.upper_idx, 1.0), (self._wake.lower_idx, -1.0)):
                np.add.at(diagonal, idx, sign * self._wake_block[idx, strips])
        return diagonal

    def _factorise(self) -> None:
        """A₀ := the current folded matrix; its LU; D := ∅ (row sums recomputed from scratch)."""
        assert self._body is not None
        self._off_sums = self._body.sum(axis=1) - np.diagonal(self._body)
        np.fill_diagonal(self._body, 1.0 - self._off_sums)
        self._base = self._folded()
        self._lu = scipy.linalg.lu_factor(self._base, check_finite=False)
        self._changed = ChangedBlocks(self._base)
        self._base_wake_corners = None if self._wake is None else self._wake.corners.copy()

    def _updated_system(self) -> UpdatedLuSystem:
        """This shape's system on A₀'s factors: ΔA in the rows and columns D (exact)."""
        assert self._base is not None and self._lu is not None and self._changed is not None
        assert self._body is not None
        blocks, base = self._changed, self._base
        if self._wake is not None and self._base_wake_corners is not None:
            if np.any(self._wake.corners != self._base_wake_corners):
                # the wake block changed in every row: the trailing-edge columns did
                te = np.unique(np.concatenate([self._wake.upper_idx, self._wake.lower_idx]))
                blocks.add(te, base, self._body)
        rows = blocks.order
        diagonal = self._folded_diagonal() - np.diagonal(base)
        diagonal[rows] = 0.0
        # the fold is additive: fold(current) − base = current − base + the folded wake
        row_delta = self._body[rows] - blocks.base_rows
        if self._wake is not None and self._wake_block is not None:
            fold_wake_columns(row_delta, self._wake_block[rows], self._wake)
        column_delta = self._folded_columns(blocks.columns - blocks.base_columns, blocks.position)
        column_delta[rows] = 0.0
        return UpdatedLuSystem(base, self._lu, rows, row_delta, column_delta, diagonal)

    def _reassemble(self, mesh: PanelMesh, symmetry, wake: Wake | None, moved=None) -> None:
        """The whole matrix afresh; with ``moved`` (not a new mesh), those panels join D and
        the kept columns D are gathered again (a move of most panels: cheaper than their rows
        and columns, which cost two kernel evaluations per pair)."""
        self._body = assemble_influence(mesh, symmetry)
        self._off_sums = 1.0 - np.diagonal(self._body)
        self._wake_block = self._wake_influence(mesh.centroids, wake, symmetry)
        if moved is not None:
            assert self._changed is not None and self._base is not None
            blocks = self._changed
            blocks.add(moved, self._base, self._body)
            blocks.columns = self._body[:, blocks.order]

    def _moved(self, mesh: PanelMesh) -> np.ndarray:
        """The panels whose corners moved since the last shape."""
        assert self._mesh is not None
        return np.nonzero(np.any(mesh.corners != self._mesh.corners, axis=(1, 2)))[0]

    def _moved_count(self, mesh: PanelMesh) -> int:
        return len(self._moved(mesh))

    def _update(self, mesh: PanelMesh, symmetry, wake: Wake | None) -> None:
        """Rewrite the rows and columns of the panels that moved."""
        assert self._body is not None and self._off_sums is not None and self._changed is not None
        moved = self._moved(mesh)
        body, sums = self._body, self._off_sums
        if len(moved):
            assert self._base is not None
            blocks = self._changed
            blocks.add(moved, self._base, body)
            at = blocks.position[moved]
            corners, tri = mesh.corners, mesh.is_triangle
            new_columns = assemble_panel_influence(mesh.centroids, corners[moved], tri[moved], symmetry)
            # the moved columns into the body and its kept columns D; closure: A_jj = 1 − Σ_{i≠j}
            # A_ji (solver.influence): the other rows' sums change by their changed columns only
            # (the old values are the kept columns D: body[:, moved] without the gather)
            write_moved_columns(body, blocks.columns, moved, at, new_columns, sums)
            body[moved] = assemble_panel_influence(mesh.centroids[moved], corners, tri, symmetry)
            body[moved, moved] = 0.0
            sums[moved] = body[moved].sum(axis=1)  # the moved rows are summed afresh
            body.flat[:: len(body) + 1] = 1.0 - sums
            # the body's columns D again at the moved rows, and every diagonal
            blocks.columns[moved] = body[moved][:, blocks.order]
            blocks.columns[blocks.order, np.arange(len(blocks.order))] = np.diagonal(body)[blocks.order]
        wake = wake if wake is not None and wake.n_panels else None
        if wake is not None:
            assert self._wake is not None
            strips = None  # the wake strips whose corners moved (None: another wake)
            if wake.corners.shape == self._wake.corners.shape:
                strips = np.nonzero(np.any(wake.corners != self._wake.corners, axis=(1, 2)))[0]
            if self._wake_block is None or strips is None or len(strips) > 0.5 * wake.n_panels:
                self._wake_block = self._wake_influence(mesh.centroids, wake, symmetry)
            else:
                # the strips whose trailing-edge corners moved (a few of the keel's 35), at every
                # collocation point; then every strip at the moved collocation points
                if len(strips):
                    self._wake_block[:, strips] = assemble_panel_influence(
                        mesh.centroids, wake.corners[strips], wake.is_triangle[strips], symmetry
                    )
                if len(moved):
                    self._wake_block[moved] = self._wake_influence(mesh.centroids[moved], wake, symmetry)
