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

import numpy as np

from fin_env._compile import jit, prange
from fin_env.config import DeadReckoningConfig, VehicleConfig
from fin_env.dynamics.fins import COMPOSITION_CODES, KinematicsLibrary, build_command_table, compose_weights
from fin_env.sensing.sensors import DEG

__all__ = [
    "DeadReckoning",
    "FinModelSpeed",
    "fin_model_speed_batch",
    "fin_model_speed_cycle",
    "fin_model_speed_row",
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
    is evaluated, with the sums of ``build_command_table``, so this equals ``fin_model_speed_cycle``.
    """
    n_sets, n_u = library.shape[0], library.shape[1]
    for i in range(n_u):
        total_x[i] = 0.0
    for f in range(thrust_membership.shape[0]):
        compose_weights(thrust_membership[f], lift_membership[f], composition, weights)
        c, s = math.cos(bias_rad[f]), math.sin(bias_rad[f])
        eta = efficiency[f]
        for i in range(n_u):
            x0 = 0.0
            z0 = 0.0
            for j in range(n_sets):
                x0 += weights[j] * library[j, i, 0, 0]
                z0 += weights[j] * library[j, i, 1, 0]
            total_x[i] += eta * (c * x0 + s * z0)
    return _surge_cycle(speed_mps, total_x, speed_grid, cycle_s, substeps, surge_mass_kg, x_u, x_uu)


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

    Args:
        config: the dead-reckoning configuration (fix interval, noise levels).
        rng: generator of the position-fix noise.
        use_fixes: fuse the periodic fixes (``config.fix_interval_s`` must be set for any to happen).
    """

    def __init__(self, config: DeadReckoningConfig, rng: np.random.Generator, use_fixes: bool = True) -> None:
        self.config = config
        self.rng = rng
        self.use_fixes = use_fixes and config.fix_interval_s is not None
        self.position_ned_m = np.zeros(3)
        self.variance_m2 = 0.0
        self._next_fix_s = math.inf
        self.fixes = 0

    def reset(self, position_ned_m: np.ndarray) -> None:
        """Start from a known position (m)."""
        self.position_ned_m = np.array(position_ned_m, dtype=float)
        self.variance_m2 = 0.0
        self.fixes = 0
        interval = self.config.fix_interval_s
        self._next_fix_s = interval if (self.use_fixes and interval is not None) else math.inf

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
        cfg = self.config
        horizontal = speed_mps * dt_s * math.cos(pitch_rad)
        self.position_ned_m[0] += horizontal * math.cos(heading_rad)
        self.position_ned_m[1] += horizontal * math.sin(heading_rad)
        self.position_ned_m[2] = depth_m
        self.variance_m2 += (cfg.speed_error_std_mps * dt_s) ** 2 + (horizontal * cfg.heading_error_std_deg * DEG) ** 2
        if t_end_s >= self._next_fix_s - 1e-9:
            fix = np.asarray(true_position_ned_m[:2], dtype=float) + cfg.fix_std_m * self.rng.standard_normal(2)
            gain = self.variance_m2 / (self.variance_m2 + cfg.fix_std_m**2)
            self.position_ned_m[:2] += gain * (fix - self.position_ned_m[:2])
            self.variance_m2 *= 1.0 - gain
            self.fixes += 1
            self._next_fix_s += cfg.fix_interval_s or math.inf
        return self.position_ned_m
