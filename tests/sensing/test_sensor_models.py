"""Each sensor's quantisation step, saturation and filter cutoff, measured from its own output (docs/model.md §3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fin_env.config import AccelerometerConfig, CompassConfig, DepthSensorConfig, GyroConfig
from fin_env.sensing.sensors import STANDARD_GRAVITY, Accelerometer, Compass, DepthSensor, Gyro

DEG = math.pi / 180.0
QUIET_ACC = AccelerometerConfig(noise_density_ug_per_rthz=(0.0, 0.0, 0.0))
QUIET_GYRO = GyroConfig(noise_density_dps_per_rthz=0.0, zero_count_error=(0.0, 0.0))


def fit_sine(t: np.ndarray, y: np.ndarray, freq_hz: float) -> tuple[float, float]:
    """Least-squares amplitude and phase (rad) of the ``freq_hz`` component of ``y``."""
    w = 2 * math.pi * freq_hz
    basis = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    (a, b, _), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return math.hypot(a, b), math.atan2(b, a)


def unique_steps(values: np.ndarray) -> np.ndarray:
    return np.diff(np.unique(np.round(values, 12)))


# ---------------------------------------------------------------------------------------------------------------------
# accelerometer


def test_accelerometer_quantisation_step_is_046(rng: np.random.Generator) -> None:
    acc = Accelerometer(QUIET_ACC, rng, dt_s=0.01)
    ramp = np.linspace(-5.0, 5.0, 4001)
    out = acc.measure(np.column_stack([ramp, ramp, ramp]))
    steps = unique_steps(out[:, 0])
    assert len(steps) >= 20
    np.testing.assert_allclose(steps, 0.46, atol=1e-9)
    # every output is a whole number of counts and within half a count of the (slow) input
    np.testing.assert_allclose(out[:, 0] / 0.46, np.round(out[:, 0] / 0.46), atol=1e-9)
    assert np.abs(out[10:, 0] - ramp[10:]).max() <= 0.23 + 0.01


def test_accelerometer_saturates_at_3g(rng: np.random.Generator) -> None:
    acc = Accelerometer(QUIET_ACC, rng, dt_s=0.01)
    big = np.array([[35.0, -35.0, 0.0]] * 5 + [[60.0, -60.0, 0.0]] * 5)
    out = acc.measure(big)
    assert np.all(out[:, 0] == out[0, 0]) and np.all(out[:, 1] == -out[0, 0])
    assert abs(out[0, 0] - 3.0 * STANDARD_GRAVITY) <= 0.46  # ±3 g to within one count
    assert out[0, 0] == pytest.approx(64 * 0.46)


def test_accelerometer_rc_cutoff_is_50hz(rng: np.random.Generator) -> None:
    dt, f = 1e-4, 50.0
    t = np.arange(0.0, 0.5, dt)
    x = 10.0 * np.sin(2 * math.pi * f * t)
    acc = Accelerometer(QUIET_ACC, rng, dt_s=dt)
    out = acc.measure(np.column_stack([x, np.zeros_like(x), np.full_like(x, -9.81)]))[:, 0].copy()
    keep = t > 0.05
    gain_amp, phase = fit_sine(t[keep], out[keep], f)
    gain = gain_amp / 10.0
    cutoff = f * gain / math.sqrt(1.0 - gain**2)
    assert cutoff == pytest.approx(50.0, rel=0.02)
    assert math.degrees(phase) == pytest.approx(-45.0, abs=1.0)  # single pole: −45° at the cutoff
    # and a slow signal passes unattenuated
    slow = 10.0 * np.sin(2 * math.pi * 2.0 * t)
    out_slow = Accelerometer(QUIET_ACC, rng, dt_s=dt).measure(np.column_stack([slow, slow, slow]))[:, 0].copy()
    assert fit_sine(t[keep], out_slow[keep], 2.0)[0] == pytest.approx(10.0, rel=0.002)


def test_accelerometer_rc_lag_at_the_plant_substep(rng: np.random.Generator) -> None:
    """At the 100 Hz substep (dt = 3τ) the filter is still exact: a ramp lags by τ = 1/(2π·50 Hz) = 3.18 ms."""
    dt, slope = 0.01, 100.0
    t = np.arange(0.0, 0.5, dt)
    ramp = slope * t
    cfg = AccelerometerConfig(noise_density_ug_per_rthz=(0.0, 0.0, 0.0), lsb_m_s2=1e-7, range_g=100.0)
    out = Accelerometer(cfg, rng, dt_s=dt).measure(np.column_stack([ramp, ramp, ramp]))[:, 0].copy()
    lag_s = np.mean(ramp[10:] - out[10:]) / slope
    assert 1.0 / (2 * math.pi * lag_s) == pytest.approx(50.0, rel=0.005)


@pytest.mark.parametrize(("dt", "rel"), [(1e-3, 0.08), (1e-2, 0.08)])
def test_accelerometer_noise_density_bandwidth_and_correlation(rng: np.random.Generator, dt: float, rel: float) -> None:
    """White noise of 280 µg/√Hz through the 50 Hz RC: σ² = N₀²·(π/2)·f_c, lag-1 correlation exp(−2π f_c dt)."""
    cfg = AccelerometerConfig(lsb_m_s2=1e-6)  # ADC step far below the noise, so the analog noise is visible
    acc = Accelerometer(cfg, rng, dt_s=dt)
    out = np.concatenate([acc.measure(np.zeros((4000, 3))).copy() for _ in range(25)])
    sigma = np.array([280.0, 280.0, 350.0]) * 1e-6 * STANDARD_GRAVITY * math.sqrt(0.5 * math.pi * 50.0)
    np.testing.assert_allclose(out.std(axis=0), sigma, rtol=0.03)
    rho = np.mean([np.corrcoef(out[:-1, c], out[1:, c])[0, 1] for c in range(3)])
    cutoff_from_noise = -math.log(rho) / (2 * math.pi * dt)
    assert cutoff_from_noise == pytest.approx(50.0, rel=rel)


def test_accelerometer_bias_and_switches(rng: np.random.Generator) -> None:
    truth = np.tile([0.3, -0.2, -9.81], (40, 1))
    biased = Accelerometer(AccelerometerConfig(bias_m_s2=(0.46, 0.0, 0.0)), rng, 0.01, stride=2, offset=1)
    plain = Accelerometer(AccelerometerConfig(), np.random.default_rng(1), 0.01, stride=2, offset=1)
    assert biased.measure(truth)[:, 0].mean() - plain.measure(truth)[:, 0].mean() == pytest.approx(0.46, abs=0.05)
    ideal = Accelerometer(AccelerometerConfig(ideal=True), rng, 0.01, stride=2, offset=1).measure(truth)
    assert ideal.shape == (20, 3) and np.array_equal(ideal, truth[1::2])
    noisy = Accelerometer(AccelerometerConfig(gaussian_only=True), rng, 0.01, stride=2, offset=1).measure(truth)
    assert 0 < np.abs(noisy - truth[1::2]).max() < 0.2  # not quantised: far below one 0.46 count


# ---------------------------------------------------------------------------------------------------------------------
# gyro


@pytest.mark.parametrize("k_dps", [0.425, 0.85])
def test_gyro_square_law_levels_and_sensitivity(rng: np.random.Generator, k_dps: float) -> None:
    """Levels are k·n²; the step above level n is k·(2n + 1): the seed's sensitivity 2k·n (0.85·n at k = 0.425)."""
    cfg = GyroConfig(square_law_constant_dps=k_dps, noise_density_dps_per_rthz=0.0, zero_count_error=(0.0, 0.0))
    gyro = Gyro(cfg, rng, dt_s=0.01)
    ramp = np.radians(np.linspace(0.0, 300.0, 30001))
    out = np.degrees(gyro.measure(np.column_stack([ramp, -ramp]))[:, 0])
    levels = np.unique(np.round(out, 9))
    counts = np.sqrt(levels / k_dps)
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    n = np.round(counts[:-1])
    np.testing.assert_allclose(np.diff(levels), k_dps * (2 * n + 1), rtol=1e-9)
    assert np.diff(levels)[-1] / n[-1] == pytest.approx(2 * k_dps, rel=0.05)
    negative = np.degrees(gyro.measure(np.column_stack([ramp, -ramp]))[:, 1])
    np.testing.assert_allclose(negative[100:], -out[100:], atol=1e-9)  # antisymmetric (no zero-count error)


def test_gyro_saturates_near_500dps(rng: np.random.Generator) -> None:
    gyro = Gyro(QUIET_GYRO, rng, dt_s=0.01)
    rates = np.radians(np.array([[600.0, -600.0]] * 3 + [[2000.0, -2000.0]] * 3))
    out = np.degrees(gyro.measure(rates))
    top = 0.425 * 34**2
    np.testing.assert_allclose(out[:, 0], top)
    np.testing.assert_allclose(out[:, 1], -top)
    assert abs(top - 500.0) < 0.425 * (2 * 34 + 1)  # within one count step of the ±500 °/s range


def test_gyro_140hz_cutoff(rng: np.random.Generator) -> None:
    dt, f = 1e-4, 140.0
    t = np.arange(0.0, 1.0, dt)
    w = np.radians(200.0) * np.sin(2 * math.pi * f * t)
    out = Gyro(QUIET_GYRO, rng, dt_s=dt).measure(np.column_stack([w, w]))[:, 0].copy()
    keep = t > 0.02
    gain = fit_sine(t[keep], out[keep], f)[0] / np.radians(200.0)
    assert f * gain / math.sqrt(1.0 - gain**2) == pytest.approx(140.0, rel=0.04)


def test_gyro_zero_count_error_is_a_rate_bias(rng: np.random.Generator) -> None:
    """δn₀ = 0.5 count at zero rate reads k·1² = 0.425 °/s; 0.4 count rounds away. The drift source of §3.2."""
    zeros = np.zeros((20, 2))
    half = Gyro(GyroConfig(noise_density_dps_per_rthz=0.0, zero_count_error=(0.5, 0.4)), rng, dt_s=0.01)
    out = np.degrees(half.measure(zeros))
    np.testing.assert_allclose(out[:, 0], 0.425)
    np.testing.assert_allclose(out[:, 1], 0.0)
    # on a swinging rate the error is one-signed: positive rates read high, negative rates read less negative
    t = np.arange(0.0, 8.0, 0.01)
    swing = np.radians(8.0) * np.sin(2 * math.pi * t / 8.0)
    biased = Gyro(GyroConfig(noise_density_dps_per_rthz=0.0), rng, dt_s=0.01).measure(np.column_stack([swing, swing]))
    mean_error_dps = math.degrees(float(np.mean(biased[:, 1] - swing)))
    assert 0.5 < mean_error_dps < 2.0  # ≈ k·E|n| ≈ 1 °/s: tens of degrees over 30 s of integration


# ---------------------------------------------------------------------------------------------------------------------
# depth


def test_depth_quantisation_and_range(rng: np.random.Generator) -> None:
    depth = DepthSensor(DepthSensorConfig(), rng)
    ramp = np.linspace(0.0, 2.0, 2001)
    out = depth.measure(ramp).copy()
    np.testing.assert_allclose(unique_steps(out), 0.044, atol=1e-9)
    assert np.abs(out - ramp).max() <= 0.022 + 1e-9
    extremes = depth.measure(np.array([-5.0, 50.0])).copy()
    assert extremes[0] == pytest.approx(-10.2 * 0.044)  # count 0 (out of the water)
    assert extremes[1] == pytest.approx((255 - 10.2) * 0.044)  # count 255: 10.77 m
    biased = DepthSensor(DepthSensorConfig(bias_m=0.5), rng).measure(ramp)
    assert np.mean(biased - out) == pytest.approx(0.5, abs=0.03)


# ---------------------------------------------------------------------------------------------------------------------
# compass


def compass_errors(cfg: CompassConfig, tilt_deg: float, rng: np.random.Generator, n_blocks: int = 500) -> np.ndarray:
    compass = Compass(cfg, rng, dt_s=0.01, stride=2, offset=1, update_stride=10)
    psi = np.full(40, 0.3)
    tilt = np.full(40, math.radians(tilt_deg))
    errors = [compass.measure(psi, tilt, np.zeros(40))[0][::5] - 0.3 for _ in range(n_blocks)]
    return np.degrees(np.concatenate(errors))


@pytest.mark.parametrize(("tilt_deg", "bound_deg"), [(0.0, 1.0), (10.0, 1.0), (30.0, 1.5), (60.0, 2.0)])
def test_compass_error_bound_grows_with_tilt(rng: np.random.Generator, tilt_deg: float, bound_deg: float) -> None:
    err = compass_errors(CompassConfig(resolution_deg=0.0), tilt_deg, rng)
    assert np.abs(err).max() <= bound_deg + 1e-9
    assert np.abs(err).max() >= 0.97 * bound_deg
    assert err.std() == pytest.approx(bound_deg / math.sqrt(3.0), rel=0.06)  # uniform in ±bound


def test_compass_resolution_and_update_rate(rng: np.random.Generator) -> None:
    cfg = CompassConfig(accuracy_deg=0.0, accuracy_max_deg=0.0)
    compass = Compass(cfg, rng, dt_s=0.01, stride=2, offset=1, update_stride=10)
    psi = np.radians(np.linspace(10.0, 14.0, 40))  # 10 °/s
    heading, rate = compass.measure(psi, np.zeros(40), np.zeros(40))
    heading_deg = np.degrees(heading)
    np.testing.assert_allclose(heading_deg / 0.1, np.round(heading_deg / 0.1), atol=1e-6)
    # 50 Hz samples of a 10 Hz compass: the output holds for 5 samples
    changes = np.flatnonzero(np.diff(heading_deg) != 0.0) + 1
    assert np.all(np.diff(changes) == 5)
    # the yaw rate from the compass derivative
    heading2, rate2 = compass.measure(psi + np.radians(4.0 + 4.0 / 39), np.zeros(40), np.zeros(40))
    assert math.degrees(compass.block_rate_rad_s) == pytest.approx(10.0 * 40 / 39, abs=0.3)
    assert np.degrees(rate2).mean() == pytest.approx(10.0 * 40 / 39, abs=0.6)


def test_compass_derived_yaw_rate_noise(rng: np.random.Generator) -> None:
    """σ_r of wrap(ψ_m − ψ_m,prev)/0.4 s with ±1° uniform heading errors is √2·(1°/√3)/0.4 s ≈ 2.04 °/s."""
    compass = Compass(CompassConfig(resolution_deg=0.0), rng, dt_s=0.01, stride=2, offset=1, update_stride=10)
    psi = np.full(40, -3.1)  # next to the ±π wrap
    rates = []
    for _ in range(2000):
        compass.measure(psi, np.zeros(40), np.zeros(40))
        rates.append(math.degrees(compass.block_rate_rad_s))
    rates_arr = np.array(rates[1:])
    assert abs(rates_arr.mean()) < 0.15
    assert rates_arr.std() == pytest.approx(math.sqrt(2.0) / math.sqrt(3.0) / 0.4, rel=0.06)
