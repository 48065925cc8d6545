"""Peak memory of a flow solve, estimated before anything is assembled, and the refusal.

Dense path (:func:`solver.flow.solve_flow`): the N × N matrix, factorised in place, and the
N × W wake block: 8 (N² + N W) bytes over the process's base.

Fast path (:mod:`solver.fast_solve`): per near pair the sparse correction (8 + 4 bytes), the
near operator's single-precision values (4) and the preconditioner's share with its incomplete
factors (the pair list is built in blocks of a bounded size); per FMM point (quadrature sources
with their images, and targets) the FMM3D tree and expansions of the accurate sum that sets
the diagonal (about 5.7 kB a point at 1e-7, measured on a 40 180-panel wing), which comes on
top of the near field; per panel the GMRES Krylov basis and the mesh arrays; the exact wake
columns. The constants below were fitted to the peak RSS of benchmarks/bench_solver.py
(2026-12-17: spheres of 10 000 and 40 000 panels 0.64 and 2.15 GB, wings with their wakes of
10 086 and 40 180 panels 0.81 and 2.35-2.53 GB) and err on the high side by 10-30 %
(estimates with the sampled pair count: 0.82, 2.40, 0.91 and 2.97 GB).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .far_field import quadrature_point_count
from .fast_solve import RESTART
from .influence import image_signs
from .memory_guard import MemoryLimitError
from .memory_guard import available_memory_bytes as guard_available_bytes
from .mesh import PanelMesh
from .near_field import estimate_near_pairs

#: Memory of the Python process with numpy, scipy, numba and the solver loaded [bytes].
BASE_BYTES = 300e6
#: Dense path: mesh, right-hand sides and post-processing per panel [bytes].
DENSE_PER_PANEL = 4e3
#: Fast path, per near pair (correction, near operator, ILU share) [bytes].
FAST_PER_PAIR = 24.0
#: Fast path, per FMM point (fmm3dpy's tree and expansions at FMM_EPS_ACCURATE) [bytes].
FAST_PER_FMM_POINT = 6.5e3
#: Fast path, per panel besides the Krylov basis (mesh, quadrature, stencil, fields) [bytes].
FAST_PER_PANEL = 6e3


@dataclass(frozen=True)
class MemoryEstimate:
    """Estimated peak memory of one path [bytes]."""

    solver: str
    n_panels: int
    peak_bytes: float

    @property
    def gb(self) -> float:
        return self.peak_bytes / 1e9

    @property
    def allocation_bytes(self) -> float:
        """What the solve adds to the process (the base is already resident): compared with the
        memory still available."""
        return self.peak_bytes - BASE_BYTES


def available_memory_bytes() -> float:
    """What the solve may still allocate [bytes]: :func:`solver.memory_guard.available_memory_bytes`
    (MemAvailable, a cgroup limit, or ``SOLVER_MEMORY_LIMIT``), unbounded where none is known."""
    free = guard_available_bytes()
    return float("inf") if free is None else float(free)


def readable_size(n_bytes: float) -> str:
    """'2.3 GiB' or '41 MiB'."""
    return f"{n_bytes / 1024**3:.1f} GiB" if n_bytes >= 1024**3 else f"{n_bytes / 1024**2:.0f} MiB"


def dense_solve_bytes(n_panels: int, n_wake_panels: int = 0, n_freestreams: int = 1) -> int:
    """Arrays of the dense solve: the (N, N) float64 matrix, the LU copy LAPACK makes of it (it
    is assembled C-ordered; ``lu_factor`` works on a Fortran-ordered copy: measured with
    tracemalloc in tests/test_memory_guard.py), the (N, W) wake block before it is folded onto
    the trailing-edge panels, and right-hand sides and solutions. Symmetry images add no columns
    (they are summed into each panel's column).
    """
    n, w, f = int(n_panels), int(n_wake_panels), int(n_freestreams)
    return 8 * (2 * n * n + n * w + 4 * n * f)


def estimate_dense(n_panels: int, n_wake: int = 0, n_freestreams: int = 1) -> MemoryEstimate:
    peak = BASE_BYTES + dense_solve_bytes(n_panels, n_wake, n_freestreams) + DENSE_PER_PANEL * float(n_panels)
    return MemoryEstimate("dense", n_panels, peak)


def estimate_fast(
    mesh: PanelMesh, symmetry: tuple[str, ...], n_wake_groups: int = 0, n_pairs: int | None = None
) -> MemoryEstimate:
    """``n_pairs``: the near-pair count if known (else estimated from a sample of targets)."""
    n = float(mesh.n_panels)
    if n_pairs is None:
        n_pairs = estimate_near_pairs(mesh, symmetry)
    n_quad = quadrature_point_count(mesh)
    fmm_points = n_quad * len(image_signs(symmetry)) + n
    wake = 8.0 * n * 3 * n_wake_groups  # columns, the folded block of the preconditioner, a temporary
    peak = (
        BASE_BYTES
        + FAST_PER_PAIR * n_pairs
        + FAST_PER_FMM_POINT * fmm_points
        + (8.0 * (RESTART + 4) + FAST_PER_PANEL) * n
        + wake
    )
    return MemoryEstimate("fmm", mesh.n_panels, peak)


def refusal_message(needed: MemoryEstimate, limit_bytes: float, alternative: MemoryEstimate | None) -> str:
    """One line: the estimate, the limit and the remedy."""
    what = "the dense solve" if needed.solver == "dense" else "the fast (FMM) solve"
    head = (
        f"{what} of {needed.n_panels} panels needs about {readable_size(needed.allocation_bytes)} of memory "
        f"more but only {readable_size(limit_bytes)} are available"
    )
    if alternative is not None and alternative.allocation_bytes <= limit_bytes:
        return (
            f"{head}: use --solver fmm (about {readable_size(alternative.allocation_bytes)}) "
            "or coarsen the mesh with --decimate N."
        )
    # the fast path's memory grows about linearly with the panel count
    per_panel = needed.peak_bytes / max(needed.n_panels, 1)
    target = (
        int(0.8 * limit_bytes / per_panel) if needed.solver == "fmm" else int(np.sqrt(0.8 * limit_bytes / 8))
    )
    target = max(1000, min(target, needed.n_panels - 1))
    return f"{head}: coarsen the mesh, e.g. with --decimate {target} (triangles kept)."


class InsufficientMemory(MemoryLimitError):
    """The solve would not fit in memory (a one-line message with the estimate and the remedy)."""
