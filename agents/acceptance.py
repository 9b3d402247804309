"""Non-inferiority verdicts: does a policy match or beat the reference controller in every cell of the grid?

Per cell (task × degradation × severity) and candidate policy, over the grid's paired episodes (common random
numbers), with the report's BCa intervals of the paired difference (candidate − reference):

- **tracking non-inferior**: for heading and speed, both the RMS and the mean absolute statistic, the upper end of the
  paired difference's interval is at most ``margin`` (5 %) of the reference's mean;
- **success**: the candidate's success rate is at least the reference's minus ``success_slack`` (0.05);
- **attitude**: the candidate's mean max attitude is at most max(``attitude_ratio`` (1.2) × the reference's,
  ``attitude_floor_deg`` (1.5°));
- **energy**: the candidate's mean energy per cycle is at most ``energy_ratio`` (1.25) × the reference's;
- **strictly better**: some heading or speed statistic's interval lies below 0.

The grid passes for a candidate when every cell meets the first four, at least half of the cells are strictly
better, and so is every cell with a fin at thrust efficiency ≤ ``weak_fin_efficiency`` (0.5; a dead fin counts).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["AcceptanceCriteria", "TRACKING", "cell_verdicts", "grid_verdict", "is_weak_fin_cell"]

TRACKING = ("heading_rms_deg", "speed_error_rms_mps", "heading_mean_abs_deg", "speed_error_mean_abs_mps")


@dataclass(frozen=True)
class AcceptanceCriteria:
    """The limits of the verdict (the defaults are the benchmark's acceptance targets)."""

    margin: float = 0.05
    success_slack: float = 0.05
    attitude_ratio: float = 1.2
    attitude_floor_deg: float = 1.5
    energy_ratio: float = 1.25
    weak_fin_efficiency: float = 0.5


def is_weak_fin_cell(items: Sequence[dict[str, Any]], fin_names: tuple[str, ...], threshold: float = 0.5) -> bool:
    """True when the cell's degradation leaves some fin at thrust efficiency ≤ ``threshold`` (a dead fin is 0)."""
    import numpy as np

    from fin_env.degradation import parse_degradation, sample_degradation

    active = sample_degradation(parse_degradation(list(items), fin_names), fin_names, np.random.default_rng(0))
    return bool(np.min(active.efficiency) <= threshold)


def cell_verdicts(
    summary: Sequence[dict[str, Any]],
    paired: Sequence[dict[str, Any]],
    reference: str,
    weak_cells: set[tuple[str, str, Any]],
    criteria: AcceptanceCriteria | None = None,
) -> list[dict[str, Any]]:
    """One row per candidate policy and cell: every criterion's value, its limit and whether it holds.

    Args:
        summary: ``robustness_report.summarise`` rows (means per policy and cell).
        paired: ``robustness_report.paired_differences`` rows against ``reference``.
        reference: the reference policy's label.
        weak_cells: (task, degradation, severity) of the cells with a fin at efficiency ≤ the threshold.
        criteria: the limits.
    """
    c = criteria or AcceptanceCriteria()
    means = {(r["policy"], r["task"], r["degradation"], r["severity"]): r for r in summary}
    out = []
    for diff in paired:
        cell = (diff["task"], diff["degradation"], diff["severity"])
        ref, cand = means[(reference, *cell)], means[(diff["policy"], *cell)]
        row: dict[str, Any] = {"policy": diff["policy"], "task": cell[0], "degradation": cell[1], "severity": cell[2]}
        non_inferior, better = True, False
        for column in TRACKING:
            limit = c.margin * abs(ref[f"{column}_mean"])
            high = diff[f"{column}_ci_high"]
            row[f"{column}_diff_ci_high"], row[f"{column}_limit"] = high, limit
            non_inferior &= high <= limit
            better |= high < 0.0
        row["tracking_non_inferior"] = non_inferior
        row["strictly_better"] = better
        success_limit = ref["success_mean"] - c.success_slack
        row["success"], row["success_limit"] = cand["success_mean"], success_limit
        row["success_ok"] = cand["success_mean"] >= success_limit - 1e-12
        attitude_limit = max(c.attitude_ratio * ref["max_attitude_deg_mean"], c.attitude_floor_deg)
        row["max_attitude_deg"], row["max_attitude_limit"] = cand["max_attitude_deg_mean"], attitude_limit
        row["attitude_ok"] = cand["max_attitude_deg_mean"] <= attitude_limit
        energy_limit = c.energy_ratio * ref["energy_per_cycle_mean"]
        row["energy_per_cycle"], row["energy_limit"] = cand["energy_per_cycle_mean"], energy_limit
        row["energy_ok"] = cand["energy_per_cycle_mean"] <= energy_limit
        row["weak_fin"] = cell in weak_cells
        limits_ok = row["success_ok"] and row["attitude_ok"] and row["energy_ok"]
        row["passed"] = bool(non_inferior and limits_ok and (better or not row["weak_fin"]))
        out.append(row)
    return out


def grid_verdict(verdicts: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per candidate: cells, cells passed, strictly better cells (and how many are needed), failing cells, pass."""
    out: dict[str, dict[str, Any]] = {}
    for policy in dict.fromkeys(v["policy"] for v in verdicts):
        rows = [v for v in verdicts if v["policy"] == policy]
        better = sum(bool(v["strictly_better"]) for v in rows)
        needed = (len(rows) + 1) // 2
        failing = [f"{v['task']} {v['degradation']} {v['severity']}" for v in rows if not v["passed"]]
        out[policy] = {
            "cells": len(rows),
            "cells_passed": len(rows) - len(failing),
            "strictly_better": better,
            "strictly_better_needed": needed,
            "failing": failing,
            "passed": not failing and better >= needed,
        }
    return out
