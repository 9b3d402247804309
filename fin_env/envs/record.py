"""Recorded episodes: ``RecordEpisode`` writes each finished episode to one self-describing ``.npz`` file.

A recording holds everything needed to fly the episode again and to check it: a JSON header (file format and
version, the fin-env version, the environment ID and its time limit, every constructor argument resolved to plain
data — the full vehicle, observation and action modes, the degradation spec, the INS configuration, the reward
weights —, the reset seed and options, and, for a reset without a seed, the generator state it started from), the
episode's degradation as ``info["degradation"]`` reports it, every action, and per step the observation, reward,
flags, true and estimated navigation rows (``fin_env.sensing.estimate``'s ``NAV_*`` columns) and the info dict
(JSON, whose floats round-trip exactly). ``fin_env.envs.replay`` re-simulates a recording and compares it bit for
bit. Arrays are stored without pickling: ``np.load(path, allow_pickle=False)`` reads a recording.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

import fin_env
from fin_env.config import ConfigError
from fin_env.envs.base import FinUUVEnv
from fin_env.snapshot import generator_state, plain

__all__ = ["RECORDING_FORMAT", "RECORDING_VERSION", "Recording", "RecordEpisode", "read_recording", "to_json"]

RECORDING_FORMAT = "fin-env-episode"
RECORDING_VERSION = 1
ARRAYS = ("actions", "observations", "rewards", "terminated", "truncated", "truth", "estimate")
HEADER_KEYS = ("format", "format_version", "fin_env_version", "env_id", "max_episode_steps", "env_kwargs", "seed")


def to_json(value: Any) -> Any:
    """``value`` (an info dict, options, …) as JSON-ready Python values: arrays become lists, NumPy scalars Python's."""
    return plain(value, arrays_as_lists=True)


def env_arguments(env: FinUUVEnv) -> dict[str, Any]:
    """The env's constructor arguments as plain data, resolved: the full vehicle and INS configurations."""
    from fin_env.envs.episode_state import degradation_spec_state
    from fin_env.sensing.ins import parse_ins_config

    return {
        "vehicle": env.vehicle.model_dump(mode="json"),
        "obs_mode": env.obs_mode,
        "action_mode": env.action_mode,
        "degradation": degradation_spec_state(env),
        "sensors": parse_ins_config(env._sensor_overrides).model_dump(mode="json"),
        "reward_weights": dict(env.reward_weights),
    }


class Recording:
    """One recorded episode: its ``header`` (dict), arrays (``ARRAYS``) and ``infos`` (one dict per observation)."""

    def __init__(self, header: dict[str, Any], arrays: dict[str, np.ndarray], infos: list[dict[str, Any]]) -> None:
        self.header, self.arrays, self.infos = header, arrays, infos

    @property
    def steps(self) -> int:
        """Steps in the episode."""
        return int(self.arrays["actions"].shape[0])

    def save(self, path: str | Path) -> Path:
        """Write the ``.npz`` file (compressed); returns its path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        header = json.dumps(self.header, allow_nan=True)
        arrays = {"header": np.array(header), "infos": np.array(json.dumps(self.infos)), **self.arrays}
        # the stubs read the keyword arrays as savez_compressed's allow_pickle
        np.savez_compressed(path, **arrays)  # type: ignore[arg-type]
        return path


def read_recording(path: str | Path) -> Recording:
    """Read a recording written by ``RecordEpisode``.

    Raises:
        ConfigError: one line naming the file and what is wrong (not a recording, a missing array or header field,
            another format version, inconsistent lengths).
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"recording {str(path)!r} does not exist")
    try:
        with np.load(path, allow_pickle=False) as data:
            contents = {name: data[name] for name in data.files}
    except (OSError, ValueError, EOFError) as exc:
        raise ConfigError(f"{path}: not a fin-env episode recording (an .npz file): {exc}") from None
    missing = [name for name in ("header", "infos", *ARRAYS) if name not in contents]
    if missing:
        raise ConfigError(f"{path}: not a fin-env episode recording: missing {missing}")
    try:
        header, infos = json.loads(str(contents["header"])), json.loads(str(contents["infos"]))
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: the recording's header or infos are not valid JSON ({exc})") from None
    if not isinstance(header, dict) or header.get("format") != RECORDING_FORMAT:
        raise ConfigError(f"{path}: not a fin-env episode recording (header format is not {RECORDING_FORMAT!r})")
    absent = [key for key in HEADER_KEYS if key not in header]
    if absent:
        raise ConfigError(f"{path}: the recording's header lacks {absent}")
    if header["format_version"] != RECORDING_VERSION:
        raise ConfigError(
            f"{path}: recording format_version = {header['format_version']!r}; this fin-env reads {RECORDING_VERSION}"
        )
    arrays = {name: contents[name] for name in ARRAYS}
    steps = arrays["actions"].shape[0]
    expected = {"rewards": steps, "terminated": steps, "truncated": steps, "observations": steps + 1}
    expected.update(truth=steps + 1, estimate=steps + 1)
    wrong = [f"{k} has {arrays[k].shape[0]}" for k, n in expected.items() if arrays[k].shape[0] != n]
    if wrong or not isinstance(infos, list) or len(infos) != steps + 1:
        raise ConfigError(f"{path}: inconsistent recording of {steps} actions: {', '.join(wrong) or 'infos'}")
    return Recording(header, arrays, infos)


class RecordEpisode(gym.Wrapper[Any, Any, Any, Any]):
    """Record every episode that ends (terminated or truncated) to ``folder/<prefix>-<n>.npz``.

    Wrap the env as ``gym.make`` returns it (a FinUUV env with its ``TimeLimit``); SB3's ``make_vec_env`` takes it
    as ``wrapper_class``. An episode still running at ``close`` is not written.

    Args:
        env: a FinUUV environment.
        folder: where the recordings go (created).
        prefix: file name prefix (default: the environment ID).

    Attributes:
        paths: the files written so far.
    """

    def __init__(self, env: gym.Env[Any, Any], folder: str | Path, prefix: str | None = None) -> None:
        super().__init__(env)
        if not isinstance(env.unwrapped, FinUUVEnv) or env.spec is None:
            raise ConfigError("RecordEpisode: wrap a FinUUV env made by gym.make (its ID is what a replay rebuilds)")
        self.folder = Path(folder)
        self.prefix = prefix or env.spec.id
        self.paths: list[Path] = []
        self._episode: dict[str, Any] | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Reset and start recording (the generator state is kept when there is no seed)."""
        inner: FinUUVEnv = self.env.unwrapped  # type: ignore[assignment]
        rng_state = None if seed is not None else generator_state(inner.np_random)
        spec = self.env.spec
        assert spec is not None
        header = {
            "format": RECORDING_FORMAT,
            "format_version": RECORDING_VERSION,
            "fin_env_version": fin_env.__version__,
            "env_id": spec.id,
            "max_episode_steps": spec.max_episode_steps,
            "env_kwargs": env_arguments(inner),
            "seed": seed,
            "rng_state": to_json(rng_state),
            "options": to_json(options),
        }
        obs, info = self.env.reset(seed=seed, options=options)
        header["degradation"] = to_json(info.get("degradation"))
        self._episode = {"header": header, "actions": [], "observations": [obs], "rewards": [], "terminated": []}
        self._episode.update(truncated=[], truth=[inner._truth_row.copy()], estimate=[inner._est_row.copy()])
        self._episode["infos"] = [to_json(info)]
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step and record; an ending step writes the episode's file."""
        episode = self._episode
        obs, reward, terminated, truncated, info = self.env.step(action)
        if episode is None:
            return obs, reward, terminated, truncated, info
        inner: FinUUVEnv = self.env.unwrapped  # type: ignore[assignment]
        episode["actions"].append(np.array(action, copy=True))
        for key, value in (("observations", obs), ("rewards", reward), ("terminated", terminated)):
            episode[key].append(value)
        episode["truncated"].append(truncated)
        episode["truth"].append(inner._truth_row.copy())
        episode["estimate"].append(inner._est_row.copy())
        episode["infos"].append(to_json(info))
        if terminated or truncated:
            self._write(episode)
            self._episode = None
        return obs, reward, terminated, truncated, info

    def _write(self, episode: dict[str, Any]) -> None:
        arrays = {
            "actions": np.stack(episode["actions"]),
            "observations": np.stack(episode["observations"]),
            "rewards": np.asarray(episode["rewards"], dtype=np.float64),
            "terminated": np.asarray(episode["terminated"], dtype=np.bool_),
            "truncated": np.asarray(episode["truncated"], dtype=np.bool_),
            "truth": np.stack(episode["truth"]),
            "estimate": np.stack(episode["estimate"]),
        }
        digits = max(4, int(math.log10(len(self.paths) + 1)) + 1)
        path = self.folder / f"{self.prefix}-{len(self.paths):0{digits}d}.npz"
        self.paths.append(Recording(episode["header"], arrays, episode["infos"]).save(path))
