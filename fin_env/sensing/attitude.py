"""Attitude estimation per fin cycle: the EKF's noise policies (docs/model.md §2.6) and its schedule (§1, §2.5).

**Noise policies.** σ² = (noise density)² × bandwidth for every sensor (the seed's rule); the bandwidth is the
single-pole filter's equivalent noise bandwidth (π/2)·f_c by default. An average of N independent samples has
variance σ²/N. With rate-input covariance Σ_u = diag(σ_p², σ_q², σ_r²):

- ``paper``: Q = Δt²·G Σ_u Gᵀ + σ_m²·(Δt/T)·I, R = diag(σ_a²)/N — white noise only; σ_m is a small model noise.
- ``honest``: adds what the hardware chain really does: Σ_u gains a rate floor (about 2 °/s, covering the gyro's
  zero-count bias) and the square-law resolution (k·(2|n| + 1))²/12 at the measured rate; R gains the ADC floor
  LSB²/12, the unmodelled-acceleration variance σ_dyn² (plus the flapping ripple in sensor-rate mode) and
  k_a·(‖z‖ − g)² (the seed: "the measurement noise varies with the accelerations experienced").

σ_r of the compass-derived yaw rate is √2·σ_ψ/Δt_ψ, with σ_ψ = e_max/√3 of the uniform heading error and Δt_ψ the
interval the derivative is taken over. A sensor switched to ``ideal`` contributes no noise (R keeps a 1e-4 m/s²
floor so H P Hᵀ + R stays invertible).

**Schedule** (``EKFConfig.mode``/``alignment``). In cycle mode a cycle's averaged accelerometer reading is centred
on mid-cycle (the samples are taken mid-interval, ``SensorSuite``), whereas the cycle-end attitude differs from the
mid-cycle one by θ̇·T/2 (1.6° at 8 °/s). With ``mid_cycle`` the filter state lives at mid-cycle: predict from the
previous mid-cycle over the gyro samples in between (second half of the last cycle, first half of this one), update
with the cycle average, then extrapolate half a cycle on the gyro for the cycle-end output (and its covariance),
which is not fed back. ``cycle_end`` updates the end state with the average directly, as a naïve implementation
would. ``sensor_rate`` predicts and updates at every sample and extrapolates to the cycle end.

**Cost.** In cycle mode the models and noise matrices of a cycle are evaluated by one compiled call
(``attitude_batch.stage_cycle``, the same expressions as ``NoisePolicy`` and ``ekf``, from the policy packed by
``pack_noise_policy`` at ``reset``), filterpy's ``predict`` and ``update`` run on them, and a second compiled call
extrapolates the output. ``attitude_batch.attitude_cycles_batch`` is the same cycle mode for N vehicles.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fin_env.config import EKFConfig, SensorsConfig
from fin_env.sensing.attitude_batch import extrapolate_cycle, stage_cycle
from fin_env.sensing.attitude_params import (
    ALIGN_CYCLE_END,
    ALIGNMENT_CODES,
    N_NOISE_PARAMS,
    N_WORK,
    W_GYRO,
    W_H,
    W_HX,
    W_PHI,
    W_Q,
    W_R,
    W_U,
    W_X_PRIOR,
    pack_noise_policy,
)
from fin_env.sensing.ekf import AttitudeEKF, GyroIntegrator, attitude_from_accel, process_jacobian, process_model
from fin_env.sensing.noise_policy import NoisePolicy
from fin_env.sensing.sensors import DEG
from fin_env.sensing.suite import CycleSamples
from fin_env.snapshot import plain

__all__ = ["AttitudeEstimator", "NoisePolicy"]

_I2 = np.eye(2)
_I2.setflags(write=False)


class AttitudeEstimator:
    """The attitude EKF and the gyro-only integrator, stepped once per fin cycle on ``CycleSamples``.

    Args:
        ekf: the EKF configuration.
        sensors: the sensor configuration (for the noise policy).
        gravity_m_s2: g (m/s²).
        cycle_s: fin cycle T (s).
        sample_dt_s: spacing of the sensor samples (s).
        compass_update_dt_s: interval of the compass updates (s), over which a per-sample yaw rate is taken.

    Attributes:
        estimate: EKF [φ̂, θ̂] at the end of the last cycle (rad).
        covariance: its 2×2 covariance (rad²).
        gyro_estimate: the gyro-only integrator's [φ, θ] at the end of the last cycle (rad).
        posterior: the filter's own state after the last update (mid-cycle with ``mid_cycle``) and ``posterior_cov``.
    """

    def __init__(
        self,
        ekf: EKFConfig,
        sensors: SensorsConfig,
        gravity_m_s2: float,
        cycle_s: float,
        sample_dt_s: float,
        compass_update_dt_s: float,
    ) -> None:
        self.config = ekf
        self.cycle_s = cycle_s
        self.sample_dt_s = sample_dt_s
        self.compass_update_dt_s = compass_update_dt_s
        self.policy = NoisePolicy(ekf, sensors, gravity_m_s2, cycle_s)
        self.filter = AttitudeEKF(gravity_m_s2)
        self.gyro = GyroIntegrator()
        self.p0 = np.eye(2) * (ekf.initial_std_deg * DEG) ** 2
        self._alignment = ALIGNMENT_CODES[ekf.alignment]
        self._params = np.zeros(N_NOISE_PARAMS)
        work = self._work = np.zeros(N_WORK)
        self._u = work[W_U : W_U + 3]
        self._phi = work[W_PHI : W_PHI + 4].reshape(2, 2)
        self._q = work[W_Q : W_Q + 4].reshape(2, 2)
        self._x_prior = work[W_X_PRIOR : W_X_PRIOR + 2]
        self._h = work[W_H : W_H + 6].reshape(3, 2)
        self._hx = work[W_HX : W_HX + 3]
        self._r = work[W_R : W_R + 9].reshape(3, 3)
        self._gyro_next = work[W_GYRO : W_GYRO + 2]
        self.reset()

    # what carries the estimator's state from cycle to cycle (``get_state``): its own attributes, the filter's
    snapshot_fields = ("cycles", "estimate", "covariance", "gyro_estimate", "posterior", "posterior_cov", "_prev_half")
    filter_fields = ("x", "P", "F", "Q", "R", "y", "K", "S", "SI", "x_prior", "P_prior", "x_post", "P_post", "dt_s")

    def get_state(self) -> dict[str, Any]:
        """The estimator, the filter and the gyro integrator as copies (plain values and arrays)."""
        return {
            **{name: plain(getattr(self, name)) for name in self.snapshot_fields},
            "filter": {name: plain(getattr(self.filter, name)) for name in self.filter_fields},
            "gyro": self.gyro.x.copy(),
            "noise_params": self._params.copy(),
            "work": self._work.copy(),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Continue from ``get_state``'s dict (arrays copied; the staging buffers written in place)."""
        for name in self.snapshot_fields:
            setattr(self, name, plain(state[name]))
        for name in self.filter_fields:
            setattr(self.filter, name, plain(state["filter"][name]))
        self.gyro.x = np.array(state["gyro"], dtype=float)
        self._params[:] = state["noise_params"]
        self._work[:] = state["work"]

    def reset(self) -> None:
        """Forget everything; the next cycle initialises from the accelerometer (and the noise policy is repacked)."""
        if self.config.mode == "cycle":
            pack_noise_policy(self.policy, self._params)
        self.cycles = 0
        self.estimate = np.zeros(2)
        self.covariance = self.p0.copy()
        self.gyro_estimate = np.zeros(2)
        self.posterior = np.zeros(2)
        self.posterior_cov = self.p0.copy()
        self._prev_half = np.zeros(2)

    def _extrapolate(self, rate: np.ndarray, r: float, dt_s: float, n_avg: int, yaw_interval_s: float) -> None:
        """Output = the filter state carried ``dt_s`` ahead on the gyro (not fed back), with its covariance."""
        x = self.filter.x
        u = np.array([rate[0], rate[1], r])
        phi = _I2 + dt_s * process_jacobian(x, u)
        q = self.policy.process_cov(x, u, dt_s, n_avg, yaw_interval_s)
        self.estimate = x + dt_s * process_model(x, u)
        self.covariance = phi @ self.filter.P @ phi.T + q

    def step_cycle(self, s: CycleSamples) -> np.ndarray:
        """Process one cycle of samples; returns the cycle-end estimate [φ̂, θ̂] (rad)."""
        if self.config.mode == "sensor_rate":
            self._step_sensor_rate(s)
            self._step_gyro(s)
        elif self.cycles == 0:
            self._first_cycle(s)
            self._step_gyro(s)
        else:
            self._step_cycle_mode(s)
        self.posterior = self.filter.x.copy()
        self.posterior_cov = self.filter.P.copy()
        self.cycles += 1
        return self.estimate

    def _step_gyro(self, s: CycleSamples) -> None:
        if self.cycles == 0:
            self.gyro.initialise(self.estimate)
        else:
            self.gyro.step(np.array([s.rate_mean[0], s.rate_mean[1], s.yaw_rate_cycle]), self.cycle_s)
        self.gyro_estimate = self.gyro.x.copy()

    def _first_cycle(self, s: CycleSamples) -> None:
        """Cycle mode, first cycle: x = the accelerometer tilt, P = P₀ (and the output extrapolated)."""
        ekf = self.filter
        ekf.initialise(attitude_from_accel(s.accel_mean), self.p0)
        if self.config.alignment == "cycle_end":
            self.estimate, self.covariance = ekf.x.copy(), ekf.P.copy()
            return
        self._prev_half = s.rate_mean_halves[1].copy()
        self._extrapolate_output(s)

    def _extrapolate_output(self, s: CycleSamples) -> None:
        estimate, covariance = np.empty(2), np.empty((2, 2))
        extrapolate_cycle(
            self._params, self.filter.x, self.filter.P, s.rate_mean_halves, s.yaw_rate_cycle, s.n, self.cycle_s,
            estimate, covariance,
        )  # fmt: skip
        self.estimate, self.covariance = estimate, covariance

    def _step_cycle_mode(self, s: CycleSamples) -> None:
        """Cycle mode after the first cycle: compiled staging, filterpy's predict and update, compiled output.

        ``stage_cycle`` evaluates Φ, Q, x⁻, H, h(x⁻), R and the gyro integrator in one call; filterpy predicts and
        updates; ``extrapolate_cycle`` carries the ``mid_cycle`` output half a cycle ahead (see ``attitude_batch``).
        """
        ekf, big_t = self.filter, self.cycle_s
        x = ekf.x
        if not (isinstance(x, np.ndarray) and x.ndim == 1 and len(x) == 2):
            ekf._check_state()  # raises the ShapeTrapError before the compiled call sees a wrong-shaped x
        stage_cycle(
            s.accel_mean, s.rate_mean, s.rate_mean_halves, s.yaw_rate_cycle, self._params, s.n, big_t,
            self._alignment, x, self._prev_half, self.gyro.x, self._work,
        )  # fmt: skip
        ekf.predict_update_staged(
            self._u, big_t, self._phi, self._q, self._x_prior, s.accel_mean, self._r, self._h, self._hx
        )
        self.gyro.x = self._gyro_next.copy()
        self.gyro_estimate = self.gyro.x.copy()
        if self._alignment == ALIGN_CYCLE_END:
            self.estimate, self.covariance = ekf.x.copy(), ekf.P.copy()
        else:
            self._extrapolate_output(s)

    def _step_sensor_rate(self, s: CycleSamples) -> None:
        ekf, policy, dt = self.filter, self.policy, self.sample_dt_s
        start = 0
        if self.cycles == 0:
            ekf.initialise(attitude_from_accel(s.accel_m_s2[0]), self.p0)
            start = 1
        for j in range(start, s.n):
            u = np.array([s.rate_rad_s[j, 0], s.rate_rad_s[j, 1], s.yaw_rate_rad_s[j]])
            ekf.propagate(u, dt, policy.process_cov(ekf.x, u, dt, 1, self.compass_update_dt_s))
            z = s.accel_m_s2[j].copy()
            ekf.correct(z, policy.measurement_cov(z, 1, raw=True))
        remaining = max(0.0, s.t_end_s - float(s.t_s[-1]))
        if remaining > 0:
            self._extrapolate(s.rate_rad_s[-1], float(s.yaw_rate_rad_s[-1]), remaining, 1, self.compass_update_dt_s)
        else:
            self.estimate, self.covariance = ekf.x.copy(), ekf.P.copy()
