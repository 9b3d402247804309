"""The attitude EKF: Jacobians by finite differences, filterpy algebra, the shape trap, NEES consistency, Fig. 5."""

from __future__ import annotations

import copy
import math
from collections.abc import Callable

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter
from filterpy.stats import NEES
from scipy.stats import chi2

from fin_env.config import (
    AccelerometerConfig,
    CompassConfig,
    DepthSensorConfig,
    EKFConfig,
    GyroConfig,
    InsConfig,
    SensorsConfig,
    VehicleConfig,
)
from fin_env.dynamics.plant import Plant
from fin_env.sensing.attitude import AttitudeEstimator, NoisePolicy
from fin_env.sensing.ekf import (
    AttitudeEKF,
    ShapeTrapError,
    attitude_from_accel,
    input_jacobian,
    measurement_jacobian,
    measurement_model,
    process_jacobian,
    process_model,
)
from fin_env.sensing.experiment import run_ins_experiment
from fin_env.sensing.suite import CycleSamples, SensorSuite

G = 9.81


def central_difference(func: Callable[[np.ndarray], np.ndarray], x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(len(x)):
        step = np.zeros_like(x)
        step[i] = h
        cols.append((func(x + step) - func(x - step)) / (2 * h))
    return np.column_stack(cols)


@pytest.mark.parametrize("point", range(25))
def test_jacobians_match_finite_differences(point: int) -> None:
    rng = np.random.default_rng(point)
    x = rng.uniform(np.radians([-60.0, -60.0]), np.radians([60.0, 60.0]))
    u = rng.uniform(-1.0, 1.0, 3)
    f_x = central_difference(lambda xx: process_model(xx, u), x)
    f_u = central_difference(lambda uu: process_model(x, uu), u)
    h_x = central_difference(lambda xx: measurement_model(xx, G), x)
    assert np.abs(process_jacobian(x, u) - f_x).max() <= 1e-6
    assert np.abs(input_jacobian(x) - f_u).max() <= 1e-6
    assert np.abs(measurement_jacobian(x, G) - h_x).max() <= 1e-6


def test_models_match_the_paper_and_invert() -> None:
    x = np.radians([12.0, -7.0])
    phi, theta = x
    u = np.array([0.1, -0.2, 0.3])
    expected_f = [
        u[0] + u[1] * math.sin(phi) * math.tan(theta) + u[2] * math.cos(phi) * math.tan(theta),
        u[1] * math.cos(phi) - u[2] * math.sin(phi),
    ]
    np.testing.assert_allclose(process_model(x, u), expected_f)
    np.testing.assert_allclose(
        measurement_model(x, G),
        [G * math.sin(theta), -G * math.cos(theta) * math.sin(phi), -G * math.cos(theta) * math.cos(phi)],
    )
    np.testing.assert_allclose(attitude_from_accel(measurement_model(x, G)), x, atol=1e-12)


def test_propagate_and_update_are_the_ekf_equations() -> None:
    """Against hand-written EKF algebra: x⁻ = x + Δt f, P⁻ = ΦPΦᵀ + Q, Joseph-form update."""
    ekf = AttitudeEKF(G)
    x0, p0 = np.radians([3.0, -5.0]), np.diag([1e-3, 2e-3])
    ekf.initialise(x0, p0)
    u, dt, q = np.array([0.05, 0.1, -0.02]), 0.4, np.diag([1e-5, 2e-5])
    ekf.propagate(u, dt, q)
    phi = np.eye(2) + dt * process_jacobian(x0, u)
    x_prior = x0 + dt * process_model(x0, u)
    p_prior = phi @ p0 @ phi.T + q
    np.testing.assert_allclose(ekf.x, x_prior)
    np.testing.assert_allclose(ekf.P, p_prior)
    z, r = np.array([-0.9, 0.5, -9.7]), np.diag([4e-4, 4e-4, 6e-4])
    ekf.correct(z, r)
    h = measurement_jacobian(x_prior, G)
    k = p_prior @ h.T @ np.linalg.inv(h @ p_prior @ h.T + r)
    x_post = x_prior + k @ (z - measurement_model(x_prior, G))
    i_kh = np.eye(2) - k @ h
    np.testing.assert_allclose(ekf.x, x_post, rtol=1e-10)
    np.testing.assert_allclose(ekf.P, i_kh @ p_prior @ i_kh.T + k @ r @ k.T, rtol=1e-10)
    assert ekf.x.shape == (2,) and ekf.P.shape == (2, 2)


@pytest.mark.parametrize("policy", ["paper", "honest"])
def test_process_noise_is_g_sigma_gt(policy: str) -> None:
    """Q = Δt²·G Σ_u Gᵀ + σ_m²(Δt/T)·I; the closed form against the matrix product."""
    noise = NoisePolicy(EKFConfig(policy=policy), SensorsConfig(), G, 0.4)  # type: ignore[arg-type]
    x, u = np.radians([20.0, -35.0]), np.array([0.3, -0.2, 0.1])
    sigma_u = noise.rate_input_cov(u, 20, 0.4)
    g = input_jacobian(x)
    expected = 0.4**2 * g @ sigma_u @ g.T + noise.model_var * np.eye(2)
    np.testing.assert_allclose(noise.process_cov(x, u, 0.4, 20, 0.4), expected, rtol=1e-12)
    # paper: σ² = density² × (π/2)·f_c, averaged over 20 samples; r from ±1° compass differences over 0.4 s
    if policy == "paper":
        gyro_var = (math.radians(0.014)) ** 2 * math.pi / 2 * 140.0 / 20
        np.testing.assert_allclose(np.diag(sigma_u), [gyro_var, gyro_var, 2 * math.radians(1.0) ** 2 / 3 / 0.16])
        accel_var = (np.array([280.0, 280.0, 350.0]) * 1e-6 * 9.80665) ** 2 * math.pi / 2 * 50.0 / 20 + 1e-8
        np.testing.assert_allclose(np.diag(noise.measurement_cov(np.array([0, 0, -G]), 20, raw=False)), accel_var)


def test_filterpy_shape_trap_exists_and_is_guarded() -> None:
    # the trap itself, in plain filterpy: column-vector x with a 1-D z silently turns x into a matrix
    plain = ExtendedKalmanFilter(dim_x=2, dim_z=3)
    plain.x = np.zeros((2, 1))
    plain.P = np.eye(2) * 0.01
    plain.R = np.eye(3) * 1e-3
    plain.update(
        np.array([0.1, 0.0, -9.8]),
        lambda x: measurement_jacobian(x.ravel(), G),
        lambda x: measurement_model(x.ravel(), G),
    )
    assert plain.x.shape != (2, 1)  # corrupted, no error raised
    # our subclass refuses both halves of the mismatch
    ekf = AttitudeEKF(G)
    ekf.initialise(np.zeros(2), np.eye(2) * 0.01)
    with pytest.raises(ShapeTrapError, match="z has shape"):
        ekf.correct(np.array([[0.1], [0.0], [-9.8]]), np.eye(3) * 1e-3)
    ekf.x = np.zeros((2, 1))
    with pytest.raises(ShapeTrapError, match="x has shape"):
        ekf.correct(np.array([0.1, 0.0, -9.8]), np.eye(3) * 1e-3)
    with pytest.raises(ShapeTrapError):
        ekf.propagate(np.zeros(3), 0.4, np.eye(2))
    with pytest.raises(AssertionError):  # the guard is an assertion, but survives python -O
        ekf.predict(u=np.zeros(3))


# ---------------------------------------------------------------------------------------------------------------------
# the paper's result: EKF tracks, gyro integration drifts (Fig. 5, docs/model.md §8 row 10)


@pytest.mark.parametrize("seed", range(10))
def test_ekf_tracks_while_gyro_integration_drifts(two_fin: VehicleConfig, seed: int) -> None:
    m = run_ins_experiment(two_fin, duration_s=30.0, seed=seed).metrics
    assert 8.0 < m["true_pitch_peak_deg"] < 13.0  # the excitation really swings ±10° of pitch
    assert m["true_roll_peak_deg"] > 3.0
    assert m["ekf_pitch_rms_deg"] < 1.5
    assert m["ekf_roll_rms_deg"] < 1.5
    assert m["gyro_pitch_error_final_deg"] > 5.0
    assert m["gyro_roll_error_final_deg"] > 5.0


def test_four_fin_vehicle_gets_the_same_excitation_and_result(four_fin: VehicleConfig) -> None:
    """Fore/aft differential lift on four fins, scaled by the moment arms, swings the same ±10° (docs/model.md §7)."""
    m = run_ins_experiment(four_fin, duration_s=30.0, seed=0).metrics
    assert 8.0 < m["true_pitch_peak_deg"] < 13.0 and m["true_roll_peak_deg"] > 3.0
    assert m["ekf_pitch_rms_deg"] < 1.5 and m["ekf_roll_rms_deg"] < 1.5
    assert m["gyro_pitch_error_final_deg"] > 5.0 and m["gyro_roll_error_final_deg"] > 5.0


def test_drift_is_the_gyro_not_the_integrator(two_fin: VehicleConfig) -> None:
    """With an ideal gyro and compass, pure integration stays within a fraction of a degree over 30 s."""
    sensors = SensorsConfig(gyro=GyroConfig(ideal=True), compass=CompassConfig(ideal=True))
    m = run_ins_experiment(two_fin, InsConfig(sensors=sensors), duration_s=30.0, seed=0).metrics
    assert m["gyro_pitch_error_final_deg"] < 0.5
    assert m["gyro_roll_error_final_deg"] < 0.5


@pytest.mark.parametrize(
    "ekf",
    [EKFConfig(policy="honest"), EKFConfig(mode="sensor_rate"), EKFConfig(mode="sensor_rate", policy="honest")],
    ids=["honest", "sensor_rate", "sensor_rate_honest"],
)
def test_other_policies_and_modes_also_track(two_fin: VehicleConfig, ekf: EKFConfig) -> None:
    m = run_ins_experiment(two_fin, InsConfig(ekf=ekf), duration_s=30.0, seed=0).metrics
    assert m["ekf_pitch_rms_deg"] < 1.5 and m["ekf_roll_rms_deg"] < 1.5


def test_mid_cycle_alignment_removes_the_half_cycle_lag(two_fin: VehicleConfig) -> None:
    """Updating the cycle-end state with a cycle average (centred half a cycle earlier) doubles the pitch error."""
    aligned = run_ins_experiment(two_fin, duration_s=30.0, seed=0).metrics
    naive = run_ins_experiment(two_fin, InsConfig(ekf=EKFConfig(alignment="cycle_end")), duration_s=30.0, seed=0)
    assert naive.metrics["ekf_pitch_rms_deg"] > 1.5 * aligned["ekf_pitch_rms_deg"]


def test_honest_policy_is_not_overconfident(two_fin: VehicleConfig) -> None:
    """With the 8-bit hardware chain the 'paper' Q/R is far too confident; the 'honest' one covers its errors."""
    paper = run_ins_experiment(two_fin, duration_s=30.0, seed=0).metrics["ekf_nees_mean"]
    honest = run_ins_experiment(two_fin, InsConfig(ekf=EKFConfig(policy="honest")), duration_s=30.0, seed=0)
    assert paper > 10.0
    assert honest.metrics["ekf_nees_mean"] < 2.0


# ---------------------------------------------------------------------------------------------------------------------
# consistency with ideal-but-noisy sensors (NEES, filterpy.stats)

# At the datasheet noise densities the cycle-averaged white noise (≈ 0.03°) is smaller than what the paper's h(x)
# leaves out (ω × v and the cycle-mean ν̇, ≈ 0.02 m/s² ≈ 0.15°), so NEES would measure that model simplification.
# The test raises the white noise until it dominates (20× the accelerometer density, 0.3 °/s/√Hz on the gyro); the
# covariance bookkeeping under test (σ² = density² × equivalent bandwidth, /N for the cycle average, G Σ Gᵀ) is the
# same at any level.
NOISY = SensorsConfig(
    accelerometer=AccelerometerConfig(gaussian_only=True, noise_density_ug_per_rthz=(5600.0, 5600.0, 7000.0)),
    gyro=GyroConfig(gaussian_only=True, noise_density_dps_per_rthz=0.3),
    compass=CompassConfig(gaussian_only=True),
    depth=DepthSensorConfig(gaussian_only=True),
)
N_RUNS, WARM_UP = 50, 10


def ensemble_nees(two_fin: VehicleConfig, ekf: EKFConfig) -> np.ndarray:
    ins = InsConfig(sensors=NOISY, ekf=ekf)
    runs = [run_ins_experiment(two_fin, ins, duration_s=30.0, seed=seed) for seed in range(N_RUNS)]
    per_run = []
    for run in runs:
        nees = NEES(run.true_euler_rad[:, :2], run.ekf_rad, run.ekf_cov_rad2)
        np.testing.assert_allclose(nees, run.nees)
        per_run.append(nees)
    return np.mean(per_run, axis=0)[WARM_UP:]


@pytest.mark.parametrize("mode", ["cycle", "sensor_rate"])
def test_nees_inside_the_95_percent_chi_square_band(two_fin: VehicleConfig, mode: str) -> None:
    average = ensemble_nees(two_fin, EKFConfig(model_noise_deg=0.05, mode=mode))  # type: ignore[arg-type]
    low, high = chi2.ppf([0.025, 0.975], df=2 * N_RUNS) / N_RUNS  # [1.48, 2.59] for 50 runs of a 2-state filter
    assert low < average.mean() < high
    inside = np.mean((average > low) & (average < high))
    assert inside > 0.8
    assert np.mean(average > high) < 0.2


def test_nees_detects_a_wrong_noise_bandwidth(two_fin: VehicleConfig) -> None:
    """σ² from the cutoff instead of the equivalent bandwidth under-states Q and R by π/2: NEES leaves the band."""
    average = ensemble_nees(two_fin, EKFConfig(model_noise_deg=0.05, noise_bandwidth="cutoff"))
    high = chi2.ppf(0.975, df=2 * N_RUNS) / N_RUNS
    assert average.mean() > high


def test_nees_detects_the_half_cycle_lag(two_fin: VehicleConfig) -> None:
    """Updating the cycle-end state with a mid-cycle-centred average is a model error the covariance cannot see."""
    average = ensemble_nees(two_fin, EKFConfig(model_noise_deg=0.05, alignment="cycle_end"))
    assert average.mean() > 2.0 * chi2.ppf(0.975, df=2 * N_RUNS) / N_RUNS


# ---------------------------------------------------------------------------------------------------------------------
# the lean cycle-mode path (compiled staging around filterpy's predict and update) against the original code


class _FrozenEKF(ExtendedKalmanFilter):
    """The original ``AttitudeEKF`` algebra: nonlinear Euler predict_x, Φ = I + Δt·F, filterpy's Joseph update."""

    def __init__(self) -> None:
        super().__init__(dim_x=2, dim_z=3, dim_u=3)
        self.dt_s = 0.0
        self.x: np.ndarray = np.zeros(2)

    def predict_x(self, u: np.ndarray | float = 0) -> None:
        self.x = self.x + self.dt_s * process_model(self.x, np.asarray(u))


class FrozenCycleEstimator:
    """The cycle-mode ``AttitudeEstimator`` as it was before the lean path (numpy Q/R/Φ, Python extrapolation)."""

    def __init__(self, ekf: EKFConfig, sensors: SensorsConfig, g: float, cycle_s: float) -> None:
        self.config, self.cycle_s, self.g = ekf, cycle_s, g
        self.policy = NoisePolicy(ekf, sensors, g, cycle_s)
        self.filter = _FrozenEKF()
        self.p0 = np.eye(2) * math.radians(ekf.initial_std_deg) ** 2
        self.cycles = 0
        self.gyro_x = np.zeros(2)
        self.prev_half = np.zeros(2)

    def _propagate_correct(self, u: np.ndarray, n: int, z: np.ndarray) -> None:
        ekf, big_t = self.filter, self.cycle_s
        q = self.policy.process_cov(ekf.x, u, big_t, n, big_t)
        ekf.dt_s = big_t
        ekf.F = np.eye(2) + big_t * process_jacobian(ekf.x, u)
        ekf.Q = q
        ekf.predict(u=u)
        g = (self.g,)
        r = self.policy.measurement_cov(z, n, raw=False)
        ekf.update(z.copy(), measurement_jacobian, measurement_model, R=r, args=g, hx_args=g)

    def step_cycle(self, s: CycleSamples) -> None:
        ekf, n, big_t = self.filter, s.n, self.cycle_s
        first = self.cycles == 0
        if first:
            ekf.x, ekf.P = attitude_from_accel(s.accel_mean), self.p0.copy()
        elif self.config.alignment == "cycle_end":
            self._propagate_correct(np.array([s.rate_mean[0], s.rate_mean[1], s.yaw_rate_cycle]), n, s.accel_mean)
        else:
            rate = 0.5 * (self.prev_half + s.rate_mean_halves[0])
            self._propagate_correct(np.array([rate[0], rate[1], s.yaw_rate_cycle]), n, s.accel_mean)
        if self.config.alignment == "cycle_end":
            self.estimate, self.covariance = ekf.x.copy(), ekf.P.copy()
        else:
            half = s.rate_mean_halves[1]
            self.prev_half = half.copy()
            u = np.array([half[0], half[1], s.yaw_rate_cycle])
            dt = 0.5 * big_t
            phi = np.eye(2) + dt * process_jacobian(ekf.x, u)
            q = self.policy.process_cov(ekf.x, u, dt, max(1, n - n // 2), big_t)
            self.estimate = ekf.x + dt * process_model(ekf.x, u)
            self.covariance = phi @ ekf.P @ phi.T + q
        u_cycle = np.array([s.rate_mean[0], s.rate_mean[1], s.yaw_rate_cycle])
        self.gyro_x = self.estimate.copy() if first else self.gyro_x + big_t * process_model(self.gyro_x, u_cycle)
        self.cycles += 1


@pytest.fixture(scope="module")
def recorded_samples(two_fin: VehicleConfig) -> list[CycleSamples]:
    """200 cycles of a noisy run with varied fin commands (pitch and roll swing)."""
    plant = Plant(two_fin)
    suite = SensorSuite(SensorsConfig(), two_fin, np.random.default_rng(4))
    rng = np.random.default_rng(9)
    out = []
    for k in range(200):
        t0 = plant.time_s
        lift = 0.4 * math.sin(2 * math.pi * k * plant.cycle_s / 8.0) + np.array([0.15, -0.15]) * math.sin(k / 4.0)
        thrust = np.clip(0.5 + 0.3 * rng.standard_normal(2), -1.0, 1.0)
        plant.step_cycle(thrust, np.clip(lift + 0.1 * rng.standard_normal(2), -1, 1), np.zeros(2), np.ones(2))
        out.append(copy.deepcopy(suite.measure_cycle(plant.record_x, plant.record_xdot, t0)))
    return out


@pytest.mark.parametrize("policy", ["paper", "honest"])
@pytest.mark.parametrize("alignment", ["mid_cycle", "cycle_end"])
def test_lean_cycle_path_equals_the_original_code(
    two_fin: VehicleConfig, recorded_samples: list[CycleSamples], policy: str, alignment: str
) -> None:
    """Every output of every cycle to 1e-12 (the compiled Q, R, Φ, H, h and extrapolation change rounding only)."""
    ekf = EKFConfig(policy=policy, alignment=alignment)  # type: ignore[arg-type]
    g, cycle_s = two_fin.water.gravity_m_s2, two_fin.fin_model.cycle_s
    lean = AttitudeEstimator(ekf, SensorsConfig(), g, cycle_s, cycle_s / 20, 0.1)
    frozen = FrozenCycleEstimator(ekf, SensorsConfig(), g, cycle_s)
    pitch = []
    for s in recorded_samples:
        returned = lean.step_cycle(s)
        frozen.step_cycle(s)
        assert returned is lean.estimate
        for got, want in [
            (lean.estimate, frozen.estimate),
            (lean.covariance, frozen.covariance),
            (lean.posterior, frozen.filter.x),
            (lean.posterior_cov, frozen.filter.P),
            (lean.gyro_estimate, frozen.gyro_x),
        ]:
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
        assert lean.filter.x.shape == (2,) and (lean.cycles == 1 or lean.filter.y.shape == (3,))
        pitch.append(lean.estimate[1])
    assert np.ptp(pitch) > math.radians(8.0)  # the attitude really moved


def test_staged_predict_update_keeps_the_shape_guard() -> None:
    ekf = AttitudeEKF(G)
    ekf.initialise(np.zeros(2), np.eye(2) * 0.01)
    x_prior, h, hx = np.zeros(2), measurement_jacobian(np.zeros(2), G), measurement_model(np.zeros(2), G)
    args = (np.zeros(3), 0.4, np.eye(2), np.eye(2) * 1e-6, x_prior)
    with pytest.raises(ShapeTrapError, match="z has shape"):
        ekf.predict_update_staged(*args, np.array([[0.1], [0.0], [-9.8]]), np.eye(3) * 1e-3, h, hx)
    ekf.x = np.zeros((2, 1))
    with pytest.raises(ShapeTrapError, match="x has shape"):
        ekf.predict_update_staged(*args, np.array([0.1, 0.0, -9.8]), np.eye(3) * 1e-3, h, hx)
    ekf.x = np.zeros(2)
    ekf.predict_update_staged(*args, np.array([0.1, 0.0, -9.8]), np.eye(3) * 1e-3, h, hx)
    assert ekf.x.shape == (2,) and ekf.P.shape == (2, 2) and ekf._staged_x is None
