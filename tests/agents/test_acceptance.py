"""Non-inferiority verdicts on hand-made tables: every criterion can fail, and the grid verdict counts them."""

from __future__ import annotations

from typing import Any

import pytest

from agents.acceptance import TRACKING, cell_verdicts, grid_verdict, is_weak_fin_cell

REF = {
    "heading_rms_deg": 2.0,
    "speed_error_rms_mps": 0.04,
    "heading_mean_abs_deg": 1.0,
    "speed_error_mean_abs_mps": 0.02,
    "success": 0.9,
    "max_attitude_deg": 2.0,
    "energy_per_cycle": 0.4,
}


def _summary(policy: str, cell: tuple[str, str, Any], **means: float) -> dict[str, Any]:
    row = {"policy": policy, "task": cell[0], "degradation": cell[1], "severity": cell[2]}
    row.update({f"{k}_mean": v for k, v in {**REF, **means}.items()})
    return row


def _paired(cell: tuple[str, str, Any], high: float | dict[str, float]) -> dict[str, Any]:
    highs = {c: high for c in TRACKING} if isinstance(high, float) else {c: high.get(c, -1.0) for c in TRACKING}
    row: dict[str, Any] = {"policy": "rl", "task": cell[0], "degradation": cell[1], "severity": cell[2]}
    row.update({f"{c}_ci_high": v for c, v in highs.items()})
    return row


def _verdict(high: float | dict[str, float], weak: bool = False, **means: float) -> dict[str, Any]:
    cell = ("T", "d", 0.4)
    summary = [_summary("ref", cell), _summary("rl", cell, **means)]
    return cell_verdicts(summary, [_paired(cell, high)], "ref", {cell} if weak else set())[0]


def test_a_policy_better_everywhere_passes_every_criterion() -> None:
    v = _verdict(-0.01)
    assert v["passed"] and v["tracking_non_inferior"] and v["strictly_better"]
    assert v["success_ok"] and v["attitude_ok"] and v["energy_ok"]


@pytest.mark.parametrize(
    ("high", "means", "failed"),
    [
        # 5 % of the reference's mean abs speed error is 0.001: just over it fails, for that statistic alone
        ({"speed_error_mean_abs_mps": 0.0011}, {}, "tracking_non_inferior"),
        ({"heading_rms_deg": 0.11}, {}, "tracking_non_inferior"),
        (-0.01, {"success": 0.84}, "success_ok"),
        (-0.01, {"max_attitude_deg": 2.41}, "attitude_ok"),  # max(1.2 × 2.0, 1.5)
        (-0.01, {"energy_per_cycle": 0.51}, "energy_ok"),  # 1.25 × 0.4
    ],
)
def test_each_limit_fails_the_cell_on_its_own(high: Any, means: dict[str, float], failed: str) -> None:
    v = _verdict(high, **means)
    assert not v[failed] and not v["passed"]
    assert sum(not v[k] for k in ("tracking_non_inferior", "success_ok", "attitude_ok", "energy_ok")) == 1


def test_limits_hold_at_their_edges_and_the_attitude_floor_applies() -> None:
    v = _verdict({"heading_rms_deg": 0.1}, success=0.85, max_attitude_deg=1.5, energy_per_cycle=0.5)
    assert v["passed"], v
    cell = ("T", "d", 1.0)
    calm_reference = [_summary("ref", cell, max_attitude_deg=0.5), _summary("rl", cell, max_attitude_deg=1.49)]
    v = cell_verdicts(calm_reference, [_paired(cell, -0.01)], "ref", set())[0]
    assert v["max_attitude_limit"] == 1.5 and v["attitude_ok"]  # not 1.2 × 0.5 = 0.6: the 1.5° floor


def test_a_weak_fin_cell_must_be_strictly_better() -> None:
    tie = 0.0  # intervals touching 0 from below are not strictly better
    assert _verdict(tie)["passed"] and not _verdict(tie)["strictly_better"]
    assert not _verdict(tie, weak=True)["passed"]
    assert _verdict({"speed_error_rms_mps": -0.001, "heading_rms_deg": 0.0}, weak=True)["passed"]


def test_grid_verdict_needs_every_cell_and_half_strictly_better() -> None:
    cells = [("T", "d", s) for s in (1.0, 0.8, 0.6, 0.4)]
    summary = [_summary(p, c) for c in cells for p in ("ref", "rl")]
    paired = [_paired(c, -0.01 if i < 2 else 0.0) for i, c in enumerate(cells)]
    verdict = grid_verdict(cell_verdicts(summary, paired, "ref", set()))["rl"]
    assert verdict == {
        "cells": 4,
        "cells_passed": 4,
        "strictly_better": 2,
        "strictly_better_needed": 2,
        "failing": [],
        "passed": True,
    }
    paired[1] = _paired(cells[1], 0.0)  # now only one of four is strictly better
    assert not grid_verdict(cell_verdicts(summary, paired, "ref", set()))["rl"]["passed"]
    paired[0] = _paired(cells[0], 5.0)
    assert grid_verdict(cell_verdicts(summary, paired, "ref", set()))["rl"]["failing"] == ["T d 1.0"]


def test_weak_fin_cells_are_read_from_the_degradation() -> None:
    fins = ("left", "right")
    assert is_weak_fin_cell([{"kind": "fin_efficiency", "fin": "left", "efficiency": 0.5}], fins)
    assert not is_weak_fin_cell([{"kind": "fin_efficiency", "fin": "left", "efficiency": 0.6}], fins)
    assert is_weak_fin_cell([{"kind": "dead_fin", "fin": "right"}], fins)
    assert not is_weak_fin_cell([{"kind": "stuck_fin", "fin": "left", "thrust": 0.0}], fins)
    assert not is_weak_fin_cell([{"kind": "drag_scale", "scale": 1.85}], fins)
