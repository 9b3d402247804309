"""``fin-env ekf``: the JSON contract and the files ``--out`` writes."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from fin_env.cli import main

KEYS = (
    "ekf_pitch_rms_deg",
    "ekf_roll_rms_deg",
    "gyro_pitch_error_final_deg",
    "gyro_roll_error_final_deg",
    "dead_reckoning_error_final_m",
)


def test_ekf_json_and_outputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["ekf", "--duration", "30", "--seed", "0", "--json", "--out", str(tmp_path)]) == 0
    result = json.loads(capsys.readouterr().out)
    for key in KEYS:
        assert isinstance(result[key], float)
    assert result["ekf_pitch_rms_deg"] < 1.5 and result["ekf_roll_rms_deg"] < 1.5
    assert result["gyro_pitch_error_final_deg"] > 5.0
    assert result["dead_reckoning_error_final_with_fixes_m"] < result["dead_reckoning_error_final_m"]
    png, table = Path(result["figure"]), Path(result["csv"])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with table.open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 75
    assert {"t_s", "true_theta_deg", "ekf_theta_deg", "gyro_theta_deg", "dr_north_m"} <= set(rows[0])
    assert float(rows[-1]["t_s"]) == pytest.approx(30.0)


def test_ekf_same_seed_same_json(capsys: pytest.CaptureFixture[str]) -> None:
    outputs = []
    for seed in ("3", "3", "4"):
        assert main(["ekf", "--duration", "4", "--seed", seed, "--json", "--policy", "honest"]) == 0
        outputs.append(capsys.readouterr().out)
    assert outputs[0] == outputs[1]
    assert outputs[0] != outputs[2]


def test_ekf_rejects_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["ekf", "--seed", "-1"]) == 2
    assert "--seed" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["ekf", "--mode", "fast"])
