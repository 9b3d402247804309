"""The sensor suite on the plant: true specific force (scipy oracle), seeding, fin-frequency ripple, validation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fin_env.config import (
    AccelerometerConfig,
    CompassConfig,
    ConfigError,
    GyroConfig,
    SensorsConfig,
    VehicleConfig,
)
from fin_env.dynamics.plant import Plant
from fin_env.sensing.suite import T_FX, T_PHI, T_THETA, SensorSuite


def run_cycles(
    vehicle: VehicleConfig, config: SensorsConfig, seed: int, cycles: int, lift: float = 0.3
) -> tuple[Plant, SensorSuite, list[dict[str, np.ndarray]]]:
    plant = Plant(vehicle)
    suite = SensorSuite(config, vehicle, np.random.default_rng(seed))
    out = []
    for _ in range(cycles):
        t0 = plant.time_s
        mu_l = lift * np.sin(2 * np.pi * t0 / 4.0)
        plant.step_cycle(np.array([0.6, 0.4]), np.array([mu_l, mu_l + 0.1]), np.zeros(2), np.ones(2))
        s = suite.measure_cycle(plant.record_x, plant.record_xdot, t0)
        out.append(
            {
                "accel": s.accel_m_s2.copy(),
                "rate": s.rate_rad_s.copy(),
                "depth": s.depth_m.copy(),
                "heading": s.heading_rad.copy(),
                "yaw_rate": s.yaw_rate_rad_s.copy(),
                "truth": s.truth.copy(),
            }
        )
    return plant, suite, out


def test_true_specific_force_matches_scipy_rotation(two_fin: VehicleConfig) -> None:
    """f_b = ν̇₁ + ω × ν₁ − g·Rᵀe₃ against scipy's rotation of gravity, on a manoeuvring plant."""
    plant, suite, _ = run_cycles(two_fin, SensorsConfig(), seed=0, cycles=12)
    truth = suite.substep_truth
    x, xdot = plant.record_x, plant.record_xdot
    rot = Rotation.from_quat(x[:, [4, 5, 6, 3]])  # scalar-last for scipy; body → NED
    g_body = rot.inv().apply(np.array([0.0, 0.0, 9.81]))
    expected = xdot[:, 7:10] + np.cross(x[:, 10:13], x[:, 7:10]) - g_body
    np.testing.assert_allclose(truth[:, T_FX : T_FX + 3], expected, atol=1e-12)
    euler = rot.as_euler("ZYX")  # ψ, θ, φ
    np.testing.assert_allclose(truth[:, T_PHI], euler[:, 2], atol=1e-9)
    np.testing.assert_allclose(truth[:, T_THETA], euler[:, 1], atol=1e-9)
    assert np.ptp(truth[:, T_THETA]) > 1e-3  # it was moving


def test_level_vehicle_at_rest_reads_minus_g(two_fin: VehicleConfig) -> None:
    plant = Plant(two_fin)
    suite = SensorSuite(SensorsConfig(accelerometer=AccelerometerConfig(ideal=True)), two_fin, np.random.default_rng(0))
    plant.step_cycle(np.zeros(2), np.zeros(2), np.zeros(2), np.ones(2))
    s = suite.measure_cycle(plant.record_x, plant.record_xdot, 0.0)
    np.testing.assert_allclose(s.accel_mean, [0.0, 0.0, -9.81], atol=1e-9)


def test_sampling_layout(two_fin: VehicleConfig) -> None:
    _, suite, out = run_cycles(two_fin, SensorsConfig(), seed=0, cycles=1)
    assert suite.n_samples == 20 and suite.stride == 2 and suite.offset == 1
    np.testing.assert_allclose(suite.samples.t_s, 0.01 + 0.02 * np.arange(20))
    assert suite.samples.t_s.mean() == pytest.approx(0.2)  # cycle averages are centred on mid-cycle
    fast = SensorSuite(SensorsConfig(sample_rate_hz=100.0), two_fin, np.random.default_rng(0))
    assert fast.n_samples == 40 and fast.stride == 1


def test_same_seed_same_streams_different_seed_differs(two_fin: VehicleConfig) -> None:
    cfg = SensorsConfig(gyro=GyroConfig(zero_count_error_std=0.2), accelerometer=AccelerometerConfig(bias_std_m_s2=0.1))
    a = run_cycles(two_fin, cfg, seed=7, cycles=8)[2]
    b = run_cycles(two_fin, cfg, seed=7, cycles=8)[2]
    c = run_cycles(two_fin, cfg, seed=8, cycles=8)[2]
    for key in ("accel", "rate", "heading", "yaw_rate"):
        stream_a = np.concatenate([cyc[key] for cyc in a])
        assert stream_a.tobytes() == np.concatenate([cyc[key] for cyc in b]).tobytes(), key
        assert stream_a.tobytes() != np.concatenate([cyc[key] for cyc in c]).tobytes(), key


def test_each_sensor_has_its_own_stream(two_fin: VehicleConfig) -> None:
    """Switching the gyro to ideal leaves the accelerometer's and compass's draws untouched."""
    base = run_cycles(two_fin, SensorsConfig(), seed=3, cycles=5)[2]
    ideal_gyro = run_cycles(two_fin, SensorsConfig(gyro=GyroConfig(ideal=True)), seed=3, cycles=5)[2]
    for key in ("accel", "heading"):
        assert all(np.array_equal(x[key], y[key]) for x, y in zip(base, ideal_gyro, strict=True))
    assert not all(np.array_equal(x["rate"], y["rate"]) for x, y in zip(base, ideal_gyro, strict=True))
    for cyc in ideal_gyro:
        np.testing.assert_array_equal(cyc["rate"], cyc["truth"][:, 3:5])


def test_flapping_ripple_in_raw_accelerometer_removed_by_cycle_average(two_fin: VehicleConfig) -> None:
    """Straight swimming at full thrust: the 5 Hz thrust ripple (two peaks per stroke) and the 2.5 Hz lift ripple
    are in the raw samples; the cycle mean equals the gravity component the EKF's h(x) models."""
    plant = Plant(two_fin)
    suite = SensorSuite(SensorsConfig(accelerometer=AccelerometerConfig(ideal=True)), two_fin, np.random.default_rng(0))
    raw, gravity, means, gravity_means = [], [], [], []
    for k in range(75):
        t0 = plant.time_s
        plant.step_cycle(np.ones(2), np.zeros(2), np.zeros(2), np.ones(2))
        s = suite.measure_cycle(plant.record_x, plant.record_xdot, t0)
        if k >= 38:  # steady speed
            theta, phi = s.truth[:, T_THETA], s.truth[:, T_PHI]
            g = 9.81 * np.column_stack([np.sin(theta), -np.cos(theta) * np.sin(phi), -np.cos(theta) * np.cos(phi)])
            raw.append(s.accel_m_s2.copy())
            gravity.append(g)
            means.append(s.accel_mean.copy())
            gravity_means.append(g.mean(axis=0))
    raw_a, grav_a = np.concatenate(raw), np.concatenate(gravity)
    freq = np.fft.rfftfreq(len(raw_a), 0.02)

    def amplitude(signal: np.ndarray, f: float) -> float:
        spectrum = 2 * np.abs(np.fft.rfft(signal - signal.mean())) / len(signal)
        return float(spectrum[np.argmin(np.abs(freq - f))])

    # surge ripple: 2·T̄(U)·(1 − cos 4πτ)/(m − X_u̇) at U ≈ 0.35 m/s gives ≈ 0.06 m/s² at 5 Hz
    assert amplitude(raw_a[:, 0], 5.0) > 0.045
    assert amplitude(raw_a[:, 2], 2.5) > 0.045  # heave: the lift ripple at the flap frequency
    flapping = raw_a - grav_a
    assert np.abs(flapping[:, 0]).max() > 0.045 and np.abs(flapping[:, 2]).max() > 0.045
    residual = np.array(means) - np.array(gravity_means)
    assert np.abs(residual).max() < 0.002  # > 20× smaller: cycle averaging removes the flapping accelerations


def test_hardware_accelerometer_sees_the_heave_ripple(two_fin: VehicleConfig) -> None:
    """With the 8-bit ADC the 0.06 m/s² heave ripple still toggles the z count at the flap frequency."""
    plant = Plant(two_fin)
    suite = SensorSuite(SensorsConfig(), two_fin, np.random.default_rng(0))
    z = []
    for k in range(60):
        t0 = plant.time_s
        plant.step_cycle(np.ones(2), np.zeros(2), np.zeros(2), np.ones(2))
        s = suite.measure_cycle(plant.record_x, plant.record_xdot, t0)
        if k >= 30:
            z.append(s.accel_m_s2[:, 2].copy())
    raw = np.concatenate(z)
    assert len(np.unique(raw)) >= 2
    freq = np.fft.rfftfreq(len(raw), 0.02)
    spectrum = 2 * np.abs(np.fft.rfft(raw - raw.mean())) / len(raw)
    assert freq[np.argmax(spectrum)] == pytest.approx(2.5)


@pytest.mark.parametrize("rate_hz", [30.0, 75.0])
def test_sample_rate_must_divide_the_cycle(two_fin: VehicleConfig, rate_hz: float) -> None:
    with pytest.raises(ConfigError, match="sample_rate_hz"):
        SensorSuite(SensorsConfig(sample_rate_hz=rate_hz), two_fin, np.random.default_rng(0))
    with pytest.raises(ConfigError, match="compass.update_rate_hz"):
        SensorSuite(SensorsConfig(compass=CompassConfig(update_rate_hz=rate_hz)), two_fin, np.random.default_rng(0))


def test_sensor_config_rejects_bad_values() -> None:
    with pytest.raises(ValueError, match="exclusive"):
        AccelerometerConfig(ideal=True, gaussian_only=True)
    with pytest.raises(ValueError, match="extra"):
        GyroConfig(square_law=0.85)  # type: ignore[call-arg]
    with pytest.raises(ValueError):
        GyroConfig(square_law_constant_dps=-1.0)
