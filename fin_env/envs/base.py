"""The base environment: one step is one fin cycle of plant, sensors, EKF and dead reckoning.

Tasks (one thin module each) subclass ``FinUUVEnv`` and implement ``_sample_task`` (initial state and commands) and
either name their compiled reward and success kernels (``task_code``, ``fin_env.envs.task_kernels``) or override
``_score_task`` (tasks with progress beyond a success streak: hover, waypoint). Everything else — action checking,
degradation, the plant, the INS, the observation, rendering — lives here once, and every task's step takes the same
path through it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from fin_env.config import ConfigError, VehicleConfig, load_vehicle
from fin_env.degradation import ActiveDegradation, parse_degradation, sample_degradation
from fin_env.dynamics.plant import Plant
from fin_env.envs.actuators import MAX_DELAY_CYCLES, actuate, actuator_table
from fin_env.envs.rewards import SHARED_REWARD_WEIGHTS
from fin_env.envs.rows import (
    CMD_DEPTH,
    CMD_HEADING,
    CMD_PITCH,
    CMD_SPEED,
    CMD_TARGET,
    FAILURES,
    N_CMD,
    N_NAV,
    NAV_DEPTH,
    NAV_HEADING,
    NAV_PITCH,
    NAV_POS,
    NAV_ROLL,
    NAV_SPEED,
    estimate_from_row,
    fill_observation,
    mean_specific_force,
    physical_failure,
    truth_row,
)
from fin_env.envs.spaces import (
    Obs,
    action_space,
    check_action_finite,
    clip_action,
    observation_space,
)
from fin_env.envs.task_kernels import finish_step_row, task_row
from fin_env.sensing.estimate import Estimate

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
        defaults = {**self.default_reward_weights(), **SHARED_REWARD_WEIGHTS}
        self.reward_weights = {**defaults, **(reward_weights or {})}
        unknown = sorted(set(self.reward_weights) - set(defaults))
        if unknown:
            raise ConfigError(f"reward_weights: unknown term(s) {unknown}; known: {sorted(defaults)}")
        self._degradation_spec = parse_degradation(degradation, self.fin_names)
        self._sensor_overrides = sensors or {}
        self.plant = Plant(self.vehicle)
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
        self._truth_row = np.zeros(N_NAV)
        self._est_row = np.zeros(N_NAV)
        self._cmd_row = np.zeros(N_CMD)
        self._task_term_names = tuple(self.default_reward_weights())
        self._term_names = (*self._task_term_names, *SHARED_REWARD_WEIGHTS)  # the task's terms, then the shared ones
        self._weights = np.array([self.reward_weights[k] for k in self._term_names], dtype=np.float64)
        self._terms = np.zeros(len(self._task_term_names))  # the task kernel's terms
        self._streak = 0
        self._applied = np.zeros(3 * self.n_fins)
        self._thrust, self._lift, self._bias = np.zeros(self.n_fins), np.zeros(self.n_fins), np.zeros(self.n_fins)
        self._prev_action = np.zeros(3 * self.n_fins)
        self._error_integrals = np.zeros(2)
        self._error_decay = math.exp(-self.plant.cycle_s / self.error_integral_time_s)
        cls = type(self)
        # a task with kernels and the base scoring hook scores its step in one compiled call (task_kernels.task_row)
        self._scores_in_kernel = cls.task_code is not None and cls._score_task is FinUUVEnv._score_task
        self._task_code = -1 if cls.task_code is None else cls.task_code
        self._step_terms = np.zeros(len(self._term_names))
        self._obs_size = len(Obs) + 3 * self.n_fins
        self._command = np.zeros(3 * self.n_fins)  # what acts at the fins this cycle (stuck fins, delay)
        self._queue = np.zeros((MAX_DELAY_CYCLES, 3 * self.n_fins))  # the commands in flight (actuators.actuate)
        self._queue_head = 0
        self._actuators = actuator_table(self.active_degradation)
        self._steps = 0
        self._history: dict[str, list[Any]] = {}
        self._renderer: Any = None
        self._episode_started = False
        self._vehicle_digest: str | None = None  # sha256 of the vehicle, for snapshot headers (computed once)

    # ---------------------------------------------------------------------------------------------------------------
    # task hooks

    @classmethod
    def default_reward_weights(cls) -> dict[str, float]:
        """Weights of the named reward terms (override per task)."""
        return {}

    def _sample_task(self, rng: np.random.Generator, options: dict[str, Any]) -> dict[str, Any]:
        """Initial state (``position_ned_m``, ``euler_rad``, ``nu`` for ``Plant.reset``) and set ``self.commands``."""
        raise NotImplementedError

    # A task whose reward and success condition are compiled kernels (``fin_env.envs.task_kernels``) names them here;
    # a task with richer state overrides ``_score_task`` instead.
    reward_kernel: ClassVar[Any] = None
    task_code: ClassVar[int | None] = None  # the task's branch of ``task_kernels.task_step_row`` (both envs)
    success_window: ClassVar[int] = 1
    terminate_on_success: ClassVar[bool] = False

    def _score_task(self, action: np.ndarray, failed: bool) -> tuple[bool, bool]:
        """The task's part of a step, after the plant and INS: (is_success, terminate_on_success).

        Writes the task's reward terms into ``self._step_terms`` (in ``default_reward_weights`` order; the shared
        terms after them and the zeros of a ``failed`` step are the step's own) and advances the task's progress
        (its success streak) and commands. This base version, for a task with kernels, is one compiled call; a task
        with progress of its own overrides it (``HoverEnv``, ``WaypointEnv``).
        """
        if failed:
            return False, False
        self._streak = task_row(
            self._task_code, self._truth_row, self._cmd_row, action, self._weights, self._streak, self._step_terms
        )
        return self._streak >= self.success_window, self.terminate_on_success

    def _reward_terms(self, action: np.ndarray) -> dict[str, float]:
        """The task's named reward terms for the current rows, without the shared terms (``reward_kernel``)."""
        type(self).reward_kernel(self._truth_row, self._cmd_row, action, self._weights, self._terms)
        return dict(zip(self._task_term_names, self._terms.tolist(), strict=True))

    def _store_terms(self, terms: dict[str, float]) -> None:
        """Put a task's named terms (from ``_reward_terms``) into ``self._step_terms``, as ``_score_task`` does."""
        self._step_terms[: len(self._task_term_names)] = [terms[name] for name in self._task_term_names]

    # ---------------------------------------------------------------------------------------------------------------
    # the flat rows behind the step (``fin_env.envs.rows``)

    @property
    def true_estimate(self) -> Estimate:
        """The true navigation quantities at the end of the last cycle."""
        return estimate_from_row(self._truth_row, with_accel=self.obs_mode == "truth")

    @property
    def estimate(self) -> Estimate:
        """What the vehicle estimates (the INS, or the truth in ``truth`` mode) at the end of the last cycle."""
        return estimate_from_row(self._est_row)

    def _sync_commands(self) -> None:
        c, row = self.commands, self._cmd_row
        row[CMD_SPEED], row[CMD_HEADING], row[CMD_PITCH] = c.speed, c.heading, c.pitch
        row[CMD_DEPTH] = math.nan if c.depth is None else c.depth
        row[CMD_TARGET : CMD_TARGET + 3] = math.nan if c.target_ned is None else c.target_ned

    def _update_truth(self, record_x: np.ndarray, record_xdot: np.ndarray) -> None:
        truth_row(self.plant.state, record_x, self.plant.cycle_s, self._truth_row)
        if self.obs_mode == "truth":
            mean_specific_force(record_x, record_xdot, self.vehicle.water.gravity_m_s2, self._truth_row)
            self._est_row[:] = self._truth_row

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
        # one child generator per episode, drawn from in a fixed order (degradation, task, sensor keys, then the
        # position fixes' noise as they fall due), so an episode never depends on how long the previous one ran
        episode_rng = self.np_random.spawn(1)[0]
        task_rng = degradation_rng = sensor_rng = fix_rng = episode_rng
        spec = self._degradation_spec
        if "degradation" in options:
            spec = parse_degradation(options.pop("degradation"), self.fin_names)
        self.active_degradation = sample_degradation(spec, self.fin_names, degradation_rng)
        self._degradation_info = self.active_degradation.as_dict()
        self.plant.set_modifiers(self.active_degradation.modifiers)
        self._streak = 0
        initial = self._sample_task(task_rng, options)
        self._sync_commands()
        self.plant.reset(**initial)
        held = self.plant.state[None, :]
        self._update_truth(held, np.zeros_like(held))
        if self.obs_mode != "truth":
            scale = self.active_degradation.sensor_noise_scale
            self._ins.reset_row(self.plant, sensor_rng, fix_rng, scale, self._est_row)
        self._prev_action = np.zeros(3 * self.n_fins)
        self._error_integrals = np.zeros(2)
        self._start_actuators(self.active_degradation)
        self._steps = 0
        self._history = {k: [] for k in ("t", "position", "euler", "euler_est", "action")}
        self._record_history()
        self._episode_started = True
        return self._observation(), self._info({}, False)

    def _start_actuators(self, degradation: ActiveDegradation) -> None:
        """The actuator path of an episode of ``degradation``: its table, no command in flight yet."""
        self._actuators = actuator_table(degradation)
        self._queue[:] = 0.0
        self._queue_head = 0

    # ---------------------------------------------------------------------------------------------------------------
    # snapshots (``fin_env.envs.episode_state``)

    # the attributes in which a task keeps its progress through an episode (saved and restored by ``get_state``)
    progress_fields: ClassVar[tuple[str, ...]] = ()

    def get_state(self) -> dict[str, Any]:
        """The episode as a plain, versioned snapshot: NumPy arrays and plain Python values, no pickled code.

        It holds the plant, sensors, attitude EKF, dead reckoning, random streams, commands and task progress;
        ``set_state`` continues from it bit for bit, in this env or another of the same task, vehicle and
        observation mode. The ``TimeLimit`` wrapper's step count is the wrapper's, not part of it.

        Raises:
            SnapshotError: before the first ``reset``.
        """
        from fin_env.envs.episode_state import episode_state

        return episode_state(self)

    def set_state(self, state: dict[str, Any]) -> None:
        """Continue the episode of ``state`` (from ``get_state``) from where it was taken.

        Raises:
            SnapshotError: (a ``ValueError``) naming what differs when the snapshot is of another format version,
                task, vehicle or observation mode.
        """
        from fin_env.envs.episode_state import restore_episode_state

        restore_episode_state(self, state)

    def __getstate__(self) -> dict[str, Any]:
        """Pickle and ``copy.deepcopy`` state: the constructor's arguments and, mid-episode, ``get_state()``."""
        from fin_env.envs.episode_state import degradation_spec_state

        return {
            "_ezpickle_args": self._ezpickle_args,
            "_ezpickle_kwargs": self._ezpickle_kwargs,
            "spec": self.spec,
            "degradation_spec": degradation_spec_state(self),
            "episode": self.get_state() if self._episode_started else None,
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Rebuild from the constructor's arguments, then continue the saved episode (if there was one)."""
        fresh = type(self)(*state["_ezpickle_args"], **state["_ezpickle_kwargs"])
        self.__dict__.update(fresh.__dict__)
        self.spec = state["spec"]
        self.set_degradation(state["degradation_spec"])
        if state["episode"] is not None:
            self.set_state(state["episode"])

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
        applied = self._applied = np.empty(3 * self.n_fins)
        a = self._to_continuous(action)
        if a.shape != applied.shape:
            raise ValueError(f"action must have shape {applied.shape} = 3 values per fin, got shape {a.shape}")
        check_action_finite(a, clip_action(a, applied))
        deg = self.active_degradation
        command = self._command
        self._queue_head = actuate(
            applied,
            self._actuators,
            self._queue,
            deg.delay_cycles,
            self._queue_head,
            self.bias_limit_rad,
            command,
            self._thrust,
            self._lift,
            self._bias,
        )
        self.plant.step_cycle(self._thrust, self._lift, self._bias, deg.efficiency)
        self._steps += 1
        self._update_truth(self.plant.record_x, self.plant.record_xdot)
        code = physical_failure(self.plant.state, self._truth_row, self.max_attitude_rad, self.max_depth_m)
        failure = FAILURES[code]
        if failure is None and self.obs_mode != "truth":
            issued_bias = command[2::3] * self.bias_limit_rad
            self._ins.update_row(self.plant, self._thrust, self._lift, issued_bias, self._est_row)
        previous, self._prev_action = self._prev_action, applied
        success, stop_on_success = self._score_task(applied, failure is not None)
        obs = np.empty(self._obs_size, dtype=np.float32)
        finish_step_row(
            failure is not None, applied, previous, self.reward_weights["action_rate"], self._est_row, self._cmd_row,
            self._error_decay, self.plant.cycle_s, self._error_integrals, self._step_terms, obs,
        )  # fmt: skip
        terms = dict(zip(self._term_names, self._step_terms.tolist(), strict=True))
        terminated = failure is not None or (success and stop_on_success)
        reason = failure if failure is not None else ("success" if terminated else None)
        reward = float(sum(terms.values())) - (10.0 if failure is not None else 0.0)
        self._record_history()
        info = self._info(terms, success)
        if reason is not None:
            info["termination_reason"] = reason
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, False, info

    # ---------------------------------------------------------------------------------------------------------------

    def _observation(self) -> np.ndarray:
        obs = np.empty(self._obs_size, dtype=np.float32)
        fill_observation(self._est_row, self._cmd_row, self._error_integrals, self._prev_action, obs)
        return obs

    def _info(self, terms: dict[str, float], success: bool) -> dict[str, Any]:
        t, e = self._truth_row.tolist(), self._est_row.tolist()
        info: dict[str, Any] = {f"reward_{k}": v for k, v in terms.items()}
        info["is_success"] = bool(success)
        info["time_s"] = self._steps * self.plant.cycle_s
        info["true_roll_deg"] = math.degrees(t[NAV_ROLL])
        info["true_pitch_deg"] = math.degrees(t[NAV_PITCH])
        info["true_heading_deg"] = math.degrees(t[NAV_HEADING])
        info["est_roll_deg"] = math.degrees(e[NAV_ROLL])
        info["est_pitch_deg"] = math.degrees(e[NAV_PITCH])
        info["attitude_error_deg"] = math.degrees(math.hypot(e[NAV_ROLL] - t[NAV_ROLL], e[NAV_PITCH] - t[NAV_PITCH]))
        info["heading_error_deg"] = math.degrees(wrap_angle(self.commands.heading - t[NAV_HEADING]))
        info["speed_mps"] = t[NAV_SPEED]
        info["speed_error_mps"] = self.commands.speed - t[NAV_SPEED]
        info["depth_m"] = t[NAV_DEPTH]
        info["position_ned_m"] = t[NAV_POS : NAV_POS + 3]
        info["degradation"] = self._degradation_info.copy()
        return info

    def _record_history(self) -> None:
        if self.render_mode is None:  # the history is what render() draws; nothing reads it otherwise
            return
        h, t, e = self._history, self._truth_row, self._est_row
        h["t"].append(self._steps * self.plant.cycle_s)
        h["position"].append(t[NAV_POS : NAV_POS + 3].copy())
        h["euler"].append((float(t[NAV_ROLL]), float(t[NAV_PITCH]), float(t[NAV_HEADING])))
        h["euler_est"].append((float(e[NAV_ROLL]), float(e[NAV_PITCH]), float(e[NAV_HEADING])))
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
