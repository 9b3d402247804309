"""A recurrent policy (sb3-contrib's RecurrentPPO, ``--algo ppo_lstm``) wherever a policy is accepted.

One tiny training of the shipped ``ppo_lstm`` recipe (a residual on the controller with an LSTM in the actor and the
critic) serves every test: its model loads as a residual policy whose LSTM state is carried from step to step, flies
``evaluate`` and the robustness grid, resumes from its checkpoint, and the exporters refuse it with the reason.
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

from agents.policies import TRAINED_DIR, algorithm_class, load_trained_policy, saved_algorithm
from agents.residual import ResidualPolicy
from agents.shipped import CONFIG_DIR
from fin_env.cli import main
from fin_env.config import ConfigError

STRAIGHT = "FinUUV-Straight-v0"


@pytest.fixture(scope="module")
def lstm_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The shipped ppo_lstm entry for Straight on 2 envs, 64-step rollouts, 256 steps; its run folder."""
    tmp = tmp_path_factory.mktemp("lstm")
    shipped = yaml.safe_load((CONFIG_DIR / "ppo_lstm.yml").read_text())[STRAIGHT]
    conf = tmp / "ppo_lstm.yml"
    conf.write_text(yaml.safe_dump({STRAIGHT: {**shipped, "n_envs": 2, "n_steps": 64, "batch_size": 64}}))
    from agents.train import train

    result = train("ppo_lstm", STRAIGHT, 256, log_folder=tmp / "logs", conf_file=conf, eval_freq=128, save_freq=128)
    return Path(result.run_dir)


def test_the_run_loads_as_a_residual_on_a_recurrent_ppo(lstm_run: Path) -> None:
    from sb3_contrib import RecurrentPPO

    model_path = lstm_run / f"{STRAIGHT}.zip"
    assert saved_algorithm(model_path) == "ppo_lstm"
    assert saved_algorithm(TRAINED_DIR / "ppo-straight.zip") == "ppo"
    policy = load_trained_policy(str(model_path))
    assert isinstance(policy, ResidualPolicy) and isinstance(policy.model, RecurrentPPO)
    assert policy.model.policy.lstm_actor.hidden_size == 64  # the recipe's LSTM, not sb3-contrib's default 256
    assert algorithm_class("ppo_lstm") is RecurrentPPO
    with pytest.raises(ConfigError, match="ppo_lstm"):
        algorithm_class("a2c")


def test_the_residual_policy_carries_the_lstm_state(lstm_run: Path) -> None:
    """The state ``predict`` returns is the LSTM's, and the learner's action depends on it."""
    policy = load_trained_policy(str(lstm_run / f"{STRAIGHT}.zip"))
    env = gym.make(STRAIGHT)
    obs, _ = env.reset(seed=3)
    _, state = policy.predict(obs[None], episode_start=np.array([True]))
    assert isinstance(state, tuple) and state[0].shape == (1, 1, 64) and np.any(state[0] != 0.0)
    model_obs = policy.model.vec_normalize.normalize_obs(obs[None].astype(np.float32))
    carried, _ = policy.model.predict(model_obs, state=state, episode_start=np.array([False]), deterministic=True)
    fresh, _ = policy.model.predict(model_obs, state=None, episode_start=np.array([True]), deterministic=True)
    assert not np.array_equal(carried, fresh)
    env.close()


def test_evaluate_and_the_robustness_grid_fly_it(lstm_run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from agents.robustness import load_robustness_config, run_grid
    from agents.robustness_cells import _Actor

    model_path = str(lstm_run / f"{STRAIGHT}.zip")
    assert main(["evaluate", "--policy", model_path, "--env", STRAIGHT, "--episodes", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 1
    env = gym.make(STRAIGHT)
    actor = _Actor(model_path, env)
    obs, _ = env.reset(seed=10_000_000)
    actor.start(10_000_000)
    actor.act(obs)
    assert isinstance(actor.state, tuple)  # the grid's actor keeps the LSTM state for the next step
    actor.start(10_000_001)
    assert actor.state is None  # and a new episode starts it afresh
    env.close()
    cfg = load_robustness_config(
        None,
        policies=["membership", model_path],
        tasks=[STRAIGHT],
        episodes=1,
        degradations=[{"name": "drag", "item": {"kind": "drag_scale"}, "parameter": "scale", "severities": [1.4]}],
    )
    rows = run_grid(cfg).rows
    assert [r["policy"] for r in rows] == ["membership", model_path] and all(np.isfinite(r["return"]) for r in rows)


def test_train_resume_continues_a_recurrent_run(lstm_run: Path) -> None:
    from agents.train import train

    conf = lstm_run.parents[2] / "ppo_lstm.yml"
    result = train("ppo_lstm", STRAIGHT, 384, log_folder=lstm_run.parents[1], conf_file=conf, resume=True)
    assert result.run_dir == str(lstm_run) and result.resumed_from is not None
    assert "rl_model_256_steps" in result.resumed_from and result.timesteps == 384
    assert isinstance(load_trained_policy(result.model_path), ResidualPolicy)


def test_the_exporters_refuse_a_recurrent_policy_with_the_reason(lstm_run: Path) -> None:
    from agents.export.network import extract_network

    with pytest.raises(ConfigError, match="recurrent policy .*RecurrentPPO.* LSTM state"):
        extract_network(load_trained_policy(str(lstm_run / f"{STRAIGHT}.zip")), "run")


def test_critic_warmup_holds_the_actor_lstm_still() -> None:
    import torch

    from agents.callbacks import CriticWarmup
    from fin_env.envs.sb3 import make_sb3_vec_env

    model = algorithm_class("ppo_lstm")(
        "MlpLstmPolicy",
        make_sb3_vec_env(STRAIGHT, 2, seed=0),
        n_steps=32,
        batch_size=32,
        seed=0,
        device="cpu",
        policy_kwargs={"lstm_hidden_size": 8},
    )
    policy = model.policy

    def lstm(net: torch.nn.Module) -> list[torch.Tensor]:
        return [p.detach().clone() for p in net.parameters()]

    actor0, critic0 = lstm(policy.lstm_actor), lstm(policy.lstm_critic)
    model.learn(128, callback=CriticWarmup(rollouts=2))
    assert all(torch.equal(a, b) for a, b in zip(actor0, lstm(policy.lstm_actor), strict=True))
    assert any(not torch.equal(a, b) for a, b in zip(critic0, lstm(policy.lstm_critic), strict=True))
    model.learn(128, callback=CriticWarmup(rollouts=2), reset_num_timesteps=False)  # warm-up over: the actor learns
    assert any(not torch.equal(a, b) for a, b in zip(actor0, lstm(policy.lstm_actor), strict=True))
