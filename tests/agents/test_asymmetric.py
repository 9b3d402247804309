"""The asymmetric actor-critic: the critic's degradation features, the actor that ignores them, training and loading."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
import yaml
from stable_baselines3.common.vec_env import DummyVecEnv

import fin_env  # noqa: F401  (registers the IDs)
from agents.asymmetric import AsymmetricPolicy, critic_width, degradation_features
from agents.policies import load_trained_policy
from agents.residual import Residual, ResidualPolicy, ResidualVecEnv
from fin_env.cli import main

MIXED = [
    {"kind": "stuck_fin", "fin": "rear_right", "thrust": 0.5},
    {"kind": "bias_offset", "fin": "front_right", "offset_deg": -10.0},
    {"kind": "actuator_delay", "cycles": 2},
    {"kind": "water_current", "speed_mps": 0.05, "direction_deg": 90.0},
    {"kind": "mass_error", "mass_scale": 1.1, "buoyancy_offset_n": -0.05},
]


def _degradation(spec: Any, env_id: str = "FinUUV-Hover-v0") -> dict[str, Any]:
    return gym.make(env_id, degradation=spec).reset(seed=0)[1]["degradation"]


def test_features_of_a_nominal_and_a_degraded_episode() -> None:
    nominal = degradation_features(_degradation(None))
    assert nominal.dtype == np.float32 and len(nominal) == critic_width(4) == 20
    expected = [1, 0, 0] * 4 + [0, 1, 1, 1, 0] + [0, 0, 0]
    assert nominal.tolist() == expected
    mixed = degradation_features(_degradation(MIXED)).tolist()
    # front_left, front_right (bias −10° / 20°), rear_left, rear_right (stuck); delay 2, noise 1, drag 1, mass 1.1,
    # buoyancy −0.05 N / 0.1; current 0.05 m/s towards east / 0.1
    assert mixed[:12] == pytest.approx([1, 0, 0, 1, 0, -0.5, 1, 0, 0, 1, 1, 0])
    assert mixed[12:17] == pytest.approx([2, 1, 1, 1.1, -0.5])
    assert mixed[17:] == pytest.approx([0.0, 0.5, 0.0], abs=1e-6)
    assert len(degradation_features(_degradation(None, "FinUUV-Straight-v0"))) == critic_width(2) == 14


def _venv(max_steps: int, specs: list[Any]) -> DummyVecEnv:
    def make(spec: Any) -> Any:
        return lambda: gym.make("FinUUV-Hover-v0", degradation=spec, max_episode_steps=max_steps)

    return DummyVecEnv([make(spec) for spec in specs])


def _step(venv: ResidualVecEnv, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[Any]]:
    venv.step_async(action)
    obs, rewards, dones, infos = venv.step_wait()
    return np.asarray(obs), rewards, dones, infos


def test_vec_env_ends_the_learner_s_observation_with_each_episode_s_degradation() -> None:
    drawn = [{"kind": "fin_efficiency", "fin": "front_left", "efficiency": {"uniform": [0.2, 1.0]}}]
    plain = ResidualVecEnv(_venv(3, [drawn, None]), scale=0.3)
    venv = ResidualVecEnv(_venv(3, [drawn, None]), scale=0.3, critic_degradation=True)
    (n,) = plain.observation_space.shape or (0,)
    assert venv.observation_space.shape == (n + 20,)
    plain.seed(4)
    venv.seed(4)
    obs, base = np.asarray(venv.reset()), np.asarray(plain.reset())
    first = degradation_features(venv.venv.reset_infos[0]["degradation"])
    assert 0.2 <= first[0] < 1.0 and first[1:].tolist() == degradation_features(_degradation(None))[1:].tolist()
    assert np.array_equal(obs[:, :n], base) and np.array_equal(obs[0, n:], first)
    assert np.array_equal(obs[1, n:], degradation_features(_degradation(None)))
    for _ in range(3):
        action = np.zeros((2, *(venv.action_space.shape or ())), np.float32)
        (obs, rewards, dones, infos), (base, base_rewards, _, base_infos) = _step(venv, action), _step(plain, action)
        assert np.array_equal(obs[:, :n], base) and np.array_equal(rewards, base_rewards)
    assert dones.all()  # the third step ends both: the last observation keeps its episode's degradation
    assert np.array_equal(infos[0]["terminal_observation"][:n], base_infos[0]["terminal_observation"])
    assert np.array_equal(infos[0]["terminal_observation"][n:], first)
    second = degradation_features(venv.venv.reset_infos[0]["degradation"])  # the next episode's, drawn afresh
    assert second[0] != first[0] and np.array_equal(obs[0, n:], second)


def test_vec_env_refuses_an_env_that_keeps_no_reset_infos() -> None:
    from fin_env.envs.sb3 import FinUUVSB3VecEnv

    with pytest.raises(ValueError, match=r"reset_infos.*DummyVecEnv"):
        ResidualVecEnv(FinUUVSB3VecEnv("FinUUV-Straight-v0", 2), critic_degradation=True).reset()


def test_actor_ignores_the_critic_s_values_and_the_critic_reads_them() -> None:
    obs_space = gym.spaces.Box(-np.inf, np.inf, shape=(10,), dtype=np.float32)
    act_space = gym.spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
    policy = AsymmetricPolicy(obs_space, act_space, lambda _: 1e-3, critic_features=4, net_arch=[16])
    obs = th.randn(6, 10)
    other = obs.clone()
    other[:, 6:] = 5.0 * th.randn(6, 4)
    assert th.equal(policy._predict(obs, deterministic=True), policy._predict(other, deterministic=True))
    assert not th.equal(policy.predict_values(obs), policy.predict_values(other))
    changed = obs.clone()
    changed[:, 0] += 1.0
    assert not th.equal(policy._predict(obs, deterministic=True), policy._predict(changed, deterministic=True))
    bad: Any
    for bad in (0, -1, True, 2.5):
        with pytest.raises(ValueError, match="critic_features"):
            AsymmetricPolicy(obs_space, act_space, lambda _: 1e-3, critic_features=bad)
    with pytest.raises(ValueError, match="share_features_extractor"):
        AsymmetricPolicy(obs_space, act_space, lambda _: 1e-3, critic_features=4, share_features_extractor=True)


WEAK_FINS = {"degradation": [{"kind": "fin_efficiency", "fin": "random", "efficiency": 0.5}]}


def test_asymmetric_recipe_trains_resumes_and_deploys_on_the_vehicle_s_observation(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], residual_conf: Callable[..., Path]
) -> None:
    conf = residual_conf(
        {"scale": 0.25, "critic_degradation": True},
        env_kwargs=WEAK_FINS,
        policy="agents.asymmetric.AsymmetricPolicy",
        policy_kwargs={"net_arch": [16], "critic_features": 14},
    )
    argv = ["train", "--algo", "ppo", "--env", "FinUUV-Turn-v0", "-conf", str(conf), "-f", str(tmp_path / "logs")]
    argv += ["--vec-env", "dummy", "--eval-freq", "128", "--save-freq", "128", "--json"]
    assert main(argv) == 0
    run = Path(json.loads(capsys.readouterr().out)["run_dir"])
    assert yaml.safe_load((run / "residual.yml").read_text()) == {
        "env": "FinUUV-Turn-v0",
        "scale": 0.25,
        "critic_degradation": True,
    }
    policy = load_trained_policy(str(run / "FinUUV-Turn-v0.zip"))
    assert isinstance(policy, ResidualPolicy) and policy.residual == Residual(0.25, critic_degradation=True)
    assert isinstance(policy.model.policy, AsymmetricPolicy) and policy.model.policy.critic_features == 14
    (n,) = gym.make("FinUUV-Turn-v0").observation_space.shape or (0,)
    assert policy.model.observation_space.shape == (n + 14,)
    env = gym.make("FinUUV-Turn-v0")
    obs, _ = env.reset(seed=1)
    action, _ = policy.predict(obs, episode_start=np.array([True]))  # the vehicle's observation alone
    assert action.shape == env.action_space.shape and env.action_space.contains(action)
    assert (
        main(["evaluate", "--policy", str(run / "FinUUV-Turn-v0.zip"), "--env", "FinUUV-Turn-v0", "--episodes", "1"])
        == 0
    )
    # the exporters' network reads the vehicle's observation alone and acts as SB3's actor does
    from agents.export.network import extract_network, reference_action

    net = extract_network(policy)
    assert net.obs_dim == n and net.layers[0].weight.shape[1] == n
    states, bases = [], []
    for _ in range(20):
        states.append(obs)
        bases.append(policy.controller.predict(obs[None], episode_start=np.array([len(states) == 1]))[0][0])
        obs, *_ = env.step(policy.predict(obs)[0])
    batch, base = np.array(states, np.float32), np.array(bases, np.float32)
    assert np.abs(net.forward(batch, base) - reference_action(policy, batch, base)).max() < 1e-5
    capsys.readouterr()
    assert main([*argv[:-1], "--resume", "--n-timesteps", "384", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["timesteps"] >= 384


@pytest.mark.parametrize(
    ("wrapper", "entry", "message"),
    [
        ({"critic_degradation": True}, {}, "needs policy agents.asymmetric.AsymmetricPolicy"),
        (
            {"critic_degradation": True},
            {"policy": "agents.asymmetric.AsymmetricPolicy", "policy_kwargs": {"critic_features": 20}},
            "critic_features = 20: must be 14",
        ),
        ({}, {"policy": "agents.asymmetric.AsymmetricPolicy", "policy_kwargs": {"critic_features": 14}}, "must be 0"),
        ({}, {"policy": "agents.asymmetric.NoSuchPolicy"}, "no such class"),
    ],
    ids=["mlp-actor-would-see", "wrong-width", "no-features", "unknown-class"],
)
def test_trainer_refuses_a_critic_view_that_does_not_fit(
    wrapper: dict[str, Any],
    entry: dict[str, Any],
    message: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    residual_conf: Callable[..., Path],
) -> None:
    conf = residual_conf(wrapper, **entry)
    argv = ["train", "--algo", "ppo", "--env", "FinUUV-Turn-v0", "-conf", str(conf), "-f", str(tmp_path / "logs")]
    assert main([*argv, "--vec-env", "dummy"]) == 2
    assert message in capsys.readouterr().err


def test_the_single_env_residual_wrapper_still_records_its_residual() -> None:
    from agents.train import Hyperparams, _residual_meta

    params = Hyperparams.model_validate(
        {"n_timesteps": 10, "env_wrapper": {"agents.residual.ResidualActionWrapper": {"scale": 0.2, "history": 1}}}
    )
    assert _residual_meta("FinUUV-Turn-v0", params) == {"env": "FinUUV-Turn-v0", "scale": 0.2, "history": 1}


def test_an_unknown_policy_class_fails_before_any_file_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], residual_conf: Callable[..., Path]
) -> None:
    conf = residual_conf({}, policy="agents.asymmetric.NoSuchPolicy")
    argv = ["train", "--algo", "ppo", "--env", "FinUUV-Turn-v0", "-conf", str(conf), "-f", str(tmp_path / "logs")]
    assert main(argv) == 2 and "no such class" in capsys.readouterr().err
    assert not (tmp_path / "logs").exists()
