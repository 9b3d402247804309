"""Dead reckoning: the fin-model speed, the position update, fixes, and the drift with and without them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fin_env.characterisation import thrust_drag_curve
from fin_env.config import DeadReckoningConfig, InsConfig, VehicleConfig
from fin_env.sensing.experiment import InsRun, run_ins_experiment
from fin_env.sensing.navigation import DeadReckoning, FinModelSpeed


@pytest.fixture(scope="module")
def default_run(two_fin: VehicleConfig) -> InsRun:
    return run_ins_experiment(two_fin, duration_s=30.0, seed=0)


def test_fin_model_speed_settles_at_the_thrust_drag_crossing(two_fin: VehicleConfig) -> None:
    model = FinModelSpeed(two_fin)
    for _ in range(150):
        model.step_cycle(np.ones(2), np.zeros(2), np.zeros(2))
    assert model.speed_mps == pytest.approx(thrust_drag_curve(two_fin).crossing_speed_mps, abs=1e-3)
    for _ in range(150):  # reverse set: brakes through zero and settles backwards
        model.step_cycle(-np.ones(2), np.zeros(2), np.zeros(2))
    assert model.speed_mps < -0.2


def test_position_update_and_fix_fusion(rng: np.random.Generator) -> None:
    cfg = DeadReckoningConfig(fix_interval_s=2.0, fix_std_m=0.1, speed_error_std_mps=0.0, heading_error_std_deg=0.0)
    nav = DeadReckoning(cfg, rng, use_fixes=False)
    nav.reset(np.zeros(3))
    heading, pitch = math.radians(30.0), math.radians(10.0)
    for k in range(5):
        nav.step_cycle(0.3, heading, pitch, 0.5, 0.4, 0.4 * (k + 1), np.zeros(3))
    horizontal = 0.3 * 2.0 * math.cos(pitch)
    np.testing.assert_allclose(
        nav.position_ned_m, [horizontal * math.cos(heading), horizontal * math.sin(heading), 0.5]
    )
    # a fix with the DR variance equal to the fix variance moves the estimate half way
    cfg_fix = DeadReckoningConfig(
        fix_interval_s=0.4, fix_std_m=1e-9, speed_error_std_mps=0.0, heading_error_std_deg=0.0
    )
    fused = DeadReckoning(cfg_fix, np.random.default_rng(0), use_fixes=True)
    fused.reset(np.zeros(3))
    fused.variance_m2 = 1e-18
    fused.step_cycle(0.0, 0.0, 0.0, 0.0, 0.4, 0.4, np.array([1.0, -1.0, 0.0]))
    np.testing.assert_allclose(fused.position_ned_m[:2], [0.5, -0.5], atol=1e-6)
    assert fused.fixes == 1


def test_drift_without_fixes_is_bounded_and_grows(default_run: InsRun) -> None:
    err = np.linalg.norm(default_run.dr_position_m - default_run.true_position_m, axis=1)
    m = default_run.metrics
    assert m["distance_travelled_m"] > 6.0
    assert 0.05 < m["dead_reckoning_error_final_m"] < 1.0  # < 15 % of the distance travelled
    assert m["dead_reckoning_error_final_m"] == pytest.approx(err[-1])
    assert err[-1] > 2.0 * err[len(err) // 4]  # unbounded in principle: it keeps growing
    assert m["speed_estimate_rms_error_mps"] < 0.02


def test_fixes_bound_the_drift(default_run: InsRun) -> None:
    m = default_run.metrics
    err = np.linalg.norm(default_run.dr_fix_position_m - default_run.true_position_m, axis=1)
    assert m["dead_reckoning_fixes"] == 3.0  # every 10 s
    assert m["dead_reckoning_error_max_with_fixes_m"] < 0.3
    assert m["dead_reckoning_error_max_with_fixes_m"] < 0.75 * m["dead_reckoning_error_final_m"]
    after_fix = np.isclose(default_run.cycle_t_s % 10.0, 0.0, atol=1e-6) | np.isclose(
        default_run.cycle_t_s % 10.0, 10.0, atol=1e-6
    )
    assert after_fix.sum() == 3
    assert np.all(err[after_fix] < 0.15)  # within 3σ of a 5 cm fix


def test_integrated_acceleration_speed_is_much_worse(two_fin: VehicleConfig, default_run: InsRun) -> None:
    """Why the fin model: integrating a_x − g·sin θ̂ integrates ADC steps and attitude error twice."""
    ins = InsConfig(dead_reckoning=DeadReckoningConfig(speed_source="accelerometer"))
    m = run_ins_experiment(two_fin, ins, duration_s=30.0, seed=0).metrics
    assert m["dead_reckoning_error_final_m"] > 10.0 * default_run.metrics["dead_reckoning_error_final_m"]
    assert m["speed_estimate_rms_error_mps"] > 0.1
