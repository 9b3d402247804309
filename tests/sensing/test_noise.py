"""The counter-based noise source: distributions, independence, determinism, compiled == Python reference."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from fin_env.sensing.noise import (
    CounterStream,
    fill_standard_normal,
    fill_uniform,
    raw_bits,
    standard_normal,
    uniform,
)

N = 400_000
KEYS = np.random.default_rng(2024).integers(0, 2**64, size=3, dtype=np.uint64)


def normals(key: np.uint64, n: int = N, start: float = 0.0) -> np.ndarray:
    out = np.empty(n)
    fill_standard_normal(key, start, out)
    return out


def uniforms(key: np.uint64, n: int = N, start: float = 0.0) -> np.ndarray:
    out = np.empty(n)
    fill_uniform(key, start, out)
    return out


@pytest.mark.parametrize("key", KEYS)
def test_standard_normal_moments_and_ks(key: np.uint64) -> None:
    x = normals(key)
    se = 1.0 / np.sqrt(N)
    assert abs(x.mean()) < 4.5 * se
    assert abs(x.var() - 1.0) < 4.5 * np.sqrt(2.0) * se
    assert abs(stats.skew(x)) < 4.5 * np.sqrt(6.0) * se
    assert abs(stats.kurtosis(x)) < 4.5 * np.sqrt(24.0) * se
    assert stats.kstest(x, "norm").pvalue > 1e-3


def test_standard_normal_tails() -> None:
    """The ziggurat's tail (beyond r = 3.654) and wedges: tail frequencies of N(0, 1) on 2·10⁶ draws."""
    x = np.concatenate([normals(k, 1_000_000) for k in KEYS[:2]])
    for level in (2.0, 3.0, 3.6541528853610088, 4.0):
        expected = 2.0 * stats.norm.sf(level) * x.size
        assert abs(np.sum(np.abs(x) > level) - expected) < 5.0 * np.sqrt(expected), level
    assert np.abs(x).max() > 4.5


@pytest.mark.parametrize("key", KEYS)
def test_uniform_moments_and_ks(key: np.uint64) -> None:
    u = uniforms(key)
    assert u.min() >= 0.0 and u.max() < 1.0
    se = np.sqrt(1.0 / 12.0 / N)
    assert abs(u.mean() - 0.5) < 4.5 * se
    assert abs(u.var() - 1.0 / 12.0) < 4.5 * np.sqrt(1.0 / 180.0 / N)
    assert stats.kstest(u, "uniform").pvalue > 1e-3


def test_lag_one_correlation_is_zero() -> None:
    bound = 4.5 / np.sqrt(N)
    for x in (normals(KEYS[0]), uniforms(KEYS[1])):
        assert abs(np.corrcoef(x[:-1], x[1:])[0, 1]) < bound
        assert abs(np.corrcoef(x[:-2], x[2:])[0, 1]) < bound


def test_different_keys_are_uncorrelated() -> None:
    bound = 4.5 / np.sqrt(N)
    a, b = normals(KEYS[0]), normals(KEYS[1])
    assert abs(np.corrcoef(a, b)[0, 1]) < bound
    # neighbouring keys too (a stream is a shifted SplitMix64 sequence), also at small lags
    c, d = normals(np.uint64(7)), normals(np.uint64(8))
    for lag in range(3):
        assert abs(np.corrcoef(c[lag:], d[: N - lag])[0, 1]) < bound
    assert abs(np.corrcoef(uniforms(np.uint64(7)), uniforms(np.uint64(8)))[0, 1]) < bound


def test_same_key_and_counter_same_value_in_any_order() -> None:
    key = KEYS[2]
    block = normals(key, 1000, start=500.0)
    backwards = np.array([standard_normal(key, j) for j in range(1499, 499, -1)])[::-1]
    assert block.tobytes() == backwards.tobytes()
    assert standard_normal(key, 777) == standard_normal(key, 777.0) == block[277]
    assert uniform(key, 3) == uniforms(key, 10)[3]
    assert raw_bits(key, np.uint64(5)) == raw_bits(key, np.uint64(5))
    assert standard_normal(KEYS[0], 3) != standard_normal(KEYS[1], 3)


def test_counter_stream_hands_out_the_stream_in_order() -> None:
    key = KEYS[0]
    stream = CounterStream(key)
    first = stream.standard_normal((3, 2))
    second = stream.random(4)
    assert first.shape == (3, 2) and second.shape == (4,) and stream.counter == 10
    np.testing.assert_array_equal(first.ravel(), normals(key, 6))
    np.testing.assert_array_equal(second, uniforms(key, 4, start=6.0))


SCRIPT = """
import sys
import numpy as np
from fin_env.sensing.noise import fill_standard_normal, fill_uniform
key = np.uint64(0x9E3779B97F4A7C15 ^ 12345)
x = np.empty(20000)
u = np.empty(1000)
fill_standard_normal(key, 3.0, x)
fill_uniform(key, 10**9, u)
np.save(sys.argv[1], np.concatenate([x, u]))
"""


def test_compiled_equals_python_reference(tmp_path: Path) -> None:
    results = []
    for jit in ("1", "0"):
        out = tmp_path / f"noise_{jit}.npy"
        env = dict(os.environ, FIN_ENV_JIT=jit)
        subprocess.run([sys.executable, "-W", "error", "-c", SCRIPT, str(out)], check=True, env=env, timeout=300)
        results.append(np.load(out))
    compiled, reference = results
    assert compiled.tobytes() == reference.tobytes()
    assert np.abs(compiled[:20000]).max() > 3.6541528853610088  # the tail branch was exercised
