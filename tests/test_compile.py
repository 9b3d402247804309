"""fin_env._compile: parallel kernels have a serial twin that threads_for picks for small batches."""

from __future__ import annotations

import numpy as np
import pytest

from fin_env._compile import JIT_ENABLED, SERIAL_BELOW, ParallelKernel, prange, threads_for


def _square_rows(x: np.ndarray, out: np.ndarray) -> None:
    for v in prange(x.shape[0]):
        out[v] = x[v] * x[v] + 1.0


@pytest.mark.skipif(not JIT_ENABLED, reason="the Python reference has no compiled twins")
def test_threads_for_runs_the_serial_twin_of_small_batches_and_the_parallel_kernel_of_large_ones() -> None:
    kernel = ParallelKernel(_square_rows, {"nogil": True, "error_model": "numpy"})
    assert kernel.__name__ == "_square_rows" and kernel.__doc__ == _square_rows.__doc__
    assert kernel.serial.py_func.__qualname__.endswith("__serial")  # its own on-disk cache entry
    small, large = np.arange(8.0), np.arange(float(SERIAL_BELOW))
    with threads_for(small.size):
        out_small = np.empty_like(small)
        kernel(small, out_small)
    assert kernel.serial.signatures and not kernel.parallel.signatures
    with threads_for(large.size):
        out_large = np.empty_like(large)
        kernel(large, out_large)
    assert kernel.parallel.signatures
    np.testing.assert_array_equal(out_small, small * small + 1.0)
    np.testing.assert_array_equal(out_large, large * large + 1.0)
    serial_out = np.empty_like(large)
    kernel.serial(large, serial_out)
    np.testing.assert_array_equal(serial_out, out_large)


@pytest.mark.skipif(not JIT_ENABLED, reason="the Python reference has no compiled twins")
def test_threads_for_nests_and_restores() -> None:
    from fin_env import _compile

    assert not _compile._SERIAL.active
    with threads_for(4):
        assert _compile._SERIAL.active
        with threads_for(4):
            assert _compile._SERIAL.active
        assert _compile._SERIAL.active  # the inner exit leaves the outer batch serial
        with threads_for(SERIAL_BELOW):
            assert _compile._SERIAL.active  # a large batch inside a small one stays on this thread
    assert not _compile._SERIAL.active
