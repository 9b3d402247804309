"""The onboard INS of N vehicles in flat arrays: the batched counterpart of ``InertialNavigation``.

Per fin cycle, for all vehicles at once: the four sensors and the cycle aggregates (``suite.sense_cycles_batch``), the
cycle-mode attitude EKF (``attitude_batch.attitude_cycles_batch``, held to filterpy's numbers to 1e-9), the fin-model
speed (``navigation.fin_model_speed_batch``) and dead reckoning, written as navigation rows
(``navigation.navigation_row``, whose one-vehicle form ``InertialNavigation`` runs). Row v, reset with the generator
an ``InertialNavigation`` would get, reproduces that ``InertialNavigation``: the same draws from the generator in the
same order, the same counter-based sensor streams, the same pre-launch (held) cycle at reset.

Supported: the cycle-mode EKF (either alignment, either noise policy), ``ekf`` and ``raw_sensors`` attitude, dead
reckoning with or without periodic position fixes (an episode's fix noise is drawn at reset, ``max_fixes`` pairs, from
the generator ``DeadReckoning`` would draw them from one pair at a time: the same numbers). ``supports(config)`` says
whether a configuration can run here; the vector env falls back to one ``InertialNavigation`` per vehicle otherwise.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from fin_env._compile import jit
from fin_env.config import InsConfig, VehicleConfig
from fin_env.dynamics.fins import COMPOSITION_CODES, KinematicsLibrary
from fin_env.sensing.attitude import NoisePolicy
from fin_env.sensing.attitude_batch import N_NOISE_PARAMS, alignment_code, attitude_cycles_batch, pack_noise_policy
from fin_env.sensing.ins import scale_sensor_noise
from fin_env.sensing.layout import (
    N_AGGREGATES,
)
from fin_env.sensing.navigation import fin_model_speed_batch, navigation_row
from fin_env.sensing.sensor_cycle import sense_cycle, sense_cycles_batch
from fin_env.sensing.sensor_rows import (
    N_KEYS,
    N_PARAMS,
    N_STATE,
    P_N_SAMPLES,
    draw_sensor_keys,
    pack_sensor_params,
    reset_sensor_state,
)

__all__ = [
    "FIN_MODEL_SUBSTEPS",
    "AttitudeRows",
    "BatchInertialNavigation",
    "FinModelRows",
    "InsRows",
    "NavigationRows",
    "SensorRows",
    "navigation_row",
    "supports",
]

FIN_MODEL_SUBSTEPS = 8


@jit
def _reset_ins_rows(
    rows: np.ndarray,
    states: np.ndarray,
    n_sub: int,
    first_fix_s: float,
    sensor_params: np.ndarray,
    sensor_state: np.ndarray,
    keys: np.ndarray,
    cycles: np.ndarray,
    position: np.ndarray,
    variance: np.ndarray,
    next_fix_s: np.ndarray,
    fix_count: np.ndarray,
    speed: np.ndarray,
    mean_speed: np.ndarray,
    aggregates: np.ndarray,
) -> None:
    """The per-row part of ``BatchInertialNavigation.reset_rows`` after the draws (sensor rows and keys set).

    Clears each row's sensor state and draws its per-run constants, resets its counters and dead reckoning at its
    plant state, and runs its sensors over the held pre-launch cycle (every substep the initial state, ẋ = 0).
    """
    held = np.empty((n_sub, states.shape[1]))
    zeros = np.zeros((n_sub, states.shape[1]))
    for v in rows:
        sensor_state[v, :] = 0.0
        reset_sensor_state(sensor_params[v], sensor_state[v], keys[v])
        cycles[v] = 0
        position[v, :] = states[v, 0:3]
        variance[v], next_fix_s[v], fix_count[v] = 0.0, first_fix_s, 0
        speed[v] = mean_speed[v] = states[v, 7]
        for s in range(n_sub):
            held[s, :] = states[v]
        sense_cycle(held, zeros, sensor_params[v], sensor_state[v], keys[v], aggregates[v])


def supports(config: InsConfig) -> bool:
    """True if ``BatchInertialNavigation`` runs this INS configuration (a cycle-mode EKF)."""
    return config.ekf.mode != "sensor_rate"


@jit
def _navigation_rows(
    aggregates: np.ndarray,
    attitude: np.ndarray,
    raw_attitude: bool,
    mean_speed: np.ndarray,
    cycle_s: float,
    first: bool,
    active: np.ndarray,
    dr: np.ndarray,
    t_end_s: np.ndarray,
    true_position: np.ndarray,
    fix_noise: np.ndarray,
    fix_count: np.ndarray,
    depth_prev: np.ndarray,
    position: np.ndarray,
    variance: np.ndarray,
    next_fix_s: np.ndarray,
    out: np.ndarray,
) -> None:
    """``navigation_row`` for every active vehicle (``true_position`` is the plant states (N, 13))."""
    for v in range(aggregates.shape[0]):
        if active[v]:
            navigation_row(
                aggregates[v],
                attitude[v],
                raw_attitude,
                mean_speed[v],
                cycle_s,
                first,
                dr,
                t_end_s[v],
                true_position[v],
                fix_noise,
                fix_count,
                depth_prev,
                position,
                variance,
                next_fix_s,
                v,
                out[v],
            )


class SensorRows(NamedTuple):
    """The four sensors of N vehicles (``sensor_cycle``): packed parameters, stream state, keys, cycle aggregates."""

    params: np.ndarray
    state: np.ndarray
    keys: np.ndarray
    aggregates: np.ndarray


class AttitudeRows(NamedTuple):
    """The cycle-mode attitude EKF of N vehicles (``attitude_batch.attitude_row``)."""

    noise_params: np.ndarray
    n_samples: int
    alignment: int
    x: np.ndarray
    p: np.ndarray
    prev_half: np.ndarray
    cycles: np.ndarray
    attitude: np.ndarray
    covariance: np.ndarray


class FinModelRows(NamedTuple):
    """The fin-model speed of N vehicles (``navigation.fin_model_speed_row``): nominal fin tables, surge model."""

    tables: np.ndarray
    composition: int
    speed_grid: np.ndarray
    surge_mass_kg: float
    x_u: float
    x_uu: float
    ones: np.ndarray
    speed: np.ndarray


class NavigationRows(NamedTuple):
    """Dead reckoning of N vehicles (``navigation.navigation_row``) and its position fixes."""

    raw_attitude: bool
    dr: np.ndarray
    fix_noise: np.ndarray
    fix_count: np.ndarray
    depth_prev: np.ndarray
    position: np.ndarray
    variance: np.ndarray
    next_fix_s: np.ndarray


class InsRows(NamedTuple):
    """Everything of the INS a compiled per-vehicle loop takes, in named groups (``BatchInertialNavigation.rows``).

    Pass the groups, not this tuple of them, to a parallel kernel (``*rows``): numba's parallel loops take flat
    tuples only.
    """

    sensors: SensorRows
    attitude: AttitudeRows
    fin_model: FinModelRows
    navigation: NavigationRows


class BatchInertialNavigation:
    """Sensors, attitude EKF, fin-model speed and dead reckoning of N vehicles, stepped once per fin cycle.

    Args:
        vehicle: the vehicle design (its nominal model is what the fin-model speed assumes).
        config: the validated INS configuration shared by the vehicles (``supports(config)`` must hold).
        n_vehicles: N.
        raw_attitude: report the accelerometer tilt of the cycle mean instead of the EKF (``raw_sensors``).
        max_cycles: the longest episode (cycles); sets how many position fixes' noise is drawn per episode.
    """

    def __init__(
        self,
        vehicle: VehicleConfig,
        config: InsConfig,
        n_vehicles: int,
        raw_attitude: bool = False,
        max_cycles: int = 1000,
    ):
        if not supports(config):
            raise ValueError("BatchInertialNavigation needs a cycle-mode EKF and no position fixes (see supports())")
        n = n_vehicles
        self.vehicle, self.config, self.raw_attitude = vehicle, config, raw_attitude
        self.cycle_s = vehicle.fin_model.cycle_s
        self.n_sub = vehicle.substeps_per_cycle
        self.library = KinematicsLibrary.from_config(vehicle.fin_model)
        self.composition = COMPOSITION_CODES[vehicle.fin_model.composition]
        self.surge_mass_kg = vehicle.hull.mass_kg - vehicle.added_mass.X_udot
        self.alignment = alignment_code(config.ekf)
        self.sensor_params = np.zeros((n, N_PARAMS))
        self.sensor_state = np.zeros((n, N_STATE))
        self.keys = np.zeros((n, N_KEYS), dtype=np.uint64)
        self.aggregates = np.zeros((n, N_AGGREGATES))
        self.noise_params = np.zeros((n, N_NOISE_PARAMS))
        self.x, self.p = np.zeros((n, 2)), np.zeros((n, 2, 2))
        self.prev_half, self.cycles = np.zeros((n, 2)), np.zeros(n, dtype=np.int64)
        self.attitude, self.covariance = np.zeros((n, 2)), np.zeros((n, 2, 2))
        self.speed, self.mean_speed = np.zeros(n), np.zeros(n)
        self.depth_prev = np.zeros(n)
        self.position = np.zeros((n, 3))
        self.variance, self.next_fix_s = np.zeros(n), np.full(n, math.inf)
        d = config.dead_reckoning
        interval = math.inf if d.fix_interval_s is None else d.fix_interval_s
        self._dr = np.array([d.speed_error_std_mps, math.radians(d.heading_error_std_deg), d.fix_std_m, interval])
        self.max_fixes = 0 if d.fix_interval_s is None else int(max_cycles * self.cycle_s / d.fix_interval_s) + 1
        self.fix_noise = np.zeros((n, self.max_fixes, 2))
        self.fix_count = np.zeros(n, dtype=np.int64)
        self._ones = np.ones((n, len(vehicle.fin_model.fins)))
        self._n_samples = 0
        self._rows_by_scale: dict[float, tuple[InsConfig, np.ndarray, np.ndarray]] = {}

    def rows(self) -> InsRows:
        """The arrays as named groups for compiled loops (build again after a reset changes the samples per cycle)."""
        return InsRows(
            SensorRows(self.sensor_params, self.sensor_state, self.keys, self.aggregates),
            AttitudeRows(
                self.noise_params,
                self._n_samples,
                self.alignment,
                self.x,
                self.p,
                self.prev_half,
                self.cycles,
                self.attitude,
                self.covariance,
            ),
            FinModelRows(
                self.library.tables,
                self.composition,
                self.library.speed_grid,
                self.surge_mass_kg,
                self.vehicle.damping.X_u,
                self.vehicle.damping.X_uu,
                self._ones,
                self.speed,
            ),
            NavigationRows(
                self.raw_attitude,
                self._dr,
                self.fix_noise,
                self.fix_count,
                self.depth_prev,
                self.position,
                self.variance,
                self.next_fix_s,
            ),
        )

    def _rows_for(self, noise_scale: float) -> tuple[InsConfig, np.ndarray, np.ndarray]:
        """The (scaled config, sensor params row, noise-policy row) of a sensor-noise scale, built once per scale."""
        if noise_scale not in self._rows_by_scale:
            config = scale_sensor_noise(self.config, noise_scale)
            sensors = pack_sensor_params(config.sensors, self.vehicle)
            policy = NoisePolicy(config.ekf, config.sensors, self.vehicle.water.gravity_m_s2, self.cycle_s)
            self._rows_by_scale[noise_scale] = (config, sensors, pack_noise_policy(policy))
        return self._rows_by_scale[noise_scale]

    def reset_rows(
        self,
        rows: np.ndarray,
        sensor_rngs: list[np.random.Generator],
        fix_rngs: list[np.random.Generator],
        noise_scales: list[float],
        states: np.ndarray,
        out: np.ndarray,
    ) -> None:
        """Start the episodes of ``rows`` (as ``InertialNavigation.reset``) and write their navigation rows.

        Args:
            rows: vehicle indices.
            sensor_rngs: each row's sensor generator (the stream keys are drawn from it, as ``SensorSuite`` does).
            fix_rngs: each row's position-fix generator.
            noise_scales: each row's sensor-noise multiplier.
            states: (N, 13) plant states, already placed at the initial state.
            out: (N, N_NAV) navigation rows; the reset rows are written.
        """
        mask = np.zeros(self.x.shape[0], dtype=np.bool_)
        # what init_sensor_row does, with the packed rows cached per noise scale (the rest in _reset_ins_rows)
        scales = np.asarray(noise_scales, dtype=np.float64)
        for scale in np.unique(scales).tolist():  # usually one scale: its rows assigned at once
            _, sensor_row, noise_row = self._rows_for(scale)
            chosen = rows[scales == scale]
            self.sensor_params[chosen] = sensor_row
            self.noise_params[chosen] = noise_row
        for v, sensor_rng, fix_rng in zip(rows.tolist(), sensor_rngs, fix_rngs, strict=True):
            self.keys[v] = draw_sensor_keys(sensor_rng)
            if self.max_fixes:
                self.fix_noise[v] = fix_rng.standard_normal((self.max_fixes, 2))
        mask[rows] = True
        _reset_ins_rows(
            rows,
            states,
            self.n_sub,
            self._dr[3],
            self.sensor_params,
            self.sensor_state,
            self.keys,
            self.cycles,
            self.position,
            self.variance,
            self.next_fix_s,
            self.fix_count,
            self.speed,
            self.mean_speed,
            self.aggregates,
        )
        self._n_samples = int(self.sensor_params[rows[0], P_N_SAMPLES]) if rows.size else self._n_samples
        self._attitude(mask)
        self._navigation(True, mask, np.zeros(self.x.shape[0]), states, out)

    def _navigation(
        self, first: bool, active: np.ndarray, t_end_s: np.ndarray, states: np.ndarray, out: np.ndarray
    ) -> None:
        _navigation_rows(
            self.aggregates,
            self.attitude,
            self.raw_attitude,
            self.mean_speed,
            self.cycle_s,
            first,
            active,
            self._dr,
            t_end_s,
            states,
            self.fix_noise,
            self.fix_count,
            self.depth_prev,
            self.position,
            self.variance,
            self.next_fix_s,
            out,
        )

    def _attitude(self, active: np.ndarray) -> None:
        attitude_cycles_batch(
            self.aggregates,
            self.noise_params,
            self._n_samples,
            self.cycle_s,
            self.alignment,
            active,
            self.x,
            self.p,
            self.prev_half,
            self.cycles,
            self.attitude,
            self.covariance,
        )

    def update(
        self,
        active: np.ndarray,
        record_x: np.ndarray,
        record_xdot: np.ndarray,
        thrust: np.ndarray,
        lift: np.ndarray,
        issued_bias_rad: np.ndarray,
        t_end_s: np.ndarray,
        states: np.ndarray,
        out: np.ndarray,
    ) -> None:
        """After ``BatchPlant.step_cycle``: one INS cycle for the ``active`` vehicles, their rows into ``out``.

        Args:
            active: (N,) bool, the vehicles that flew this cycle without failing.
            record_x: the plant's substep record of the states (N, n_sub, 13).
            record_xdot: of their derivatives (N, n_sub, 13).
            thrust: the thrust memberships the vehicles issued (N, n_fins).
            lift: the lift memberships they issued (N, n_fins).
            issued_bias_rad: the bias they issued (N, n_fins), before any mounting offset (rad).
            t_end_s: (N,) each vehicle's time since its reset at the end of this cycle (s).
            states: (N, 13) plant states at the end of the cycle (a position fix reads the true position).
            out: (N, N_NAV) navigation rows.
        """
        sense_cycles_batch(record_x, record_xdot, self.sensor_params, self.sensor_state, self.keys, self.aggregates)
        self._attitude(active)
        fin_model_speed_batch(
            self.library.tables,
            thrust,
            lift,
            issued_bias_rad,
            self._ones,
            self.composition,
            self.library.speed_grid,
            self.cycle_s,
            FIN_MODEL_SUBSTEPS,
            self.surge_mass_kg,
            self.vehicle.damping.X_u,
            self.vehicle.damping.X_uu,
            active,
            self.speed,
            self.mean_speed,
        )
        self._navigation(False, active, t_end_s, states, out)
