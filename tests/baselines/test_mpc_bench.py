"""``fin-env bench --mpc``: the figures it reports (the contract keys), on tiny settings; no timing thresholds."""

from __future__ import annotations

import math

import pytest

from baselines.mpc_bench import bench_mpc
from fin_env.cli import main
from fin_env.config import ConfigError


def test_bench_reports_the_solve_time_and_rollout_rate_per_task() -> None:
    result = bench_mpc(
        "FinUUV-Straight-v0", tasks=("FinUUV-Hover-v0",), solves=2, repeats=1, samples=4, horizon=2, iterations=1
    )
    assert list(result["by_task"]) == ["FinUUV-Straight-v0", "FinUUV-Hover-v0"]
    for figures in result["by_task"].values():
        assert figures["mpc_solve_s"] > 0 and math.isfinite(figures["mpc_solve_s"])
        # rollouts per second and vehicle cycles per second describe the same solves: H cycles per rollout
        assert figures["mpc_fin_cycles_per_s"] == pytest.approx(2 * figures["mpc_rollouts_per_s"])
    assert result["mpc_solve_s"] == result["by_task"]["FinUUV-Straight-v0"]["mpc_solve_s"]
    assert result["cycle_s"] == 0.4
    assert result["within_cycle"] == (result["mpc_solve_s"] <= 0.4)
    assert (result["samples"], result["horizon"], result["iterations"]) == (4, 2, 1)


def test_bench_refuses_bad_settings_and_flags() -> None:
    with pytest.raises(ConfigError, match="samples"):
        bench_mpc(tasks=(), samples=0)
    assert main(["bench", "--mpc", "--plant"]) == 2
    assert main(["bench", "--mpc", "--runs", "2"]) == 2
