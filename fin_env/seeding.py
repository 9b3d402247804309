"""Episode generators: ``rng.spawn(1)[0]`` of a sub-env's generator, bit for bit, at a fraction of its cost.

Every episode of a FinUUV env draws from a fresh child of the env's generator (``FinUUVEnv.reset``: one child per
episode, so how much one episode draws does not shift the next). NumPy builds that child through a new
``SeedSequence`` and a seeded ``PCG64``: about 11 µs, a third of a vector env's reset row. ``ChildGenerators`` gives
the same children, the same PCG64 states, from NumPy's documented algorithms (``numpy.random.SeedSequence``,
O'Neill's seed_seq hash; ``PCG64``'s seeding from four words of ``generate_state``), with the hashing compiled and
one ``Generator`` reused per sub-env: only its state is set. Tests compare every state with NumPy's own spawn.
``uniform`` is an episode's scalar uniform draw, bit for bit, without NumPy's broadcasting machinery.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fin_env._compile import jit

__all__ = ["ChildGenerators", "child_state_words", "uniform"]

# numpy/random/bit_generator.pyx (SeedSequence): the hash constants, all uint32
_INIT_A = 0x43B0D7E5
_MULT_A = 0x931E8875
_INIT_B = 0x8B51F9DD
_MULT_B = 0x58F38DED
_MIX_MULT_L = 0xCA01F9DD
_MIX_MULT_R = 0x4973F715
_XSHIFT = 16
_M32 = 0xFFFFFFFF
_PCG_MULT = (2549297995355413924 << 64) + 4865540595714422341  # PCG_DEFAULT_MULTIPLIER_128
_M128 = (1 << 128) - 1


@jit
def _hashmix(value: int, hash_const: int, mult: int) -> tuple[int, int]:
    """SeedSequence's ``hashmix``: (hashed value, next hash constant), all uint32 held in int64."""
    value ^= hash_const
    hash_const = (hash_const * mult) & _M32
    value = (value * hash_const) & _M32
    return value ^ (value >> _XSHIFT), hash_const


@jit
def _mix(x: int, y: int) -> int:
    """SeedSequence's ``mix`` of two uint32 words."""
    mixed = (_MIX_MULT_L * x - _MIX_MULT_R * y) & _M32
    return mixed ^ (mixed >> _XSHIFT)


@jit
def child_state_words(entropy: np.ndarray, pool_size: int, n_words: int, out: np.ndarray) -> None:
    """``SeedSequence.generate_state``'s first ``n_words`` uint32 words for the assembled ``entropy`` (int64 array).

    ``entropy`` holds the run entropy (padded to ``pool_size`` words when there is a spawn key) followed by the spawn
    key's words, as ``SeedSequence.get_assembled_entropy`` returns them; ``out`` (int64, ≥ ``n_words``) receives the
    words. Arithmetic is on int64 holding uint32 values, masked after every product.
    """
    pool = np.empty(pool_size, dtype=np.int64)
    hash_const = _INIT_A
    n = entropy.shape[0]
    for i in range(pool_size):  # mix_entropy: the entropy up to the pool size, then the hash run out
        pool[i], hash_const = _hashmix(int(entropy[i]) if i < n else 0, hash_const, _MULT_A)
    for i_src in range(pool_size):  # every word into every other
        for i_dst in range(pool_size):
            if i_src != i_dst:
                value, hash_const = _hashmix(int(pool[i_src]), hash_const, _MULT_A)
                pool[i_dst] = _mix(int(pool[i_dst]), value)
    for i_src in range(pool_size, n):  # the remaining entropy into every pool word
        for i_dst in range(pool_size):
            value, hash_const = _hashmix(int(entropy[i_src]), hash_const, _MULT_A)
            pool[i_dst] = _mix(int(pool[i_dst]), value)
    hash_const = _INIT_B
    for i in range(n_words):  # generate_state, cycling over the pool
        out[i], hash_const = _hashmix(int(pool[i % pool_size]), hash_const, _MULT_B)


def _uint32_words(value: Any) -> list[int]:
    """``SeedSequence``'s coercion of an entropy or spawn-key value to uint32 words (least significant first)."""
    if isinstance(value, int | np.integer):
        n = int(value)
        if n < 0:
            raise ValueError(f"expected a non-negative integer, got {n}")
        words = [] if n else [0]
        while n > 0:
            words.append(n & _M32)
            n >>= 32
        return words
    if isinstance(value, np.ndarray) and value.dtype == np.uint32:
        return [int(v) for v in value]
    return [w for v in value for w in _uint32_words(v)]


class ChildGenerators:
    """The successive ``parent.spawn(1)[0]`` of a generator seeded from a ``SeedSequence``, as one reused object.

    ``next()`` returns the next child, the same stream as ``parent.spawn(1)[0]`` would give at that point; the
    returned ``Generator`` is the same object every time (its state set anew), so a child must be used up before
    the next one is asked for. The parent's own ``SeedSequence`` is not advanced: take every child from here.

    Args:
        parent: a ``numpy.random.Generator`` over ``PCG64`` seeded from a ``SeedSequence`` (``default_rng`` or
            ``gymnasium.utils.seeding.np_random``).
    """

    def __init__(self, parent: np.random.Generator) -> None:
        bit_generator = parent.bit_generator
        if not isinstance(bit_generator, np.random.PCG64):
            raise TypeError(f"ChildGenerators needs a PCG64 generator, got {type(bit_generator).__name__}")
        seq = bit_generator.seed_seq
        if not isinstance(seq, np.random.SeedSequence):
            raise TypeError("ChildGenerators needs a generator seeded from a numpy.random.SeedSequence")
        run = _uint32_words(seq.entropy)
        run += [0] * max(0, seq.pool_size - len(run))  # a child always has a spawn key: the run entropy is padded
        self._prefix = run + _uint32_words(seq.spawn_key)
        self._entropy = np.array([*self._prefix, 0], dtype=np.int64)  # the last word: the child's index
        self._pool_size = int(seq.pool_size)
        self._next_child = int(seq.n_children_spawned)
        self._words = np.empty(8, dtype=np.int64)
        self._child = np.random.Generator(np.random.PCG64(0))
        self._bit_generator = self._child.bit_generator
        self._inner = {"state": 0, "inc": 0}
        self._state = {"bit_generator": "PCG64", "state": self._inner, "has_uint32": 0, "uinteger": 0}

    def next(self) -> np.random.Generator:
        """The next child generator (the one ``parent.spawn(1)[0]`` would return now)."""
        index = self._next_child
        self._next_child = index + 1
        entropy = self._entropy
        if index <= _M32:
            entropy[-1] = index
        else:  # an index of more than one word (after 2³² episodes)
            entropy = np.array(self._prefix + _uint32_words(index), dtype=np.int64)
        child_state_words(entropy, self._pool_size, 8, self._words)
        w0, w1, w2, w3, w4, w5, w6, w7 = self._words.tolist()
        # PCG64's seeding from generate_state(4, uint64): seed = (u64[0], u64[1]), sequence = (u64[2], u64[3]) as
        # (high, low) pairs; pcg_setseq_128_srandom_r: inc = 2·sequence + 1, state = (inc + seed)·MULT + inc
        inc = ((((w5 << 96) | (w4 << 64) | (w7 << 32) | w6) << 1) | 1) & _M128
        seed = (w1 << 96) | (w0 << 64) | (w3 << 32) | w2
        self._inner["state"] = ((inc + seed) * _PCG_MULT + inc) & _M128
        self._inner["inc"] = inc
        self._bit_generator.state = self._state
        return self._child


def uniform(rng: np.random.Generator, low: float, high: float) -> float:
    """``float(rng.uniform(low, high))`` for scalar bounds, bit for bit: low + (high − low)·``rng.random()``.

    NumPy's ``uniform`` computes exactly that (the range high − low times the generator's next double, plus low),
    but a scalar call still goes through its broadcasting machinery: 1.2–2.3 µs a draw against 0.36 µs. The tasks
    draw three or four at every episode reset, once per vehicle in a vector env.
    """
    return low + (high - low) * rng.random()
