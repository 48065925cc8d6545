"""Cost of building the surface-gradient stencils (once per mesh, before the first solve), per
fit, on cube-projected spheres of about 1000, 4000 and 10 000 panels, in one process.

Each entry is the minimum over ``--repeat`` builds of this process's CPU time
(``time.process_time``: less disturbed than wall time when other jobs share the machine), the
fits interleaved build by build, with the ratio to the first-order fit's. Prints JSON:

    python benchmarks/bench_stencil_build.py [--per-face 13 26 41] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import time

from solver.surface import GRADIENT_FITS, build_stencil
from solver.verification_meshes import cube_sphere_mesh


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-face", nargs="+", type=int, default=[13, 26, 41])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    build_stencil(cube_sphere_mesh(4), (), gradient="cubic")  # numba compilation, not timed
    report: dict = {"benchmark": "stencil_build_cpu_s", "repeat": args.repeat, "meshes": []}
    for n_face in args.per_face:
        mesh = cube_sphere_mesh(n_face)
        times: dict[str, list[float]] = {g: [] for g in GRADIENT_FITS}
        for _ in range(args.repeat):
            for g in GRADIENT_FITS:
                t0 = time.process_time()
                build_stencil(mesh, (), gradient=g)
                times[g].append(time.process_time() - t0)
        best = {g: min(t) for g, t in times.items()}
        report["meshes"].append(
            {
                "n_panels": mesh.n_panels,
                "cpu_s": {g: round(t, 4) for g, t in best.items()},
                "ms_per_panel": {g: round(1e3 * t / mesh.n_panels, 4) for g, t in best.items()},
                "ratio_to_linear": {g: round(t / best["linear"], 2) for g, t in best.items()},
            }
        )
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
