"""The batched, compiled cycle-mode attitude EKF against AttitudeEstimator (filterpy), row by row, every cycle."""

from __future__ import annotations

import copy
import dataclasses
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fin_env.config import ConfigError, EKFConfig, GyroConfig, InsConfig, SensorsConfig, VehicleConfig
from fin_env.dynamics.plant import Plant
from fin_env.sensing.attitude import AttitudeEstimator, NoisePolicy
from fin_env.sensing.attitude_batch import (
    N_NOISE_PARAMS,
    AttitudeBatch,
    alignment_code,
    attitude_cycles_batch,
    pack_noise_policy,
)
from fin_env.sensing.ins import scale_sensor_noise
from fin_env.sensing.layout import (
    A_ACCEL_MEAN,
    A_DEPTH_LAST,
    A_DEPTH_MEAN,
    A_HEADING_LAST,
    A_HEADING_MEAN,
    A_RATE_HALF0,
    A_RATE_HALF1,
    A_RATE_MEAN,
    A_YAW_RATE_CYCLE,
    N_AGGREGATES,
)
from fin_env.sensing.suite import CycleSamples, SensorSuite

N_ROWS, N_CYCLES, N_SAMPLES = 3, 240, 20
TOL = 1e-9
COMBOS = [(policy, alignment) for policy in ("paper", "honest") for alignment in ("mid_cycle", "cycle_end")]


def aggregate_row(s: CycleSamples) -> np.ndarray:
    row = np.zeros(N_AGGREGATES)
    row[A_ACCEL_MEAN : A_ACCEL_MEAN + 3] = s.accel_mean
    row[A_RATE_MEAN : A_RATE_MEAN + 2] = s.rate_mean
    row[A_RATE_HALF0 : A_RATE_HALF0 + 2] = s.rate_mean_halves[0]
    row[A_RATE_HALF1 : A_RATE_HALF1 + 2] = s.rate_mean_halves[1]
    row[A_YAW_RATE_CYCLE] = s.yaw_rate_cycle
    row[A_HEADING_LAST] = s.heading_rad[-1]
    row[A_HEADING_MEAN] = s.heading_mean_rad
    row[A_DEPTH_LAST] = s.depth_m[-1]
    row[A_DEPTH_MEAN] = s.depth_mean_m
    return row


def samples_from_row(row: np.ndarray, n: int) -> CycleSamples:
    """A CycleSamples carrying only what cycle mode reads (the aggregates)."""
    fields: dict[str, Any] = {
        "t_s": np.zeros(n),
        "accel_m_s2": np.zeros((n, 3)),
        "rate_rad_s": np.zeros((n, 2)),
        "depth_m": np.zeros(n),
        "heading_rad": np.zeros(n),
        "yaw_rate_rad_s": np.zeros(n),
        "truth": np.zeros((n, 9)),
        "accel_mean": row[A_ACCEL_MEAN : A_ACCEL_MEAN + 3].copy(),
        "rate_mean": row[A_RATE_MEAN : A_RATE_MEAN + 2].copy(),
        "rate_mean_halves": row[A_RATE_HALF0 : A_RATE_HALF1 + 2].reshape(2, 2).copy(),
        "yaw_rate_cycle": float(row[A_YAW_RATE_CYCLE]),
    }
    if "aggregates" in {f.name for f in dataclasses.fields(CycleSamples)}:
        fields["aggregates"] = row.copy()
    return CycleSamples(**fields)


def recorded_run(vehicle: VehicleConfig, sensors: SensorsConfig, seed: int) -> list[CycleSamples]:
    """A noisy closed-loop-free run with varied fin commands that swings pitch and roll."""
    plant = Plant(vehicle)
    suite = SensorSuite(sensors, vehicle, np.random.default_rng(seed))
    rng = np.random.default_rng(100 + seed)
    n_fins = len(vehicle.fin_model.fins)
    side = np.where(np.arange(n_fins) % 2 == 0, 1.0, -1.0)
    out = []
    for k in range(N_CYCLES):
        t0 = plant.time_s
        phase = 2.0 * np.pi * k * plant.cycle_s
        thrust = np.clip(0.5 + 0.3 * rng.standard_normal(n_fins), -1.0, 1.0)
        lift = (
            0.4 * np.sin(phase / (8.0 + seed)) + 0.15 * side * np.sin(phase / 5.0) + 0.1 * rng.standard_normal(n_fins)
        )
        plant.step_cycle(thrust, np.clip(lift, -1.0, 1.0), np.zeros(n_fins), np.ones(n_fins))
        out.append(copy.deepcopy(suite.measure_cycle(plant.record_x, plant.record_xdot, t0)))
    return out


@pytest.fixture(scope="module")
def recorded(two_fin: VehicleConfig) -> np.ndarray:
    """Aggregates (N_CYCLES, N_ROWS, N_AGGREGATES) of three runs with different seeds and commands."""
    sensors = InsConfig().sensors
    runs = [recorded_run(two_fin, sensors, seed) for seed in range(N_ROWS)]
    agg = np.array([[aggregate_row(s) for s in run] for run in runs]).transpose(1, 0, 2)
    assert np.ptp(np.arcsin(np.clip(agg[:, :, A_ACCEL_MEAN] / 9.81, -1, 1)), axis=0).min() > np.radians(8.0)
    return np.ascontiguousarray(agg)


def random_aggregates(seed: int) -> np.ndarray:
    """Random but plausible aggregate rows: gravity at a random-walk attitude plus noise, random rates."""
    rng = np.random.default_rng(seed)
    agg = np.zeros((N_CYCLES, N_ROWS, N_AGGREGATES))
    att = np.zeros((N_ROWS, 2))
    for k in range(N_CYCLES):
        att = np.clip(att + rng.normal(0.0, 0.05, (N_ROWS, 2)), -1.0, 1.0)
        phi, theta = att[:, 0], att[:, 1]
        g = 9.81
        grav = np.stack([g * np.sin(theta), -g * np.cos(theta) * np.sin(phi), -g * np.cos(theta) * np.cos(phi)], 1)
        agg[k, :, A_ACCEL_MEAN : A_ACCEL_MEAN + 3] = grav + rng.normal(0.0, 0.3, (N_ROWS, 3))
        halves = rng.normal(0.0, 0.2, (N_ROWS, 2, 2))
        agg[k, :, A_RATE_HALF0 : A_RATE_HALF0 + 2] = halves[:, 0]
        agg[k, :, A_RATE_HALF1 : A_RATE_HALF1 + 2] = halves[:, 1]
        agg[k, :, A_RATE_MEAN : A_RATE_MEAN + 2] = halves.mean(axis=1)
        agg[k, :, A_YAW_RATE_CYCLE] = rng.normal(0.0, 0.1, N_ROWS)
    return agg


def row_sensors() -> list[SensorsConfig]:
    """Row 0 nominal, row 1 with 3× the sensor noise (a degradation), row 2 with a Gaussian-only gyro."""
    base = InsConfig()
    return [
        base.sensors,
        scale_sensor_noise(base, 3.0).sensors,
        base.sensors.model_copy(update={"gyro": GyroConfig(gaussian_only=True)}),
    ]


def row_estimators(two_fin: VehicleConfig, policy: str, alignment: str) -> list[AttitudeEstimator]:
    """One filterpy AttitudeEstimator per row; their ``policy`` is what the batch packs."""
    ekf = EKFConfig(policy=policy, alignment=alignment)  # type: ignore[arg-type]
    cycle_s, g = two_fin.fin_model.cycle_s, two_fin.water.gravity_m_s2
    return [AttitudeEstimator(ekf, sensors, g, cycle_s, cycle_s / N_SAMPLES, 0.1) for sensors in row_sensors()]


def compare(two_fin: VehicleConfig, agg: np.ndarray, policy: str, alignment: str) -> float:
    refs = row_estimators(two_fin, policy, alignment)
    batch = AttitudeBatch([est.policy for est in refs], N_ROWS, N_SAMPLES, two_fin.fin_model.cycle_s)
    worst = 0.0
    for k in range(agg.shape[0]):
        batch.step(agg[k])
        for v, est in enumerate(refs):
            est.step_cycle(samples_from_row(agg[k, v], N_SAMPLES))
            for got, want in [
                (batch.estimate[v], est.estimate),
                (batch.covariance[v], est.covariance),
                (batch.x[v], est.posterior),
                (batch.p[v], est.posterior_cov),
            ]:
                err = float(np.abs(got - want).max())
                assert err <= TOL, f"cycle {k} row {v}: {err:.3g}"
                worst = max(worst, err)
    return worst


@pytest.mark.parametrize(("policy", "alignment"), COMBOS)
def test_batch_matches_filterpy_on_a_recorded_run(
    two_fin: VehicleConfig, recorded: np.ndarray, policy: str, alignment: str
) -> None:
    compare(two_fin, recorded, policy, alignment)


@pytest.mark.parametrize(("policy", "alignment"), COMBOS)
def test_batch_matches_filterpy_on_random_inputs(two_fin: VehicleConfig, policy: str, alignment: str) -> None:
    compare(two_fin, random_aggregates(7), policy, alignment)


def test_rows_have_their_own_noise(two_fin: VehicleConfig) -> None:
    params = np.array([pack_noise_policy(est.policy) for est in row_estimators(two_fin, "honest", "mid_cycle")])
    assert params.shape == (N_ROWS, N_NOISE_PARAMS)
    assert not np.allclose(params[0], params[1]) and not np.allclose(params[0], params[2])


def test_reset_and_active_mask_select_rows(two_fin: VehicleConfig, recorded: np.ndarray) -> None:
    """A row reset mid-run restarts from the accelerometer; an inactive row keeps its state and outputs."""
    refs = row_estimators(two_fin, "paper", "mid_cycle")
    batch = AttitudeBatch([est.policy for est in refs], N_ROWS, N_SAMPLES, two_fin.fin_model.cycle_s)
    restart, frozen = 100, range(150, 160)
    active = np.array([True, True, False])
    for k in range(200):
        if k == restart:
            batch.reset(np.array([False, True, False]))
            refs[1].reset()
        mask = active if k in frozen else None
        before = (batch.x[2].copy(), batch.p[2].copy(), batch.estimate[2].copy(), int(batch.cycles[2]))
        batch.step(recorded[k], mask)
        for v, est in enumerate(refs):
            if mask is None or mask[v]:
                est.step_cycle(samples_from_row(recorded[k, v], N_SAMPLES))
        if mask is not None:
            assert np.array_equal(batch.x[2], before[0]) and np.array_equal(batch.p[2], before[1])
            assert np.array_equal(batch.estimate[2], before[2]) and batch.cycles[2] == before[3]
        for v, est in enumerate(refs):
            np.testing.assert_allclose(batch.x[v], est.posterior, rtol=0, atol=TOL)
            np.testing.assert_allclose(batch.p[v], est.posterior_cov, rtol=0, atol=TOL)
    assert list(batch.cycles) == [200, 100, 200 - len(frozen)]


def test_sensor_rate_mode_is_rejected(two_fin: VehicleConfig) -> None:
    ekf = EKFConfig(mode="sensor_rate")
    policy = NoisePolicy(ekf, SensorsConfig(), 9.81, 0.4)
    for call in (
        lambda: pack_noise_policy(policy),
        lambda: alignment_code(ekf),
        lambda: AttitudeBatch(policy, 2, 20, 0.4),
    ):
        with pytest.raises(ConfigError, match=r"ekf\.mode = 'sensor_rate'.*allowed values are 'cycle'"):
            call()


SCRIPT = """
import sys
import numpy as np
from fin_env.sensing.attitude_batch import attitude_cycles_batch
data = np.load(sys.argv[1])
agg, params, n_rows = data["agg"], data["params"], data["agg"].shape[1]
n, cycle_s = int(data["n"]), float(data["cycle_s"])
out = []
for alignment in (0, 1):
    x, p, prev = np.zeros((n_rows, 2)), np.zeros((n_rows, 2, 2)), np.zeros((n_rows, 2))
    cycles = np.zeros(n_rows, dtype=np.int64)
    est, cov = np.zeros((n_rows, 2)), np.zeros((n_rows, 2, 2))
    active = np.ones(n_rows, dtype=np.bool_)
    for k in range(agg.shape[0]):
        attitude_cycles_batch(agg[k], params, n, cycle_s, alignment, active, x, p, prev, cycles, est, cov)
        out.append(np.concatenate([x.ravel(), p.ravel(), est.ravel(), cov.ravel()]))
np.save(sys.argv[2], np.array(out))
"""


def test_compiled_batch_equals_the_python_reference(
    two_fin: VehicleConfig, recorded: np.ndarray, tmp_path: Path
) -> None:
    params = np.array([pack_noise_policy(est.policy) for est in row_estimators(two_fin, "honest", "mid_cycle")])
    data = tmp_path / "inputs.npz"
    cycle_s = two_fin.fin_model.cycle_s
    np.savez(data, agg=recorded[:60], params=params, n=N_SAMPLES, cycle_s=cycle_s)
    results = []
    for flag in ("1", "0"):
        out = tmp_path / f"out_{flag}.npy"
        env = dict(os.environ, FIN_ENV_JIT=flag)
        subprocess.run([sys.executable, "-c", SCRIPT, str(data), str(out)], check=True, env=env, timeout=300)
        results.append(np.load(out))
    assert results[0].shape == (120, N_ROWS * 12)
    np.testing.assert_allclose(results[0], results[1], rtol=0, atol=1e-12)
    # and the in-process compiled kernel is the same function
    x, p, prev = np.zeros((N_ROWS, 2)), np.zeros((N_ROWS, 2, 2)), np.zeros((N_ROWS, 2))
    cycles, est, cov = np.zeros(N_ROWS, dtype=np.int64), np.zeros((N_ROWS, 2)), np.zeros((N_ROWS, 2, 2))
    for k in range(60):
        active = np.ones(N_ROWS, np.bool_)
        attitude_cycles_batch(recorded[k], params, N_SAMPLES, cycle_s, 0, active, x, p, prev, cycles, est, cov)
    np.testing.assert_array_equal(np.concatenate([x.ravel(), p.ravel(), est.ravel(), cov.ravel()]), results[0][59])
