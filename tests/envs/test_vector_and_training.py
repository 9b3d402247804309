"""Vectorised stepping (Gymnasium async, SB3 subprocess), the membership controller through evaluate_policy,
and a PPO smoke test whose reward terms reach TensorBoard."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import SubprocVecEnv

import fin_env
from agents.callbacks import RewardTermsCallback
from agents.evaluation import evaluate

# Every ID runs with -m slow; the default suite keeps one ID per vectorisation path (subprocess start-up dominates).
VEC_IDS = [
    env_id if env_id == "FinUUV-Straight-v0" else pytest.param(env_id, marks=pytest.mark.slow)
    for env_id in fin_env.ENV_IDS
]


@pytest.mark.parametrize("env_id", VEC_IDS)
def test_gymnasium_async_vector_env_runs_1000_steps(env_id: str) -> None:
    envs = gym.make_vec(env_id, num_envs=4, vectorization_mode="async")
    envs.reset(seed=0)
    envs.action_space.seed(0)
    total = 0.0
    for _ in range(250):  # 250 × 4 = 1 000 env steps
        obs, reward, *_ = envs.step(envs.action_space.sample())
        total += float(np.sum(reward))
    envs.close()
    assert obs.shape == (4, *envs.single_observation_space.shape) and np.isfinite(total)


@pytest.mark.parametrize("env_id", VEC_IDS)
def test_sb3_subproc_vec_env_runs_1000_steps_and_reaches_env_method(env_id: str) -> None:
    vec = make_vec_env(env_id, n_envs=4, vec_env_cls=SubprocVecEnv, seed=0)
    vec.env_method("set_degradation", [{"kind": "drag_scale", "scale": 1.5}])
    obs = vec.reset()
    for _ in range(250):
        obs, rewards, dones, infos = vec.step(np.stack([vec.action_space.sample() for _ in range(4)]))
    assert all(info["degradation"]["drag_scale"] == 1.5 for info in infos)
    vec.close()
    assert obs.shape[0] == 4 and np.all(np.isfinite(obs))


@pytest.mark.parametrize("env_id", ["FinUUV-Straight-v0", "FinUUV-Turn-v0", "FinUUV-Climb-v0", "FinUUV-Hover-v0"])
def test_membership_controller_succeeds_and_random_does_not(env_id: str) -> None:
    controller = evaluate("membership", env_id, episodes=20, seed=100)
    random = evaluate("random", env_id, episodes=20, seed=100)
    assert controller["success_rate"] >= 0.9
    assert random["success_rate"] <= 0.1
    assert controller["mean_reward"] > random["mean_reward"] + 3 * random["std_reward"]


@pytest.mark.parametrize("env_id", fin_env.ENV_IDS)
def test_ppo_smoke_logs_reward_terms_to_tensorboard(env_id: str, tmp_path: Path) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    vec = make_vec_env(env_id, n_envs=2, seed=0)
    model = PPO(
        "MlpPolicy",
        vec,
        n_steps=512,
        batch_size=256,
        n_epochs=1,
        seed=0,
        policy_kwargs={"net_arch": [32]},
        tensorboard_log=str(tmp_path),
        device="cpu",
    )
    model.learn(total_timesteps=2048, callback=RewardTermsCallback(), tb_log_name="smoke")
    assert model.num_timesteps >= 2048
    runs = list(tmp_path.glob("smoke_*"))
    assert runs, "no TensorBoard run written"
    events = EventAccumulator(str(runs[0]))
    events.Reload()
    tags = events.Tags()["scalars"]
    assert any(tag.startswith("reward_terms/") for tag in tags)
    assert "ekf/attitude_error_deg" in tags
    values = [e.value for e in events.Scalars(next(t for t in tags if t.startswith("reward_terms/")))]
    assert len(values) >= 2 and np.all(np.isfinite(values))
