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

from fin_env.config import DeadReckoningConfig, VehicleConfig
from fin_env.dynamics.fins import COMPOSITION_CODES, KinematicsLibrary, build_command_table
from fin_env.sensing.sensors import DEG

__all__ = ["DeadReckoning", "FinModelSpeed"]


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
        """Latch a cycle's command, integrate the surge equation over the cycle; returns the cycle-mean speed."""
        build_command_table(
            self.library.tables,
            np.asarray(thrust_membership, dtype=np.float64),
            np.asarray(lift_membership, dtype=np.float64),
            np.asarray(bias_rad, dtype=np.float64),
            self._ones,
            self.composition,
            self.table,
        )
        self._total_x = self.table[:, :, 0, 0].sum(axis=0)
        dt = self.cycle_s / self.substeps
        u = self.speed_mps
        total = 0.5 * u
        for i in range(self.substeps):
            drag = self.x_u * u + self.x_uu * u * abs(u)
            u += dt * (self.thrust_n(u) + drag) / self.surge_mass_kg
            total += u if i < self.substeps - 1 else 0.5 * u
        self.speed_mps = u
        return total / self.substeps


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
