"""Training-only tracking terms: hand-computed values, the env's own reward untouched, errors at the edge."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import fin_env  # noqa: F401  (registers the IDs)
from agents.shaping import TrackingTerms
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
