"""fin_env._compile: parallel kernels have a serial twin that threads_for picks for small batches; borrowed views."""

from __future__ import annotations

import numpy as np
import pytest

from fin_env._compile import (
    JIT_ENABLED,
    SERIAL_BELOW,
    ParallelKernel,
    borrow,
    jit,
    prange,
    retain,
    row_view,
    threads_for,
)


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


@jit
def _through_borrowed_views(a: np.ndarray, b: np.ndarray, i: int) -> tuple[float, float]:
    """Writes through ``row_view(a, i)`` and ``borrow`` of a scratch array; returns what it read back."""
    r = row_view(a, i)
    for k in range(r.shape[0]):
        r[k] = 10.0 * i + k
    owner = np.zeros(4)
    scratch = borrow(owner)
    scratch[1] = 2.5
    inner = row_view(b, 1)  # a row of a 3-D, strided array: a strided 2-D view
    total = 0.0
    for j in range(inner.shape[0]):
        for k in range(inner.shape[1]):
            total += inner[j, k]
    value = owner[1] + scratch[1]
    retain(owner)
    return value, total


@pytest.mark.parametrize("index", [0, 2])
def test_borrowed_views_read_and_write_the_arrays_they_view(index: int) -> None:
    a = np.zeros((3, 5))
    b = np.arange(24.0).reshape(2, 3, 4).transpose(0, 2, 1)  # not C-contiguous
    value, total = _through_borrowed_views(a, b, index)
    np.testing.assert_array_equal(a[index], 10.0 * index + np.arange(5.0))
    assert np.count_nonzero(a) == (5 if index else 4)  # the other rows untouched (row 0 starts with a 0)
    assert value == 5.0
    assert total == b[1].sum()
