"""fin_env.seeding: the episode generators equal NumPy's own ``spawn(1)[0]``, state for state and draw for draw."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest
from gymnasium.utils import seeding

from fin_env.seeding import ChildGenerators, uniform

SEEDS = [0, 1, 7, 12345, 2**32 - 1, 2**32, 2**40 + 7, 2**64 + 5, 2**128 + 3, None]


def twin_of(parent: np.random.Generator) -> np.random.Generator:
    """An independent generator over the same SeedSequence (its spawn counter included)."""
    return np.random.Generator(np.random.PCG64(parent.bit_generator.seed_seq))


@pytest.mark.parametrize("seed", SEEDS, ids=[f"seed={s}" for s in SEEDS])
def test_children_equal_numpy_spawn(seed: int | None) -> None:
    parent, _ = seeding.np_random(seed)
    numpy_side = twin_of(parent)
    children = ChildGenerators(parent)
    for _ in range(6):
        ours, theirs = children.next(), numpy_side.spawn(1)[0]
        assert ours.bit_generator.state == theirs.bit_generator.state
        np.testing.assert_array_equal(ours.random(5), theirs.random(5))  # and the draws that follow


def test_children_of_a_spawned_parent_of_a_sequence_seed_and_after_earlier_spawns() -> None:
    spawned = np.random.default_rng(99).spawn(3)[2]  # a parent with a spawn key of its own
    listed = np.random.default_rng([3, 1, 4, 1, 5])  # entropy given as a sequence
    used = np.random.default_rng(5)
    used.spawn(4)  # its SeedSequence has handed out 4 children already
    for parent in (spawned, listed, used):
        numpy_side = twin_of(parent)
        children = ChildGenerators(parent)
        for _ in range(3):
            assert children.next().bit_generator.state == numpy_side.spawn(1)[0].bit_generator.state
    far = ChildGenerators(np.random.default_rng(8))
    far._next_child = 2**32 + 1  # an index of two words (more episodes than any run has)
    expected = np.random.Generator(
        np.random.PCG64(
            np.random.SeedSequence(np.random.default_rng(8).bit_generator.seed_seq.entropy, spawn_key=(2**32 + 1,))
        )
    )
    assert far.next().bit_generator.state == expected.bit_generator.state


def test_children_need_a_pcg64_seeded_from_a_seed_sequence() -> None:
    with pytest.raises(TypeError, match="PCG64"):
        ChildGenerators(np.random.Generator(np.random.MT19937(0)))


def test_the_python_reference_gives_the_same_children() -> None:
    """With ``FIN_ENV_JIT=0`` the hash runs as plain Python on Python ints: the same states."""
    script = (
        "import numpy as np\n"
        "from fin_env.seeding import ChildGenerators\n"
        "c = ChildGenerators(np.random.default_rng(2**70 + 9))\n"
        "print([c.next().bit_generator.state['state']['state'] for _ in range(3)])\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", script],
        env={**os.environ, "FIN_ENV_JIT": "0"},
        capture_output=True,
        text=True,
        check=True,
    )
    numpy_side = np.random.default_rng(2**70 + 9)
    assert out.stdout.strip() == str([numpy_side.spawn(1)[0].bit_generator.state["state"]["state"] for _ in range(3)])


def test_uniform_is_numpys_scalar_uniform_bit_for_bit() -> None:
    ours, numpys = np.random.default_rng(11), np.random.default_rng(11)
    bounds = [(-math.pi, math.pi), (-math.radians(20.0), math.radians(20.0)), (0.15, 0.25), (-5.0, 5.0), (2.0, 2.0)]
    for k in range(20_000):
        low, high = bounds[k % len(bounds)]
        assert uniform(ours, low, high) == float(numpys.uniform(low, high))
    assert ours.bit_generator.state == numpys.bit_generator.state
