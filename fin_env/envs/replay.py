"""Replaying a recorded episode: fly it again from its seed and actions and compare it bit for bit.

``replay_recording(path)`` rebuilds the environment from the recording's header (``fin_env.envs.record``), resets it
with the recorded seed (or, for a reset without one, the recorded generator state) and options, steps the recorded
actions and compares, at every step and in this order, the reward, the flags, the observation, the true and the
estimated navigation rows and every info entry. Floats are compared bit for bit (their bytes), so a replay that
matches reproduces the recording exactly; one that does not names the first step and quantity that differ.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from pydantic import ValidationError

from fin_env.config import ConfigError, VehicleConfig, format_validation_error
from fin_env.envs.record import Recording, read_recording, to_json
from fin_env.envs.spaces import OBSERVATION_NAMES
from fin_env.sensing.estimate import N_NAV
from fin_env.snapshot import generator_from_state

__all__ = ["Difference", "ReplayResult", "make_recorded_env", "replay_recording"]

NAV_NAMES = (
    "roll_rad",
    "pitch_rad",
    "heading_rad",
    "p_rad_s",
    "q_rad_s",
    "r_rad_s",
    "depth_m",
    "depth_rate_m_s",
    "speed_mps",
    "north_m",
    "east_m",
    "down_m",
    "accel_x_m_s2",
    "accel_y_m_s2",
    "accel_z_m_s2",
)  # fmt: skip  (the NAV_* columns of fin_env.sensing.estimate, in order)
assert len(NAV_NAMES) == N_NAV


@dataclass(frozen=True)
class Difference:
    """The first quantity of a replay that differs from the recording (``step`` 0 is the reset)."""

    step: int
    quantity: str
    recorded: Any
    replayed: Any

    def __str__(self) -> str:
        return f"step {self.step}: {self.quantity}: recorded {self.recorded!r}, replayed {self.replayed!r}"


@dataclass(frozen=True)
class ReplayResult:
    """The outcome of ``replay_recording``: steps replayed and the first difference (``None``: bit for bit)."""

    path: Path
    steps: int
    difference: Difference | None

    @property
    def match(self) -> bool:
        """True when the replay reproduced the recording bit for bit."""
        return self.difference is None

    def as_dict(self) -> dict[str, Any]:
        """The ``fin-env replay --json`` object."""
        d = self.difference
        first = None if d is None else {"step": d.step, "quantity": d.quantity, "recorded": d.recorded}
        if first is not None and d is not None:
            first["replayed"] = d.replayed
        return {"file": str(self.path), "steps": self.steps, "match": self.match, "first_difference": first}


def make_recorded_env(
    recording: Recording, source: str | Path = "recording", render_mode: str | None = None
) -> gym.Env[Any, Any]:
    """The environment a recording was flown in, built from its header (``render_mode`` changes no number)."""
    header = recording.header
    kwargs = dict(header["env_kwargs"])
    try:
        kwargs["vehicle"] = VehicleConfig.model_validate(kwargs["vehicle"])
    except ValidationError as exc:
        raise ConfigError(format_validation_error(f"{source}: env_kwargs.vehicle", exc)) from None
    env_id = header["env_id"]
    if env_id not in gym.registry:
        raise ConfigError(f"{source}: env_id {env_id!r} is not registered (import the package that defines it)")
    return gym.make(env_id, max_episode_steps=header["max_episode_steps"], render_mode=render_mode, **kwargs)


def _bits(value: Any) -> np.ndarray:
    array = np.ascontiguousarray(value)
    return array.view(f"u{array.itemsize}") if array.dtype.kind == "f" else array


def _first_array_difference(
    step: int, name: str, labels: tuple[str, ...], recorded: np.ndarray, replayed: np.ndarray
) -> Difference | None:
    recorded, replayed = np.asarray(recorded), np.asarray(replayed)
    if recorded.shape != replayed.shape or recorded.dtype != replayed.dtype:
        shapes = (f"{recorded.dtype}{recorded.shape}", f"{replayed.dtype}{replayed.shape}")
        return Difference(step, f"{name} (shape)", *shapes)
    differ = np.flatnonzero(_bits(recorded).ravel() != _bits(replayed).ravel())
    if differ.size == 0:
        return None
    i = int(differ[0])
    label = labels[i] if i < len(labels) else str(i)
    return Difference(step, f"{name}.{label}", recorded.ravel()[i].item(), replayed.ravel()[i].item())


def _first_info_difference(step: int, recorded: dict[str, Any], replayed: dict[str, Any]) -> Difference | None:
    for key in sorted(recorded.keys() | replayed.keys()):
        a, b = recorded.get(key, "<absent>"), replayed.get(key, "<absent>")
        if json.dumps(a, sort_keys=True) != json.dumps(b, sort_keys=True):  # floats as repr: exact
            return Difference(step, f"info[{key!r}]", a, b)
    return None


def replay_recording(path: str | Path, video: str | Path | None = None, progress: bool = False) -> ReplayResult:
    """Re-simulate the recording at ``path`` from its seed and actions and compare it bit for bit.

    Args:
        path: the recording.
        video: also write the replay as a video (``.mp4`` or ``.gif``, ``fin_env.video``): one ``rgb_array``
            frame per fin cycle, played in simulated time; it ends where a difference is found.
        progress: a progress bar for the video on stderr.

    Raises:
        ConfigError: for a file that is not a readable recording (``read_recording``), or a bad video path.
    """
    path = Path(path)
    rec = read_recording(path)
    env = make_recorded_env(rec, path, render_mode=None if video is None else "rgb_array")
    writer = None
    if video is not None:
        from fin_env.video import VideoWriter

        cycle_s = float(env.unwrapped.plant.cycle_s)  # type: ignore[attr-defined]
        writer = VideoWriter(video, fps=1.0 / cycle_s, total=rec.steps + 1, progress=progress)
    header, arrays = rec.header, rec.arrays
    n_fins = int(env.unwrapped.n_fins)  # type: ignore[attr-defined]
    obs_labels = (*OBSERVATION_NAMES, *(f"previous_action_{i}" for i in range(3 * n_fins)))
    if header["seed"] is None and header.get("rng_state") is not None:
        env.unwrapped.np_random = generator_from_state(header["rng_state"])
    obs, info = env.reset(seed=header["seed"], options=header.get("options"))
    inner: Any = env.unwrapped
    try:
        for step in range(rec.steps + 1):
            if step > 0:
                obs, reward, terminated, truncated, info = env.step(arrays["actions"][step - 1])
                flags = (("reward", "rewards", reward, np.float64), ("terminated", "terminated", terminated, np.bool_))
                for name, key, value, dtype in (*flags, ("truncated", "truncated", truncated, np.bool_)):
                    recorded, replayed = arrays[key][step - 1 : step], np.array([value], dtype=dtype)
                    if (found := _first_array_difference(step, name, (), recorded, replayed)) is not None:
                        return ReplayResult(path, step, Difference(step, name, found.recorded, found.replayed))
            found = (
                _first_array_difference(step, "observation", obs_labels, arrays["observations"][step], obs)
                or _first_array_difference(step, "truth", NAV_NAMES, arrays["truth"][step], inner._truth_row)
                or _first_array_difference(step, "estimate", NAV_NAMES, arrays["estimate"][step], inner._est_row)
                or _first_info_difference(step, rec.infos[step], to_json(info))
            )
            if found is not None:
                return ReplayResult(path, step, found)
            if writer is not None:
                writer.add(env.render())  # type: ignore[arg-type]
    finally:
        if writer is not None:
            writer.close()
        env.close()
    return ReplayResult(path, rec.steps, None)
