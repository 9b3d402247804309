"""Residual learning on the membership controller: a zero residual is the controller, to the bit."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from agents.residual import ResidualActionWrapper, ResidualPolicy
from baselines.membership import MembershipController
from fin_env.envs.spaces import Obs


def test_zero_residual_is_the_controller() -> None:
    wrapped = ResidualActionWrapper(gym.make("FinUUV-Straight-v0"), scale=0.5)
    plain = gym.make("FinUUV-Straight-v0")
    controller = MembershipController(plain.unwrapped.vehicle)
    obs_w, _ = wrapped.reset(seed=7)
    obs_p, _ = plain.reset(seed=7)
    for k in range(20):
        action, _ = controller.predict(obs_p[None], episode_start=np.array([k == 0]))
        obs_p, reward_p, *_ = plain.step(action[0])
        obs_w, reward_w, *_ = wrapped.step(np.zeros(6, dtype=np.float32))
        assert np.array_equal(obs_w, obs_p) and reward_w == reward_p


def test_residual_is_added_to_the_controller_and_clipped() -> None:
    wrapped = ResidualActionWrapper(gym.make("FinUUV-Straight-v0"), scale=0.2)
    shadow = MembershipController(wrapped.unwrapped.vehicle)  # sees the same observations as the wrapper's controller
    obs, _ = wrapped.reset(seed=0, options={"speed_command": 0.15})
    residual = np.array([-1, 1, 0.5, -1, -1, 1], dtype=np.float32)
    for k in range(8):
        base, _ = shadow.predict(obs[None], episode_start=np.array([k == 0]))
        obs, *_ = wrapped.step(residual)
        applied = obs[len(Obs) :]  # the env reports the previous (applied) action
        assert np.allclose(applied, np.clip(base[0] + 0.2 * residual, -1, 1), atol=1e-6)
    with pytest.raises(ValueError, match="scale"):
        ResidualActionWrapper(gym.make("FinUUV-Straight-v0"), scale=0.0)


class _ZeroModel:
    vec_normalize = None

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        return np.zeros((len(obs), 6), dtype=np.float32), None


def test_residual_policy_with_zero_model_acts_like_the_controller() -> None:
    env = gym.make("FinUUV-Turn-v0")
    obs, _ = env.reset(seed=1)
    policy = ResidualPolicy(_ZeroModel(), env.unwrapped.vehicle, scale=0.5)
    controller = MembershipController(env.unwrapped.vehicle)
    a, _ = policy.predict(obs[None], episode_start=np.array([True]))
    b, _ = controller.predict(obs[None], episode_start=np.array([True]))
    assert np.array_equal(a, b)
