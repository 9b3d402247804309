"""The reference-table command on a tiny budget: trains each seed once, reuses finished runs, writes its files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from agents.reference_table import find_run, t_interval
from fin_env.cli import main


def test_t_interval_is_students() -> None:
    mean, low, high = t_interval([1.0, 2.0, 3.0])
    assert mean == 2.0 and high - mean == pytest.approx(4.302653 * 1.0 / np.sqrt(3), rel=1e-6)
    assert np.isnan(t_interval([5.0])[1])


def test_reference_table_trains_two_seeds_then_reuses_them(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    conf = tmp_path / "ppo.yml"
    entry = {"n_envs": 2, "n_timesteps": 128, "normalize": True, "n_steps": 64, "batch_size": 64}
    conf.write_text(yaml.safe_dump({"FinUUV-Climb-v0": entry}))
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
    conf.write_text(yaml.safe_dump({"FinUUV-Climb-v0": {**entry, "gamma": 0.9}}))  # another recipe: not reused
    assert main([*argv[:5], *argv[6:]]) == 0  # seed 0 only
    assert sorted(p.name for p in (tmp_path / "logs" / "ppo").iterdir()) == [*runs, "FinUUV-Climb-v0_3"]
