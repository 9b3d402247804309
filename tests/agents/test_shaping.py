"""Training-only tracking terms and paired terms: hand-computed values, the env's own reward untouched, errors at the
edge, the shadow controller flying the same episode."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import fin_env  # noqa: F401  (registers the IDs)
from agents.shaping import PairedTerms, TrackingTerms
from baselines.membership import MembershipController
from fin_env.cli import main
from fin_env.config import ConfigError


def test_terms_are_the_bounded_squares_of_the_true_errors() -> None:
    shaping = TrackingTerms(gym.make("FinUUV-Straight-v0"), heading_weight=2.0, speed_weight=1.0)
    # 0.5° on a 1° scale: 2·0.25; 0.025 m/s on the default 0.05 m/s scale: 1·0.25
    assert shaping.terms({"heading_error_deg": -0.5, "speed_error_mps": 0.025}) == pytest.approx((-0.5, -0.25))
    # far off, each term is capped at 4·w, as the tasks' own bounded squares are
    assert shaping.terms({"heading_error_deg": 30.0, "speed_error_mps": -1.0}) == pytest.approx((-8.0, -4.0))
    assert shaping.terms({}) == (-0.0, -0.0)  # a step without the errors costs nothing


def test_step_adds_the_terms_to_the_env_s_own_reward() -> None:
    plain, shaped = gym.make("FinUUV-Hover-v0"), TrackingTerms(gym.make("FinUUV-Hover-v0"), 1.0, 1.0, 3.0, 0.01)
    plain.reset(seed=3)
    shaped.reset(seed=3)
    action = np.full(plain.action_space.shape, 0.2, dtype=np.float32)
    for _ in range(3):
        _, reward, _, _, info = plain.step(action)
        _, shaped_reward, _, _, shaped_info = shaped.step(action)
        expected = -1.0 * min(info["heading_error_deg"] ** 2, 4.0) - 3.0 * min(
            (info["speed_error_mps"] / 0.01) ** 2, 4.0
        )
        assert expected < 0.0 and shaped_reward == pytest.approx(reward + expected, rel=1e-12)
        # the env's reward terms, as the info reports them, are the env's: evaluation never sees the shaping
        assert {k: v for k, v in shaped_info.items() if k.startswith("reward_")} == {
            k: v for k, v in info.items() if k.startswith("reward_")
        }


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"heading_weight": -1.0}, r"heading_weight = -1\.0: must be a finite number ≥ 0"),
        ({"speed_scale_mps": 0.0}, r"speed_scale_mps = 0\.0: must be a finite number > 0"),
        ({"heading_scale_deg": float("nan")}, r"heading_scale_deg = nan"),
        ({"speed_weight": float("inf")}, r"speed_weight = inf"),
    ],
)
def test_bad_settings_name_the_field(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        TrackingTerms(gym.make("FinUUV-Straight-v0"), **kwargs)


def test_the_zoo_env_wrapper_form_trains_with_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    conf = tmp_path / "ppo.yml"
    entry = {
        "n_envs": 2,
        "n_steps": 64,
        "batch_size": 64,
        "n_epochs": 1,
        "policy_kwargs": {"net_arch": [16]},
        "env_wrapper": [{"agents.shaping.TrackingTerms": {"heading_weight": 1.0, "speed_scale_mps": 0.0}}],
    }
    conf.write_text(yaml.safe_dump({"FinUUV-Straight-v0": {**entry, "n_timesteps": 128}}))
    argv = ["train", "--algo", "ppo", "--vec-env", "dummy", "--env", "FinUUV-Straight-v0", "-f", str(tmp_path / "logs")]
    assert main([*argv, "-conf", str(conf)]) != 0  # the wrapper's check reaches the trainer's one-line error
    assert "TrackingTerms speed_scale_mps = 0.0: must be a finite number > 0" in capsys.readouterr().err
    entry["env_wrapper"] = [{"agents.shaping.TrackingTerms": {"heading_weight": 1.0}}]
    conf.write_text(yaml.safe_dump({"FinUUV-Straight-v0": {**entry, "n_timesteps": 128}}))
    assert main([*argv, "-conf", str(conf), "--json"]) == 0
    run = Path(json.loads(capsys.readouterr().out)["run_dir"])
    recorded = yaml.safe_load((run / "config.yml").read_text())["FinUUV-Straight-v0"]["env_wrapper"]
    assert recorded == {"agents.shaping.TrackingTerms": {"heading_weight": 1.0}}


WEAK_FIN = [{"kind": "fin_efficiency", "fin": "random", "efficiency": 0.4, "probability": 1.0}]


def _fly(env: gym.Env, seed: int, offset: float = 0.0) -> tuple[list[float], list[float], int]:
    """One episode of the controller's commands (plus a constant ``offset``): rewards, paired costs, steps."""
    controller = MembershipController(env.unwrapped.vehicle)  # type: ignore[attr-defined]
    obs, _ = env.reset(seed=seed)
    rewards, costs, start = [], [], True
    while True:
        base, _ = controller.predict(obs[None], episode_start=np.array([start]))
        start = False
        obs, reward, terminated, truncated, info = env.step(np.clip(base[0] + offset, -1.0, 1.0))
        rewards.append(float(reward))
        costs.append(info.get("reward_paired", np.nan))
        if terminated or truncated:
            return rewards, costs, len(rewards)


def test_the_controller_s_own_commands_cost_nothing_on_every_step_of_a_faulty_episode() -> None:
    # the shadow is the same episode (fault, start, sensor noise): the controller's commands match it bit for bit
    env = PairedTerms(gym.make("FinUUV-Hover-v0", degradation=WEAK_FIN), 1.0, 1.0, 1.0, 0.01, failure_weight=5.0)
    for seed in (0, 7):
        rewards, costs, steps = _fly(env, seed)
        plain_rewards, _, plain_steps = _fly(gym.make("FinUUV-Hover-v0", degradation=WEAK_FIN), seed)
        assert steps == plain_steps and costs == [0.0] * steps
        assert rewards == plain_rewards


def test_flying_worse_than_the_controller_costs_the_excess_and_lost_success() -> None:
    kwargs = {"heading_weight": 2.0, "speed_weight": 0.5, "speed_scale_mps": 0.01, "failure_weight": 5.0}
    env = PairedTerms(gym.make("FinUUV-Hover-v0"), **kwargs)
    plain = gym.make("FinUUV-Hover-v0")
    controller, learner = MembershipController(plain.unwrapped.vehicle), MembershipController(plain.unwrapped.vehicle)
    shadow_obs, _ = plain.reset(seed=4)
    obs, _ = env.reset(seed=4)
    lost = False
    for step in range(40):
        base, _ = controller.predict(shadow_obs[None], episode_start=np.array([step == 0]))
        shadow_obs, _, _, _, shadow = plain.step(base[0])  # the controller alone, by hand
        mine, _ = learner.predict(obs[None], episode_start=np.array([step == 0]))
        obs, _, _, _, info = env.step(np.clip(mine[0] + 0.6, -1.0, 1.0))  # a constant push off the controller's
        heading = max(abs(info["heading_error_deg"]) - abs(shadow["heading_error_deg"]), 0.0)
        speed = max(abs(info["speed_error_mps"]) - abs(shadow["speed_error_mps"]), 0.0)
        expected = -(2.0 * heading + 0.5 * speed / 0.01)
        if not info["is_success"] and shadow["is_success"] and not lost:
            expected, lost = expected - 5.0, True
        assert info["reward_paired"] == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert lost  # the push drifts the vehicle out of its 0.1 m box while the controller holds it


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"failure_weight": -1.0}, r"PairedTerms failure_weight = -1\.0: must be a finite number ≥ 0"),
        ({"speed_scale_mps": 0.0}, r"PairedTerms speed_scale_mps = 0\.0: must be a finite number > 0"),
    ],
)
def test_paired_terms_bad_settings_name_the_field(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        PairedTerms(gym.make("FinUUV-Hover-v0"), **kwargs)
