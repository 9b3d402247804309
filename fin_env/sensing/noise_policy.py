"""Q and R of the attitude EKF from the sensor configuration (the noise policy, docs/model.md §2.6).

``policy = "paper"`` takes the sensors' white-noise densities over their noise bandwidths only; ``"honest"`` adds
the quantisation floors, the square-law rate resolution, unmodelled accelerations and an inflated rate floor
(``fin_env.config.EKFConfig``). ``fin_env.sensing.attitude`` runs the EKF with it; ``attitude_batch`` packs it into
the flat row its compiled kernels read (``pack_noise_policy``).
"""

from __future__ import annotations

import math

import numpy as np

from fin_env.config import EKFConfig, SensorsConfig
from fin_env.sensing.sensors import DEG, STANDARD_GRAVITY

__all__ = ["R_FLOOR_M_S2", "NoisePolicy"]

R_FLOOR_M_S2 = 1e-4
"""Standard deviation floor of R (m/s²), so H P Hᵀ + R stays invertible with ideal sensors."""


class NoisePolicy:
    """Q and R of the attitude EKF from the sensor configuration (see the module docstring).

    Args:
        ekf: the EKF configuration (policy, bandwidth convention, honest-policy terms).
        sensors: the sensor configuration (noise densities, filters, ADC steps).
        gravity_m_s2: g (m/s²).
        cycle_s: the fin cycle T (s), the reference interval of the model noise.
    """

    def __init__(self, ekf: EKFConfig, sensors: SensorsConfig, gravity_m_s2: float, cycle_s: float) -> None:
        self.ekf = ekf
        self.gravity_m_s2 = gravity_m_s2
        self.cycle_s = cycle_s
        factor = 0.5 * math.pi if ekf.noise_bandwidth == "equivalent" else 1.0
        acc, gyro, compass = sensors.accelerometer, sensors.gyro, sensors.compass
        density_a = np.asarray(acc.noise_density_ug_per_rthz) * 1e-6 * STANDARD_GRAVITY
        self.accel_var = np.zeros(3) if acc.ideal else density_a**2 * factor * acc.cutoff_hz
        self.rate_var = 0.0 if gyro.ideal else (gyro.noise_density_dps_per_rthz * DEG) ** 2 * factor * gyro.cutoff_hz
        self.heading_var = 0.0 if compass.ideal else (compass.accuracy_deg * DEG) ** 2 / 3.0
        hardware_acc = not (acc.ideal or acc.gaussian_only)
        self.accel_quant_var = acc.lsb_m_s2**2 / 12.0 if hardware_acc else 0.0
        self.hardware_gyro = not (gyro.ideal or gyro.gaussian_only)
        self.k_rad_s = gyro.square_law_constant_dps * DEG
        self.model_var = (ekf.model_noise_deg * DEG) ** 2

    def yaw_rate_var(self, interval_s: float) -> float:
        """Variance of a compass-derivative yaw rate taken over ``interval_s`` (rad²/s²)."""
        return 2.0 * self.heading_var / interval_s**2

    def rate_input_var(self, rate: np.ndarray, n_avg: int, yaw_interval_s: float) -> tuple[float, float, float]:
        """(σ_p², σ_q², σ_r²) of a rate input [p, q, r] whose p, q are averages of ``n_avg`` samples."""
        var_p = var_q = self.rate_var / n_avg
        var_r = self.yaw_rate_var(yaw_interval_s)
        if self.ekf.policy == "honest":
            floor = (self.ekf.honest_rate_floor_dps * DEG) ** 2
            var_p, var_q, var_r = var_p + floor, var_q + floor, var_r + floor
            if self.hardware_gyro:  # square-law resolution k·(2|n| + 1) at the measured rate, uniform
                k = self.k_rad_s
                var_p += (k * (2.0 * math.sqrt(abs(rate[0]) / k) + 1.0)) ** 2 / 12.0
                var_q += (k * (2.0 * math.sqrt(abs(rate[1]) / k) + 1.0)) ** 2 / 12.0
        return var_p, var_q, var_r

    def rate_input_cov(self, rate: np.ndarray, n_avg: int, yaw_interval_s: float) -> np.ndarray:
        """Σ_u = diag(σ_p², σ_q², σ_r²) (see ``rate_input_var``)."""
        return np.diag(self.rate_input_var(rate, n_avg, yaw_interval_s))

    def process_cov(self, x: np.ndarray, u: np.ndarray, dt_s: float, n_avg: int, yaw_interval_s: float) -> np.ndarray:
        """Q_k = Δt²·G Σ_u Gᵀ + σ_m²·(Δt/T)·I, written out for the diagonal Σ_u (G = ``input_jacobian``)."""
        var_p, var_q, var_r = self.rate_input_var(u, n_avg, yaw_interval_s)
        s, c, t = math.sin(x[0]), math.cos(x[0]), math.tan(x[1])
        dt2, model = dt_s * dt_s, self.model_var * dt_s / self.cycle_s
        q00 = dt2 * (var_p + t * t * (s * s * var_q + c * c * var_r)) + model
        q01 = dt2 * s * c * t * (var_q - var_r)
        q11 = dt2 * (c * c * var_q + s * s * var_r) + model
        return np.array([[q00, q01], [q01, q11]])

    def measurement_cov(self, z: np.ndarray, n_avg: int, raw: bool) -> np.ndarray:
        """R_k of an accelerometer reading averaged over ``n_avg`` samples (``raw``: a single sample, flapping in)."""
        var = self.accel_var / n_avg + R_FLOOR_M_S2**2
        if self.ekf.policy == "honest":
            var = var + self.accel_quant_var + self.ekf.honest_dynamic_accel_std_m_s2**2
            if raw:
                var = var + self.ekf.honest_flapping_accel_std_m_s2**2
            var = var + self.ekf.honest_accel_norm_gain * (float(np.linalg.norm(z)) - self.gravity_m_s2) ** 2
        return np.diag(var)
