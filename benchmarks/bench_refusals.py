"""Refusal benchmark: how fast oversized input is refused, and how much memory that costs.

Issue 17 measured an OBJ of 10 M faces on 3 vertices refused only after 77 s and 3.2 GB, and
a 60 492-triangle STL failing after 4 s with a 27-line allocation traceback. Each case here
runs in a fresh subprocess (so its peak RSS is its own) and prints JSON
{"refusals": [{what, seconds, cpu_s, peak_rss_mb, exit_code, message}]}; ``seconds`` is the
wall time of the whole command (interpreter start and imports included) and ``cpu_s`` its CPU
time (the steadier number on a shared machine), medians of --repeat.

    python benchmarks/bench_refusals.py [--repeat 3] [--faces 10000000]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PROBE = """
import resource, sys
from solver.__main__ import main
code = main(sys.argv[1:])
usage = resource.getrusage(resource.RUSAGE_SELF)
print(usage.ru_maxrss, usage.ru_utime + usage.ru_stime, file=sys.stderr)
raise SystemExit(code)
"""


def refuse(args: list[str]) -> dict:
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", PROBE, *args], capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    lines = proc.stderr.strip().splitlines()
    rss_kb, cpu_s = lines[-1].split()
    return {
        "seconds": seconds,
        "cpu_s": float(cpu_s),
        "peak_rss_mb": int(rss_kb) / 1024,
        "exit_code": proc.returncode,
        "message": lines[0] if len(lines) > 1 else "",
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--faces", type=int, default=10_000_000)
    args = parser.parse_args()
    from solver.mesh_io import save_stl
    from solver.primitives import sphere_mesh

    with tempfile.TemporaryDirectory() as folder:
        obj = Path(folder) / "many_faces.obj"
        with open(obj, "w") as f:
            f.write("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
            f.write("f 1 2 3\n" * args.faces)
        stl = Path(folder) / "sphere_120k.stl"
        save_stl(sphere_mesh(n_panels=60492, half=False), stl)  # quads split: ~121 k triangles
        cases = {
            f"OBJ with {args.faces} faces on 3 vertices": ["analyse", str(obj)],
            # --solver dense: by default a mesh this size takes the fast path and is solved
            "STL sphere of ~121 k triangles (dense solve over memory)": [
                "analyse",
                str(stl),
                "--solver",
                "dense",
            ],
        }
        out = []
        for what, cli in cases.items():
            runs = [refuse(cli) for _ in range(args.repeat)]
            out.append(
                {
                    "what": what,
                    "seconds": statistics.median(r["seconds"] for r in runs),
                    "cpu_s": statistics.median(r["cpu_s"] for r in runs),
                    "peak_rss_mb": statistics.median(r["peak_rss_mb"] for r in runs),
                    "exit_code": runs[0]["exit_code"],
                    "message": runs[0]["message"],
                }
            )
    print(json.dumps({"refusals": out}, indent=2))


if __name__ == "__main__":
    main()
