"""Residual learning on the membership controller: a zero residual is the controller, to the bit."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from agents.residual import Residual, ResidualActionWrapper, ResidualPolicy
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

    def predict(
        self, obs: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        return np.zeros((len(obs), 6), dtype=np.float32), None


def test_residual_policy_with_zero_model_acts_like_the_controller() -> None:
    env = gym.make("FinUUV-Turn-v0")
    obs, _ = env.reset(seed=1)
    policy = ResidualPolicy(_ZeroModel(), env.unwrapped.vehicle, 0.5)
    controller = MembershipController(env.unwrapped.vehicle)
    a, _ = policy.predict(obs[None], episode_start=np.array([True]))
    b, _ = controller.predict(obs[None], episode_start=np.array([True]))
    assert np.array_equal(a, b)


def test_residual_vec_env_with_zero_residual_flies_the_controller_on_the_native_env() -> None:
    from agents.residual import ResidualVecEnv
    from fin_env.envs.sb3 import make_sb3_vec_env

    n = 3
    venv = ResidualVecEnv(make_sb3_vec_env("FinUUV-Turn-v0", n, seed=11), scale=0.4)
    singles = [gym.make("FinUUV-Turn-v0") for _ in range(n)]
    controller = MembershipController(singles[0].unwrapped.vehicle)
    obs = venv.reset()
    single_obs = np.stack([env.reset(seed=11 + i)[0] for i, env in enumerate(singles)])
    np.testing.assert_array_equal(obs, single_obs)
    start = np.ones(n, dtype=bool)
    for _ in range(60):  # Turn episodes end on success: the autoreset restarts the controller's integrators
        actions, _ = controller.predict(single_obs, episode_start=start)
        obs, rewards, dones, infos = venv.step(np.zeros((n, 6), dtype=np.float32))
        for i, env in enumerate(singles):
            o, r, terminated, truncated, _ = env.step(actions[i])
            assert rewards[i] == np.float32(r)
            if terminated or truncated:
                assert dones[i]
                np.testing.assert_array_equal(infos[i]["terminal_observation"], o)
                o, _ = env.reset()
            single_obs[i] = o
        np.testing.assert_allclose(obs, single_obs, rtol=0, atol=1e-5)
        start = dones.copy()


def test_residual_vec_env_penalises_the_residual_it_applies() -> None:
    from agents.residual import ResidualVecEnv
    from fin_env.envs.sb3 import make_sb3_vec_env

    plain = ResidualVecEnv(make_sb3_vec_env("FinUUV-Straight-v0", 2, seed=3), scale=0.3)
    priced = ResidualVecEnv(make_sb3_vec_env("FinUUV-Straight-v0", 2, seed=3), scale=0.3, penalty=2.0)
    plain.reset(), priced.reset()
    residual = np.array([[0.5, -0.5, 0.0, 1.0, 0.0, 0.0], [0.0] * 6], dtype=np.float32)
    _, r_plain, _, _ = plain.step(residual)
    _, r_priced, _, infos = priced.step(residual)
    cost = 2.0 * np.mean(residual**2, axis=1)
    np.testing.assert_allclose(r_plain - r_priced, cost, rtol=1e-6)
    assert infos[0]["reward_residual"] == pytest.approx(-cost[0]) and infos[1]["reward_residual"] == 0.0
    with pytest.raises(ValueError, match="penalty"):
        ResidualVecEnv(make_sb3_vec_env("FinUUV-Straight-v0", 1), penalty=-1.0)


def test_common_mode_residual_moves_every_fin_alike() -> None:
    """With common_mode the learner's (thrust, lift, bias) triple is added to both fins: the differential is the
    controller's own."""
    wrapped = ResidualActionWrapper(gym.make("FinUUV-Straight-v0"), scale=0.2, common_mode=True)
    assert wrapped.action_space.shape == (3,)
    shadow = MembershipController(wrapped.unwrapped.vehicle)
    obs, _ = wrapped.reset(seed=3)
    triple = np.array([0.5, -1.0, 0.25], dtype=np.float32)
    for k in range(6):
        base, _ = shadow.predict(obs[None], episode_start=np.array([k == 0]))
        obs, *_ = wrapped.step(triple)
        applied = obs[len(Obs) :]
        expected = np.clip(base[0] + 0.2 * np.concatenate([triple, triple]), -1, 1)
        assert np.allclose(applied, expected, atol=1e-6)


class _ConstantModel:
    vec_normalize = None

    def __init__(self, value: np.ndarray) -> None:
        self.value = value

    def predict(
        self, obs: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        return np.tile(self.value, (len(obs), 1)), None


def test_common_mode_policy_and_vec_env_agree() -> None:
    from agents.residual import ResidualVecEnv
    from fin_env.envs.sb3 import make_sb3_vec_env

    triple = np.array([-0.4, 0.3, 0.8], dtype=np.float32)
    venv = ResidualVecEnv(make_sb3_vec_env("FinUUV-Straight-v0", 2, seed=5), scale=0.3, common_mode=True)
    assert venv.action_space.shape == (3,)
    env = gym.make("FinUUV-Straight-v0")
    policy = ResidualPolicy(_ConstantModel(triple), env.unwrapped.vehicle, Residual(0.3, common_mode=True))
    obs_v = venv.reset()
    obs_s, _ = env.reset(seed=5)
    for k in range(10):
        action, _ = policy.predict(obs_s[None], episode_start=np.array([k == 0]))
        obs_s, reward, *_ = env.step(action[0])
        obs_v, rewards, _, _ = venv.step(np.tile(triple, (2, 1)))
        np.testing.assert_array_equal(obs_v[0], obs_s)
        assert rewards[0] == np.float32(reward)
    with pytest.raises(ValueError, match="width 4"):
        ResidualPolicy(_ConstantModel(np.zeros(4, np.float32)), env.unwrapped.vehicle, 0.3).predict(obs_s[None])


def test_deadzone_leaves_small_corrections_to_the_controller_and_keeps_full_authority() -> None:
    shape = Residual(0.2, deadzone=0.25)
    base = np.array([[0.1, -0.2, 0.0, 0.3, 0.0, -0.5]], dtype=np.float32)
    small = np.array([[0.25, -0.2, 0.1, -0.25, 0.0, 0.2]], dtype=np.float32)
    assert np.array_equal(shape.command(base, small), base)  # |a| <= deadzone: the controller's command, bit for bit
    large = np.array([[1.0, -1.0, 0.625, -0.625, 2.0, 0.0]], dtype=np.float32)
    expected = base + 0.2 * np.array([[1.0, -1.0, 0.5, -0.5, 1.0, 0.0]], dtype=np.float32)
    np.testing.assert_allclose(shape.command(base, large), expected, atol=1e-7)
    assert shape.meta() == {"scale": 0.2, "deadzone": 0.25}
    with pytest.raises(ValueError, match="deadzone"):
        Residual(0.2, deadzone=1.0)


class _RecordingModel:
    """A zero residual that keeps every observation it is shown."""

    vec_normalize = None

    def __init__(self, n_actions: int) -> None:
        self.n_actions, self.seen = n_actions, []

    def predict(
        self, obs: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        self.seen.append(np.array(obs))
        return np.zeros((len(obs), self.n_actions), dtype=np.float32), None


def test_history_shows_the_learner_its_earlier_observations_newest_first() -> None:
    """A history of 2: the learner sees o_t, o_{t-1}, o_{t-2}; at an episode's start the first observation stands in
    for the missing ones; the controller's commands are untouched (a zero residual is still the controller)."""
    from agents.residual import ResidualVecEnv
    from fin_env.envs.sb3 import make_sb3_vec_env

    n = 2
    plain = ResidualVecEnv(make_sb3_vec_env("FinUUV-Turn-v0", n, seed=4), scale=0.3)
    remembering = ResidualVecEnv(make_sb3_vec_env("FinUUV-Turn-v0", n, seed=4), scale=0.3, history=2)
    width = plain.observation_space.shape[0]
    assert remembering.observation_space.shape == (3 * width,)
    assert remembering.observation_space.contains(remembering.observation_space.sample())
    raw = [plain.reset()]
    seen = [remembering.reset()]
    ends = [np.zeros(n, dtype=bool)]
    for _ in range(60):  # Turn episodes end on success: a history restarts with its sub-env's episode
        obs, _, dones, infos = plain.step(np.zeros((n, 6), dtype=np.float32))
        learner, _, dones_r, infos_r = remembering.step(np.zeros((n, 6), dtype=np.float32))
        assert np.array_equal(dones, dones_r)
        raw.append(obs), seen.append(learner), ends.append(dones)
        for row in np.flatnonzero(dones):
            final = infos_r[row]["terminal_observation"]
            assert final.shape == (3 * width,) and np.array_equal(final[:width], infos[row]["terminal_observation"])
    assert any(e.any() for e in ends)
    for t in range(len(raw)):
        for row in range(n):
            start = max(k for k in range(t + 1) if k == 0 or ends[k][row])  # the step its episode began
            expected = [raw[max(t - lag, start)][row] for lag in range(3)]
            np.testing.assert_array_equal(seen[t][row], np.concatenate(expected))


def test_history_policy_sees_what_the_training_wrapper_showed() -> None:
    from agents.residual import ResidualVecEnv
    from fin_env.envs.sb3 import make_sb3_vec_env

    venv = ResidualVecEnv(make_sb3_vec_env("FinUUV-Straight-v0", 1, seed=9), scale=0.3, history=3)
    env = gym.make("FinUUV-Straight-v0")
    model = _RecordingModel(6)
    policy = ResidualPolicy(model, env.unwrapped.vehicle, Residual(0.3, history=3))
    learner = venv.reset()
    obs, _ = env.reset(seed=9)
    for k in range(8):
        action, _ = policy.predict(obs, episode_start=np.array([k == 0]))
        np.testing.assert_array_equal(model.seen[-1][0], learner[0])
        obs, *_ = env.step(action)
        learner, *_ = venv.step(np.zeros((1, 6), dtype=np.float32))
    assert Residual(0.3, history=3).meta() == {"scale": 0.3, "history": 3}
    for bad in (-1, 9, 1.5, True):
        with pytest.raises(ValueError, match="history"):
            Residual(0.3, history=bad)  # type: ignore[arg-type]


def test_a_residual_with_a_history_is_refused_by_the_exporters_by_name() -> None:
    from agents.export.network import unwrap_residual
    from fin_env.config import ConfigError

    env = gym.make("FinUUV-Straight-v0")
    with pytest.raises(ConfigError, match="history of 2 observations"):
        unwrap_residual(ResidualPolicy(_ZeroModel(), env.unwrapped.vehicle, Residual(0.3, history=2)))
