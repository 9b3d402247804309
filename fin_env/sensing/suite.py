"""The INS sensor suite: all four sensors sampled from the plant's substep record after each fin cycle.

``SensorSuite.measure_cycle`` reads ``Plant.record_x`` / ``record_xdot`` (the state and its derivative at the start
of each RK4 substep), computes the true sensed quantities at every substep in one compiled pass, and hands them to
the sensor models. The analog filters run at the substep rate (100 Hz by default, exact discretisation); samples are
taken at ``sample_rate_hz`` (50 Hz: every second substep). Sample j of a cycle is taken at substep
j·stride + stride//2, the middle of its sampling interval, so the average of a cycle's samples is centred on
mid-cycle; the attitude EKF relies on that (``EKFConfig.alignment``).

True body specific force at the CG (the accelerometer sits at the CG):
f_b = ν̇₁ + ω × ν₁ − g·R(q)ᵀ e₃, with ν̇₁ from the record, so the flapping-induced accelerations are included.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fin_env._compile import jit
from fin_env.config import ConfigError, SensorsConfig, VehicleConfig
from fin_env.dynamics.packing import I_NU, I_POS, I_QUAT
from fin_env.dynamics.rigid_body import euler_from_quaternion, gravity_direction_body
from fin_env.sensing.sensors import Accelerometer, Compass, DepthSensor, Gyro

__all__ = [
    "N_TRUTH",
    "T_FX",
    "T_P",
    "T_PHI",
    "T_PSI",
    "T_Q",
    "T_THETA",
    "T_Z",
    "CycleSamples",
    "SensorSuite",
    "substep_truth",
]

# columns of the truth table
T_FX, T_FY, T_FZ, T_P, T_Q, T_Z, T_PHI, T_THETA, T_PSI = range(9)
N_TRUTH = 9


@jit
def substep_truth(record_x: np.ndarray, record_xdot: np.ndarray, gravity: float, out: np.ndarray) -> None:
    """Per substep: specific force (3), p, q, depth z, φ, θ, ψ into ``out`` (n_sub, 9)."""
    for s in range(record_x.shape[0]):
        q0, q1, q2, q3 = record_x[s, I_QUAT], record_x[s, I_QUAT + 1], record_x[s, I_QUAT + 2], record_x[s, I_QUAT + 3]
        u, v, w = record_x[s, I_NU], record_x[s, I_NU + 1], record_x[s, I_NU + 2]
        p, q, r = record_x[s, I_NU + 3], record_x[s, I_NU + 4], record_x[s, I_NU + 5]
        dx, dy, dz = gravity_direction_body(q0, q1, q2, q3)
        out[s, T_FX] = record_xdot[s, I_NU] + q * w - r * v - gravity * dx
        out[s, T_FY] = record_xdot[s, I_NU + 1] + r * u - p * w - gravity * dy
        out[s, T_FZ] = record_xdot[s, I_NU + 2] + p * v - q * u - gravity * dz
        out[s, T_P] = p
        out[s, T_Q] = q
        out[s, T_Z] = record_x[s, I_POS + 2]
        phi, theta, psi = euler_from_quaternion(q0, q1, q2, q3)
        out[s, T_PHI] = phi
        out[s, T_THETA] = theta
        out[s, T_PSI] = psi


@jit
def _aggregate(
    accel: np.ndarray,
    rate: np.ndarray,
    heading: np.ndarray,
    depth: np.ndarray,
    half: int,
    accel_mean: np.ndarray,
    rate_mean: np.ndarray,
    rate_halves: np.ndarray,
) -> tuple[float, float]:
    """Cycle means into the given arrays; returns (circular mean heading, mean depth)."""
    n = accel.shape[0]
    for c in range(3):
        accel_mean[c] = accel[:, c].mean()
    for c in range(2):
        rate_mean[c] = rate[:, c].mean()
        rate_halves[0, c] = rate[:half, c].mean()
        rate_halves[1, c] = rate[half:, c].mean()
    sin_sum = 0.0
    cos_sum = 0.0
    for j in range(n):
        sin_sum += math.sin(heading[j])
        cos_sum += math.cos(heading[j])
    return math.atan2(sin_sum, cos_sum), depth.mean()


@dataclass
class CycleSamples:
    """One fin cycle of sensor samples and their cycle aggregates. Arrays are overwritten by the next cycle.

    Attributes:
        t_s: sample times (s), shape (n,).
        accel_m_s2: accelerometer samples, body x, y, z (m/s²), shape (n, 3).
        rate_rad_s: gyro samples [p̂, q̂] (rad/s), shape (n, 2).
        depth_m: depth samples (m), shape (n,).
        heading_rad: compass heading samples in [−π, π) (rad), shape (n,).
        yaw_rate_rad_s: compass-derivative yaw rate r̂ per sample (rad/s), shape (n,).
        truth: the true values at the sample instants, columns ``T_*`` (shape (n, 9)).
        accel_mean: cycle mean of the accelerometer samples (m/s²), shape (3,).
        rate_mean: cycle mean of the gyro samples (rad/s), shape (2,).
        rate_mean_halves: means over the first and second half of the cycle (rad/s), shape (2, 2).
        yaw_rate_cycle: compass derivative over the cycle (rad/s).
        heading_mean_rad: circular mean of the heading samples (rad).
        depth_mean_m: mean of the depth samples (m).
        t_end_s: end of the cycle (s).
    """

    t_s: np.ndarray
    accel_m_s2: np.ndarray
    rate_rad_s: np.ndarray
    depth_m: np.ndarray
    heading_rad: np.ndarray
    yaw_rate_rad_s: np.ndarray
    truth: np.ndarray
    accel_mean: np.ndarray
    rate_mean: np.ndarray
    rate_mean_halves: np.ndarray
    yaw_rate_cycle: float = 0.0
    heading_mean_rad: float = 0.0
    depth_mean_m: float = 0.0
    t_end_s: float = 0.0

    @property
    def n(self) -> int:
        """Samples per cycle."""
        return int(self.t_s.shape[0])


def _whole(ratio: float) -> int | None:
    n = round(ratio)
    return n if n >= 1 and abs(ratio - n) < 1e-9 else None


class SensorSuite:
    """Accelerometer, gyro, depth sensor and compass of one vehicle, sampled after each fin cycle.

    Args:
        config: the sensor configuration.
        vehicle: the vehicle (fin cycle, substep and g).
        rng: the run's generator; each sensor gets its own child (``Generator.spawn``), so switching one sensor to
            ideal leaves the other sensors' streams unchanged.

    Raises:
        ConfigError: if the sample rate or the compass rate does not divide the cycle and its substeps.
    """

    def __init__(self, config: SensorsConfig, vehicle: VehicleConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.cycle_s = vehicle.fin_model.cycle_s
        self.n_sub = vehicle.substeps_per_cycle
        self.dt_s = self.cycle_s / self.n_sub
        self.gravity_m_s2 = vehicle.water.gravity_m_s2
        self.n_samples = self._divisor("sample_rate_hz", config.sample_rate_hz)
        n_updates = self._divisor("compass.update_rate_hz", config.compass.update_rate_hz)
        self.stride = self.n_sub // self.n_samples
        self.offset = self.stride // 2
        self.sample_dt_s = self.stride * self.dt_s
        rng_acc, rng_gyro, rng_depth, rng_compass = rng.spawn(4)
        self.accelerometer = Accelerometer(config.accelerometer, rng_acc, self.dt_s, self.stride, self.offset)
        self.gyro = Gyro(config.gyro, rng_gyro, self.dt_s, self.stride, self.offset)
        self.depth = DepthSensor(config.depth, rng_depth, self.stride, self.offset)
        self.compass = Compass(
            config.compass, rng_compass, self.dt_s, self.stride, self.offset, update_stride=self.n_sub // n_updates
        )
        self._truth = np.zeros((self.n_sub, N_TRUTH))
        n = self.n_samples
        self.samples = CycleSamples(
            t_s=np.zeros(n),
            accel_m_s2=np.zeros((n, 3)),
            rate_rad_s=np.zeros((n, 2)),
            depth_m=np.zeros(n),
            heading_rad=np.zeros(n),
            yaw_rate_rad_s=np.zeros(n),
            truth=np.zeros((n, N_TRUTH)),
            accel_mean=np.zeros(3),
            rate_mean=np.zeros(2),
            rate_mean_halves=np.zeros((2, 2)),
        )
        self._sample_times = (np.arange(n) * self.stride + self.offset) * self.dt_s
        self._half = n // 2

    def _divisor(self, field: str, rate_hz: float) -> int:
        per_cycle = _whole(self.cycle_s * rate_hz)
        if per_cycle is None or self.n_sub % per_cycle:
            raise ConfigError(
                f"sensors.{field} = {rate_hz!r} Hz must give a whole number of samples per fin cycle "
                f"({self.cycle_s} s) that divides its {self.n_sub} substeps"
            )
        return per_cycle

    @property
    def substep_truth(self) -> np.ndarray:
        """The true values of the last cycle at every substep, columns ``T_*`` (a buffer reused by the next cycle)."""
        return self._truth

    def reset(self) -> None:
        """Start a new run: clear filter states and held values, redraw per-run constants (biases)."""
        self.accelerometer.reset()
        self.gyro.reset()
        self.depth.reset()
        self.compass.reset()

    def measure_cycle(self, record_x: np.ndarray, record_xdot: np.ndarray, cycle_start_s: float) -> CycleSamples:
        """Sample one fin cycle from the plant's substep record (``Plant.record_x``, ``Plant.record_xdot``)."""
        truth = self._truth
        substep_truth(record_x, record_xdot, self.gravity_m_s2, truth)
        s = self.samples
        s.t_s[:] = cycle_start_s + self._sample_times
        s.t_end_s = cycle_start_s + self.cycle_s
        s.truth[:] = truth[self.offset :: self.stride]
        s.accel_m_s2[:] = self.accelerometer.measure(truth[:, T_FX : T_FX + 3])
        s.rate_rad_s[:] = self.gyro.measure(truth[:, T_P : T_Q + 1])
        s.depth_m[:] = self.depth.measure(truth[:, T_Z])
        heading, yaw_rate = self.compass.measure(truth[:, T_PSI], truth[:, T_PHI], truth[:, T_THETA])
        s.heading_rad[:] = heading
        s.yaw_rate_rad_s[:] = yaw_rate
        s.yaw_rate_cycle = self.compass.block_rate_rad_s
        s.heading_mean_rad, s.depth_mean_m = _aggregate(
            s.accel_m_s2,
            s.rate_rad_s,
            s.heading_rad,
            s.depth_m,
            self._half,
            s.accel_mean,
            s.rate_mean,
            s.rate_mean_halves,
        )
        return s
