"""The base environment: one step is one fin cycle of plant, sensors, EKF and dead reckoning.

Tasks (one thin module each) subclass ``FinUUVEnv`` and implement ``_sample_task`` (initial state and commands),
``_reward_terms`` and ``_task_status``. Everything else — action checking, degradation, the plant, the INS, the
observation, rendering — lives here once.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from fin_env.config import ConfigError, VehicleConfig, load_vehicle
from fin_env.degradation import ActiveDegradation, parse_degradation, sample_degradation
from fin_env.dynamics.plant import Plant
from fin_env.envs.estimation import Estimate, TruthEstimator
from fin_env.envs.spaces import (
    OBS_BOUND,
    Obs,
    action_space,
    decode_action,
    observation_space,
)

__all__ = ["Commands", "FinUUVEnv"]

ObsMode = Literal["ekf", "truth", "raw_sensors"]
ActionMode = Literal["continuous", "discrete"]
# discrete action: kinematics set (thrust, lift memberships) × bias bin, per fin
DISCRETE_SETS = ((1.0, 0.0), (0.0, 1.0), (0.0, -1.0), (-1.0, 0.0), (0.0, 0.0))  # S_T, S_L+, S_L−, S_R, S_0
DISCRETE_BIAS = (-1.0, -0.5, 0.0, 0.5, 1.0)


@dataclass
class Commands:
    """What the task asks for this cycle (SI, rad). ``None`` means the task does not hold that quantity."""

    speed: float = 0.0
    heading: float = 0.0
    pitch: float = 0.0
    depth: float | None = None
    target_ned: np.ndarray | None = None
    extra: dict[str, float] = field(default_factory=dict)


def wrap_angle(angle: float) -> float:
    """Wrap to (−π, π]."""
    return math.atan2(math.sin(angle), math.cos(angle))


class FinUUVEnv(gym.Env[np.ndarray, np.ndarray], EzPickle):
    """Base of the FinUUV tasks. See the task classes for the Gymnasium documentation sections."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 2.5}  # noqa: RUF012
    default_vehicle: ClassVar[str] = "two_fin"
    max_attitude_rad: ClassVar[float] = math.radians(60.0)
    max_depth_m: ClassVar[float] = 10.0
    error_integral_time_s: ClassVar[float] = 10.0

    def __init__(
        self,
        vehicle: str | VehicleConfig | None = None,
        obs_mode: ObsMode = "ekf",
        action_mode: ActionMode = "continuous",
        degradation: Any = None,
        sensors: dict[str, Any] | None = None,
        render_mode: str | None = None,
        reward_weights: dict[str, float] | None = None,
    ) -> None:
        EzPickle.__init__(self, vehicle, obs_mode, action_mode, degradation, sensors, render_mode, reward_weights)
        self.vehicle = load_vehicle(vehicle if vehicle is not None else self.default_vehicle)
        if obs_mode not in ("ekf", "truth", "raw_sensors"):
            raise ConfigError(f"obs_mode = {obs_mode!r}: use 'ekf', 'truth' or 'raw_sensors'")
        if action_mode not in ("continuous", "discrete"):
            raise ConfigError(f"action_mode = {action_mode!r}: use 'continuous' or 'discrete'")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode = {render_mode!r}: use one of {self.metadata['render_modes']}")
        self.obs_mode, self.action_mode, self.render_mode = obs_mode, action_mode, render_mode
        self.fin_names = self.vehicle.fin_model.fin_names
        self.n_fins = len(self.fin_names)
        self.bias_limit_rad = math.radians(self.vehicle.fin_model.bias_limit_deg)
        self.reward_weights = {**self.default_reward_weights(), **(reward_weights or {})}
        unknown = sorted(set(self.reward_weights) - set(self.default_reward_weights()))
        if unknown:
            raise ConfigError(
                f"reward_weights: unknown term(s) {unknown}; known: {sorted(self.default_reward_weights())}"
            )
        self._degradation_spec = parse_degradation(degradation, self.fin_names)
        self._sensor_overrides = sensors or {}
        self.plant = Plant(self.vehicle)
        self._truth = TruthEstimator(self.vehicle.water.gravity_m_s2)
        self._ins = self._make_ins()
        self.observation_space = observation_space(self.n_fins)
        if action_mode == "discrete":
            self.action_space: spaces.Space[np.ndarray] = spaces.MultiDiscrete(
                [len(DISCRETE_SETS), len(DISCRETE_BIAS)] * self.n_fins
            )
        else:
            self.action_space = action_space(self.n_fins)
        self.active_degradation = ActiveDegradation.nominal(self.fin_names)
        self._degradation_info = self.active_degradation.as_dict()
        self.commands = Commands()
        self.estimate = Estimate()
        self.true_estimate = Estimate()
        self._prev_action = np.zeros(3 * self.n_fins)
        self._error_integrals = np.zeros(2)
        self._queue: deque[np.ndarray] = deque()
        self._steps = 0
        self._history: dict[str, list[Any]] = {}
        self._renderer: Any = None

    # ---------------------------------------------------------------------------------------------------------------
    # task hooks

    @classmethod
    def default_reward_weights(cls) -> dict[str, float]:
        """Weights of the named reward terms (override per task)."""
        return {}

    def _sample_task(self, rng: np.random.Generator, options: dict[str, Any]) -> dict[str, Any]:
        """Initial state (``position_ned_m``, ``euler_rad``, ``nu`` for ``Plant.reset``) and set ``self.commands``."""
        raise NotImplementedError

    def _reward_terms(self, action: np.ndarray) -> dict[str, float]:
        """Named reward terms for this step (summed into the reward)."""
        raise NotImplementedError

    def _task_status(self) -> tuple[bool, bool]:
        """(is_success, terminate_on_success) after this step."""
        raise NotImplementedError

    def _update_commands(self) -> None:
        """Called after every step before the observation is built (e.g. waypoint switching)."""

    # ---------------------------------------------------------------------------------------------------------------
    # INS

    def _make_ins(self) -> Any:
        if self.obs_mode == "truth":
            return None
        from fin_env.sensing.ins import InertialNavigation

        return InertialNavigation(self.vehicle, self._sensor_overrides, raw_attitude=self.obs_mode == "raw_sensors")

    # ---------------------------------------------------------------------------------------------------------------
    # degradation

    def set_degradation(self, degradation: Any) -> None:
        """Replace the degradation spec for all following episodes (reachable through SB3 ``env_method``)."""
        self._degradation_spec = parse_degradation(degradation, self.fin_names)

    # ---------------------------------------------------------------------------------------------------------------
    # Gymnasium API

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``options`` may carry ``degradation`` (this episode only) and task overrides."""
        super().reset(seed=seed)
        options = dict(options or {})
        task_rng, degradation_rng, sensor_rng = self.np_random.spawn(3)
        spec = self._degradation_spec
        if "degradation" in options:
            spec = parse_degradation(options.pop("degradation"), self.fin_names)
        self.active_degradation = sample_degradation(spec, self.fin_names, degradation_rng)
        self._degradation_info = self.active_degradation.as_dict()
        self.plant.set_modifiers(self.active_degradation.modifiers)
        initial = self._sample_task(task_rng, options)
        self.plant.reset(**initial)
        self.true_estimate = self._truth.reset(self.plant)
        if self.obs_mode == "truth":
            self.estimate = self.true_estimate
        else:
            self.estimate = self._ins.reset(self.plant, sensor_rng, self.active_degradation.sensor_noise_scale)
        self._prev_action = np.zeros(3 * self.n_fins)
        self._error_integrals = np.zeros(2)
        self._queue = deque(np.zeros(3 * self.n_fins) for _ in range(self.active_degradation.delay_cycles))
        self._steps = 0
        self._history = {k: [] for k in ("t", "position", "euler", "euler_est", "action")}
        self._record_history()
        return self._observation(), self._info({}, False)

    def _to_continuous(self, action: np.ndarray) -> np.ndarray:
        if self.action_mode == "continuous":
            return np.asarray(action)
        a = np.asarray(action)
        if a.shape != (2 * self.n_fins,) or not self.action_space.contains(a.astype(np.int64)):
            raise ValueError(
                f"discrete action must be {2 * self.n_fins} integers (set index 0–4, bias bin 0–4 per fin), got {a!r}"
            )
        out = np.empty(3 * self.n_fins)
        for f in range(self.n_fins):
            out[3 * f : 3 * f + 2] = DISCRETE_SETS[int(a[2 * f])]
            out[3 * f + 2] = DISCRETE_BIAS[int(a[2 * f + 1])]
        return out

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Advance one fin cycle (0.4 s for the paper's vehicle).

        Out-of-range continuous actions are clipped to [−1, 1]; NaN/inf or a wrong shape raises ``ValueError``.
        """
        applied, _, _, _ = decode_action(self._to_continuous(action), self.n_fins, self.bias_limit_rad)
        deg = self.active_degradation
        command = applied.reshape(self.n_fins, 3).copy()
        command[deg.stuck] = deg.stuck_action[deg.stuck]
        if deg.delay_cycles:
            self._queue.append(command.ravel())
            command = self._queue.popleft().reshape(self.n_fins, 3)
        bias = np.clip(command[:, 2] * self.bias_limit_rad + deg.bias_offset_rad, -math.pi / 2, math.pi / 2)
        self.plant.step_cycle(command[:, 0], command[:, 1], bias, deg.efficiency)
        self._steps += 1
        self.true_estimate = self._truth.update(self.plant, with_accel=self.obs_mode == "truth")
        failure = self._physical_failure()
        if failure is None:
            self.estimate = (
                self.true_estimate
                if self.obs_mode == "truth"
                else self._ins.update(self.plant, command[:, 0], command[:, 1], command[:, 2] * self.bias_limit_rad)
            )
        self._prev_action = applied
        terms = self._reward_terms(applied) if failure is None else {k: 0.0 for k in self.default_reward_weights()}
        success, stop_on_success = self._task_status() if failure is None else (False, False)
        self._update_commands()
        self._integrate_errors()
        terminated = failure is not None or (success and stop_on_success)
        reason = failure if failure is not None else ("success" if terminated else None)
        reward = float(sum(terms.values())) - (10.0 if failure is not None else 0.0)
        self._record_history()
        info = self._info(terms, success)
        if reason is not None:
            info["termination_reason"] = reason
        if self.render_mode == "human":
            self.render()
        return self._observation(), reward, terminated, False, info

    # ---------------------------------------------------------------------------------------------------------------

    def _physical_failure(self) -> str | None:
        if not self.plant.is_finite():
            return "numerical"
        t = self.true_estimate
        if abs(t.roll) > self.max_attitude_rad or abs(t.pitch) > self.max_attitude_rad:
            return "attitude"
        if t.depth < 0.0:
            return "surfaced"
        if t.depth > self.max_depth_m:
            return "too_deep"
        return None

    def _integrate_errors(self) -> None:
        """Leaky integrals of the observed heading and speed errors: what a memoryless policy needs for PI action."""
        e, c = self.estimate, self.commands
        decay = math.exp(-self.plant.cycle_s / self.error_integral_time_s)
        errors = np.array([wrap_angle(c.heading - e.heading), c.speed - e.speed])
        self._error_integrals = np.clip(decay * self._error_integrals + self.plant.cycle_s * errors, -10.0, 10.0)

    def _observation(self) -> np.ndarray:
        e, c = self.estimate, self.commands
        obs = np.zeros(len(Obs) + 3 * self.n_fins, dtype=np.float64)
        heading_error = c.heading - e.heading
        obs[Obs.ROLL], obs[Obs.PITCH] = e.roll, e.pitch
        obs[Obs.SIN_HEADING_ERROR], obs[Obs.COS_HEADING_ERROR] = math.sin(heading_error), math.cos(heading_error)
        obs[Obs.ROLL_RATE], obs[Obs.PITCH_RATE], obs[Obs.YAW_RATE] = e.roll_rate, e.pitch_rate, e.yaw_rate
        obs[Obs.DEPTH_ERROR] = 0.0 if c.depth is None else c.depth - e.depth
        obs[Obs.DEPTH_RATE] = e.depth_rate
        obs[Obs.SPEED_ERROR], obs[Obs.SPEED] = c.speed - e.speed, e.speed
        if e.accel is not None:
            obs[Obs.ACCEL_X : Obs.ACCEL_Z + 1] = e.accel
        obs[Obs.PITCH_COMMAND] = c.pitch
        if c.target_ned is not None and e.position_ned is not None:
            obs[Obs.POSITION_ERROR_X : Obs.POSITION_ERROR_Z + 1] = self._ned_to_body(c.target_ned - e.position_ned, e)
        obs[Obs.HEADING_ERROR_INTEGRAL], obs[Obs.SPEED_ERROR_INTEGRAL] = self._error_integrals
        obs[len(Obs) :] = self._prev_action
        if not np.all(np.isfinite(obs)):
            obs = np.zeros_like(obs)
        return np.clip(obs, -OBS_BOUND, OBS_BOUND).astype(np.float32)

    @staticmethod
    def _ned_to_body(vector: np.ndarray, e: Estimate) -> np.ndarray:
        from fin_env.dynamics.rigid_body import quaternion_from_euler, rotate_ned_to_body

        q = quaternion_from_euler(e.roll, e.pitch, e.heading)
        return np.array(rotate_ned_to_body(*q, *vector))

    def _info(self, terms: dict[str, float], success: bool) -> dict[str, Any]:
        t, e = self.true_estimate, self.estimate
        info: dict[str, Any] = {f"reward_{k}": v for k, v in terms.items()}
        info.update(
            {
                "is_success": bool(success),
                "time_s": self._steps * self.plant.cycle_s,
                "true_roll_deg": math.degrees(t.roll),
                "true_pitch_deg": math.degrees(t.pitch),
                "true_heading_deg": math.degrees(t.heading),
                "est_roll_deg": math.degrees(e.roll),
                "est_pitch_deg": math.degrees(e.pitch),
                "attitude_error_deg": math.degrees(math.hypot(e.roll - t.roll, e.pitch - t.pitch)),
                "heading_error_deg": math.degrees(wrap_angle(self.commands.heading - t.heading)),
                "speed_mps": t.speed,
                "speed_error_mps": self.commands.speed - t.speed,
                "depth_m": t.depth,
                "position_ned_m": t.position_ned.tolist() if t.position_ned is not None else None,
                "degradation": dict(self._degradation_info),
            }
        )
        return info

    def _record_history(self) -> None:
        h, t = self._history, self.true_estimate
        h["t"].append(self._steps * self.plant.cycle_s)
        h["position"].append(None if t.position_ned is None else t.position_ned.copy())
        h["euler"].append((t.roll, t.pitch, t.heading))
        h["euler_est"].append((self.estimate.roll, self.estimate.pitch, self.estimate.heading))
        h["action"].append(self._prev_action.copy())

    def render(self) -> np.ndarray | None:
        """``rgb_array``: an RGB frame (top view, side view, attitude, fin memberships); ``human``: a window."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from fin_env.rendering import EpisodeRenderer

        if self._renderer is None:
            self._renderer = EpisodeRenderer(self.fin_names, human=self.render_mode == "human")
        frame = self._renderer.draw(self._history, self.commands)
        return frame if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        """Release the figure."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
