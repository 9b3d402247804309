"""The fin-env command: JSON contracts, files written, one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fin_env.cli import main


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


def test_thrust_drag_json_and_plot(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    result = run_json(capsys, "thrust-drag", "--vehicle", "two_fin", "--json", "--out", str(tmp_path))
    assert result["crossing_speed_mps"] == pytest.approx(0.35, abs=0.01)
    assert (tmp_path / "thrust_drag.png").stat().st_size > 10_000


def test_open_loop_json_keys_csv_and_plot(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    argv = ["open-loop", "--vehicle", "two_fin", "--left-thrust", "1", "--right-thrust", "1", "--duration", "15"]
    result = run_json(capsys, *argv, "--json", "--out", str(tmp_path))
    assert {"speed_at_5s", "top_speed", "mean_speed_10s", "mean_speed_15s"} <= set(result)
    assert result["top_speed"] == pytest.approx(0.35, abs=0.02)
    lines = (tmp_path / "open_loop.csv").read_text().splitlines()
    assert lines[0].startswith("t_s,x_m,y_m,z_m,phi_deg,theta_deg,psi_deg")
    assert len(lines) == 1 + 38 * 40 + 1  # header, 38 cycles of 40 substeps, final state
    assert (tmp_path / "open_loop.png").stat().st_size > 10_000


def test_drag_scale_flag(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["open-loop", "--left-thrust", "1", "--right-thrust", "1", "--duration", "15", "--drag-scale", "1.85"]
    result = run_json(capsys, *argv, "--json")
    assert result["mean_speed_10s"] == pytest.approx(0.24, abs=0.015)


def test_bench_plant_reports_a_rate(capsys: pytest.CaptureFixture[str]) -> None:
    result = run_json(capsys, "bench", "--plant", "--json", "--cycles", "50", "--repeats", "2")
    assert result["fin_cycles_per_s"] > 0 and result["substeps_per_cycle"] == 40


def test_four_fin_open_loop_by_fin_name(capsys: pytest.CaptureFixture[str]) -> None:
    argv = [
        "open-loop",
        "--vehicle",
        "four_fin",
        "--thrust",
        "rear_left=1",
        "--thrust",
        "rear_right=1",
        "--duration",
        "4",
    ]
    result = run_json(capsys, *argv, "--json")
    assert result["top_speed"] > 0.1


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["thrust-drag", "--vehicle", "three_fin"], "unknown vehicle 'three_fin'"),
        (["open-loop", "--thrust", "middle=1"], "unknown fin 'middle'"),
        (["open-loop", "--vehicle", "missing.yaml"], "does not exist"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys: pytest.CaptureFixture[str], argv: list[str], message: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_out_of_range_membership_is_an_argparse_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["open-loop", "--left-thrust", "1.5"])
    assert info.value.code == 2
    assert "membership must be in [-1, 1]" in capsys.readouterr().err
