"""Ctrl-C held during one store write (workbench/service/sigint_hold.py): the write completes
and the KeyboardInterrupt comes right after it. Without the hold, the interrupt inside numpy's
zip writer surfaced as ``ValueError: Can't close the ZIP file ...`` (seen in the sweep's
Ctrl-C test under load)."""

from __future__ import annotations

import io
import os
import signal

import numpy as np
import pytest

from workbench.service.sigint_hold import sigint_held


@pytest.fixture
def default_handler():
    """Python's own SIGINT handler for the test (an earlier test may have installed another)."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)


def test_a_ctrl_c_inside_the_block_is_delivered_after_the_write_completes(default_handler):
    written = {}
    with pytest.raises(KeyboardInterrupt):
        with sigint_held():
            os.kill(os.getpid(), signal.SIGINT)  # pending, not raised here
            buf = io.BytesIO()
            np.savez_compressed(buf, cp=np.arange(1000.0))
            written["blob"] = buf.getvalue()
    with np.load(io.BytesIO(written["blob"])) as data:  # the record is whole
        np.testing.assert_array_equal(data["cp"], np.arange(1000.0))
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
