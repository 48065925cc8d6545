"""A worker whose numba pool was sized before its thread share was set still compiles and runs
on its share (workbench/service/thread_share.py). Reference: numba's own refusal, "Cannot set
NUMBA_NUM_THREADS to a different value once the threads have been launched", which a kernel
compiled after the share appeared raised in every member of a study before the fix."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent(
    """
    import os
    import numba
    import numpy as np

    @numba.njit(parallel=True, cache=False)
    def launch(x):
        s = 0.0
        for i in numba.prange(len(x)):
            s += x[i]
        return s

    launch(np.ones(1000))  # the pool is launched at its full size
    os.environ["NUMBA_NUM_THREADS"] = "1"  # the share, set after numba started (as the nanny does)
    {fix}

    @numba.njit(cache=False)
    def compiled_later(x):
        return x + 1.0

    print(compiled_later(1.0), numba.get_num_threads())
    """
)


def _run(fix: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_NUM_THREADS"}
    code = SCRIPT.format(fix=fix)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="needs a numba pool of more than one thread")
def test_a_share_set_after_numba_started_compiles_and_runs_on_the_share():
    without = _run("")
    assert without.returncode != 0 and "Cannot set NUMBA_NUM_THREADS" in without.stderr
    fixed = _run("from workbench.service.thread_share import use_thread_share; use_thread_share()")
    assert fixed.returncode == 0, fixed.stderr
    assert fixed.stdout.split() == ["2.0", "1"]
