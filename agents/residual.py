"""Residual policy learning on top of the membership controller.

The learner's action is a correction added to the paper controller's action: ``a = clip(a_controller + scale·a_rl)``.
Training wraps a single environment with ``ResidualActionWrapper`` or any SB3 ``VecEnv`` (the native vector env
included) with ``ResidualVecEnv``, whose one controller runs batched over every vehicle (the controller runs inside the
wrapper on the raw observation; the policy sees the same observation, normalised when ``VecNormalize`` wraps it);
deployment uses ``ResidualPolicy``, a ``PolicyPredictor`` that combines the trained model
with a fresh controller, so it plugs into ``evaluate_policy`` like any other policy. With ``a_rl = 0`` it *is* the
controller, which gives the learner the controller's nominal performance to start from and leaves it free to learn
what the controller lacks (e.g. compensating a weak fin the vehicle's speed estimate does not know about).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from baselines.membership import MembershipController

__all__ = ["ResidualActionWrapper", "ResidualPolicy", "ResidualVecEnv", "check_scale"]


def check_scale(scale: float) -> float:
    """The residual's authority, checked: in (0, 2]."""
    if not 0.0 < scale <= 2.0:
        raise ValueError(f"residual scale = {scale!r} must be in (0, 2]")
    return float(scale)


class ResidualActionWrapper(gym.Wrapper[np.ndarray, np.ndarray, np.ndarray, np.ndarray]):
    """Turn a FinUUV env's action into a residual on the membership controller's action.

    Args:
        env: a FinUUV environment (continuous actions).
        scale: the residual's authority; the learner's [-1, 1] action moves each command by at most ``scale``.
    """

    def __init__(self, env: gym.Env[np.ndarray, np.ndarray], scale: float = 0.3) -> None:
        super().__init__(env)
        self.scale = check_scale(scale)
        self.controller = MembershipController(env.unwrapped.vehicle)  # type: ignore[attr-defined]
        self._obs = np.zeros(env.observation_space.shape or (0,), dtype=np.float32)
        self._start = True

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the env and the controller's integrators."""
        obs, info = self.env.reset(**kwargs)
        self._obs, self._start = obs, True
        return obs, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply controller action + scale·action (clipped to the env's range)."""
        base, _ = self.controller.predict(self._obs[None], episode_start=np.array([self._start]))
        self._start = False
        combined = np.clip(base[0] + self.scale * np.asarray(action, dtype=np.float32), -1.0, 1.0)
        obs, reward, terminated, truncated, info = self.env.step(combined)
        self._obs = obs
        return obs, float(reward), terminated, truncated, info


class ResidualVecEnv(VecEnvWrapper):
    """``ResidualActionWrapper`` for a whole ``VecEnv``: one controller, batched over every sub-env.

    The wrapped env's observations must be raw (put ``VecNormalize`` outside this wrapper, as rl-zoo3 does with its
    ``vec_env_wrapper``). A sub-env that finished in the last step (SB3 resets it in the same step) starts a new
    episode for the controller too.

    Args:
        venv: a ``VecEnv`` of FinUUV envs of one vehicle (continuous actions).
        scale: the residual's authority (see ``ResidualActionWrapper``).
        penalty: training-only reward term −penalty·mean(a_rl²) on the learner's own action, so that the residual
            stays at zero (the controller) wherever a correction does not pay; reported as ``info["reward_residual"]``.
    """

    def __init__(self, venv: VecEnv, scale: float = 0.3, penalty: float = 0.0) -> None:
        super().__init__(venv)
        self.scale = check_scale(scale)
        if not 0.0 <= penalty <= 100.0:
            raise ValueError(f"residual penalty = {penalty!r} must be in [0, 100]")
        self.penalty = float(penalty)
        self._cost = np.zeros(self.num_envs, dtype=np.float32)
        self.controller = MembershipController(venv.get_attr("vehicle", indices=[0])[0])
        self._obs = np.zeros((self.num_envs, *(venv.observation_space.shape or ())), dtype=np.float32)
        self._start = np.ones(self.num_envs, dtype=bool)

    def reset(self) -> VecEnvObs:
        """Reset every sub-env; the controller starts every episode afresh."""
        obs = self.venv.reset()
        self._obs, self._start = np.asarray(obs), np.ones(self.num_envs, dtype=bool)
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Send controller action + scale·action (clipped to [-1, 1]) to the wrapped env."""
        residual = np.clip(np.asarray(actions, dtype=np.float32), -1.0, 1.0)
        base, _ = self.controller.predict(self._obs, episode_start=self._start)
        self._cost = (self.penalty * np.mean(residual**2, axis=1)).astype(np.float32)
        self.venv.step_async(np.clip(base + self.scale * residual, -1.0, 1.0))

    def step_wait(self) -> VecEnvStepReturn:
        """The wrapped env's step (less the residual penalty); remembers observations and episode starts."""
        obs, rewards, dones, infos = self.venv.step_wait()
        self._obs, self._start = np.asarray(obs), np.asarray(dones, dtype=bool).copy()
        if self.penalty > 0.0:
            rewards = rewards - self._cost
            for info, cost in zip(infos, self._cost.tolist(), strict=True):
                info["reward_residual"] = -cost
        return obs, rewards, dones, infos


class ResidualPolicy:
    """Controller + trained residual, as one SB3 ``PolicyPredictor``.

    Args:
        model: the trained SB3 model (its ``vec_normalize`` statistics, if any, normalise its input).
        vehicle: the vehicle the controller flies.
        scale: the residual scale the model was trained with.
        env_id: the environment the model was trained on (the residual file's ``env``), kept for the exporters.
    """

    def __init__(self, model: Any, vehicle: Any, scale: float, env_id: str | None = None) -> None:
        self.model = model
        self.scale = scale
        self.env_id = env_id
        self.controller = MembershipController(vehicle)
        self.vec_normalize = None  # normalisation is applied inside predict

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """controller(obs) + scale·model(normalised obs), clipped to [-1, 1]."""
        obs = np.asarray(observation, dtype=np.float32)
        batch = obs[None] if obs.ndim == 1 else obs
        base, _ = self.controller.predict(batch, episode_start=episode_start)
        stats = getattr(self.model, "vec_normalize", None)
        model_obs = stats.normalize_obs(batch) if stats is not None else batch
        residual, _ = self.model.predict(model_obs, deterministic=deterministic)
        action = np.clip(base + self.scale * residual, -1.0, 1.0).astype(np.float32)
        return (action[0] if obs.ndim == 1 else action), state
