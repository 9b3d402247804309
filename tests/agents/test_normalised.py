"""Normalised scores (0 = random, 100 = mpc-oracle), their IQM and stratified bootstrap, on hand-made numbers."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from agents.normalised import aggregate_scores, can_normalise, ceiling_check, iqm, normalised_scores
from agents.robustness import CSV_COLUMNS, GridResult, RobustnessConfig
from agents.robustness_report import write_report

# two cells, two episodes each: (return, heading RMS) per policy and episode
TABLE = {
    ("eff", 1.0): {
        "random": [(-110, 45), (-90, 35)],
        "mpc-oracle": [(-12, 3), (-8, 1)],
        "membership": [(-60, 22), (-50, 20)],
    },
    ("eff", 0.5): {
        "random": [(-100, 40), (-100, 40)],
        "mpc-oracle": [(-100, 4), (-100, 4)],
        "membership": [(-80, 13), (-80, 31)],
    },
}


def rows(table: dict[tuple[str, float], dict[str, list[tuple[float, float]]]] = TABLE) -> list[dict[str, Any]]:
    out = []
    for (degradation, severity), policies in table.items():
        for policy, episodes in policies.items():
            for k, (ret, heading) in enumerate(episodes):
                row: dict[str, Any] = dict.fromkeys(CSV_COLUMNS, 0.0)
                row.update(policy=policy, task="FinUUV-Straight-v0", degradation=degradation, parameter="efficiency")
                row.update(severity=severity, episode=k, seed=10_000_000 + k, termination="time_limit", failed=0)
                row.update({"return": float(ret), "heading_rms_deg": float(heading), "success": 1, "steps": 75})
                row.update(speed_error_rms_mps=0.1, energy_per_cycle=1.0, max_attitude_deg=1.0, duration_s=30.0)
                out.append(row)
    return out


def scores_by(policy: str, severity: float) -> dict[str, Any]:
    (row,) = [r for r in normalised_scores(rows()) if r["policy"] == policy and r["severity"] == severity]
    return row


def test_floor_scores_0_ceiling_100_and_a_policy_halfway_50() -> None:
    assert scores_by("random", 1.0)["return_score"] == pytest.approx(0.0)
    assert scores_by("mpc-oracle", 1.0)["return_score"] == pytest.approx(100.0)
    membership = scores_by("membership", 1.0)
    # cell means: random −100, oracle −10, membership −55 → 100·(−55 + 100)/90 = 50; episodes −60, −50
    assert membership["return_score"] == pytest.approx(50.0)
    assert membership["return_episodes"] == pytest.approx([100 * 40 / 90, 100 * 50 / 90])
    # an error (lower is better) on the same scale: random 40°, oracle 2°, membership 21° → 50
    assert membership["heading_rms_deg_score"] == pytest.approx(50.0)


def test_a_cell_where_floor_and_ceiling_tie_has_no_score() -> None:
    tied = scores_by("membership", 0.5)
    assert math.isnan(tied["return_score"])  # random and oracle both −100
    # heading 40° vs 4°: membership 13° and 31° → 75 and 25, mean 50
    assert tied["heading_rms_deg_episodes"] == pytest.approx([75.0, 25.0])
    assert aggregate_scores(normalised_scores(rows()), "return")["membership"]["cells"] == 1


def test_a_cell_without_the_floor_is_an_error() -> None:
    no_floor = [r for r in rows() if not (r["policy"] == "random" and r["severity"] == 0.5)]
    with pytest.raises(ValueError, match="random"):
        normalised_scores(no_floor)
    assert can_normalise(["membership", "random", "mpc-oracle"]) and not can_normalise(["membership", "mpc"])


def test_iqm_is_the_mean_of_the_middle_half() -> None:
    x = [100.0, 1.0, 7.0, 3.0, 5.0, -50.0, 4.0, 2.0]  # sorted: −50 1 2 3 4 5 7 100 → middle half 2 3 4 5
    assert iqm(x) == pytest.approx(3.5)
    assert iqm([7.0]) == 7.0 and math.isnan(iqm([]))


def test_aggregate_is_the_iqm_over_cells_with_a_seeded_stratified_interval() -> None:
    scores = normalised_scores(rows())
    heading = aggregate_scores(scores, "heading_rms_deg", resamples=500, seed=3)
    m = heading["membership"]
    # membership's four episode scores: 100·(40 − 22)/38, 100·(40 − 20)/38, 75, 25 → IQM of the middle two
    episodes = sorted([100 * 18 / 38, 100 * 20 / 38, 75.0, 25.0])
    assert m["iqm"] == pytest.approx(np.mean(episodes[1:3])) and m["cells"] == 2
    assert m["ci_low"] <= m["iqm"] <= m["ci_high"] and m["ci_low"] < m["ci_high"]
    # resampling within a cell keeps one episode per cell at least: the interval stays inside the cells' extremes
    assert episodes[0] <= m["ci_low"] and m["ci_high"] <= episodes[-1]
    assert heading == aggregate_scores(scores, "heading_rms_deg", resamples=500, seed=3)  # same seed, same numbers
    assert heading["mpc-oracle"]["iqm"] == pytest.approx(100.0, abs=5.0)


@pytest.mark.filterwarnings("ignore:No artists with labels")  # no trajectories in a hand-made grid
def test_report_has_the_normalised_section_csv_and_plot(tmp_path: Path) -> None:
    sweep = {
        "name": "eff",
        "item": {"kind": "fin_efficiency", "fin": "left"},
        "parameter": "efficiency",
        "severities": [1.0, 0.5],
    }
    config = RobustnessConfig(
        policies=["membership", "random", "mpc-oracle"],
        tasks=["FinUUV-Straight-v0"],
        episodes=2,
        degradations=[sweep],
        bootstrap={"resamples": 200},
    )
    written = write_report(GridResult(config, rows(), {}), tmp_path)
    report = (tmp_path / "report.md").read_text()
    assert "## Normalised scores: 0 = `random`, 100 = `mpc-oracle`" in report
    assert "| FinUUV-Straight-v0 | eff | 1 | 50 | 0 | 100 |" in report  # membership, random, oracle return scores
    assert (tmp_path / "normalised.png").stat().st_size > 0
    assert "membership,FinUUV-Straight-v0,eff,1,50" in (tmp_path / "normalised.csv").read_text()
    assert written["normalised_aggregates"]["return"]["membership"]["cells"] == 1
    # the ceiling check: the oracle's −10 beats the controller's −55 at 1.0, its −100 loses to −80 at 0.5
    assert "Met in **1 of 2 cells** (cell means; FinUUV-Straight-v0 1/2)" in report
    assert "| FinUUV-Straight-v0 | eff | 0.5 | -80.00 / -100.00 | 1.00 / 1.00 |" in report
    assert [c["met"] for c in written["ceiling"]] == [True, False]
    assert "FinUUV-Straight-v0,eff,0.5,-80" in (tmp_path / "ceiling.csv").read_text()


def test_ceiling_check_compares_the_cell_means_of_return_and_success() -> None:
    table = rows()
    for r in table:  # the oracle loses one episode's success at severity 1.0: 0.5 against the controller's 1.0
        if r["policy"] == "mpc-oracle" and r["severity"] == 1.0 and r["episode"] == 1:
            r["success"] = 0
    by_severity = {c["severity"]: c for c in ceiling_check(table, "membership")}
    assert by_severity[1.0]["return_ok"] and not by_severity[1.0]["success_ok"] and not by_severity[1.0]["met"]
    assert by_severity[1.0]["ceiling_success"] == 0.5 and by_severity[1.0]["reference_return"] == -55.0
    assert not by_severity[0.5]["return_ok"] and by_severity[0.5]["success_ok"]
    assert ceiling_check(table, "random", ceiling="membership")[0]["met"]  # −55 ≥ −100, success 1 ≥ 1
    assert ceiling_check([r for r in table if r["policy"] != "mpc-oracle"], "membership") == []
