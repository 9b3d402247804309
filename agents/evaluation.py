"""Evaluate any policy (the membership controller, a random policy, a trained SB3 model) on a FinUUV environment.

One harness for every policy: SB3's ``evaluate_policy`` over seeded episodes, with a callback collecting the
tracking metrics from ``info`` (success, heading and speed error, attitude, energy).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from fin_env.config import ConfigError

__all__ = ["RandomPolicy", "evaluate", "frozen_normalizer", "load_policy"]


class RandomPolicy:
    """Uniformly random actions (a ``PolicyPredictor``), the floor every controller must clear."""

    def __init__(self, action_space: gym.Space[Any], seed: int = 0) -> None:
        self.action_space = action_space
        self.action_space.seed(seed)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:
        """One random action per observation."""
        n = 1 if np.ndim(observation) == 1 else len(observation)
        actions = np.stack([self.action_space.sample() for _ in range(n)])
        return (actions[0] if np.ndim(observation) == 1 else actions), state


def load_policy(name: str, env: gym.Env[Any, Any], seed: int = 0) -> Any:
    """A policy by name: ``membership``, ``random``, ``mpc``/``mpc-oracle`` (planning on ``env``), a trained one.

    A C export with its controller (``fin_controller.c``: ``fin-env export`` of a policy with an env) flies as the
    whole on-board controller, reading ``env``'s raw sensor samples (``agents.export.controller_c``).
    """
    from fin_env.envs.base import FinUUVEnv

    base: FinUUVEnv = env.unwrapped  # type: ignore[assignment]
    if name == "membership":
        from baselines.membership import MembershipController

        return MembershipController(base.vehicle)
    if name == "random":
        return RandomPolicy(base.action_space, seed)
    if name in ("mpc", "mpc-oracle"):
        from baselines.mpc import make_mpc_policy

        return make_mpc_policy(name, env, seed)
    path = Path(name)
    folder = path if path.is_dir() else path.parent
    if (path.is_dir() or path.name == "fin_policy_q8.c") and (folder / "fin_controller.c").is_file():
        from agents.export.controller_c import ControllerPolicy

        return ControllerPolicy(path, env)  # the whole C controller: pipeline, membership controller, policy
    from agents.policies import load_trained_policy

    return load_trained_policy(name)


def frozen_normalizer(stored: Any, venv: Any) -> Any:
    """A fresh, non-updating ``VecNormalize`` around ``venv`` with a trained model's observation statistics."""
    import copy

    from stable_baselines3.common.vec_env import VecNormalize

    norm = VecNormalize(
        venv,
        training=False,
        norm_obs=stored.norm_obs,
        norm_reward=False,
        clip_obs=stored.clip_obs,
        epsilon=stored.epsilon,
    )
    norm.obs_rms = copy.deepcopy(stored.obs_rms)
    return norm


def evaluate(
    policy: str | Any,
    env_id: str,
    episodes: int = 20,
    seed: int = 0,
    degradation: Any = None,
    env_kwargs: dict[str, Any] | None = None,
    deterministic: bool = True,
    record_dir: str | Path | None = None,
) -> dict[str, Any]:
    """Run ``episodes`` seeded episodes (seeds ``seed``, ``seed + 1``, ...) through SB3's ``evaluate_policy``.

    ``record_dir``: save every episode flown there (``fin_env.envs.record.RecordEpisode``; ``fin-env replay``).

    Returns:
        ``mean_reward, std_reward, success_rate, mean_heading_error_deg, mean_speed_error_mps,
        max_attitude_deg, mean_episode_length, episodes`` and the per-episode lists (and ``recordings``, the files).
    """
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    if episodes < 1:
        raise ConfigError(f"episodes = {episodes}: must be ≥ 1")
    kwargs = dict(env_kwargs or {})
    if degradation is not None:
        kwargs["degradation"] = degradation
    recorders: list[Any] = []
    make: Any = env_id
    if record_dir is not None:  # the recorder inside SB3's Monitor, so it saves the env's own infos
        from fin_env.envs.record import RecordEpisode

        def make(**env_kwargs: Any) -> gym.Env[Any, Any]:
            recorders.append(RecordEpisode(gym.make(env_id, **env_kwargs), record_dir))
            return recorders[-1]

    vec = make_vec_env(make, n_envs=1, seed=seed, env_kwargs=kwargs)
    model = load_policy(policy, vec.envs[0], seed) if isinstance(policy, str) else policy  # type: ignore[attr-defined]
    stored = getattr(model, "vec_normalize", None)
    if stored is not None:
        vec = frozen_normalizer(stored, vec)
    per_episode: dict[str, list[float]] = {k: [] for k in ("success", "heading", "speed", "attitude", "length")}
    running = {"heading": [], "speed": [], "attitude": []}  # type: dict[str, list[float]]

    def collect(local: dict[str, Any], _: dict[str, Any]) -> None:
        info = local["info"]
        running["heading"].append(abs(info["heading_error_deg"]))
        running["speed"].append(abs(info["speed_error_mps"]))
        running["attitude"].append(max(abs(info["true_roll_deg"]), abs(info["true_pitch_deg"])))
        if local["done"]:
            per_episode["success"].append(float(info.get("is_success", False)))
            per_episode["heading"].append(float(np.mean(running["heading"])))
            per_episode["speed"].append(float(np.mean(running["speed"])))
            per_episode["attitude"].append(float(np.max(running["attitude"])))
            per_episode["length"].append(float(len(running["heading"])))
            for values in running.values():
                values.clear()

    rewards, lengths = evaluate_policy(
        model, vec, n_eval_episodes=episodes, deterministic=deterministic, return_episode_rewards=True, callback=collect
    )
    vec.close()
    rewards_arr = np.asarray(rewards, dtype=float)
    return {
        "mean_reward": float(rewards_arr.mean()),
        "std_reward": float(rewards_arr.std()),
        "success_rate": float(np.mean(per_episode["success"])),
        "mean_heading_error_deg": float(np.mean(per_episode["heading"])),
        "mean_speed_error_mps": float(np.mean(per_episode["speed"])),
        "max_attitude_deg": float(np.max(per_episode["attitude"])),
        "mean_episode_length": float(np.mean(lengths)),
        "episodes": episodes,
        "episode_rewards": rewards_arr.tolist(),
        "episode_success": per_episode["success"],
        **({"recordings": [str(p) for r in recorders for p in r.paths]} if record_dir is not None else {}),
    }
