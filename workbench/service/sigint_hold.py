"""Ctrl-C held while the sweep client writes one message to the run store.

Why: the client's main thread writes every iterate a member sends (its per-panel fields as a
compressed .npz blob). A KeyboardInterrupt raised inside numpy's zip writer leaves the zip
handle open, and closing it raises ``ValueError: Can't close the ZIP file while there is an
open writing handle`` instead: Ctrl-C then ended the sweep as an error (exit 2) with the
record half-written, rather than as a clean cancel (exit 130) with the record kept. Holding
SIGINT for the few milliseconds of one write, and acting on it right after, keeps both.

A Python-level handler, not a blocked signal mask: a process-directed SIGINT goes to any
thread that does not block it (the Dask client and the BLAS pools have several), and
Python runs its handlers in the main thread whichever thread received the signal.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator


@contextlib.contextmanager
def sigint_held() -> Iterator[None]:
    """Within the block a SIGINT is only noted; on leaving, it is raised again, so that the
    handler installed before (Python's default raises KeyboardInterrupt; a library's may do
    otherwise) sees it as if it had just arrived. Signal handlers can only be set from the
    main thread, so elsewhere this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    noted: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: noted.append(signum))
    try:
        yield
    finally:
        # a handler installed outside Python reads back as None: SIG_DFL is the closest
        signal.signal(signal.SIGINT, signal.SIG_DFL if previous is None else previous)
        if noted:
            signal.raise_signal(signal.SIGINT)
