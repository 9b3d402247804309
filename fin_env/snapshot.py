"""Snapshots: the plain, versioned state of an episode, and the helpers every stateful piece builds its own with.

``FinUUVEnv.get_state()`` returns a dict of NumPy arrays and plain Python values (no pickled code, no objects of
ours) from which ``set_state`` continues the episode bit for bit; ``copy.deepcopy`` and ``pickle`` of an env go
through the same pair (``FinUUVEnv.__getstate__``), and so do the native vector env's. Each stateful object (plant,
sensor suite, attitude estimator, dead reckoning, …) names the attributes that carry its state and snapshots them
with ``capture`` / ``restore``; ``restore`` writes an array back *into* the array already there when shape and dtype
agree, so the views and the argument tuples compiled kernels hold onto keep pointing at live data.

Random streams are saved as ``Generator.bit_generator.state`` dicts plus the fields of the generator's
``SeedSequence`` (``spawn`` depends on its ``n_children_spawned``), so a restored env also starts the same next
episode.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from fin_env.config import ConfigError

__all__ = [
    "FORMAT_VERSION",
    "SnapshotError",
    "capture",
    "check_header",
    "generator_from_state",
    "generator_state",
    "plain",
    "restore",
]

FORMAT_VERSION = 1


class SnapshotError(ConfigError):
    """A snapshot that does not fit the object it is restored into (another vehicle, task or format version)."""


def plain(value: Any, arrays_as_lists: bool = False) -> Any:
    """A copy of ``value`` made of NumPy arrays and plain Python values only (tuples become lists).

    ``arrays_as_lists``: arrays become (nested) lists too, so the copy is JSON-ready.
    """
    if isinstance(value, np.ndarray):
        return value.tolist() if arrays_as_lists else value.copy()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Mapping):
        return {str(k): plain(v, arrays_as_lists) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v, arrays_as_lists) for v in value]
    if value is None or isinstance(value, bool | int | float | str):
        return value
    raise TypeError(f"snapshot: {type(value).__name__} is not a plain value")


def capture(obj: Any, names: Iterable[str]) -> dict[str, Any]:
    """The named attributes of ``obj`` as plain copies (``plain``)."""
    return {name: plain(getattr(obj, name)) for name in names}


def restore(obj: Any, state: Mapping[str, Any], names: Iterable[str]) -> None:
    """Set the named attributes of ``obj`` from ``state``; arrays of the same shape and dtype are written in place."""
    for name in names:
        value = state[name]
        current = getattr(obj, name, None)
        if isinstance(value, np.ndarray):
            if isinstance(current, np.ndarray) and current.shape == value.shape and current.dtype == value.dtype:
                current[...] = value
            else:
                setattr(obj, name, value.copy())
        else:
            setattr(obj, name, value)


def generator_state(rng: np.random.Generator) -> dict[str, Any]:
    """A generator as plain data: its bit generator's ``state`` dict and its ``SeedSequence``'s fields."""
    bit_generator = rng.bit_generator
    seq = bit_generator.seed_seq
    out: dict[str, Any] = {"bit_generator": plain(bit_generator.state), "seed_seq": None}
    if isinstance(seq, np.random.SeedSequence):
        entropy = seq.entropy
        out["seed_seq"] = {
            "entropy": plain(entropy),
            "spawn_key": list(seq.spawn_key),
            "pool_size": seq.pool_size,
            "n_children_spawned": seq.n_children_spawned,
        }
    return out


def generator_from_state(state: Mapping[str, Any]) -> np.random.Generator:
    """The generator ``generator_state`` described: the same next draws and the same next ``spawn``."""
    bit_state = state["bit_generator"]
    cls = getattr(np.random, str(bit_state["bit_generator"]), None)
    if not (isinstance(cls, type) and issubclass(cls, np.random.BitGenerator)):
        raise SnapshotError(f"snapshot: unknown bit generator {bit_state['bit_generator']!r}")
    seq_fields = state.get("seed_seq")
    if seq_fields is None:
        bit_generator = cls()
    else:
        entropy = seq_fields["entropy"]
        seq = np.random.SeedSequence(
            entropy if not isinstance(entropy, list) else [int(e) for e in entropy],
            spawn_key=tuple(int(k) for k in seq_fields["spawn_key"]),
            pool_size=int(seq_fields["pool_size"]),
            n_children_spawned=int(seq_fields["n_children_spawned"]),
        )
        bit_generator = cls(seq)
    bit_generator.state = dict(bit_state)
    return np.random.Generator(bit_generator)


def check_header(state: Mapping[str, Any], expected: Mapping[str, Any], what: str) -> None:
    """Raise ``SnapshotError`` naming every header field of ``state`` that differs from ``expected``.

    Args:
        state: the snapshot.
        expected: the header fields the receiving object would write (format version, task, vehicle, …).
        what: the receiving object, for the message (e.g. ``"StraightEnv.set_state"``).
    """
    if not isinstance(state, Mapping):
        raise SnapshotError(f"{what}: a snapshot is the dict get_state() returns, got {type(state).__name__}")
    differ = [
        f"{key} = {state.get(key, '<missing>')!r} (this env: {value!r})"
        for key, value in expected.items()
        if state.get(key) != value
    ]
    if differ:
        raise SnapshotError(f"{what}: the snapshot does not fit: " + "; ".join(differ))
