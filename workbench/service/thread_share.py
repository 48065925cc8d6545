"""A Dask worker's share of the cores for numba, applied where the worker runs a task.

``sweep.worker_environment`` gives each local worker process ``NUMBA_NUM_THREADS`` = its share.
The nanny sets that environment inside the new process, after Python's ``spawn`` bootstrap
has re-imported the parent's main module. When that module imports numba (a script such as
docs/sweep_studies.py that imports the solver at its top), numba has already sized its thread
pool to every core, and the first kernel the worker then compiles re-reads the environment,
finds another NUMBA_NUM_THREADS and raises "Cannot set NUMBA_NUM_THREADS to a different value
once the threads have been launched" (seen: every member of a study failed so).

So each task calls :func:`use_thread_share` first: it puts back the pool size numba started with
(numba then compiles in peace) and limits the threads this task uses to the share with
``numba.set_num_threads``, which is what the variable was for.
"""

from __future__ import annotations

import os


def use_thread_share() -> int:
    """Run this thread's numba kernels on the worker's share of the cores; the share used."""
    import numba

    pool = int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
    try:
        share = int(os.environ.get("NUMBA_NUM_THREADS", pool))
    except ValueError:
        share = pool
    if share != pool:
        os.environ["NUMBA_NUM_THREADS"] = str(pool)  # what the pool was launched with
    share = max(1, min(share, pool))
    numba.set_num_threads(share)
    return share
