"""``fin-env bench``: the JSON contract and that every figure is a measured positive rate (no timing thresholds)."""

from __future__ import annotations

import pytest

from fin_env.bench import bench_envs


def test_bench_envs_reports_every_key_of_the_contract() -> None:
    result = bench_envs(
        vector_sizes=(1, 3), ppo_n_envs=2, repeats=1, ppo_steps=128, single_steps=60, vector_env_steps=60
    )
    for key in (
        "pendulum_steps_per_s",
        "single_steps_per_s",
        "ppo_pendulum_steps_per_s",
        "ppo_fin_steps_per_s",
        "sim_seconds_per_wall_second",
    ):
        assert result[key] > 0, key
    assert set(result["vector_steps_per_s"]) == {"1", "3"} and min(result["vector_steps_per_s"].values()) > 0
    assert result["sim_seconds_per_wall_second"] == pytest.approx(result["single_steps_per_s"] * result["cycle_s"])
    assert result["ppo_fin_over_pendulum"] == pytest.approx(
        result["ppo_fin_steps_per_s"] / result["ppo_pendulum_steps_per_s"]
    )
    (only,) = result["ppo_rounds"]  # one round: the paired ratio is that round's
    assert only["pendulum"] == result["ppo_pendulum_steps_per_s"] and only["fin"] == result["ppo_fin_steps_per_s"]
    assert result["ppo_fin_over_pendulum_paired"] == pytest.approx(only["fin"] / only["pendulum"])
    assert result["ppo_n_envs"] == 2
