"""The compiled sensor suite against a plain-NumPy transcription of the sensor equations, written here.

The transcription follows the model as documented (docs/model.md §3, the module docstrings of
``fin_env.sensing.sensors`` and ``fin_env.sensing.suite``), not the kernel's code: the true specific force and
Euler angles from scipy's rotations; the single-pole RC / gyro filters as the exact first-order-hold discretisation
y_k = a·y_{k−1} + b₀·u_{k−1} + b₁·u_k (a = e^{−dt/τ}, b₁ = 1 − (τ/dt)(1 − a), b₀ = 1 − a − b₁), started in steady
state; samples at substep j·stride + stride//2; the accelerometer's saturation and round-half-up ADC; the gyro's
square-law counts n = sign(ω)·√(|ω|/k) + δn₀, rounded and clipped, read back as k·n·|n|; the depth sensor's ADC
count zero + (z + bias)/lsb; the compass updated at its own rate, quantised to its resolution and held between
updates. The noise sources are switched off so that every value is determined by the trajectory.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fin_env.config import (
    AccelerometerConfig,
    CompassConfig,
    DepthSensorConfig,
    GyroConfig,
    SensorsConfig,
    VehicleConfig,
)
from fin_env.dynamics.plant import Plant
from fin_env.sensing.suite import SensorSuite

G0 = 9.80665
DEG = math.pi / 180.0
CYCLES = 8

CONFIG = SensorsConfig(
    accelerometer=AccelerometerConfig(noise_density_ug_per_rthz=(0.0, 0.0, 0.0), bias_m_s2=(0.03, -0.05, 0.0)),
    gyro=GyroConfig(noise_density_dps_per_rthz=0.0, zero_count_error=(0.4, -0.3), rate_bias_dps=(0.2, -0.1)),
    depth=DepthSensorConfig(bias_m=0.01),
    compass=CompassConfig(accuracy_deg=0.0, accuracy_max_deg=0.0, resolution_deg=0.1),
)


def _fly(vehicle: VehicleConfig) -> tuple[list[np.ndarray], list[np.ndarray], list[dict[str, np.ndarray]]]:
    plant = Plant(vehicle)
    suite = SensorSuite(CONFIG, vehicle, np.random.default_rng(5))
    xs, xdots, samples = [], [], []
    for k in range(CYCLES):
        t0 = plant.time_s
        plant.step_cycle(np.array([0.9, 0.3]), np.array([0.4 * math.sin(k), -0.3]), np.zeros(2), np.ones(2))
        s = suite.measure_cycle(plant.record_x, plant.record_xdot, t0)
        xs.append(plant.record_x.copy())
        xdots.append(plant.record_xdot.copy())
        samples.append(
            {"accel": s.accel_m_s2.copy(), "rate": s.rate_rad_s.copy(), "depth": s.depth_m.copy(),
             "heading": s.heading_rad.copy(), "accel_mean": s.accel_mean.copy(), "rate_mean": s.rate_mean.copy()}
        )  # fmt: skip
    return xs, xdots, samples


def _lowpass(u: np.ndarray, cutoff_hz: float, dt: float) -> np.ndarray:
    """Exact first-order-hold single-pole filter of the columns of ``u``, started in steady state at u[0]."""
    tau = 1.0 / (2.0 * math.pi * cutoff_hz)
    a = math.exp(-dt / tau)
    b1 = 1.0 - tau / dt * (1.0 - a)
    b0 = 1.0 - a - b1
    y = np.empty_like(u)
    y_prev, u_prev = u[0].copy(), u[0].copy()
    for k in range(u.shape[0]):
        y[k] = a * y_prev + b0 * u_prev + b1 * u[k]
        y_prev, u_prev = y[k], u[k]
    return y


def _reference(
    vehicle: VehicleConfig, xs: list[np.ndarray], xdots: list[np.ndarray], config: SensorsConfig = CONFIG
) -> list[dict[str, np.ndarray]]:
    x, xdot = np.concatenate(xs), np.concatenate(xdots)  # every substep of the run, in order
    n_sub = xs[0].shape[0]
    dt = vehicle.fin_model.cycle_s / n_sub
    g = vehicle.water.gravity_m_s2
    rot = Rotation.from_quat(x[:, [4, 5, 6, 3]])  # scalar-last for scipy; body → NED
    nu1, omega = x[:, 7:10], x[:, 10:13]
    force = xdot[:, 7:10] + np.cross(omega, nu1) - rot.inv().apply([0.0, 0.0, g])
    psi = rot.as_euler("ZYX")[:, 0]
    n = round(vehicle.fin_model.cycle_s * config.sample_rate_hz)
    stride = n_sub // n
    acc, gyr, dep, cmp = config.accelerometer, config.gyro, config.depth, config.compass

    accel = _lowpass(force, acc.cutoff_hz, dt) + np.array(acc.bias_m_s2)
    limit = acc.range_g * G0
    accel = acc.lsb_m_s2 * np.floor(np.clip(accel, -limit, limit) / acc.lsb_m_s2 + 0.5)

    k_law = gyr.square_law_constant_dps * DEG
    w = np.clip(_lowpass(omega[:, :2], gyr.cutoff_hz, dt) + np.array(gyr.rate_bias_dps) * DEG, -500 * DEG, 500 * DEG)
    n_max = math.floor(math.sqrt(gyr.range_dps / gyr.square_law_constant_dps))
    counts = np.clip(np.floor(np.sign(w) * np.sqrt(np.abs(w) / k_law) + np.array(gyr.zero_count_error) + 0.5),
                     -n_max, n_max)  # fmt: skip
    rate = k_law * counts * np.abs(counts)

    depth_counts = np.clip(np.floor(dep.zero_offset_count + (x[:, 2] + dep.bias_m) / dep.lsb_m + 0.5), 0, 255)
    depth = dep.lsb_m * (depth_counts - dep.zero_offset_count)

    resolution = cmp.resolution_deg * DEG
    quantised = (np.floor(psi / resolution + 0.5) * resolution + math.pi) % (2 * math.pi) - math.pi
    update_stride = n_sub // round(vehicle.fin_model.cycle_s * cmp.update_rate_hz)
    update_offset = update_stride // 2
    updates = np.array([k for k in range(x.shape[0]) if (k % n_sub - update_offset) % update_stride == 0])

    out = []
    for c in range(len(xs)):
        idx = c * n_sub + np.arange(n) * stride + stride // 2
        held = np.array([updates[updates <= k].max() if np.any(updates <= k) else updates[0] for k in idx])
        out.append({"accel": accel[idx], "rate": rate[idx], "depth": depth[idx], "heading": quantised[held],
                    "accel_mean": accel[idx].mean(axis=0), "rate_mean": rate[idx].mean(axis=0)})  # fmt: skip
    return out


def test_sensor_suite_matches_an_independent_transcription_of_the_sensor_equations(two_fin: VehicleConfig) -> None:
    xs, xdots, samples = _fly(two_fin)
    expected = _reference(two_fin, xs, xdots)
    for c, (got, want) in enumerate(zip(samples, expected)):
        for name in want:
            np.testing.assert_allclose(got[name], want[name], rtol=1e-12, atol=1e-12, err_msg=f"cycle {c}, {name}")
    # the run exercises the chain: quantised accelerations that vary, nonzero gyro counts, heading moving
    accel = np.concatenate([s["accel"] for s in samples])
    rate = np.concatenate([s["rate"] for s in samples])
    heading = np.concatenate([s["heading"] for s in samples])
    assert len(np.unique(accel[:, 0])) > 2 and np.count_nonzero(rate) > len(rate)
    assert np.ptp(heading) > 2 * CONFIG.compass.resolution_deg * DEG


@pytest.mark.parametrize(
    ("field", "sensor", "change"),
    [
        ("accel", "accelerometer", {"cutoff_hz": 5.0}),
        ("rate", "gyro", {"square_law_constant_dps": 0.85}),
        ("depth", "depth", {"bias_m": 0.05}),
        ("heading", "compass", {"resolution_deg": 1.0}),
    ],
)
def test_the_transcription_is_sharp(two_fin: VehicleConfig, field: str, sensor: str, change: dict) -> None:
    """With one constant of the transcription changed, the suite's samples no longer match it."""
    xs, xdots, samples = _fly(two_fin)
    changed = CONFIG.model_copy(update={sensor: getattr(CONFIG, sensor).model_copy(update=change)})
    expected = _reference(two_fin, xs, xdots, changed)
    assert any(not np.allclose(s[field], e[field], rtol=1e-12, atol=1e-12) for s, e in zip(samples, expected))
