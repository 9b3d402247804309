"""Training with rl-zoo3's flags and layout, resuming after a kill, and the zoo itself."""

from __future__ import annotations

import json
import os
import pickle
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

from agents.policies import bundled_policies, checkpoint_vecnormalize_path, load_trained_policy
from agents.train import LinearSchedule, _native_vec_env, _parse_dict_call, load_hyperparams, resolve_schedules
from fin_env import ENV_IDS
from fin_env.cli import main
from fin_env.config import ConfigError

FIN_ENV = [sys.executable, "-m", "fin_env.cli"]


@pytest.mark.parametrize("vec_env", ["auto", "dummy"])
def test_train_2048_steps_writes_the_zoo_layout(
    vec_env: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [
        "train",
        "--vec-env",
        vec_env,
        "--algo",
        "ppo",
        "--env",
        "FinUUV-Straight-v0",
        "-n",
        "2048",
        "-f",
        str(tmp_path / "logs"),
        "-tb",
        str(tmp_path / "tb"),
        "--eval-freq",
        "1024",
        "--save-freq",
        "1024",
        "--json",
    ]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    run = Path(result["run_dir"])
    assert run == tmp_path / "logs" / "ppo" / "FinUUV-Straight-v0_1" and result["timesteps"] >= 2048
    names = ("FinUUV-Straight-v0.zip", "best_model.zip", "best_model_vecnormalize.pkl", "vecnormalize.pkl")
    for name in (*names, "config.yml", "evaluations.npz"):
        assert (run / name).is_file(), name
    with (run / "best_model_vecnormalize.pkl").open("rb") as handle:
        best_stats = pickle.load(handle)
    from agents.residual import ResidualPolicy

    best = load_trained_policy(str(run / "best_model.zip"))  # evaluated on the statistics it was saved with
    assert isinstance(best, ResidualPolicy)  # the shipped recipe learns a residual on the controller
    np.testing.assert_array_equal(best.model.vec_normalize.obs_rms.mean, best_stats.obs_rms.mean)
    checkpoint = load_trained_policy(str(run / "checkpoints" / "rl_model_1024_steps.zip"))
    assert isinstance(checkpoint, ResidualPolicy)  # a checkpoint flies as the residual it was trained as
    with (run / "checkpoints" / "rl_model_vecnormalize_1024_steps.pkl").open("rb") as handle:
        np.testing.assert_array_equal(checkpoint.model.vec_normalize.obs_rms.mean, pickle.load(handle).obs_rms.mean)
    evaluations = np.load(run / "evaluations.npz")
    assert list(evaluations["timesteps"]) == list(range(1024, result["timesteps"] + 1, 1024))
    config = yaml.safe_load((run / "config.yml").read_text())
    assert config["FinUUV-Straight-v0"]["env_kwargs"]["degradation"][0]["fin"] == "random"
    assert list((tmp_path / "tb").glob("FinUUV-Straight-v0_ppo_*"))
    # the trained model plugs into the same evaluation harness as the controller
    assert main(["evaluate", "--policy", str(run / "FinUUV-Straight-v0.zip"), "--episodes", "2", "--json"]) == 0
    assert "mean_reward" in json.loads(capsys.readouterr().out)
    model = load_trained_policy(str(run / "FinUUV-Straight-v0.zip"))
    assert model.model.vec_normalize is not None  # the VecNormalize statistics travel with the model


def test_resume_after_a_killed_run(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    argv = [
        *FIN_ENV,
        "train",
        "--algo",
        "ppo",
        "--env",
        "FinUUV-Straight-v0",
        "-n",
        "100000",
        "-f",
        str(logs),
        "--save-freq",
        "1024",
        "--eval-freq",
        "100000",
    ]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    ckpts = logs / "ppo" / "FinUUV-Straight-v0_1" / "checkpoints"
    deadline = time.time() + 120
    while time.time() < deadline and not list(ckpts.glob("rl_model_*_steps.zip")):
        time.sleep(0.5)
    time.sleep(1.0)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (logs / "ppo" / "FinUUV-Straight-v0_1" / "FinUUV-Straight-v0.zip").exists()  # it really died
    # checkpoints the kill did not cut short: the model and, written after it, its own VecNormalize statistics
    stats = {z: checkpoint_vecnormalize_path(z) for z in ckpts.glob("rl_model_*_steps.zip")}
    saved = sorted((z for z in stats if stats[z].is_file()), key=lambda z: int(z.stem.split("_")[-2]))
    assert saved, "the run was killed before its first complete checkpoint"
    (ckpts / "rl_model_99999999_steps.zip").write_bytes(b"PK\x03\x04 cut short")  # a kill mid-write: skipped
    # a checkpoint evaluates on its own VecNormalize statistics (the run's vecnormalize.pkl does not exist yet)
    with stats[saved[-1]].open("rb") as handle:
        expected = pickle.load(handle)
    from agents.residual import ResidualPolicy

    checkpoint_model = load_trained_policy(str(saved[-1]))
    assert isinstance(checkpoint_model, ResidualPolicy)  # the run's residual.yml, beside checkpoints/
    assert checkpoint_model.model.vec_normalize is not None
    np.testing.assert_array_equal(checkpoint_model.model.vec_normalize.obs_rms.mean, expected.obs_rms.mean)
    out = subprocess.run(
        [
            *argv[:8],
            "-n",
            "4096",
            "-f",
            str(logs),
            "--resume",
            "--save-freq",
            "1024",
            "--eval-freq",
            "100000",
            "--json",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["run_dir"].endswith("FinUUV-Straight-v0_1")  # the same run, continued
    assert result["resumed_from"] == str(saved[-1])  # the newest complete checkpoint
    assert result["timesteps"] >= 4096
    assert (logs / "ppo" / "FinUUV-Straight-v0_1" / "FinUUV-Straight-v0.zip").is_file()


def test_resume_without_a_run_is_one_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["train", "--algo", "ppo", "--env", "FinUUV-Turn-v0", "-f", str(tmp_path), "--resume"]
    assert main(argv) == 2
    assert "no earlier run" in capsys.readouterr().err


def test_hyperparams_are_validated_and_never_evaluated(tmp_path: Path) -> None:
    params = load_hyperparams("ppo", "FinUUV-Straight-v0")
    assert params.n_envs == 16 and params.normalize is True and params.algo_kwargs["gamma"] == 0.98
    assert params.env_kwargs["reward_weights"]["action_rate"] == 0.5 and params.policy_kwargs["net_arch"] == [128, 128]
    assert params.vec_env_wrapper == {
        "agents.residual.ResidualVecEnv": {"scale": 0.3, "penalty": 0.2, "deadzone": 0.08}
    }
    kinds = {item["kind"] for item in params.env_kwargs["degradation"]}
    assert len(kinds) == 8 and "dead_fin" not in kinds  # every kind a two-fin vehicle can survive
    hover = {item["kind"] for item in load_hyperparams("ppo", "FinUUV-Hover-v0").env_kwargs["degradation"]}
    assert len(hover) == 9  # every degradation kind of fin_env.degradation
    assert load_hyperparams("ppo", "FinUUV-Hover-v0").n_envs == 8  # no native vector env: fewer envs
    assert _parse_dict_call("dict(net_arch=dict(pi=[64], vf=[32]), log_std_init=-1)") == {
        "net_arch": {"pi": [64], "vf": [32]},
        "log_std_init": -1,
    }
    with pytest.raises(ConfigError, match="only literals"):
        _parse_dict_call("dict(activation_fn=__import__('os').system('true'))")
    bad = tmp_path / "ppo.yml"
    bad.write_text("FinUUV-Straight-v0:\n  n_envs: -2\n  n_timesteps: 100\n")
    with pytest.raises(ConfigError, match=r"n_envs.*greater than or equal to 1"):
        load_hyperparams("ppo", "FinUUV-Straight-v0", bad)
    bad.write_text("FinUUV-Straight-v0:\n  n_timesteps: 100\n  frame_stack: 4\n")
    with pytest.raises(ConfigError, match="frame_stack"):
        load_hyperparams("ppo", "FinUUV-Straight-v0", bad)


def test_lin_schedules_decay_linearly_and_bad_ones_name_the_field(tmp_path: Path) -> None:
    conf = tmp_path / "ppo.yml"
    conf.write_text("FinUUV-Straight-v0:\n  n_timesteps: 100\n  learning_rate: lin_3e-4\n  clip_range: 0.2\n")
    params = load_hyperparams("ppo", "FinUUV-Straight-v0", conf)
    assert params.algo_kwargs["learning_rate"] == "lin_3e-4"  # config.yml keeps the zoo spelling
    resolved = resolve_schedules(params.algo_kwargs)
    schedule = resolved["learning_rate"]
    assert isinstance(schedule, LinearSchedule) and resolved["clip_range"] == 0.2
    assert schedule(1.0) == pytest.approx(3e-4) and schedule(0.25) == pytest.approx(7.5e-5) and schedule(0.0) == 0.0
    assert pickle.loads(pickle.dumps(schedule))(0.5) == pytest.approx(1.5e-4)  # saved models keep it
    for text, match in (("exp_3e-4", "'lin_<number>'"), ("lin_fast", "'lin_<number>'"), ("lin_-1", "must be > 0")):
        conf.write_text(f"FinUUV-Straight-v0:\n  n_timesteps: 100\n  learning_rate: {text}\n")
        with pytest.raises(ConfigError, match=rf"learning_rate = '{text}': .*{match}"):
            load_hyperparams("ppo", "FinUUV-Straight-v0", conf)


def test_a_bundled_ppo_policy_for_every_task() -> None:
    tasks = [env_id.removeprefix("FinUUV-").rsplit("-v", 1)[0].lower() for env_id in ENV_IDS]
    assert {f"ppo-{task}" for task in tasks} <= set(bundled_policies())


@pytest.mark.parametrize("name", bundled_policies())
def test_every_bundled_policy_loads_by_name(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    from agents.residual import ResidualPolicy
    from fin_env import ENV_IDS

    model = load_trained_policy(name)
    network = model.model if isinstance(model, ResidualPolicy) else model
    assert network.vec_normalize is not None  # the VecNormalize statistics travel with the network
    env_id = next(e for e in ENV_IDS if e.lower().startswith(f"finuuv-{name.split('-', 1)[1]}-"))
    assert main(["evaluate", "--policy", name, "--env", env_id, "--episodes", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 1


@pytest.mark.slow
def test_rl_zoo_trains_with_our_config(tmp_path: Path) -> None:
    pytest.importorskip("rl_zoo3")
    argv = [
        sys.executable,
        "-m",
        "rl_zoo3.train",
        "--algo",
        "ppo",
        "--env",
        "FinUUV-Straight-v0",
        "--gym-packages",
        "fin_env",
        "--conf-file",
        str(Path(__file__).parents[2] / "configs" / "ppo.yml"),
        "-n",
        "2048",
        "-f",
        str(tmp_path),
    ]
    subprocess.run(argv, check=True, capture_output=True, cwd=tmp_path, timeout=600)
    assert (tmp_path / "ppo" / "FinUUV-Straight-v0_1" / "FinUUV-Straight-v0.zip").is_file()


def test_critic_warmup_holds_the_actor_still_then_lets_it_learn() -> None:
    import torch
    from stable_baselines3 import PPO

    from agents.callbacks import CriticWarmup
    from fin_env.envs.sb3 import make_sb3_vec_env

    def snapshot(model: PPO) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        policy = model.policy
        actor = [p.detach().clone() for p in (*policy.action_net.parameters(), policy.log_std)]
        actor += [p.detach().clone() for p in policy.mlp_extractor.policy_net.parameters()]
        critic = [
            p.detach().clone() for p in (*policy.value_net.parameters(), *policy.mlp_extractor.value_net.parameters())
        ]
        return actor, critic

    def changed(before: list[torch.Tensor], after: list[torch.Tensor]) -> bool:
        return any(not torch.equal(a, b) for a, b in zip(before, after))

    model = PPO("MlpPolicy", make_sb3_vec_env("FinUUV-Straight-v0", 2, seed=0), n_steps=32, batch_size=32, seed=0)
    actor0, critic0 = snapshot(model)
    model.learn(128, callback=CriticWarmup(rollouts=2))  # two updates with the actor frozen
    actor1, critic1 = snapshot(model)
    assert not changed(actor0, actor1) and changed(critic0, critic1)
    model.learn(128, callback=CriticWarmup(rollouts=2), reset_num_timesteps=False)  # a resumed run: warm-up is over
    actor2, _ = snapshot(model)
    assert changed(actor1, actor2)
    with pytest.raises(ValueError, match="rollouts"):
        CriticWarmup(rollouts=-1)


def test_every_evaluation_flies_the_same_episodes(tmp_path: Path) -> None:
    """With the actor held still (warm-up) and no normalisation every evaluation point is the same number."""
    from agents.train import train

    conf = tmp_path / "ppo.yml"
    entry = {"n_envs": 2, "n_timesteps": 256, "normalize": False, "n_steps": 64, "batch_size": 64}
    entry["callback"] = [{"agents.callbacks.CriticWarmup": {"rollouts": 10}}]
    entry["env_kwargs"] = {"degradation": [{"kind": "drag_scale", "scale": {"uniform": [0.8, 2.0]}, "probability": 1}]}
    conf.write_text(yaml.safe_dump({"FinUUV-Straight-v0": entry}))
    result = train(
        "ppo", "FinUUV-Straight-v0", seed=3, log_folder=tmp_path, conf_file=conf, eval_freq=64, eval_episodes=2
    )
    evaluations = np.load(Path(result.run_dir) / "evaluations.npz")
    returns = evaluations["results"]
    assert returns.shape == (4, 2) and len(set(returns[:, 0])) == 1 and len(set(returns[:, 1])) == 1
    assert returns[0, 0] != returns[0, 1]  # two different episodes (drag drawn per episode), the same two each time


@pytest.mark.parametrize("history", [0, 2], ids=["memoryless", "history"])
def test_residual_recipe_trains_on_the_native_env_and_deploys_as_a_residual_policy(
    history: int, tmp_path: Path, capsys: pytest.CaptureFixture[str], residual_conf: Callable[..., Path]
) -> None:
    """The residual recipe end to end (train, resume-free reload, evaluate), without and with an observation history."""
    from agents.residual import ResidualPolicy

    conf = residual_conf({"scale": 0.25, "penalty": 0.1, **({"history": history} if history else {})})
    argv = ["train", "--algo", "ppo", "--env", "FinUUV-Turn-v0", "-conf", str(conf), "-f", str(tmp_path / "logs")]
    assert main([*argv, "--eval-freq", "128", "--save-freq", "128", "--json"]) == 0
    run = Path(json.loads(capsys.readouterr().out)["run_dir"])
    assert yaml.safe_load((run / "residual.yml").read_text()) == {
        "env": "FinUUV-Turn-v0",
        "scale": 0.25,
        **({"history": history} if history else {}),
    }
    assert yaml.safe_load((run / "result.yml").read_text())["timesteps"] >= 256
    policy = load_trained_policy(str(run / "FinUUV-Turn-v0.zip"))
    assert isinstance(policy, ResidualPolicy) and policy.scale == 0.25 and policy.model.vec_normalize is not None
    assert policy.residual.history == history
    assert (
        policy.model.observation_space.shape[0] == (1 + history) * gym.make("FinUUV-Turn-v0").observation_space.shape[0]
    )
    assert (
        main(["evaluate", "--policy", str(run / "FinUUV-Turn-v0.zip"), "--env", "FinUUV-Turn-v0", "--episodes", "1"])
        == 0
    )
    conf.write_text("FinUUV-Turn-v0:\n  n_timesteps: 100\n  callback: agents.callbacks.NoSuchCallback\n")
    assert main(argv) == 2
    assert "NoSuchCallback': no such class" in capsys.readouterr().err


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_the_shipped_recipe_trains_end_to_end_for_each_algorithm(
    algo: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The shipped entry of each algorithm (its wrapper, callbacks and training faults), on a tiny budget."""
    from agents.residual import ResidualPolicy
    from agents.train import CONFIG_DIR

    entry = load_hyperparams(algo, "FinUUV-Straight-v0").model_dump()
    shipped = yaml.safe_load((CONFIG_DIR / f"{algo}.yml").read_text())["FinUUV-Straight-v0"]
    small = {**shipped, "n_envs": 2}
    small.update({"n_steps": 64, "batch_size": 64} if algo == "ppo" else {"learning_starts": 64, "batch_size": 32})
    conf = tmp_path / f"{algo}.yml"
    conf.write_text(yaml.safe_dump({"FinUUV-Straight-v0": small}))
    argv = ["train", "--algo", algo, "--env", "FinUUV-Straight-v0", "-n", "256", "-conf", str(conf)]
    assert main([*argv, "-f", str(tmp_path / "logs"), "--eval-freq", "128", "--save-freq", "128", "--json"]) == 0
    run = Path(json.loads(capsys.readouterr().out)["run_dir"])
    policy = load_trained_policy(str(run / "FinUUV-Straight-v0.zip"))
    assert isinstance(policy, ResidualPolicy) and entry["vec_env_wrapper"] is not None
    assert main(["evaluate", "--policy", str(run / "FinUUV-Straight-v0.zip"), "--episodes", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 1


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_the_sac_recipe_is_the_ppo_recipe_for_every_task(env_id: str) -> None:
    """Same training faults, reward weights and residual settings: only the algorithm's own settings differ."""
    ppo, sac = load_hyperparams("ppo", env_id), load_hyperparams("sac", env_id)
    assert sac.env_kwargs == ppo.env_kwargs and sac.vec_env_wrapper == ppo.vec_env_wrapper
    assert sac.env_kwargs["degradation"]


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_the_recurrent_recipe_is_the_ppo_recipe_with_an_lstm(env_id: str) -> None:
    """configs/ppo_lstm.yml: every setting of the PPO entry, the policy an LSTM one with its own three settings."""
    ppo, lstm = load_hyperparams("ppo", env_id).model_dump(), load_hyperparams("ppo_lstm", env_id).model_dump()
    assert lstm.pop("policy") == "MlpLstmPolicy" and ppo.pop("policy") == "MlpPolicy"
    extra = {k: lstm["policy_kwargs"].pop(k) for k in ("lstm_hidden_size", "n_lstm_layers", "enable_critic_lstm")}
    assert extra == {"lstm_hidden_size": 64, "n_lstm_layers": 1, "enable_critic_lstm": True}
    assert lstm == ppo


def test_the_cli_offers_the_algorithms_training_knows() -> None:
    from agents.train import ALGOS
    from fin_env.cli.parser import TRAIN_ALGOS

    assert TRAIN_ALGOS == ALGOS


def test_residual_meta_takes_the_wrapper_s_default_scale(tmp_path: Path) -> None:
    from agents.train import _residual_meta

    conf = tmp_path / "ppo.yml"
    conf.write_text("FinUUV-Turn-v0:\n  n_timesteps: 100\n  vec_env_wrapper: agents.residual.ResidualVecEnv\n")
    assert _residual_meta("FinUUV-Turn-v0", load_hyperparams("ppo", "FinUUV-Turn-v0", conf)) == {
        "env": "FinUUV-Turn-v0",
        "scale": 0.3,
    }
    conf.write_text("FinUUV-Turn-v0:\n  n_timesteps: 100\n")
    assert _residual_meta("FinUUV-Turn-v0", load_hyperparams("ppo", "FinUUV-Turn-v0", conf)) is None


def test_residual_meta_records_common_mode_and_the_loader_reads_it(tmp_path: Path) -> None:
    from agents.train import _residual_meta

    conf = tmp_path / "ppo.yml"
    conf.write_text(
        "FinUUV-Climb-v0:\n  n_timesteps: 100\n  vec_env_wrapper:\n"
        "    - agents.residual.ResidualVecEnv: {scale: 0.2, common_mode: true, deadzone: 0.1}\n"
    )
    meta = _residual_meta("FinUUV-Climb-v0", load_hyperparams("ppo", "FinUUV-Climb-v0", conf))
    assert meta == {"env": "FinUUV-Climb-v0", "scale": 0.2, "common_mode": True, "deadzone": 0.1}


def test_auto_vec_env_trains_on_single_envs_where_the_native_env_does_not_run_and_native_says_why() -> None:
    sensor_rate = {"sensors": {"ekf": {"mode": "sensor_rate"}}}
    with pytest.warns(UserWarning, match="sensor_rate.*DummyVecEnv"):
        assert _native_vec_env("FinUUV-Straight-v0", 2, 0, sensor_rate, strict=False) is None
    with pytest.raises(ConfigError, match=r"--vec-env native: sensors\.ekf\.mode = 'sensor_rate'"):
        _native_vec_env("FinUUV-Straight-v0", 2, 0, sensor_rate, strict=True)
