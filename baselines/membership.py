"""The paper's membership controller as an SB3 ``PolicyPredictor`` (docs/model.md §6, gains per §12.3).

PID outer loops for speed, heading, pitch/depth and roll map desired forces to per-fin kinematics-set memberships.
It runs once per fin cycle on the observation the environment gives every policy (EKF attitude, compass heading,
depth sensor, dead-reckoned speed in the default ``ekf`` observation mode) and emits exactly the action vector the
environment takes, so one evaluation harness (SB3 ``evaluate_policy``) serves it and PPO/SAC alike.

Cruise law (two fins, or any vehicle outside hover):

- speed: μ_T0 = sat(PID(u_d − û), 0, 1);
- heading: Δμ = sat(PID(ψ_d − ψ), ±Δ_max); left fins μ_T0 + Δμ, right fins μ_T0 − Δμ; if a fin would exceed 1 both
  shift down so Δμ is kept (**yaw has priority over speed**: this is what lowers the healthy fin's thrust membership
  when the other fin is weak); a negative result runs the reverse set at c_rev·|μ|;
- pitch: μ_L0 = sat(ff + PID(θ_d − θ̂), ±1) with the gravity feed-forward ff = BG·B·sin θ_d / Σ L̄·x_i, and
  θ_d = θ_command + sat(PID(d − d_d), ±20°);
- roll: Δμ_L = sat(PID(−φ̂), ±0.3); left fins μ_L0 + Δμ_L, right fins μ_L0 − Δμ_L.

Hover law (four fins, §12.3): per fin, lift = heave + sign(x_i)·Δθ + side_i·Δφ and thrust = surge + side_i·Δψ.

The heading error is unwrapped across cycles per environment (a wrapped error at exactly π would turn the vehicle
back and forth, docs/model.md §12.5). Integrators reset on ``episode_start``.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from baselines.config import LoopGains, MembershipGains, load_gains
from fin_env.config import VehicleConfig
from fin_env.dynamics.fins import KinematicsLibrary
from fin_env.envs.spaces import Obs

__all__ = ["MembershipController"]

Mode = Literal["cruise", "hover"]


class _Loop:
    """A PID loop vectorised over environments, with conditional anti-windup."""

    def __init__(self, gains: LoopGains, dt_s: float) -> None:
        self.gains = gains
        self.dt_s = dt_s
        self.integral = np.zeros(0)

    def reset(self, n_envs: int, mask: np.ndarray | None = None) -> None:
        if self.integral.shape != (n_envs,):
            self.integral = np.zeros(n_envs)
        elif mask is not None:
            self.integral[mask] = 0.0

    def __call__(self, error: np.ndarray, error_rate: np.ndarray, feedforward: np.ndarray | float = 0.0) -> np.ndarray:
        g = self.gains
        base = feedforward + g.kp * error + g.kd * error_rate
        candidate = self.integral + error * self.dt_s
        unsaturated = (base + g.ki * candidate >= g.low) & (base + g.ki * candidate <= g.high)
        self.integral = np.where(unsaturated, candidate, self.integral)
        return np.asarray(np.clip(base + g.ki * self.integral, g.low, g.high))


class MembershipController:
    """The membership controller (a ``stable_baselines3`` ``PolicyPredictor``).

    Args:
        vehicle: the vehicle the environment simulates (fin layout, hull, kinematics sets).
        mode: ``cruise`` (two-fin laws) or ``hover`` (fore/aft station keeping); default hover for vehicles with
            fins both fore and aft of the CG, else cruise.
        gains: loop gains (default: the shipped ``membership_gains.yaml``).
    """

    def __init__(self, vehicle: VehicleConfig, mode: Mode | None = None, gains: MembershipGains | None = None) -> None:
        self.vehicle = vehicle
        self.gains = gains or load_gains()
        positions = np.array([fin.position_m for fin in vehicle.fin_model.fins])
        self.n_fins = len(positions)
        self.side = np.where(positions[:, 1] < 0, 1.0, -1.0)  # +1 port (left) fins, −1 starboard
        self.fore = np.sign(positions[:, 0])
        if mode is None:
            mode = "hover" if (self.fore > 0).any() and (self.fore < 0).any() else "cruise"
        self.mode: Mode = mode
        self.bias_limit_rad = math.radians(vehicle.fin_model.bias_limit_deg)
        dt = vehicle.fin_model.cycle_s
        library = KinematicsLibrary.from_config(vehicle.fin_model)
        max_lift = float(-library.mean_force("up_lift", 0.0)[1])
        lift_arm = float(np.sum(max_lift * np.clip(positions[:, 0], 0.0, None)))
        bg_b = -vehicle.hull.r_b_m[2] * vehicle.buoyancy_n
        self.feedforward_per_sin = bg_b / lift_arm if lift_arm > 0 and self.gains.cruise.gravity_feedforward else 0.0
        c, h = self.gains.cruise, self.gains.hover
        self.loops = {
            "speed": _Loop(c.speed, dt),
            "heading": _Loop(c.heading, dt),
            "pitch": _Loop(c.pitch, dt),
            "roll": _Loop(c.roll, dt),
            "depth": _Loop(c.depth, dt),
            "heave": _Loop(h.heave, dt),
            "hover_pitch": _Loop(h.pitch, dt),
            "hover_roll": _Loop(h.roll, dt),
            "surge": _Loop(h.surge, dt),
            "yaw": _Loop(h.yaw, dt),
        }
        self._heading_error = np.zeros(0)
        self._prev_rates = np.zeros((0, 2))
        self._yaw_rate = np.zeros(0)
        self._prev_attitude = np.zeros((0, 2))
        self._rate_bias = np.zeros((0, 2))
        self.cycle_s = dt
        tau_b = self.gains.rate_bias_time_s
        self.rate_bias_alpha = 0.0 if tau_b == 0 else 1.0 - math.exp(-dt / tau_b)
        self.lead_s = 0.5 * dt if self.gains.delay_compensation else 0.0
        tau = self.gains.yaw_rate_filter_s
        self.yaw_rate_alpha = 1.0 if tau == 0 else 1.0 - math.exp(-dt / tau)
        self.last_memberships: dict[str, np.ndarray] = {}

    def reset(self, n_envs: int = 1, mask: np.ndarray | None = None) -> None:
        """Zero the integrators (of the masked environments) and forget the heading history."""
        for loop in self.loops.values():
            loop.reset(n_envs, mask)
        if self._heading_error.shape != (n_envs,):
            self._heading_error = np.full(n_envs, np.nan)
            self._prev_rates = np.full((n_envs, 2), np.nan)
            self._yaw_rate = np.full(n_envs, np.nan)
            self._prev_attitude = np.full((n_envs, 2), np.nan)
            self._rate_bias = np.zeros((n_envs, 2))
        elif mask is not None:
            self._prev_attitude[mask] = np.nan
            self._rate_bias[mask] = 0.0
            self._heading_error[mask] = np.nan
            self._prev_rates[mask] = np.nan
            self._yaw_rate[mask] = np.nan

    def _unwrapped_heading_error(self, sin_e: np.ndarray, cos_e: np.ndarray) -> np.ndarray:
        measured = np.arctan2(sin_e, cos_e)
        prev = self._heading_error
        step = np.angle(np.exp(1j * (measured - np.nan_to_num(prev))))
        self._heading_error = np.where(np.isnan(prev), measured, prev + step)
        return self._heading_error

    def predict(
        self,
        observation: np.ndarray,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Actions for a batch of observations (SB3 ``PolicyPredictor``).

        Args:
            observation: (n_envs, n_obs) or a single (n_obs,) observation.
            state: unused (the controller keeps its integrators itself); returned unchanged.
            episode_start: (n_envs,) booleans; True resets that environment's integrators.
            deterministic: unused, the controller is deterministic.

        Returns:
            (actions (n_envs, 3·n_fins) float32, or (3·n_fins,) for a single observation; state).
        """
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        obs = np.atleast_2d(obs)
        n_envs = obs.shape[0]
        if self._heading_error.shape != (n_envs,):
            self.reset(n_envs)
        elif episode_start is not None:
            mask = np.asarray(episode_start, dtype=bool).reshape(n_envs)
            if mask.any():
                self.reset(n_envs, mask)
        obs = self._compensate_delay(obs)
        thrust, lift = self._hover(obs) if self.mode == "hover" else self._cruise(obs)
        self.last_memberships = {"thrust": thrust, "lift": lift}
        actions = np.stack([thrust, lift, np.zeros_like(thrust)], axis=-1).reshape(n_envs, 3 * self.n_fins)
        actions = actions.astype(np.float32)
        return (actions[0] if single else actions), state

    def _compensate_delay(self, obs: np.ndarray) -> np.ndarray:
        """Filter the compass yaw rate; predict roll/pitch rates and attitude half a cycle ahead.

        The compass-derivative yaw rate is noisy (about 2 °/s per cycle from the ±1° compass); a first-order
        low-pass (``yaw_rate_filter_s``) keeps that noise out of the thrust differential.

        The observed rates are cycle means, centred half a cycle in the past; extrapolating them linearly to the
        cycle end (1.5·ω̄_k − 0.5·ω̄_{k−1}) and leading the attitude by ω·T/2 removes most of the sample-and-hold
        lag that otherwise drives the lightly damped roll mode into a limit cycle.
        """
        out = obs.copy()
        raw_r = obs[:, Obs.YAW_RATE]
        prev_r = np.where(np.isnan(self._yaw_rate), raw_r, self._yaw_rate)
        self._yaw_rate = prev_r + self.yaw_rate_alpha * (raw_r - prev_r)
        out[:, Obs.YAW_RATE] = self._yaw_rate
        if self.lead_s == 0.0:
            return out
        slots = [Obs.ROLL_RATE, Obs.PITCH_RATE]
        rates = out[:, slots]
        if self.rate_bias_alpha > 0.0:
            attitude = obs[:, [Obs.ROLL, Obs.PITCH]]
            known = ~np.isnan(self._prev_attitude[:, 0])
            attitude_rate = (attitude - np.nan_to_num(self._prev_attitude)) / self.cycle_s
            innovation = np.where(known[:, None], rates - attitude_rate - self._rate_bias, 0.0)
            self._rate_bias = self._rate_bias + self.rate_bias_alpha * innovation
            self._prev_attitude = attitude.copy()
            rates = rates - self._rate_bias
        prev = np.where(np.isnan(self._prev_rates), rates, self._prev_rates)
        self._prev_rates = rates.copy()
        out[:, slots] = 1.5 * rates - 0.5 * prev
        out[:, Obs.ROLL] += self.lead_s * out[:, Obs.ROLL_RATE]
        out[:, Obs.PITCH] += self.lead_s * out[:, Obs.PITCH_RATE]
        return out

    def _attitude_loops(self, obs: np.ndarray, pitch_loop: str, roll_loop: str) -> tuple[np.ndarray, np.ndarray]:
        """Pitch lift (with feed-forward) and roll differential lift."""
        theta_d = obs[:, Obs.PITCH_COMMAND]
        if self.mode == "cruise":
            depth_error = -obs[:, Obs.DEPTH_ERROR]  # d − d_d: too deep → pitch up
            theta_d = theta_d + self.loops["depth"](depth_error, obs[:, Obs.DEPTH_RATE])
        ff = self.feedforward_per_sin * np.sin(theta_d) if self.mode == "cruise" else 0.0
        pitch = self.loops[pitch_loop](theta_d - obs[:, Obs.PITCH], -obs[:, Obs.PITCH_RATE], ff)
        roll = self.loops[roll_loop](-obs[:, Obs.ROLL], -obs[:, Obs.ROLL_RATE])
        return pitch, roll

    def _cruise(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mu_t0 = self.loops["speed"](obs[:, Obs.SPEED_ERROR], np.zeros(len(obs)))
        e_psi = self._unwrapped_heading_error(obs[:, Obs.SIN_HEADING_ERROR], obs[:, Obs.COS_HEADING_ERROR])
        delta = self.loops["heading"](e_psi, -obs[:, Obs.YAW_RATE])
        thrust = mu_t0[:, None] + self.side[None, :] * delta[:, None]
        excess = np.clip(thrust.max(axis=1) - 1.0, 0.0, None)  # yaw has priority over speed
        thrust = thrust - excess[:, None]
        thrust = np.where(thrust < 0.0, self.gains.cruise.reverse_scale * thrust, thrust)
        pitch, roll = self._attitude_loops(obs, "pitch", "roll")
        lift = np.clip(pitch[:, None] + self.side[None, :] * roll[:, None], -1.0, 1.0)
        return np.clip(thrust, -1.0, 1.0), lift

    def _hover(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        heave = self.loops["heave"](-obs[:, Obs.DEPTH_ERROR], obs[:, Obs.DEPTH_RATE])
        pitch, roll = self._attitude_loops(obs, "hover_pitch", "hover_roll")
        surge = self.loops["surge"](obs[:, Obs.POSITION_ERROR_X], -obs[:, Obs.SPEED])
        e_psi = self._unwrapped_heading_error(obs[:, Obs.SIN_HEADING_ERROR], obs[:, Obs.COS_HEADING_ERROR])
        yaw = self.loops["yaw"](e_psi, -obs[:, Obs.YAW_RATE])
        lift = heave[:, None] + self.fore[None, :] * pitch[:, None] + self.side[None, :] * roll[:, None]
        thrust = surge[:, None] + self.side[None, :] * yaw[:, None]
        return np.clip(thrust, -1.0, 1.0), np.clip(lift, -1.0, 1.0)
