"""The native vector env: N vehicles of one FinUUV task stepped together by a few batched compiled calls.

``FinUUVVectorEnv`` is registered as the ``vector_entry_point`` of the tasks whose reward and success condition are
compiled kernels (Straight, Turn, Climb), so ``gym.make_vec("FinUUV-Straight-v0", num_envs=1024)`` returns it. Each
step runs, for all vehicles at once: the actuator commands (degradation applied), the plant (``BatchPlant``), the
true navigation rows, the failure checks, the INS (sensors, attitude EKF, fin-model speed, dead reckoning), the task
kernels, the error integrals and the observations. Sub-env ``i`` is the single env ``gym.make(ID)`` seeded with
``seed + i``: it draws its task, degradation and sensor noise from its own generator in the same order, and every
stage computes the same arithmetic as the single env's (the same compiled kernels, or a compiled EKF held to
filterpy's numbers to 1e-9), so the vector env reproduces N single envs (tests).

Semantics follow Gymnasium's ``SyncVectorEnv`` over ``gym.make`` envs: ``max_episode_steps`` truncation
(``TimeLimit``), autoreset in ``NEXT_STEP`` mode by default (the step after an episode ends resets that sub-env and
returns its first observation with reward 0), or ``SAME_STEP`` (the reset happens in the ending step; the final
observation and info are in ``info["final_obs"]`` / ``info["final_info"]``), and ``reset(options={"reset_mask":
mask})`` for a partial reset. Step infos are dicts of arrays with ``_key`` masks (the reward terms, ``is_success``,
``INFO_COLUMNS`` and the single env's other step keys, ``fin_env.envs.vector_info``; ``termination_reason`` where
a vehicle failed or succeeded); ``reset`` returns an empty info, and
``degradation(i)`` gives sub-env i's degradation of the episode as a single env's ``info["degradation"]``.

This module holds the env (reset, step, infos); its compiled kernels live beside it: the actuator path in
``vector_commands``, the true rows at reset and the outcome of a step in ``vector_outcomes``, and the step itself (one
compiled call: commands, plant, INS and scoring per block of vehicles) in ``vector_fused``. An INS configuration the
batched INS does not run (the sensor-rate EKF, ``ekf.mode = "sensor_rate"``) has no native vector env:
``FinUUVVectorEnv`` raises ``NativeUnsupported``, and the registered entry points warn once and return Gymnasium's
``SyncVectorEnv`` of single envs instead.
"""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from fin_env._compile import threads_for
from fin_env.config import ConfigError, InsConfig
from fin_env.degradation import ActiveDegradation, nominal_degradation, parse_degradation, sample_degradation
from fin_env.dynamics.batch import BatchPlant
from fin_env.envs.actuators import ACTUATOR_COLUMNS, MAX_DELAY_CYCLES, actuator_table
from fin_env.envs.base import FinUUVEnv
from fin_env.envs.rows import (
    N_CMD,
    N_NAV,
    fill_observation_batch,
    fill_observation_rows,
)
from fin_env.envs.spaces import Obs, check_action_finite
from fin_env.envs.vector_commands import Actuation, command_row
from fin_env.envs.vector_fused import PlantRows, PostPlant, cycle_batch, lane_scratch
from fin_env.envs.vector_info import (
    NAV_INFO_COLUMNS,
    DegradationInfo,
    nav_info_columns,
    position_columns,
    termination_reasons,
)
from fin_env.envs.vector_outcomes import (
    INFO_COLUMNS,
    TaskRows,
    truth_rows_at_rest,
)
from fin_env.seeding import ChildGenerators
from fin_env.sensing.ins_batch import BatchInertialNavigation, supports

__all__ = [
    "INFO_COLUMNS",
    "FinUUVVectorEnv",
    "NativeUnsupported",
    "command_row",
    "make_climb",
    "make_straight",
    "make_turn",
]


class NativeUnsupported(ConfigError):
    """A configuration the native vector env does not run (Gymnasium's ``SyncVectorEnv`` of single envs does)."""


class FinUUVVectorEnv(VectorEnv):
    """N sub-envs of one FinUUV task in one process, stepped by batched compiled kernels.

    Args:
        task: the single-env class (``StraightEnv``, ``TurnEnv``, ``ClimbEnv``) or a registered FinUUV ID.
        num_envs: N.
        max_episode_steps: truncation limit (default: the task's).
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default, as Gymnasium's vector envs) or ``SAME_STEP``.
        **env_kwargs: the single env's keyword arguments (``vehicle``, ``obs_mode``, ``degradation``, ``sensors``,
            ``reward_weights``); ``action_mode`` must be ``continuous``.

    Raises:
        NativeUnsupported: for an INS configuration the batched INS does not run (``ekf.mode = "sensor_rate"``).
        ConfigError: for a task without compiled kernels, a non-continuous action mode, or a bad argument.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        task: type[FinUUVEnv] | str,
        num_envs: int,
        max_episode_steps: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **env_kwargs: Any,
    ) -> None:
        env_cls = _task_class(task)
        if env_cls.reward_kernel is None or env_cls.task_code is None:
            raise ConfigError(
                f"{env_cls.__name__} has no compiled task kernels, so no native vector env; use "
                "gym.make_vec(..., vectorization_mode='sync') for it"
            )
        if not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ConfigError(f"num_envs = {num_envs!r}: must be an integer ≥ 1")
        if env_kwargs.get("action_mode", "continuous") != "continuous":
            raise ConfigError(
                f"action_mode = {env_kwargs['action_mode']!r}: the native vector env is 'continuous' only"
            )
        if env_kwargs.get("render_mode") is not None:
            raise ConfigError("render_mode: the native vector env does not render; render a single env instead")
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        if self.autoreset_mode == AutoresetMode.DISABLED:
            raise ConfigError("autoreset_mode = DISABLED is not supported: use NEXT_STEP or SAME_STEP")
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        self.template = env_cls(**env_kwargs)
        t = self.template
        self.env_cls = env_cls
        self._task_code = int(env_cls.task_code)
        self.num_envs = int(num_envs)
        self.max_episode_steps = int(max_episode_steps or env_cls.max_episode_steps)  # type: ignore[attr-defined]
        self.single_observation_space = t.observation_space
        self.single_action_space = t.action_space
        self.observation_space = batch_space(t.observation_space, self.num_envs)
        self.action_space = batch_space(t.action_space, self.num_envs)
        self.render_mode = None
        self.spec = None
        n, nf = self.num_envs, t.n_fins
        self.n_fins = nf
        self.plant = BatchPlant(t.vehicle, n)
        self.cycle_s = self.plant.cycle_s
        self._gravity = t.vehicle.water.gravity_m_s2
        self._truth_obs = t.obs_mode == "truth"
        if self._truth_obs:  # no INS runs: one of no vehicle gives the fused step its groups (types only)
            self._ins = BatchInertialNavigation(t.vehicle, InsConfig(), 0)
        else:
            config = t._ins.config
            if not supports(config):
                t.close()
                raise NativeUnsupported(
                    f"sensors.ekf.mode = {config.ekf.mode!r}: the native vector env runs the cycle-mode EKF only "
                    "(one predict/update per fin cycle); use gym.make_vec(..., vectorization_mode='sync') for it"
                )
            raw = t.obs_mode == "raw_sensors"
            self._ins = BatchInertialNavigation(t.vehicle, config, n, raw, max_cycles=self.max_episode_steps)
        self._term_names = t._term_names
        self._weights = t._weights.copy()
        assert self._term_names[-1] == "action_rate"  # the shared term outcome_rows computes
        self._rate_weight = float(t.reward_weights["action_rate"])
        self._error_decay = t._error_decay
        self._truth = np.zeros((n, N_NAV))
        self._est = np.zeros((n, N_NAV))
        self._cmd = np.zeros((n, N_CMD))
        self._integrals = np.zeros((n, 2))
        self._applied = np.zeros((n, 3 * nf))
        self._command = np.zeros((n, 3 * nf))
        self._prev_action = np.zeros((n, 3 * nf))
        self._thrust, self._lift, self._bias = np.zeros((n, nf)), np.zeros((n, nf)), np.zeros((n, nf))
        self._efficiency = np.ones((n, nf))
        self._actuators = np.zeros((n, nf, ACTUATOR_COLUMNS))  # each row's actuator table (actuators.actuate)
        self._queue = np.zeros((n, MAX_DELAY_CYCLES, 3 * nf))  # each row's commands in flight
        self._delay = np.zeros(n, dtype=np.int64)
        self._queue_head = np.zeros(n, dtype=np.int64)
        self._streak = np.zeros(n, dtype=np.int64)
        self._terms = np.zeros((n, len(self._term_names)))
        self._failure = np.zeros(n, dtype=np.int64)
        self._steps = np.zeros(n, dtype=np.int64)
        self._needs_reset = np.zeros(n, dtype=np.bool_)
        self._degradations: list[ActiveDegradation] = [ActiveDegradation.nominal(t.fin_names)] * n
        self._degradation_info = DegradationInfo(self._degradations)  # the batched info["degradation"]
        self._children: list[ChildGenerators | None] = [None] * n  # each sub-env's episode generators
        self._obs = np.zeros((n, len(Obs) + 3 * nf), dtype=np.float32)
        self._all = np.ones(n, dtype=np.bool_)
        self._skip = np.zeros(n, dtype=np.bool_)  # the rows this step leaves out (NEXT_STEP: the ones resetting)
        self._issued_bias = np.zeros((n, nf))
        self._post_args: PostPlant | None = None
        self._post_args_samples = -1
        self._lane_scratch = lane_scratch(self.plant.n_sub)  # cycle_batch's per-thread work arrays
        self._commands = Actuation(  # the actuator side of the step (cycle_batch)
            applied=self._applied,
            command=self._command,
            actuators=self._actuators,
            queue=self._queue,
            delay=self._delay,
            head=self._queue_head,
            bias_limit_rad=float(t.bias_limit_rad),
            thrust=self._thrust,
            lift=self._lift,
            bias_rad=self._bias,
            issued_bias=self._issued_bias,
            steps=self._steps,
            time_s=self.plant.time_s,
            cycle_s=float(self.cycle_s),
        )
        self._task_rows = TaskRows(  # the task side of the step (outcome_rows, post_plant_rows)
            task=self._task_code,
            weights=self._weights,
            decay=self._error_decay,
            cmd=self._cmd,
            truth=self._truth,
            failure=self._failure,
            est=self._est,
            streak=self._streak,
            terms=self._terms,
            integrals=self._integrals,
            obs=self._obs,
            steps=self._steps,
            skip=self._skip,
            success_window=self.env_cls.success_window,
            terminate_on_success=self.env_cls.terminate_on_success,
            max_episode_steps=self.max_episode_steps,
            cycle_s=self.cycle_s,
            applied=self._applied,
            prev_action=self._prev_action,
            rate_weight=self._rate_weight,
        )
        self._table_info_keys = (*(f"reward_{name}" for name in self._term_names), "is_success", *INFO_COLUMNS)
        self.dense_info_keys: tuple[str, ...] = (
            *self._table_info_keys,
            *NAV_INFO_COLUMNS,
            "position_ned_m",
            "degradation",
        )  # the step info keys present for every sub-env (all-True masks): the single env's step keys, batched
        self._dense_masks = {f"_{key}": self._all for key in self.dense_info_keys}
        # the step info keys present for some sub-envs only (with their ``_key`` masks), besides the final ones
        self.sparse_info_keys: tuple[str, ...] = ("termination_reason",)

    # ---------------------------------------------------------------------------------------------------------------

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-env (or those of ``options["reset_mask"]``); an int ``seed`` seeds sub-env i with seed+i."""
        with threads_for(self.num_envs):
            return self._reset(seed, options)

    def _reset(
        self, seed: int | list[int | None] | None, options: dict[str, Any] | None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        options = dict(options or {})
        mask = np.asarray(options.pop("reset_mask", self._all), dtype=np.bool_)
        if mask.shape != (self.num_envs,):
            raise ValueError(f"reset_mask must have shape ({self.num_envs},), got {mask.shape}")
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, int | np.integer):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed: expected {self.num_envs} seeds (one per sub-env), got {len(seeds)}")
        rows = np.flatnonzero(mask)
        self._reset_rows(rows, seeds, options)
        fill_observation_batch(self._est, self._cmd, self._integrals, self._prev_action, self._obs)
        return self._obs.copy(), {}

    def _reset_rows(self, rows: np.ndarray, seeds: list[int | None], options: dict[str, Any]) -> None:
        t = self.template
        spec = t._degradation_spec
        if "degradation" in options:
            spec = parse_degradation(options["degradation"], t.fin_names)
        task_options = {k: v for k, v in options.items() if k != "degradation"}
        positions, eulers, nus = [], [], []
        episode_rngs: list[np.random.Generator] = []
        degradations: list[ActiveDegradation] = []
        for v in rows.tolist():
            children = self._children[v]
            if seeds[v] is not None or children is None:
                rng, _ = seeding.np_random(seeds[v])
                children = self._children[v] = ChildGenerators(rng)
            # as FinUUVEnv.reset: the next rng.spawn(1)[0], one child per episode, drawn from in a fixed order
            episode_rng = children.next()
            deg = sample_degradation(spec, t.fin_names, episode_rng)
            degradations.append(deg)
            self._degradations[v] = deg
            initial = t._sample_task(episode_rng, dict(task_options))
            t._sync_commands()
            self._cmd[v] = t._cmd_row
            positions.append(initial.get("position_ned_m", (0.0, 0.0, 0.0)))
            eulers.append(initial.get("euler_rad", (0.0, 0.0, 0.0)))
            nus.append(initial.get("nu", (0.0,) * 6))
            episode_rngs.append(episode_rng)
        if rows.size == 0:
            return
        self._degradation_info.update(rows.tolist(), degradations)
        nominal = nominal_degradation(t.fin_names)
        if all(d is nominal for d in degradations):  # no degradation spec (the usual case): whole-row fills
            self._efficiency[rows], self._actuators[rows], self._delay[rows] = 1, 0, 0
            self.plant.set_modifiers(nominal.modifiers, indices=rows)
        else:
            self._efficiency[rows] = [d.efficiency for d in degradations]
            self._actuators[rows] = [actuator_table(d) for d in degradations]
            self._delay[rows] = [d.delay_cycles for d in degradations]
            self.plant.set_modifiers([d.modifiers for d in degradations], indices=rows)
        self.plant.reset(np.array(positions, float), np.array(eulers, float), np.array(nus, float), indices=rows)
        states = self.plant.states
        truth_rows_at_rest(rows, states, self.cycle_s, self._gravity, self._truth_obs, self._truth, self._est)
        if not self._truth_obs:
            scales = [d.sensor_noise_scale for d in degradations]
            self._ins.reset_rows(rows, episode_rngs, episode_rngs, scales, self.plant.states, self._est)
        self._queue[rows], self._queue_head[rows] = 0.0, 0
        self._prev_action[rows] = 0.0
        self._integrals[rows] = 0.0
        self._streak[rows] = 0
        self._steps[rows] = 0
        self._needs_reset[rows] = False

    # ---------------------------------------------------------------------------------------------------------------

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Advance every sub-env one fin cycle (actions (N, 3·n_fins), clipped to [−1, 1]; NaN/inf raises)."""
        with threads_for(self.num_envs):
            return self._step(actions)

    def _step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        next_step = self.autoreset_mode == AutoresetMode.NEXT_STEP
        outcomes, n_failed, n_done = self._advance(actions)
        rewards, terminated, truncated, success, columns = outcomes
        skip = self._skip
        info = self._step_info(success, columns, terminated & ~skip)
        if next_step and skip.any():
            rows = np.flatnonzero(skip)
            self._reset_rows(rows, [None] * self.num_envs, {})
            rewards[rows], terminated[rows], truncated[rows] = 0.0, False, False
            fill_observation_rows(rows, self._est, self._cmd, self._integrals, self._prev_action, self._obs)
        done = terminated | truncated
        if next_step:
            self._needs_reset = done
            return self._obs.copy(), rewards, terminated, truncated, info
        if n_done:
            rows, final_obs = self._reset_done(done)
            info["final_obs"] = np.full(self.num_envs, None, dtype=object)
            info["_final_obs"] = done.copy()
            for v, row in zip(rows.tolist(), final_obs, strict=True):
                info["final_obs"][v] = row
            info["final_info"] = {k: val for k, val in info.items() if not k.startswith(("final", "_final"))}
            info["_final_info"] = done.copy()
        return self._obs.copy(), rewards, terminated, truncated, info

    def _advance(self, actions: np.ndarray) -> tuple[tuple[np.ndarray, ...], int, int]:
        """Advance every sub-env one fin cycle (``_step`` without the info and the resets; ``SAME_STEP`` has none).

        One compiled call (``vector_fused.cycle_batch``): per block of vehicles, the commands, the plant cycle, the
        true rows, the INS (or the truth), the task's reward terms, the outcome and the observation.

        Returns:
            (rewards, terminated, truncated, success, ``INFO_COLUMNS``) of the step, the number of sub-envs that
            failed and the number whose episode ended. The reward terms are in ``self._terms``, the failure codes in
            ``self._failure``, the observations in ``self._obs``.
        """
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, got {a.shape}")
        a = np.ascontiguousarray(a)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._skip[:] = self._needs_reset  # the sub-envs this step resets instead of stepping (SAME_STEP: none)
        n = self.num_envs
        rewards, success = np.empty(n), np.empty(n, dtype=np.bool_)
        terminated, truncated = np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.bool_)
        columns = np.empty((n, len(INFO_COLUMNS)))
        outcomes = (rewards, terminated, truncated, success, columns)
        plant_args = self.plant.lane_arguments(self._thrust, self._lift, self._bias, self._efficiency)
        post = self._post_plant()
        n_failed, n_done = cycle_batch(
            a, self._commands, plant_args, outcomes,
            post.plant, post.sensors, post.ekf, post.fin_model, post.dead_reckoning, post.task, self._lane_scratch,
        )  # fmt: skip
        if n_failed < 0:  # a non-finite action, found before anything moved
            self._raise_non_finite(a, n_done)
        return outcomes, n_failed, n_done

    def _raise_non_finite(self, a: np.ndarray, row: int) -> None:
        """Raise the ``ValueError`` naming the first non-finite entry of action row ``row``."""
        check_action_finite(a[row], int(np.flatnonzero(~np.isfinite(a[row]))[0]))

    def _reset_done(self, done: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``SAME_STEP``: reset the sub-envs whose episode ended; returns their rows and their last observations."""
        rows = np.flatnonzero(done)
        final_obs = self._obs[rows]
        self._reset_rows(rows, [None] * self.num_envs, {})
        fill_observation_rows(rows, self._est, self._cmd, self._integrals, self._prev_action, self._obs)
        return rows, final_obs

    def _post_plant(self) -> PostPlant:
        """``post_plant_rows``'s groups (``post`` of the batch kernels), for this step.

        Every array is one the env owns and updates in place (the issued bias of the step is written into its
        buffer, the rows to skip are ``self._skip``), so the groups are built once and again only when the sensors'
        samples per cycle change (a reset).
        """
        ins = self._ins
        if self._post_args is None or self._post_args_samples != ins._n_samples:
            plant = self.plant
            rows = PlantRows(
                states=plant.states,
                record_x=plant.record_x,
                record_xdot=plant.record_xdot,
                time_s=plant.time_s,
                cycle_s=self.cycle_s,
                max_attitude_rad=self.template.max_attitude_rad,
                max_depth_m=self.template.max_depth_m,
                thrust=self._thrust,
                lift=self._lift,
                issued_bias=self._issued_bias,
                gravity=self._gravity,
                truth_obs=self._truth_obs,
            )
            self._post_args, self._post_args_samples = PostPlant(rows, *ins.rows(), self._task_rows), ins._n_samples
        return self._post_args

    def _step_info(self, success: np.ndarray, columns: np.ndarray, terminated: np.ndarray) -> dict[str, Any]:
        """The step's info: the single env's step keys as arrays over sub-envs, with ``_key`` masks.

        The keys with all-True masks are ``dense_info_keys``, in that order; ``termination_reason`` (a failure's
        name or ``"success"``) is there for the sub-envs that ``terminated`` (``vector_info``).
        """
        info = dict(zip(self._table_info_keys, (*self._terms.copy().T, success, *columns.T), strict=True))
        info.update(zip(NAV_INFO_COLUMNS, nav_info_columns(self._truth, self._est).T, strict=True))
        info["position_ned_m"] = position_columns(self._truth)
        info["degradation"] = self._degradation_info.batched()
        info.update(self._dense_masks)
        reasons = termination_reasons(self._failure, terminated)
        if reasons is not None:
            info["termination_reason"], info["_termination_reason"] = reasons
        return info

    def degradation(self, index: int) -> dict[str, Any]:
        """Sub-env ``index``'s degradation this episode, as a single env's ``info["degradation"]`` reports it."""
        return self._degradation_info.row(index)

    def set_degradation(self, degradation: Any) -> None:
        """Replace the degradation spec of every sub-env for all following episodes."""
        self.template.set_degradation(degradation)

    def close_extras(self, **kwargs: Any) -> None:
        """Release the template env."""
        self.template.close()


def _task_class(task: type[FinUUVEnv] | str) -> type[FinUUVEnv]:
    if isinstance(task, str):
        creator = gym.envs.registration.load_env_creator(gym.spec(task).entry_point)  # type: ignore[arg-type]
        if not (isinstance(creator, type) and issubclass(creator, FinUUVEnv)):
            raise ConfigError(f"task = {task!r} is not a FinUUV env")
        return creator  # type: ignore[return-value]
    if isinstance(task, type) and issubclass(task, FinUUVEnv):
        return task
    raise ConfigError(f"task = {task!r}: pass a FinUUV env class or ID")


def _native_or_sync(env_id: str, task: type[FinUUVEnv], num_envs: int, **kwargs: Any) -> VectorEnv:
    """The native vector env of ``env_id``; for a configuration it does not run, one warning and a ``SyncVectorEnv``."""
    try:
        return FinUUVVectorEnv(task, num_envs=num_envs, **kwargs)
    except NativeUnsupported as error:
        warnings.warn(f"{error}; gym.make_vec returns a SyncVectorEnv of {env_id} envs instead", stacklevel=3)
    autoreset = AutoresetMode(kwargs.pop("autoreset_mode", AutoresetMode.NEXT_STEP))
    return gym.make_vec(
        env_id, num_envs=num_envs, vectorization_mode="sync", vector_kwargs={"autoreset_mode": autoreset}, **kwargs
    )


def make_straight(num_envs: int = 1, **kwargs: Any) -> VectorEnv:
    """``vector_entry_point`` of FinUUV-Straight-v0."""
    from fin_env.envs.straight import StraightEnv

    return _native_or_sync("FinUUV-Straight-v0", StraightEnv, num_envs, **kwargs)


def make_turn(num_envs: int = 1, **kwargs: Any) -> VectorEnv:
    """``vector_entry_point`` of FinUUV-Turn-v0."""
    from fin_env.envs.turn import TurnEnv

    return _native_or_sync("FinUUV-Turn-v0", TurnEnv, num_envs, **kwargs)


def make_climb(num_envs: int = 1, **kwargs: Any) -> VectorEnv:
    """``vector_entry_point`` of FinUUV-Climb-v0."""
    from fin_env.envs.climb import ClimbEnv

    return _native_or_sync("FinUUV-Climb-v0", ClimbEnv, num_envs, **kwargs)
