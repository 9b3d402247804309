"""The reference-table command on a tiny budget: trains each seed once, reuses finished runs, writes its files."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from agents.evaluation import evaluate
from agents.reference_table import EVAL_SEED, find_run, t_interval, training_faults
from fin_env.cli import main


def test_t_interval_is_students() -> None:
    mean, low, high = t_interval([1.0, 2.0, 3.0])
    assert mean == 2.0 and high - mean == pytest.approx(4.302653 * 1.0 / np.sqrt(3), rel=1e-6)
    assert np.isnan(t_interval([5.0])[1])


FAULTS = [{"kind": "fin_efficiency", "fin": "left", "efficiency": 0.3, "probability": 1.0}]  # the tiny recipe's


def tiny_recipe(tmp_path: Path) -> tuple[Path, dict[str, Any]]:
    """A Climb recipe of 128 steps training with a weak left fin in every episode: its file and its entry."""
    entry = {"n_envs": 2, "n_timesteps": 128, "normalize": True, "n_steps": 64, "batch_size": 64}
    entry["env_kwargs"] = {"degradation": FAULTS}
    conf = tmp_path / "ppo.yml"
    conf.write_text(yaml.safe_dump({"FinUUV-Climb-v0": entry}))
    return conf, entry


@pytest.mark.parametrize(
    ("flag", "value"),
    [("--episodes", "0"), ("--eval-freq", "0"), ("--jobs", "0"), ("--grid-episodes", "-1"), ("--curve-every", "0")],
)
def test_reference_table_refuses_a_bad_count_before_training(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flag: str, value: str
) -> None:
    conf, _ = tiny_recipe(tmp_path)  # a tiny budget, should a check be missing
    argv = ["reference-table", "--env", "FinUUV-Climb-v0", "-conf", str(conf), "-f", str(tmp_path / "logs")]
    assert main([*argv, "--out", str(tmp_path / "ref"), "--grid", flag, value]) == 2
    assert f"{flag} {value}: must be ≥ 1" in capsys.readouterr().err
    assert not (tmp_path / "logs").exists()  # nothing trained


def test_curve_faults_need_checkpoint_curves(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["reference-table", "--env", "FinUUV-Climb-v0", "-f", str(tmp_path / "logs"), "--curve-faults"]
    assert main([*argv, "--out", str(tmp_path / "ref")]) == 2
    assert "--curve-faults: only with --curves checkpoints" in capsys.readouterr().err
    assert not (tmp_path / "logs").exists()


def test_reference_table_trains_two_seeds_then_reuses_them(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    conf, entry = tiny_recipe(tmp_path)
    argv = ["reference-table", "--env", "FinUUV-Climb-v0", "--seeds", "0", "1", "-conf", str(conf)]
    argv += [
        "-f",
        str(tmp_path / "logs"),
        "--out",
        str(tmp_path / "ref"),
        "--episodes",
        "2",
        "--eval-freq",
        "64",
        "--json",
    ]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    (row,) = result["rows"]
    assert row["env"] == "FinUUV-Climb-v0" and row["runs"] == 2 and row["timesteps"] == 128
    assert row["mean_reward_ci_low"] <= row["mean_reward"] <= row["mean_reward_ci_high"]
    runs = sorted(p.name for p in (tmp_path / "logs" / "ppo").iterdir())
    assert runs == ["FinUUV-Climb-v0_1", "FinUUV-Climb-v0_2"]
    assert find_run(tmp_path / "logs", "ppo", "FinUUV-Climb-v0", 1, 128) == tmp_path / "logs/ppo/FinUUV-Climb-v0_2"
    assert row["controller"]["success_rate"] == 1.0 and row["controller"]["mean_heading_error_deg"] > 0
    table = Path(result["table"]).read_text()
    assert "| `FinUUV-Climb-v0` | 2 |" in table and "learning_curves_ppo.png" in table
    assert "| controller (`membership`) | — | — | — |" in table
    assert Path(result["figure"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads(Path(result["json"]).read_text())["rows"] == result["rows"]
    assert main(argv) == 0  # finished runs are reused, not trained again
    assert json.loads(capsys.readouterr().out)["rows"] == result["rows"]
    assert sorted(p.name for p in (tmp_path / "logs" / "ppo").iterdir()) == runs
    # learning curves from the checkpoints (one at every --eval-freq point), each on the same nominal episodes
    assert main([*argv, "--curves", "checkpoints", "--curve-every", "64", "--curve-episodes", "1"]) == 0
    curved = json.loads(capsys.readouterr().out)
    assert curved["curves"] == "checkpoints" and curved["rows"] == result["rows"]  # the table itself is unchanged
    assert "checkpoints every 64 steps, 1 nominal episodes" in Path(curved["table"]).read_text()
    first = tmp_path / "logs/ppo/FinUUV-Climb-v0_1"
    stored = json.loads((first / "curve_checkpoints.json").read_text())
    assert stored["key"] == {"every": 64, "episodes": 1, "seed": EVAL_SEED}
    assert sorted(stored["points"]) == ["128", "64"]
    flown = evaluate(str(first / "checkpoints/rl_model_128_steps.zip"), "FinUUV-Climb-v0", episodes=1, seed=EVAL_SEED)
    assert stored["points"]["128"] == flown["mean_reward"]
    assert main([*argv, "--curves", "checkpoints", "--curve-every", "128", "--curve-episodes", "1", "--jobs", "2"]) == 0
    assert json.loads(capsys.readouterr().out)["curve_every"] == 128  # in worker processes, the same point
    assert json.loads((first / "curve_checkpoints.json").read_text())["points"] == {"128": flown["mean_reward"]}
    hand = evaluate("membership", "FinUUV-Climb-v0", episodes=1, seed=EVAL_SEED)["mean_reward"]
    assert curved["curve_controller"] == {"FinUUV-Climb-v0": hand}  # the dashed line: the same episodes
    # on episodes of the training faults instead (the tiny recipe's faults: a weak left fin in every episode)
    assert training_faults(first, "FinUUV-Climb-v0") == FAULTS
    curve_args = ["--curves", "checkpoints", "--curve-every", "128", "--curve-episodes", "1"]
    assert main([*argv, *curve_args, "--curve-faults"]) == 0
    faulted = json.loads(capsys.readouterr().out)
    weak = evaluate("membership", "FinUUV-Climb-v0", episodes=1, seed=EVAL_SEED, degradation=FAULTS)["mean_reward"]
    assert faulted["curve_faults"] is True and faulted["curve_controller"] == {"FinUUV-Climb-v0": weak}
    assert weak != hand  # a weak fin costs the controller return
    stored = json.loads((first / "curve_checkpoints_faults.json").read_text())["points"]
    flown = evaluate(str(first / "checkpoints/rl_model_128_steps.zip"), "FinUUV-Climb-v0", 1, EVAL_SEED, FAULTS)
    assert stored == {"128": flown["mean_reward"]}
    conf.write_text(yaml.safe_dump({"FinUUV-Climb-v0": {**entry, "gamma": 0.9}}))  # another recipe: not reused
    assert main([*argv[:5], *argv[6:]]) == 0  # seed 0 only
    assert sorted(p.name for p in (tmp_path / "logs" / "ppo").iterdir()) == [*runs, "FinUUV-Climb-v0_3"]


def test_reference_table_grid_gives_each_seed_s_verdict(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``--grid``: each seed's model on the task's grid cells against the controller, its verdict in the table."""
    conf, entry = tiny_recipe(tmp_path)
    grid = tmp_path / "grid.yaml"
    sweep = {"name": "left_fin_efficiency", "description": "left-fin thrust efficiency", "parameter": "efficiency"}
    sweep |= {"item": {"kind": "fin_efficiency", "fin": "left"}, "severities": [1.0, 0.4]}
    grid.write_text(yaml.safe_dump({"policies": ["membership"], "tasks": ["FinUUV-Climb-v0"], "degradations": [sweep]}))
    argv = ["reference-table", "--env", "FinUUV-Climb-v0", "--seeds", "0", "1", "-conf", str(conf), "--grid"]
    argv += ["--grid-config", str(grid), "--grid-episodes", "2", "-f", str(tmp_path / "logs"), "--out"]
    argv += [str(tmp_path / "ref"), "--episodes", "1", "--eval-freq", "64", "--json"]
    assert main(argv) == 0
    (row,) = json.loads(capsys.readouterr().out)["rows"]
    verdict = row["grid"]
    assert verdict["cells"] == 2 and verdict["episodes_per_cell"] == 2
    assert len(verdict["cells_passed"]) == len(verdict["strictly_better"]) == len(verdict["failing"]) == 2
    assert all(0 <= n <= 2 for n in verdict["cells_passed"])
    assert all(passed + len(fails) == 2 for passed, fails in zip(verdict["cells_passed"], verdict["failing"]))
    report = Path(verdict["report"])
    assert report.is_file() and report.parent == tmp_path / "logs" / "grid_ppo" / "FinUUV-Climb-v0"
    table = (tmp_path / "ref" / "reference_ppo.md").read_text()
    cells = [f"{p} ({b})" for p, b in zip(verdict["cells_passed"], verdict["strictly_better"])]
    assert f"| `FinUUV-Climb-v0` | 2 | {cells[0]} | {cells[1]} |" in table


def test_reference_table_of_a_recurrent_ppo_with_checkpoint_curves(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--algo ppo_lstm``: RecurrentPPO trained, its final model and checkpoints flown with their LSTM state."""
    _, entry = tiny_recipe(tmp_path)
    conf = tmp_path / "ppo_lstm.yml"
    lstm = {**entry, "policy": "MlpLstmPolicy", "policy_kwargs": {"lstm_hidden_size": 8}}
    conf.write_text(yaml.safe_dump({"FinUUV-Climb-v0": lstm}))
    argv = ["reference-table", "--algo", "ppo_lstm", "--env", "FinUUV-Climb-v0", "--seeds", "0", "-conf", str(conf)]
    argv += ["-f", str(tmp_path / "logs"), "--out", str(tmp_path / "ref"), "--episodes", "1", "--eval-freq", "64"]
    assert main([*argv, "--curves", "checkpoints", "--curve-every", "128", "--curve-episodes", "1", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["algo"] == "ppo_lstm" and result["rows"][0]["timesteps"] == 128
    run = tmp_path / "logs/ppo_lstm/FinUUV-Climb-v0_1"
    flown = evaluate(str(run / "checkpoints/rl_model_128_steps.zip"), "FinUUV-Climb-v0", episodes=1, seed=EVAL_SEED)
    assert json.loads((run / "curve_checkpoints.json").read_text())["points"] == {"128": flown["mean_reward"]}
    assert Path(result["table"]).name == "reference_ppo_lstm.md"
