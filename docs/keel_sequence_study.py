"""The keel's fairings one after the other, as the dissertation ran them (Section 4.4): the
hull–fin fairing optimised first, then the fin–bulb fairing from that result
(static_cases/keel_sequence.py); writes docs/keel_sequence.json, which
docs/dissertation_comparison.py reads for the claim "the fin–bulb fairing is already near
optimal" (stage 2 gains little after stage 1). Both stages use the dissertation's set-up
(``workbench.design.dissertation_settings``).

    python docs/keel_sequence_study.py [--max-iter N]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from protocol_comparison import outcome  # docs/ is the script's own directory

from static_cases import bulb_keel
from static_cases.keel_sequence import optimise_in_sequence
from workbench.design import dissertation_settings

DOCS = Path(__file__).resolve().parent


def stage(result) -> dict:
    return {**outcome(result), "max_control_m": float(np.abs(result.final.k).max())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-iter", type=int, default=300, help="iterations per stage")
    args = parser.parse_args()
    t0 = time.perf_counter()
    # the dissertation's set-up, as in docs/protocol_comparison.py (whose keel row this follows)
    settings = dissertation_settings("bulb_keel")
    seq = optimise_in_sequence(
        bulb_keel.Params(**settings.case_params), gradient=settings.gradient, max_iter=args.max_iter
    )
    out = {
        "max_iter_per_stage": args.max_iter,
        "hull_fin": stage(seq.hull_fin),
        "fin_bulb": stage(seq.fin_bulb),
        "wall_s": time.perf_counter() - t0,
    }
    (DOCS / "keel_sequence.json").write_text(json.dumps(out, indent=1))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
