"""Two policies flying the same seeded episode, side by side in one video (``fin-env demo``'s controller vs PPO).

Each policy gets its own environment (same ID, degradation and seed, so the same task and sensor noise), both are
stepped in lockstep and rendered (``rgb_array``) each fin cycle; a policy whose episode ended holds its last frame.
The frames are labelled with the policy's name and written by ``fin_env.video.VideoWriter`` in simulated time.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from fin_env.video import VideoWriter, side_by_side

__all__ = ["link_video", "side_by_side_video"]


class _Pilot:
    """One policy on its own rendering env."""

    def __init__(self, name: str, env_id: str, env_kwargs: dict[str, Any], seed: int) -> None:
        from agents.evaluation import load_policy

        self.name = name
        self.env = gym.make(env_id, render_mode="rgb_array", **env_kwargs)
        self.model = load_policy(name, self.env, seed)
        self.normalizer = getattr(self.model, "vec_normalize", None)
        self.obs, _ = self.env.reset(seed=seed)
        self.done, self.first, self.state = False, True, None
        self.frame = self._frame()

    def _frame(self) -> np.ndarray:
        return _label(np.asarray(self.env.render()), self.name)

    def step(self) -> None:
        if self.done:
            return
        batch = self.obs[None] if self.normalizer is None else self.normalizer.normalize_obs(self.obs[None])
        action, self.state = self.model.predict(
            batch, state=self.state, episode_start=np.array([self.first]), deterministic=True
        )
        self.first = False
        self.obs, _, terminated, truncated, _ = self.env.step(np.asarray(action)[0])
        self.done = bool(terminated or truncated)
        self.frame = self._frame()


def _label(frame: np.ndarray, text: str) -> np.ndarray:
    """``frame`` with ``text`` in a white strip above it."""
    from PIL import Image, ImageDraw

    strip = Image.new("RGB", (frame.shape[1], 24), "white")
    ImageDraw.Draw(strip).text((8, 6), text, fill="black")
    return np.concatenate((np.asarray(strip), frame[..., :3]), axis=0)


def side_by_side_video(
    path: str | Path,
    env_id: str,
    policies: Sequence[str],
    env_kwargs: dict[str, Any] | None = None,
    seed: int = 0,
    progress: bool = False,
) -> Path:
    """Fly ``policies`` (two names ``load_policy`` takes) on one seeded episode of ``env_id`` into one video.

    Returns:
        The video's path (``.mp4`` or ``.gif``).
    """
    if len(policies) != 2:
        raise ValueError(f"policies = {list(policies)!r}: give two, left and right")
    pilots = [_Pilot(name, env_id, dict(env_kwargs or {}), seed) for name in policies]
    spec = pilots[0].env.spec
    limit = spec.max_episode_steps if spec is not None and spec.max_episode_steps else None
    cycle_s = float(pilots[0].env.unwrapped.plant.cycle_s)  # type: ignore[attr-defined]
    try:
        with VideoWriter(path, fps=1.0 / cycle_s, total=None if limit is None else limit + 1, progress=progress) as out:
            out.add(side_by_side(pilots[0].frame, pilots[1].frame))
            while not all(p.done for p in pilots):
                for pilot in pilots:
                    pilot.step()
                out.add(side_by_side(pilots[0].frame, pilots[1].frame))
    finally:
        for pilot in pilots:
            pilot.env.close()
    return Path(path)


def link_video(report: Path, video: Path, title: str, caption: str) -> None:
    """Append a section linking ``video`` (relative to the report's folder) to the Markdown ``report``."""
    link = Path(video).resolve().relative_to(Path(report).resolve().parent)
    with Path(report).open("a", encoding="utf-8") as handle:
        handle.write(f"\n## {title}\n\n{caption}\n\n[{link.as_posix()}]({link.as_posix()})\n")
