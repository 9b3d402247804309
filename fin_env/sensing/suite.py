"""The INS sensor suite: all four sensors sampled from the plant's substep record in one compiled call per fin cycle.

``SensorSuite.measure_cycle`` reads ``Plant.record_x`` / ``record_xdot`` (the state and its derivative at the start
of each RK4 substep) and, in one compiled call, computes the true sensed quantities at every substep, runs the four
sensor models (each equation is a compiled function in ``fin_env.sensing.sensors`` / ``compass``, shared with the
readable reference classes there; this module holds the sampling, the draw order and the state) and the cycle
aggregates (``fin_env.sensing.layout``). The analog filters run at the substep rate (100 Hz by default, exact
discretisation); samples are taken at ``sample_rate_hz`` (50 Hz: every second substep). Sample j of a cycle is taken
at substep j·stride + stride//2, the middle of its sampling interval, so the average of a cycle's samples is centred
on mid-cycle; the attitude EKF relies on that (``EKFConfig.alignment``).

True body specific force at the CG (the accelerometer sits at the CG):
f_b = ν̇₁ + ω × ν₁ − g·R(q)ᵀ e₃, with ν̇₁ from the record, so the flapping-induced accelerations are included.

**Noise.** Every random value comes from a counter-based stream (``fin_env.sensing.noise``): one uint64 key per
sensor (``K_*``), drawn from the run's ``Generator`` when the suite is built, and one counter per sensor carried in
the state row. A sensor consumes its stream in exactly the order its reference class draws from its generator
(per-run constants at reset; per cycle: the filter priming on the first cycle, the substep white noise in
row-major (substep, channel) order, then the count-domain noise; the compass: the uniforms of its updates, then the
normals). Switching one sensor to ideal therefore leaves the other sensors' noise unchanged.

**Flat rows.** A vehicle's sensors are three flat rows, so a vector env can hold N of them as (N, ·) arrays:

- ``params`` (``N_PARAMS`` float64, ``pack_sensor_params``): the sampling structure and every sensor constant,
  indices ``P_*``. Mode fields hold ``MODE_HARDWARE``, ``MODE_GAUSSIAN`` or ``MODE_IDEAL``.
- ``state`` (``N_STATE`` float64): the carried per-run state, indices ``S_*``: the filter states y, u and the
  Ornstein-Uhlenbeck noise n of the accelerometer (3 each) and the gyro (2 each), their primed flags, the per-run
  accelerometer bias (3, m/s²) and gyro zero-count error (2, counts), the compass state (last heading, has-one
  flag, Gauss-Markov error, last update's rate) and the four stream counters.
- ``keys`` (``N_KEYS`` uint64): the four stream keys, indices ``K_*``.

``init_sensor_row`` fills one vehicle's rows exactly as ``SensorSuite(config, vehicle, rng)`` starts;
``sense_cycle`` (one row) and ``sense_cycles_batch`` (N rows, parallel) advance them by one fin cycle and write the
aggregates; ``SensorSuite.measure_cycle`` runs the same inner function and also returns every sample.

**Modules.** This module holds ``SensorSuite`` and ``CycleSamples`` and re-exports the names above from their homes:
the row layout, packing and reset in ``fin_env.sensing.sensor_rows``, the substep truth (``T_*``) in
``fin_env.sensing.sensor_truth``, the one-cycle kernels in ``fin_env.sensing.sensor_cycle``, and the sensor
equations in ``fin_env.sensing.sensors`` and ``compass``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fin_env.config import SensorsConfig, VehicleConfig
from fin_env.sensing.compass import Compass
from fin_env.sensing.layout import (
    A_ACCEL_MEAN,
    A_DEPTH_MEAN,
    A_HEADING_MEAN,
    A_RATE_HALF0,
    A_RATE_HALF1,
    A_RATE_MEAN,
    A_YAW_RATE_CYCLE,
    N_AGGREGATES,
)
from fin_env.sensing.noise import CounterStream
from fin_env.sensing.sensor_cycle import (
    measure_cycle,
    sense_cycle,
    sense_cycles_batch,
    sense_row,
    sense_scratch,
    sense_truth_row,
)
from fin_env.sensing.sensor_rows import (
    B_ACC,
    B_AGG,
    B_DEPTH,
    B_HEADING,
    B_RATE,
    B_T,
    B_TRUTH,
    B_YAW,
    K_ACCEL,
    K_COMPASS,
    K_DEPTH,
    K_GYRO,
    MODE_GAUSSIAN,
    MODE_HARDWARE,
    MODE_IDEAL,
    N_KEYS,
    N_PARAMS,
    N_STATE,
    P_CMP_UPDATE_STRIDE,
    P_N_SAMPLES,
    P_OFFSET,
    P_STRIDE,
    draw_sensor_keys,
    init_sensor_row,
    pack_sensor_params,
    reset_sensor_state,
    restart_sensor_row,
)
from fin_env.sensing.sensor_truth import (
    N_TRUTH,
    T_FX,
    T_P,
    T_PHI,
    T_PSI,
    T_Q,
    T_THETA,
    T_Z,
    lane_substep_truth,
    substep_truth,
)

__all__ = [
    "K_ACCEL",
    "K_COMPASS",
    "K_DEPTH",
    "K_GYRO",
    "MODE_GAUSSIAN",
    "MODE_HARDWARE",
    "MODE_IDEAL",
    "N_KEYS",
    "N_PARAMS",
    "N_STATE",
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
    "draw_sensor_keys",
    "init_sensor_row",
    "lane_substep_truth",
    "pack_sensor_params",
    "reset_sensor_state",
    "restart_sensor_row",
    "sense_cycle",
    "sense_cycles_batch",
    "sense_row",
    "sense_scratch",
    "sense_truth_row",
    "substep_truth",
]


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
        accel_mean: cycle mean of the accelerometer samples (m/s²), shape (3,) (a view of ``aggregates``).
        rate_mean: cycle mean of the gyro samples (rad/s), shape (2,) (a view of ``aggregates``).
        rate_mean_halves: means over the first and second half of the cycle (rad/s), shape (2, 2) (a view).
        aggregates: the cycle aggregates in the ``fin_env.sensing.layout`` order, shape (``N_AGGREGATES``,).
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
    aggregates: np.ndarray
    yaw_rate_cycle: float = 0.0
    heading_mean_rad: float = 0.0
    depth_mean_m: float = 0.0
    t_end_s: float = 0.0

    @property
    def n(self) -> int:
        """Samples per cycle."""
        return int(self.t_s.shape[0])


class SensorSuite:
    """Accelerometer, gyro, depth sensor and compass of one vehicle, sampled after each fin cycle.

    Args:
        config: the sensor configuration.
        vehicle: the vehicle (fin cycle, substep and g).
        rng: the run's generator; the four stream keys are drawn from it (``draw_sensor_keys``), one per sensor,
            so switching one sensor to ideal leaves the other sensors' noise unchanged.

    Attributes:
        params, state, keys: the vehicle's flat rows (see the module docstring); ``state`` advances every cycle.
        compass: the compass reference model with this suite's configuration (its ``update_dt_s`` is what the EKF
            needs); ``measure_cycle`` does not step it.

    Raises:
        ConfigError: if the sample rate or the compass rate does not divide the cycle and its substeps.
    """

    def __init__(self, config: SensorsConfig, vehicle: VehicleConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.cycle_s = vehicle.fin_model.cycle_s
        self.n_sub = vehicle.substeps_per_cycle
        self.dt_s = self.cycle_s / self.n_sub
        self.gravity_m_s2 = vehicle.water.gravity_m_s2
        self.params = np.zeros(N_PARAMS)
        self.state = np.zeros(N_STATE)
        self.keys = np.zeros(N_KEYS, dtype=np.uint64)
        init_sensor_row(config, vehicle, rng, self.params, self.state, self.keys)
        self.n_samples = int(self.params[P_N_SAMPLES])
        self.stride = int(self.params[P_STRIDE])
        self.offset = int(self.params[P_OFFSET])
        self.sample_dt_s = self.stride * self.dt_s
        self.compass = self._reference_compass()
        self._truth = np.zeros((self.n_sub, N_TRUTH))
        self._scratch = np.zeros(4 * self.n_sub + 1)
        n = self.n_samples
        self._buf = np.zeros(B_AGG * n + N_AGGREGATES)
        b = self._buf
        aggregates = b[B_AGG * n :]
        self.samples = CycleSamples(
            t_s=b[B_T * n : B_ACC * n],
            accel_m_s2=b[B_ACC * n : B_RATE * n].reshape(n, 3),
            rate_rad_s=b[B_RATE * n : B_DEPTH * n].reshape(n, 2),
            depth_m=b[B_DEPTH * n : B_HEADING * n],
            heading_rad=b[B_HEADING * n : B_YAW * n],
            yaw_rate_rad_s=b[B_YAW * n : B_TRUTH * n],
            truth=b[B_TRUTH * n : B_AGG * n].reshape(n, N_TRUTH),
            accel_mean=aggregates[A_ACCEL_MEAN : A_ACCEL_MEAN + 3],
            rate_mean=aggregates[A_RATE_MEAN : A_RATE_MEAN + 2],
            rate_mean_halves=aggregates[A_RATE_HALF0 : A_RATE_HALF1 + 2].reshape(2, 2),
            aggregates=aggregates,
        )

    @property
    def substep_truth(self) -> np.ndarray:
        """The true values of the last cycle at every substep, columns ``T_*`` (a buffer reused by the next cycle)."""
        return self._truth

    def _reference_compass(self) -> Compass:
        return Compass(
            self.config.compass,
            CounterStream(int(self.keys[K_COMPASS])),
            self.dt_s,
            self.stride,
            self.offset,
            update_stride=int(self.params[P_CMP_UPDATE_STRIDE]),
        )

    def reset(self) -> None:
        """Start a new run: clear filter states and held values, redraw per-run constants (biases)."""
        reset_sensor_state(self.params, self.state, self.keys)

    def restart(self, rng: np.random.Generator) -> None:
        """Start a new run with new stream keys from ``rng``: the same state as ``SensorSuite(config, vehicle, rng)``.

        The packed parameters are kept (they depend on the configuration only), so an episode reset costs four
        raw draws and the state reset instead of a repack.
        """
        restart_sensor_row(rng, self.params, self.state, self.keys)
        self.compass = self._reference_compass()

    def get_rows(self) -> dict[str, np.ndarray]:
        """Copies of the flat rows (``params``, ``state``, ``keys``) and of the last cycle's sample buffer."""
        rows = {"params": self.params, "state": self.state, "keys": self.keys, "buf": self._buf}
        return {name: row.copy() for name, row in rows.items()}

    def set_rows(self, rows: dict[str, np.ndarray]) -> None:
        """Continue from ``get_rows``'s copies (written in place; the compass reference follows the keys).

        Raises:
            ValueError: if a row's shape differs from this suite's (another sensor configuration).
        """
        for name, target in (("params", self.params), ("state", self.state), ("keys", self.keys), ("buf", self._buf)):
            value = np.asarray(rows[name])
            if value.shape != target.shape:
                raise ValueError(f"sensor rows: {name} has shape {value.shape}, this suite's has {target.shape}")
            target[...] = value
        self.compass = self._reference_compass()

    def measure_cycle(self, record_x: np.ndarray, record_xdot: np.ndarray, cycle_start_s: float) -> CycleSamples:
        """Sample one fin cycle from the plant's substep record (``Plant.record_x``, ``Plant.record_xdot``).

        Args:
            record_x: the substep record of the state (``Plant.record_x``), (n_sub, 13).
            record_xdot: the state derivative at the substeps (``Plant.record_xdot``), (n_sub, 13).
            cycle_start_s: time of the cycle's first substep (s).

        Returns:
            The samples (``self.samples``, overwritten by the next call).
        """
        measure_cycle(
            record_x,
            record_xdot,
            self.params,
            self.state,
            self.keys,
            cycle_start_s,
            self._truth,
            self._buf,
            self._scratch,
        )
        s = self.samples
        agg = s.aggregates
        s.t_end_s = cycle_start_s + self.cycle_s
        s.yaw_rate_cycle = float(agg[A_YAW_RATE_CYCLE])
        s.heading_mean_rad = float(agg[A_HEADING_MEAN])
        s.depth_mean_m = float(agg[A_DEPTH_MEAN])
        return s
