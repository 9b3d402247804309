"""Dead reckoning: position from compass heading, depth and a speed estimate, with optional position fixes.

The paper designed this but never built it (seed §3). The vehicle has no speed sensor, so the speed must be
estimated. Two estimates are provided (``DeadReckoningConfig.speed_source``):

- ``fin_model`` (default): the surge equation (m − X_u̇)·u̇ = Σ_i X̄_i(u) + X_u·u + X_|u|u·u|u|, driven by the
  cycle-mean thrust of the *commanded* memberships and bias (the vehicle knows what it commanded) through the
  vehicle's own kinematics-set library, with the nominal hull drag. Its error is a model error — a drag or thrust
  mismatch — that is bounded in speed (the speed settles where the model's thrust = drag), so position error grows
  only linearly in time.
- ``accelerometer``: u̇ = a_x − g·sin θ̂ integrated. The 0.46 m/s² ADC step and any attitude error (1° of θ̂ is
  0.17 m/s²) are integrated twice, so the speed error itself grows without bound; it is kept for comparison.

Position: per cycle Δn = û·T·cos θ̂·cos ψ̄, Δe = û·T·cos θ̂·sin ψ̄ (ψ̄ the circular mean compass heading of the
cycle); sway and current are not observable and are ignored. Down is the depth sensor's last sample. The horizontal
variance grows by (σ_u·T)² + (û·T·σ_ψ)² per cycle; a position fix (true position + N(0, σ_fix²) per axis, from the
injected generator) is fused with the scalar Kalman gain K = P/(P + σ_fix²).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fin_env._compile import jit, prange
from fin_env.config import DeadReckoningConfig, VehicleConfig
from fin_env.dynamics.fins import (
    COMPOSITION_CODES,
    KinematicsLibrary,
    blended_force,
    build_command_table,
    compose_weights,
)
from fin_env.sensing.estimate import (
    NAV_ACCEL,
    NAV_DEPTH,
    NAV_DEPTH_RATE,
    NAV_HEADING,
    NAV_P,
    NAV_PITCH,
    NAV_POS,
    NAV_Q,
    NAV_R,
    NAV_ROLL,
    NAV_SPEED,
)
from fin_env.sensing.layout import (
    A_ACCEL_MEAN,
    A_DEPTH_LAST,
    A_DEPTH_MEAN,
    A_HEADING_LAST,
    A_HEADING_MEAN,
    A_RATE_MEAN,
    A_YAW_RATE_CYCLE,
)
from fin_env.sensing.sensors import DEG
from fin_env.snapshot import capture, generator_from_state, generator_state, restore

__all__ = [
    "DeadReckoning",
    "FinModelSpeed",
    "fin_model_speed_batch",
    "fin_model_speed_cycle",
    "fin_model_speed_row",
    "navigation_row",
]


@jit(inline=True)
def _interp(x: float, grid: np.ndarray, values: np.ndarray) -> float:
    """``numpy.interp`` of one point (held beyond the ends), with NumPy's arithmetic."""
    n = grid.shape[0]
    if x < grid[0]:
        return values[0]
    if x >= grid[n - 1]:
        return values[n - 1]
    j = 0
    while grid[j + 1] <= x:
        j += 1
    if grid[j] == x:
        return values[j]
    slope = (values[j + 1] - values[j]) / (grid[j + 1] - grid[j])
    return slope * (x - grid[j]) + values[j]


@jit(inline=True)
def _surge_cycle(
    speed_mps: float,
    total_x: np.ndarray,
    speed_grid: np.ndarray,
    cycle_s: float,
    substeps: int,
    surge_mass_kg: float,
    x_u: float,
    x_uu: float,
) -> tuple[float, float]:
    """Euler substeps of (m − X_u̇)·u̇ = X̄(u) + X_u·u + X_|u|u·u|u|; returns (end speed, cycle-mean speed)."""
    dt = cycle_s / substeps
    u = speed_mps
    total = 0.5 * u
    for i in range(substeps):
        drag = x_u * u + x_uu * u * abs(u)
        u += dt * (_interp(u, speed_grid, total_x) + drag) / surge_mass_kg
        total += u if i < substeps - 1 else 0.5 * u
    return u, total / substeps


@jit
def fin_model_speed_cycle(
    library: np.ndarray,
    thrust_membership: np.ndarray,
    lift_membership: np.ndarray,
    bias_rad: np.ndarray,
    efficiency: np.ndarray,
    composition: int,
    table: np.ndarray,
    total_x: np.ndarray,
    speed_grid: np.ndarray,
    speed_mps: float,
    cycle_s: float,
    substeps: int,
    surge_mass_kg: float,
    x_u: float,
    x_uu: float,
) -> tuple[float, float]:
    """One cycle of the fin-model surge speed: latch the command table, integrate the surge equation.

    Args:
        library: the kinematics-set tables (n_sets, n_U, 2, n_coef) (``KinematicsLibrary.tables``).
        thrust_membership: per-fin signed thrust membership, (n_fins,).
        lift_membership: per-fin signed lift membership, (n_fins,).
        bias_rad: per-fin bias rotation β (rad), (n_fins,).
        efficiency: per-fin thrust efficiency the model assumes, (n_fins,).
        composition: ``COMPOSITION_CODES`` value.
        table: out, the command table (n_fins, n_U, 2, n_coef) (``build_command_table``).
        total_x: out, the total cycle-mean body-x fin force on the speed grid (N), (n_U,).
        speed_grid: inflow-speed grid (m/s), (n_U,).
        speed_mps: surge speed at the start of the cycle (m/s).
        cycle_s: fin cycle T (s).
        substeps: Euler substeps per cycle.
        surge_mass_kg: m − X_u̇ (kg).
        x_u: linear surge damping X_u (N·s/m).
        x_uu: quadratic surge damping X_|u|u (N·s²/m²).

    Returns:
        (speed at the end of the cycle, cycle-mean speed by the trapezoidal rule) (m/s).
    """
    build_command_table(library, thrust_membership, lift_membership, bias_rad, efficiency, composition, table)
    for i in range(total_x.shape[0]):
        acc = 0.0
        for f in range(table.shape[0]):
            acc += table[f, i, 0, 0]
        total_x[i] = acc
    return _surge_cycle(speed_mps, total_x, speed_grid, cycle_s, substeps, surge_mass_kg, x_u, x_uu)


@jit(parallel=True)
def fin_model_speed_batch(
    library: np.ndarray,
    thrust_membership: np.ndarray,
    lift_membership: np.ndarray,
    bias_rad: np.ndarray,
    efficiency: np.ndarray,
    composition: int,
    speed_grid: np.ndarray,
    cycle_s: float,
    substeps: int,
    surge_mass_kg: float,
    x_u: float,
    x_uu: float,
    active: np.ndarray,
    speed_mps: np.ndarray,
    mean_speed_mps: np.ndarray,
) -> None:
    """``fin_model_speed_cycle`` for N vehicles in parallel over rows (one nominal vehicle model for all).

    Only the cycle-mean thrust column of each command table is evaluated (the same sums as
    ``build_command_table``), so row v equals the single-vehicle path.

    Args:
        library: the kinematics-set tables (n_sets, n_U, 2, n_coef).
        thrust_membership: signed thrust memberships, (N, n_fins).
        lift_membership: signed lift memberships, (N, n_fins).
        bias_rad: bias rotations β (rad), (N, n_fins).
        efficiency: thrust efficiencies the model assumes, (N, n_fins).
        composition: ``COMPOSITION_CODES`` value.
        speed_grid: inflow-speed grid (m/s), (n_U,).
        cycle_s: fin cycle T (s).
        substeps: Euler substeps per cycle.
        surge_mass_kg: m − X_u̇ (kg).
        x_u: linear surge damping X_u (N·s/m).
        x_uu: quadratic surge damping X_|u|u (N·s²/m²).
        active: rows to step, bool (N,); inactive rows are untouched.
        speed_mps: per-row surge speed state (m/s), (N,), advanced in place to the end of the cycle.
        mean_speed_mps: out, per-row cycle-mean speed (m/s), (N,).
    """
    n_sets, n_u = library.shape[0], library.shape[1]
    for v in prange(thrust_membership.shape[0]):
        if not active[v]:
            continue
        weights = np.empty(n_sets)
        total_x = np.empty(n_u)
        end, mean = fin_model_speed_row(
            library,
            thrust_membership[v],
            lift_membership[v],
            bias_rad[v],
            efficiency[v],
            composition,
            speed_grid,
            cycle_s,
            substeps,
            surge_mass_kg,
            x_u,
            x_uu,
            speed_mps[v],
            weights,
            total_x,
        )
        speed_mps[v] = end
        mean_speed_mps[v] = mean


@jit
def fin_model_speed_row(
    library: np.ndarray,
    thrust_membership: np.ndarray,
    lift_membership: np.ndarray,
    bias_rad: np.ndarray,
    efficiency: np.ndarray,
    composition: int,
    speed_grid: np.ndarray,
    cycle_s: float,
    substeps: int,
    surge_mass_kg: float,
    x_u: float,
    x_uu: float,
    speed_mps: float,
    weights: np.ndarray,
    total_x: np.ndarray,
) -> tuple[float, float]:
    """One vehicle's row of ``fin_model_speed_batch``: (end speed, cycle-mean speed) from ``speed_mps``.

    ``weights`` (n_sets,) and ``total_x`` (n_U,) are scratch. Only the cycle-mean thrust column of the command table
    is evaluated, with the plant's blend (``fins.blended_force``), so this equals ``fin_model_speed_cycle``.
    """
    n_u = library.shape[1]
    for i in range(n_u):
        total_x[i] = 0.0
    for f in range(thrust_membership.shape[0]):
        compose_weights(thrust_membership[f], lift_membership[f], composition, weights)
        c, s = math.cos(bias_rad[f]), math.sin(bias_rad[f])
        for i in range(n_u):
            total_x[i] += blended_force(library, weights, i, 0, c, s, efficiency[f])[0]
    return _surge_cycle(speed_mps, total_x, speed_grid, cycle_s, substeps, surge_mass_kg, x_u, x_uu)


@jit(inline=True)
def navigation_row(
    a: np.ndarray,
    attitude: np.ndarray,
    raw_attitude: bool,
    mean_speed: float,
    cycle_s: float,
    first: bool,
    dr: np.ndarray,
    t_end_s: float,
    true_position: np.ndarray,
    fix_noise: np.ndarray,
    fix_count: np.ndarray,
    depth_prev: np.ndarray,
    position: np.ndarray,
    variance: np.ndarray,
    next_fix_s: np.ndarray,
    v: int,
    row: np.ndarray,
) -> None:
    """Dead reckoning and the navigation row of vehicle ``v`` (``InertialNavigation`` and the batched INS).

    ``InertialNavigation`` passes its one-vehicle arrays with ``v`` = 0; the batched INS runs it on every row.

    Args:
        a: the vehicle's cycle aggregates (``N_AGGREGATES``,).
        attitude: its EKF cycle-end [φ̂, θ̂] (rad).
        raw_attitude: use the accelerometer tilt of the cycle mean instead.
        mean_speed: its fin-model cycle-mean speed (m/s).
        cycle_s: fin cycle T (s).
        first: the pre-launch cycle of a reset: no dead-reckoning step, zero depth rate.
        dr: (speed error σ (m/s), heading error σ (rad), fix σ (m), fix interval (s, inf = none)).
        t_end_s: the vehicle's time since reset at the end of the cycle (s).
        true_position: its true NED position (m), read by a position fix.
        fix_noise: (N, k, 2) standard-normal fix noise; a fix uses ``fix_noise[v, fix_count[v]]`` (a fix due
            beyond the last entry is skipped: the batched INS draws an episode's at reset, ``DeadReckoning`` each
            as it falls due).
        fix_count: (N,) fixes used so far, updated.
        depth_prev: (N,) last cycle's mean depth (m), updated.
        position: (N, 3) dead-reckoned NED position (m), updated.
        variance: (N,) its horizontal variance (m²), updated.
        next_fix_s: (N,) time of each vehicle's next fix (s), updated.
        v: the vehicle's index into the per-vehicle arrays.
        row: out, its navigation row (``fin_env.sensing.estimate`` layout).
    """
    ax, ay, az = a[A_ACCEL_MEAN], a[A_ACCEL_MEAN + 1], a[A_ACCEL_MEAN + 2]
    if raw_attitude:
        roll, pitch = math.atan2(-ay, -az), math.atan2(ax, math.hypot(ay, az))
    else:
        roll, pitch = attitude[0], attitude[1]
    if first:
        depth_rate = 0.0
    else:
        horizontal = mean_speed * cycle_s * math.cos(pitch)
        position[v, 0] += horizontal * math.cos(a[A_HEADING_MEAN])
        position[v, 1] += horizontal * math.sin(a[A_HEADING_MEAN])
        position[v, 2] = a[A_DEPTH_LAST]
        variance[v] += (dr[0] * cycle_s) ** 2 + (horizontal * dr[1]) ** 2
        if t_end_s >= next_fix_s[v] - 1e-9 and fix_count[v] < fix_noise.shape[1]:
            k = fix_count[v]
            gain = variance[v] / (variance[v] + dr[2] ** 2)
            for i in range(2):
                fix = true_position[i] + dr[2] * fix_noise[v, k, i]
                position[v, i] += gain * (fix - position[v, i])
            variance[v] *= 1.0 - gain
            fix_count[v] = k + 1
            next_fix_s[v] += dr[3]
        depth_rate = (a[A_DEPTH_MEAN] - depth_prev[v]) / cycle_s
    depth_prev[v] = a[A_DEPTH_MEAN]
    heading = a[A_HEADING_LAST]
    row[NAV_ROLL], row[NAV_PITCH] = roll, pitch
    row[NAV_HEADING] = math.pi if heading <= -math.pi else heading  # the compass's [−π, π) as (−π, π] (NaN kept)
    row[NAV_P], row[NAV_Q], row[NAV_R] = a[A_RATE_MEAN], a[A_RATE_MEAN + 1], a[A_YAW_RATE_CYCLE]
    row[NAV_DEPTH], row[NAV_DEPTH_RATE], row[NAV_SPEED] = a[A_DEPTH_LAST], depth_rate, mean_speed
    for i in range(3):
        row[NAV_POS + i] = position[v, i]
        row[NAV_ACCEL + i] = a[A_ACCEL_MEAN + i]


class FinModelSpeed:
    """Surge speed predicted from the commanded fin memberships and the nominal vehicle model.

    Args:
        vehicle: the nominal vehicle the on-board model assumes.
        substeps: Euler substeps per fin cycle.
    """

    def __init__(self, vehicle: VehicleConfig, substeps: int = 8) -> None:
        fin_model = vehicle.fin_model
        self.library = KinematicsLibrary.from_config(fin_model)
        self.composition = COMPOSITION_CODES[fin_model.composition]
        self.n_fins = len(fin_model.fins)
        self.table = np.zeros((self.n_fins, *self.library.tables.shape[1:]))
        self.surge_mass_kg = vehicle.hull.mass_kg - vehicle.added_mass.X_udot
        self.x_u = vehicle.damping.X_u
        self.x_uu = vehicle.damping.X_uu
        self.cycle_s = fin_model.cycle_s
        self.substeps = substeps
        self._ones = np.ones(self.n_fins)
        self._total_x = np.zeros(len(self.library.speed_grid))
        self.speed_mps = 0.0

    def reset(self, speed_mps: float = 0.0) -> None:
        """Start from a known surge speed (m/s)."""
        self.speed_mps = speed_mps

    def thrust_n(self, speed_mps: float) -> float:
        """Total cycle-mean body-x fin force of the latched command at surge speed ``speed_mps`` (N)."""
        return float(np.interp(speed_mps, self.library.speed_grid, self._total_x))

    def step_cycle(self, thrust_membership: np.ndarray, lift_membership: np.ndarray, bias_rad: np.ndarray) -> float:
        """Latch a cycle's command, integrate the surge equation over the cycle; returns the cycle-mean speed.

        One compiled call (``fin_model_speed_cycle``); the memberships and bias are per fin, shape (n_fins,).
        """
        self.speed_mps, mean = fin_model_speed_cycle(
            self.library.tables,
            np.asarray(thrust_membership, dtype=np.float64),
            np.asarray(lift_membership, dtype=np.float64),
            np.asarray(bias_rad, dtype=np.float64),
            self._ones,
            self.composition,
            self.table,
            self._total_x,
            self.library.speed_grid,
            self.speed_mps,
            self.cycle_s,
            self.substeps,
            self.surge_mass_kg,
            self.x_u,
            self.x_uu,
        )
        return mean


class DeadReckoning:
    """Horizontal position from speed, heading and pitch, depth from the depth sensor, optional position fixes.

    The state is kept in the one-vehicle form of the batched INS's arrays, so the compiled ``navigation_row`` steps
    it in place (``InertialNavigation``); ``step_cycle`` is the readable form of the same update, bit for bit.

    Args:
        config: the dead-reckoning configuration (fix interval, noise levels).
        rng: generator of the position-fix noise.
        use_fixes: fuse the periodic fixes (``config.fix_interval_s`` must be set for any to happen).

    Attributes:
        dr: (speed error σ (m/s), heading error σ (rad), fix σ (m), fix interval (s, inf = none)).
        position, variance, next_fix_s, fix_count: (1, 3) estimate (NED, m), (1,) its horizontal variance (m²),
            (1,) time of the next fix (s), (1,) fixes fused.
        fix_noise: (1, k, 2) the standard-normal noise of fix ``i`` at ``[0, i]``, drawn when the fix falls due.
    """

    def __init__(self, config: DeadReckoningConfig, rng: np.random.Generator, use_fixes: bool = True) -> None:
        self.config = config
        self.rng = rng
        self.use_fixes = use_fixes and config.fix_interval_s is not None
        interval = math.inf if config.fix_interval_s is None else config.fix_interval_s
        self.dr = np.array([config.speed_error_std_mps, config.heading_error_std_deg * DEG, config.fix_std_m, interval])
        self.position = np.zeros((1, 3))
        self.variance = np.zeros(1)
        self.next_fix_s = np.full(1, math.inf)
        self.fix_count = np.zeros(1, dtype=np.int64)
        self.fix_noise = np.zeros((1, 0, 2))

    @property
    def position_ned_m(self) -> np.ndarray:
        """The position estimate (NED, m), a view of ``position``."""
        return self.position[0]

    @position_ned_m.setter
    def position_ned_m(self, value: np.ndarray) -> None:
        self.position[0] = value

    @property
    def variance_m2(self) -> float:
        """The horizontal variance of the estimate (m²)."""
        return float(self.variance[0])

    @variance_m2.setter
    def variance_m2(self, value: float) -> None:
        self.variance[0] = value

    @property
    def fixes(self) -> int:
        """Position fixes fused since ``reset``."""
        return int(self.fix_count[0])

    snapshot_fields = ("position", "variance", "next_fix_s", "fix_count", "fix_noise")

    def get_state(self) -> dict[str, Any]:
        """The estimate, the fix schedule and drawn fix noise, and the fix generator, as plain copies."""
        return {**capture(self, self.snapshot_fields), "rng": generator_state(self.rng)}

    def set_state(self, state: dict[str, Any]) -> None:
        """Continue from ``get_state``'s dict (the fix generator is rebuilt from its saved state)."""
        restore(self, state, self.snapshot_fields)
        self.rng = generator_from_state(state["rng"])

    def reset(self, position_ned_m: np.ndarray) -> None:
        """Start from a known position (m)."""
        self.position[0] = position_ned_m
        self.variance[0] = 0.0
        self.fix_count[0] = 0
        self.next_fix_s[0] = self.dr[3] if self.use_fixes else math.inf

    def draw_due_fix(self, t_end_s: float) -> None:
        """Draw the noise of the fix that falls due at ``t_end_s``, if one does, into ``fix_noise[0, fixes]``.

        The compiled row reads it there; drawing as the fix falls due keeps the generator's order of ``step_cycle``.
        """
        if t_end_s >= self.next_fix_s[0] - 1e-9:
            k = int(self.fix_count[0])
            if k >= self.fix_noise.shape[1]:
                grown = np.zeros((1, 2 * k + 4, 2))
                grown[:, :k] = self.fix_noise[:, :k]
                self.fix_noise = grown
            self.fix_noise[0, k] = self.rng.standard_normal(2)

    def step_cycle(
        self,
        speed_mps: float,
        heading_rad: float,
        pitch_rad: float,
        depth_m: float,
        dt_s: float,
        t_end_s: float,
        true_position_ned_m: np.ndarray,
    ) -> np.ndarray:
        """Advance one cycle; fuse a fix if one is due at ``t_end_s``. Returns the position estimate (NED, m).

        ``true_position_ned_m`` is read only to simulate a fix (true position plus fix noise).
        """
        sigma_u, sigma_psi, sigma_fix, interval = self.dr.tolist()
        position = self.position[0]
        horizontal = speed_mps * dt_s * math.cos(pitch_rad)
        position[0] += horizontal * math.cos(heading_rad)
        position[1] += horizontal * math.sin(heading_rad)
        position[2] = depth_m
        self.variance[0] += (sigma_u * dt_s) ** 2 + (horizontal * sigma_psi) ** 2
        if t_end_s >= self.next_fix_s[0] - 1e-9:
            fix = np.asarray(true_position_ned_m[:2], dtype=float) + sigma_fix * self.rng.standard_normal(2)
            gain = self.variance[0] / (self.variance[0] + sigma_fix**2)
            position[:2] += gain * (fix - position[:2])
            self.variance[0] *= 1.0 - gain
            self.fix_count[0] += 1
            self.next_fix_s[0] += interval
        return position
