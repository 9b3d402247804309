"""Counter-based random numbers for the sensor noise: value j of a stream is a pure function of (key, j).

A stream is a uint64 ``key``; its value number ``counter`` is computed from (key, counter) alone, so draws are
reproducible, independent of the order they are made in, and can be made in parallel (one stream per sensor and
vehicle, the counter carried in the vehicle's state row).

**Bits.** ``raw_bits(key, position)`` is SplitMix64 (Steele, Lea & Flood, "Fast splittable pseudorandom number
generators", OOPSLA 2014) used in its natural counter form: the generator's state after ``position + 1`` steps from
seed ``key`` is ``key + (position + 1)·γ`` (γ = 0x9E3779B97F4A7C15, the golden-ratio Weyl increment), and the
output is Stafford's "variant 13" 64-bit finaliser of that state. Consecutive positions of one key are therefore
exactly the SplitMix64 sequence seeded with ``key`` (the generator behind Java's ``SplittableRandom``), which
passes TestU01 BigCrush. Two keys give the same sequence at an offset of (k₂ − k₁)·γ⁻¹ mod 2⁶⁴ positions, a
pseudo-random 64-bit offset for keys drawn from a ``numpy.random.Generator``: two streams of L values overlap with
probability ≈ 2L/2⁶⁴ (10⁻⁹ for L = 10¹⁰, i.e. 10⁸ fin cycles of one sensor), and disjoint stretches of a
BigCrush-clean sequence are as good as independent for sensor noise.

**Uniform.** ``uniform(key, j)``: the top 53 bits of ``raw_bits(key, j)`` times 2⁻⁵³, in [0, 1) like
``Generator.random``.

**Normal.** ``standard_normal(key, j)``: the Marsaglia-Tsang ziggurat (256 layers, r = 3.6541528853610088,
v = 4.92867323399e-3, the usual 256-layer constants; tables built at import), with Marsaglia's exact tail
method beyond r. It is exact: the only approximations are the 53-bit uniforms and the double-precision tables. The
first attempt of value j reads the 64-bit word at position j (8 bits layer, 1 bit sign, 53 bits abscissa) and is
accepted with probability ≈ 0.988; any further words it needs (the wedge test, a retry, the tail) are read at the
deterministic sub-positions j + s·2⁴⁸, s = 1, 2, …, so value j never touches another value's words as long as
j < 2⁴⁸ and s < 2¹⁶ (a retry is needed with probability ≈ 0.012, 2¹⁶ of them never happen).

Every function is written once in the numba subset; with ``FIN_ENV_JIT=0`` it runs as plain Python on Python ints
(masked to 64 bits), giving the same values bit for bit. ``CounterStream`` hands out a stream's values through the
``Generator`` methods the per-sensor reference models call (``standard_normal(shape)``, ``random(shape)``).
"""

from __future__ import annotations

import math
from typing import Any, TypeAlias

import numpy as np

from fin_env._compile import JIT_ENABLED, jit

__all__ = [
    "CounterStream",
    "Key",
    "NoiseSource",
    "fill_standard_normal",
    "fill_standard_normal_at",
    "fill_uniform",
    "raw_bits",
    "standard_normal",
    "uniform",
]

Key: TypeAlias = "int | np.uint64"  # a stream key (uint64)

# uint64 arithmetic: numpy's uint64 in the compiled path (wraps), masked Python ints in the reference
_u64: Any = np.uint64 if JIT_ENABLED else int
_i64: Any = np.int64 if JIT_ENABLED else int  # int64 ↔ float conversions are single instructions, uint64 ones are not
_MASK = _u64(0xFFFFFFFFFFFFFFFF)
_GAMMA = _u64(0x9E3779B97F4A7C15)
_M1 = _u64(0xBF58476D1CE4E5B9)
_M2 = _u64(0x94D049BB133111EB)
_ONE = _u64(1)
_S30, _S27, _S31, _S11, _S8, _S48 = _u64(30), _u64(27), _u64(31), _u64(11), _u64(8), _u64(48)
_LOW8 = _u64(0xFF)
_TWO_M53 = 2.0**-53

# ---------------------------------------------------------------------------------------------------------------------
# ziggurat tables (Marsaglia & Tsang 2000, 256 layers): layer 0 is the base strip with the tail, layer i ≥ 1 spans
# y ∈ [f(x_{i−1}), f(x_i)] with width x_{i−1}; every layer has area v.

_ZIG_R = 3.6541528853610088
_ZIG_V = 4.92867323399e-3


def _ziggurat_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(scale, inner, fy), each (256,): abscissa per 53-bit integer, inner (always accepted) bound, f at the edge."""
    f = lambda x: math.exp(-0.5 * x * x)  # noqa: E731
    x = np.zeros(256)
    fy = np.zeros(256)
    x[0] = _ZIG_R
    fy[0] = f(_ZIG_R)
    for i in range(1, 255):
        fy[i] = fy[i - 1] + _ZIG_V / x[i - 1]
        x[i] = math.sqrt(-2.0 * math.log(fy[i]))
    x[255], fy[255] = 0.0, 1.0  # the top layer: its area x₂₅₄·(1 − f(x₂₅₄)) equals v to ~1e-9
    width = np.empty(256)
    width[0] = _ZIG_V / fy[0]  # the base strip's pseudo-width: rectangle plus tail mass
    width[1:] = x[:255]
    return width * _TWO_M53, x.copy(), fy


_ZIG_SCALE, _ZIG_INNER, _ZIG_FY = _ziggurat_tables()


@jit
def raw_bits(key: Key, position: Key) -> int:
    """The 64-bit word at ``position`` of stream ``key``: SplitMix64's output number ``position`` (both uint64)."""
    z = (_u64(key) + (_u64(position) + _ONE) * _GAMMA) & _MASK
    z = ((z ^ (z >> _S30)) * _M1) & _MASK
    z = ((z ^ (z >> _S27)) * _M2) & _MASK
    return z ^ (z >> _S31)


@jit
def _unit(word: int) -> float:
    """The top 53 bits of a word as a float in [0, 1)."""
    return float(_i64(word >> _S11)) * _TWO_M53


@jit
def uniform(key: Key, counter: float) -> float:
    """Value ``counter`` of stream ``key`` as a uniform in [0, 1).

    Args:
        key: the stream (uint64).
        counter: the position in the stream, a whole number in [0, 2⁴⁸) (int or float).

    Returns:
        The uniform variate.
    """
    return _unit(raw_bits(key, _u64(_i64(counter))))


@jit
def _normal_slow(key: Key, base: int, word: int) -> float:
    """The ziggurat after its first word missed the inner rectangle: wedge test, tail, retries at sub-positions."""
    sub = _ONE
    while True:
        idx = int(word & _LOW8)
        x = float(_i64(word >> _S11)) * _ZIG_SCALE[idx]
        negative = ((word >> _S8) & _ONE) == _ONE
        if x < _ZIG_INNER[idx]:
            return -x if negative else x
        if idx == 0:  # the tail beyond r (Marsaglia 1964)
            while True:
                u1 = 1.0 - _unit(raw_bits(key, base + (sub << _S48)))
                u2 = 1.0 - _unit(raw_bits(key, base + ((sub + _ONE) << _S48)))
                sub += _u64(2)
                xx = -math.log(u1) / _ZIG_R
                yy = -math.log(u2)
                if yy + yy > xx * xx:
                    return -(_ZIG_R + xx) if negative else _ZIG_R + xx
        u = _unit(raw_bits(key, base + (sub << _S48)))
        sub += _ONE
        if _ZIG_FY[idx - 1] + u * (_ZIG_FY[idx] - _ZIG_FY[idx - 1]) < math.exp(-0.5 * x * x):
            return -x if negative else x
        word = raw_bits(key, base + (sub << _S48))
        sub += _ONE


@jit
def standard_normal(key: Key, counter: float) -> float:
    """Value ``counter`` of stream ``key`` as a standard normal variate (exact ziggurat, see the module docstring).

    Args:
        key: the stream (uint64).
        counter: the position in the stream, a whole number in [0, 2⁴⁸) (int or float).

    Returns:
        The N(0, 1) variate.
    """
    base = _u64(_i64(counter))
    word = raw_bits(key, base)
    idx = int(word & _LOW8)
    x = float(_i64(word >> _S11)) * _ZIG_SCALE[idx]
    if x < _ZIG_INNER[idx]:  # ≈ 98.8 %: inside the layer's inner rectangle
        return -x if ((word >> _S8) & _ONE) == _ONE else x
    return _normal_slow(key, base, word)


@jit
def fill_standard_normal(key: Key, start: float, out: np.ndarray) -> None:
    """Values ``start``, ``start`` + 1, … of stream ``key`` as standard normals into the 1-D array ``out``.

    The same values as ``standard_normal`` one at a time, in two passes: every value's first word and inner-rectangle
    test with no call or branch (the values overlap in the CPU), NaN marking the ≈ 1.2 % that miss, then
    ``standard_normal`` for those. About 0.7× the time of the one-at-a-time loop.
    """
    fill_standard_normal_at(key, start, out, 0, out.shape[0])


@jit
def fill_standard_normal_at(key: Key, start: float, out: np.ndarray, first: int, n: int) -> None:
    """``fill_standard_normal`` of ``n`` values into ``out[first : first + n]``, for compiled callers' scratch.

    A slice of ``out`` would be a new view, whose reference counting costs two atomic updates per call.
    """
    base = _u64(_i64(start))
    for i in range(n):
        word = raw_bits(key, base + _u64(i))
        idx = word & _LOW8
        x = float(_i64(word >> _S11)) * _ZIG_SCALE[idx]
        signed = -x if ((word >> _S8) & _ONE) == _ONE else x
        out[first + i] = signed if x < _ZIG_INNER[idx] else math.nan
    for i in range(n):
        if math.isnan(out[first + i]):
            out[first + i] = standard_normal(key, start + i)


@jit
def fill_uniform(key: Key, start: float, out: np.ndarray) -> None:
    """Values ``start``, ``start`` + 1, … of stream ``key`` as uniforms in [0, 1) into the 1-D array ``out``."""
    for i in range(out.shape[0]):
        out[i] = uniform(key, start + i)


class CounterStream:
    """A stream (key, counter) behind the two ``numpy.random.Generator`` methods the sensor reference models call.

    Every call hands out the next values of the stream in row-major order and advances ``counter``, so a reference
    model driven by it sees exactly the values the fused sensor kernel draws at the same counters.

    Args:
        key: the stream's key (uint64).
        counter: the position of the next value.
    """

    def __init__(self, key: Key, counter: int = 0) -> None:
        self.key = _u64(int(key))
        self.counter = int(counter)

    def _take(self, size: int | tuple[int, ...] | None, fill: object) -> np.ndarray:
        shape = () if size is None else (size,) if isinstance(size, int) else tuple(size)
        out = np.empty(int(np.prod(shape)))
        fill(self.key, float(self.counter), out)  # type: ignore[operator]
        self.counter += out.shape[0]
        return out.reshape(shape)

    def standard_normal(self, size: int | tuple[int, ...] | None = None) -> np.ndarray:
        """The next ``prod(size)`` values as standard normals, shape ``size``."""
        return self._take(size, fill_standard_normal)

    def random(self, size: int | tuple[int, ...] | None = None) -> np.ndarray:
        """The next ``prod(size)`` values as uniforms in [0, 1), shape ``size``."""
        return self._take(size, fill_uniform)


NoiseSource: TypeAlias = "np.random.Generator | CounterStream"  # what the sensor reference models draw from
