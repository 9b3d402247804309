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
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from fin_env._compile import borrow, jit, max_threads, prange, retain, row_view, thread_id, threads_for
from fin_env.config import ConfigError
from fin_env.degradation import ActiveDegradation, nominal_degradation, parse_degradation, sample_degradation
from fin_env.dynamics.batch import BatchPlant
from fin_env.dynamics.lanes import LANES, lane_block, lane_record_rows, lane_record_shape, n_lane_blocks
from fin_env.envs.base import FinUUVEnv, split_command
from fin_env.envs.rewards import action_rate
from fin_env.envs.rows import (
    CMD_HEADING,
    CMD_SPEED,
    N_CMD,
    N_NAV,
    NAV_HEADING,
    NAV_PITCH,
    NAV_ROLL,
    NAV_SPEED,
    fill_observation_batch,
    fill_observation_into,
    fill_observation_rows,
    integrate_errors,
    mean_specific_force,
    physical_failure,
    truth_row,
    wrap,
)
from fin_env.envs.spaces import Obs, check_action_finite, clip_action
from fin_env.envs.task_kernels import task_step_batch, task_step_row
from fin_env.envs.vector_info import (
    NAV_INFO_COLUMNS,
    DegradationInfo,
    nav_info_columns,
    position_columns,
    termination_reasons,
)
from fin_env.seeding import ChildGenerators
from fin_env.sensing.attitude_batch import attitude_row
from fin_env.sensing.ins_batch import FIN_MODEL_SUBSTEPS, BatchInertialNavigation, navigation_row, supports
from fin_env.sensing.navigation import fin_model_speed_row
from fin_env.sensing.suite import N_TRUTH, lane_substep_truth, sense_row, sense_scratch, sense_truth_row

__all__ = ["FinUUVVectorEnv", "command_row", "make_climb", "make_straight", "make_turn"]


@jit
def _command_row(
    v: int,
    actions: np.ndarray,
    applied: np.ndarray,
    command: np.ndarray,
    stuck: np.ndarray,
    stuck_action: np.ndarray,
    bias_limit_rad: float,
    bias_offset_rad: np.ndarray,
    thrust: np.ndarray,
    lift: np.ndarray,
    bias_rad: np.ndarray,
) -> int:
    """Row v: clip the action into ``applied``, apply stuck fins into ``command``, split that into fin commands.

    Returns the index of the action's first non-finite entry, or −1.
    """
    bad = clip_action(row_view(actions, v), row_view(applied, v))
    for i in range(applied.shape[1]):
        command[v, i] = applied[v, i]
    for f in range(thrust.shape[1]):
        if stuck[v, f]:
            for k in range(3):
                command[v, 3 * f + k] = stuck_action[v, f, k]
    split_command(
        row_view(command, v),
        bias_limit_rad,
        row_view(bias_offset_rad, v),
        row_view(thrust, v),
        row_view(lift, v),
        row_view(bias_rad, v),
    )
    return bad


command_row = _command_row  # the actuator path of one row, public for planners that model the actuators (baselines)


@jit
def _commands_batch(actions: np.ndarray, bad: np.ndarray, commands: tuple[Any, ...]) -> int:
    """``_command_row`` of every vehicle (``commands`` as for ``_cycle_batch``; only its fin-command arrays are used).

    ``bad[v]`` is the first non-finite index of row v's action, or −1. Returns the first row with one, or −1.
    """
    first_bad = -1
    for v in range(actions.shape[0]):
        bad[v] = _command_row(v, actions, *commands[1:10])
        if bad[v] >= 0 and first_bad < 0:
            first_bad = v
    return first_bad


@jit
def _command_rows(v_start: int, v_stop: int, actions: np.ndarray, commands: tuple[Any, ...]) -> None:
    """The fused kernel's start of the step for vehicles ``v_start`` … ``v_stop − 1``.

    Counts the step, advances the clock and turns each action into its fin commands (``commands`` as for
    ``_cycle_batch``). With ``commands[0]`` (``with_commands``) each row's action becomes its fin commands
    (``_command_row``); without (a delayed command, split beforehand) only the issued bias is written.
    """
    with_commands, applied, command, stuck, stuck_action, bias_limit_rad, bias_offset_rad = commands[:7]
    thrust, lift, bias_rad, issued_bias, steps, time_s, cycle_s = commands[7:]
    for v in range(v_start, v_stop):  # the tuple unpacked once, not per row (see _outcome_rows)
        steps[v] += 1
        time_s[v] += cycle_s  # the clock first: dead reckoning reads the cycle-end time
        if with_commands:
            _command_row(
                v,
                actions,
                applied,
                command,
                stuck,
                stuck_action,
                bias_limit_rad,
                bias_offset_rad,
                thrust,
                lift,
                bias_rad,
            )
        for f in range(issued_bias.shape[1]):
            issued_bias[v, f] = command[v, 3 * f + 2] * bias_limit_rad


@jit
def _first_non_finite_row(actions: np.ndarray) -> int:
    """The first row of ``actions`` with a NaN or infinite entry, or −1."""
    for v in range(actions.shape[0]):
        for i in range(actions.shape[1]):
            if not np.isfinite(actions[v, i]):
                return v
    return -1


@jit
def _truth_rows_at_rest(
    rows: np.ndarray,
    states: np.ndarray,
    cycle_s: float,
    gravity: float,
    truth_obs: bool,
    truth: np.ndarray,
    est: np.ndarray,
) -> None:
    """The true navigation rows of freshly reset vehicles (a record of one substep at the state, at rest).

    With ``truth_obs`` (no INS) the specific force is added and the row is also the estimate.
    """
    held = np.empty((1, states.shape[1]))
    zeros = np.zeros((1, states.shape[1]))
    for v in rows:
        held[0, :] = states[v]
        truth_row(states[v], held, cycle_s, truth[v])
        if truth_obs:
            mean_specific_force(held, zeros, gravity, truth[v])
            est[v, :] = truth[v]


@jit(parallel=True)
def _after_plant_batch(
    states: np.ndarray,
    record_x: np.ndarray,
    record_xdot: np.ndarray,
    cycle_s: float,
    gravity: float,
    with_accel: bool,
    max_attitude_rad: float,
    max_depth_m: float,
    truth: np.ndarray,
    failure: np.ndarray,
) -> None:
    """True navigation rows (specific force only when the observation is the truth) and failure codes."""
    for v in prange(states.shape[0]):
        truth_row(states[v], record_x[v], cycle_s, truth[v])
        if with_accel:
            mean_specific_force(record_x[v], record_xdot[v], gravity, truth[v])
        failure[v] = physical_failure(states[v], truth[v], max_attitude_rad, max_depth_m)


@jit
def _integrate_errors_batch(
    est: np.ndarray, cmd: np.ndarray, decay: float, cycle_s: float, active: np.ndarray, integrals: np.ndarray
) -> None:
    for v in range(est.shape[0]):
        if active[v]:
            integrate_errors(est[v], cmd[v], decay, cycle_s, integrals[v])


@jit
def _post_plant_rows(
    v_start: int,
    v_stop: int,
    outcomes: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    states: np.ndarray,
    record_x: np.ndarray,
    record_xdot: np.ndarray,
    lane_record: np.ndarray,
    substep_truth: np.ndarray,
    cycle_s: float,
    max_attitude_rad: float,
    max_depth_m: float,
    skip: np.ndarray,
    time_s: np.ndarray,
    thrust: np.ndarray,
    lift: np.ndarray,
    issued_bias: np.ndarray,
    sensor_params: np.ndarray,
    sensor_state: np.ndarray,
    keys: np.ndarray,
    aggregates: np.ndarray,
    noise_params: np.ndarray,
    n_samples: int,
    alignment: int,
    x: np.ndarray,
    p: np.ndarray,
    prev_half: np.ndarray,
    cycles: np.ndarray,
    attitude: np.ndarray,
    covariance: np.ndarray,
    library: np.ndarray,
    composition: int,
    speed_grid: np.ndarray,
    surge_mass_kg: float,
    x_u: float,
    x_uu: float,
    ones: np.ndarray,
    speed: np.ndarray,
    raw_attitude: bool,
    dr: np.ndarray,
    fix_noise: np.ndarray,
    fix_count: np.ndarray,
    depth_prev: np.ndarray,
    position: np.ndarray,
    variance: np.ndarray,
    next_fix_s: np.ndarray,
    task: int,
    applied: np.ndarray,
    weights: np.ndarray,
    decay: float,
    cmd: np.ndarray,
    truth: np.ndarray,
    failure: np.ndarray,
    est: np.ndarray,
    streak: np.ndarray,
    terms: np.ndarray,
    integrals: np.ndarray,
    obs: np.ndarray,
    steps: np.ndarray,
    success_window: int,
    terminate_on_success: bool,
    max_episode_steps: int,
    rate_weight: float,
    prev_action: np.ndarray,
) -> tuple[int, int]:
    """Everything after the plant for vehicles ``v_start`` … ``v_stop − 1`` (the rest: the step's arrays).

    ``record_x`` and ``record_xdot`` are these rows' substep records (row 0 is vehicle ``v_start``): slices of the
    plant's, or in the fused kernel the views ``lanes.lane_record_rows`` of the block's ``lane_record``, from which
    the sensors' substep truth is computed for the whole block at once (``suite.lane_substep_truth``) into
    ``substep_truth`` (``LANES``, n_sub, ``N_TRUTH``); an empty ``lane_record`` (shape (0, 0, 0)): each vehicle's
    sensors compute theirs from its record.

    Per vehicle: the true row and failure code; unless it failed or is about to be reset (``skip``): sensors,
    attitude EKF, fin-model speed and dead reckoning into its estimate row, the task's reward terms and streak, and
    the error integrals; then its reward, flags and info columns (``_outcome_rows`` into ``outcomes`` = this step's
    rewards, terminated, truncated, success and ``INFO_COLUMNS`` arrays), ``applied`` as its previous action, and
    its observation. The row kernels of the staged path (and of the single env), in the same order. One call per
    block of vehicles, so the per-vehicle loop has no call boundary (numba prunes the array reference counting).

    Returns:
        (vehicles that failed, vehicles whose episode ended) among the rows.
    """
    scoring = (
        truth,
        est,
        cmd,
        terms,
        failure,
        streak,
        steps,
        skip,
        success_window,
        terminate_on_success,
        max_episode_steps,
        cycle_s,
        applied,
        prev_action,
        rate_weight,
    )
    # scratch, passed to the per-vehicle calls as borrowed views (``_compile.borrow``; released by ``retain`` below)
    truth_own, buf_own, scratch_own = sense_scratch(record_x.shape[1], n_samples)
    obs_own, weights_own, total_own = np.empty(obs.shape[1]), np.empty(library.shape[0]), np.empty(library.shape[1])
    truth_buf, buf, scratch = borrow(truth_own), borrow(buf_own), borrow(scratch_own)
    obs_buf, weights_buf, total_x = borrow(obs_own), borrow(weights_own), borrow(total_own)
    from_lanes = lane_record.shape[0] > 0
    if from_lanes:
        lane_substep_truth(lane_record, v_start, v_stop - v_start, sensor_params, substep_truth)
    _, terminated, truncated, _, _ = outcomes
    n_failed = 0
    n_done = 0
    for v in range(v_start, v_stop):
        # the rows as views that are not reference-counted (``_compile.row_view``; see lanes._lane_derivative)
        state_v, truth_v, agg_v = row_view(states, v), row_view(truth, v), row_view(aggregates, v)
        attitude_v, est_v, cmd_v = row_view(attitude, v), row_view(est, v), row_view(cmd, v)
        applied_v, integrals_v = row_view(applied, v), row_view(integrals, v)
        rec_v = row_view(record_x, v - v_start)
        truth_row(state_v, rec_v, cycle_s, truth_v)
        failure[v] = physical_failure(state_v, truth_v, max_attitude_rad, max_depth_m)
        if failure[v] == 0 and not skip[v]:
            if from_lanes:
                sense_truth_row(
                    rec_v,
                    row_view(substep_truth, v - v_start),
                    row_view(sensor_params, v),
                    row_view(sensor_state, v),
                    row_view(keys, v),
                    buf,
                    scratch,
                    agg_v,
                )
            else:
                sense_row(
                    rec_v,
                    row_view(record_xdot, v - v_start),
                    row_view(sensor_params, v),
                    row_view(sensor_state, v),
                    row_view(keys, v),
                    truth_buf,
                    buf,
                    scratch,
                    agg_v,
                )
            attitude_row(
                agg_v,
                row_view(noise_params, v),
                n_samples,
                cycle_s,
                alignment,
                cycles[v] == 0,
                row_view(x, v),
                row_view(p, v),
                row_view(prev_half, v),
                attitude_v,
                row_view(covariance, v),
            )
            cycles[v] += 1
            end, mean = fin_model_speed_row(
                library,
                row_view(thrust, v),
                row_view(lift, v),
                row_view(issued_bias, v),
                row_view(ones, v),
                composition,
                speed_grid,
                cycle_s,
                FIN_MODEL_SUBSTEPS,
                surge_mass_kg,
                x_u,
                x_uu,
                speed[v],
                weights_buf,
                total_x,
            )
            speed[v] = end
            navigation_row(
                agg_v,
                attitude_v,
                raw_attitude,
                mean,
                cycle_s,
                False,
                dr,
                time_s[v],
                state_v,
                fix_noise,
                fix_count,
                depth_prev,
                position,
                variance,
                next_fix_s,
                v,
                est_v,
            )
            streak[v] = task_step_row(task, truth_v, cmd_v, applied_v, weights, streak[v], row_view(terms, v))
            integrate_errors(est_v, cmd_v, decay, cycle_s, integrals_v)
        else:
            for k in range(terms.shape[1]):
                terms[v, k] = 0.0
    _outcome_rows(v_start, v_stop, scoring, outcomes)
    for v in range(v_start, v_stop):
        applied_v, est_v = row_view(applied, v), row_view(est, v)
        cmd_v, integrals_v = row_view(cmd, v), row_view(integrals, v)
        for i in range(applied.shape[1]):
            prev_action[v, i] = applied[v, i]
        fill_observation_into(est_v, cmd_v, integrals_v, applied_v, obs_buf, row_view(obs, v))
        n_failed += failure[v] != 0
        n_done += terminated[v] or truncated[v]
    retain(truth_own, buf_own, scratch_own, obs_own, weights_own, total_own)
    return n_failed, n_done


@jit(parallel=True)
def _post_plant_batch(outcomes: tuple[Any, ...], post: tuple[Any, ...]) -> tuple[int, int]:
    """``_post_plant_rows`` over every vehicle, in chunks, in one parallel loop (one thread wake-up).

    ``outcomes`` and ``post`` are ``_post_plant_rows``'s arguments after the vehicle range (``post`` is
    ``FinUUVVectorEnv._post_plant_arguments``). The truth observation and the per-vehicle INS take the staged path.
    """
    n_veh = post[0].shape[0]
    n_failed = 0
    n_done = 0
    for chunk in prange((n_veh + _CHUNK - 1) // _CHUNK):
        v0, v1 = chunk * _CHUNK, min(n_veh, (chunk + 1) * _CHUNK)
        per_vehicle = np.empty((0, 0, 0))  # no lane record: the sensors take their truth from the plant's record
        failed, done = _post_plant_rows(
            v0, v1, outcomes, post[0], post[1][v0:v1], post[2][v0:v1], per_vehicle, per_vehicle, *post[3:]
        )
        n_failed += failed
        n_done += done
    return n_failed, n_done


@jit(parallel=True)
def _cycle_batch(
    actions: np.ndarray,
    commands: tuple[Any, ...],
    plant: tuple[Any, ...],
    outcomes: tuple[Any, ...],
    post: tuple[Any, ...],
    scratch: tuple[np.ndarray, np.ndarray],
) -> tuple[int, int]:
    """Each block's commands, plant cycle and ``_post_plant_rows`` in one parallel loop, the record in cache.

    ``commands`` = (with_commands, applied, command, stuck, stuck_action, bias_limit_rad, bias_offset_rad, thrust,
    lift, bias_rad, issued_bias, steps, time_s, cycle_s): each row's step count and clock (the plant's ``time_s``)
    advance and its action becomes its fin commands (``_command_rows``); ``plant`` is ``lanes.lane_cycles``'s
    arguments (``BatchPlant.lane_arguments``, whose command arrays are ``commands``' thrust, lift and bias),
    ``outcomes`` and ``post`` as for ``_post_plant_batch``. Each block of ``lanes.LANES`` vehicles is commanded,
    integrated (``lanes.lane_block``) and then sensed, filtered and scored while its substep record is still in
    cache. The record stays in the block's lane layout (``lanes.new_lane_record``): the plant's ``record_x`` and
    ``record_xdot`` are not written by this kernel. ``scratch`` (``lane_scratch``) holds each thread's lane record
    and substep truth.

    Returns:
        (vehicles that failed, vehicles whose episode ended); or (−1, row) and nothing changed when that row of
        ``actions`` has a NaN or infinite entry.
    """
    bad = _first_non_finite_row(actions)
    if bad >= 0:
        return -1, bad
    n_veh = post[0].shape[0]
    n_failed = 0
    n_done = 0
    for b in prange(n_lane_blocks(n_veh)):
        _command_rows(b * LANES, min(n_veh, (b + 1) * LANES), actions, commands)
        t = thread_id()
        lane_record = scratch[0][t]
        v0, n_valid = lane_block(b, plant, lane_record)
        record_x, record_xdot = lane_record_rows(lane_record)
        failed, done = _post_plant_rows(
            v0, v0 + n_valid, outcomes, post[0], record_x, record_xdot, lane_record, scratch[1][t], *post[3:]
        )
        n_failed += failed
        n_done += done
    return n_failed, n_done


def _lane_scratch(n_sub: int) -> tuple[np.ndarray, np.ndarray]:
    """``_cycle_batch``'s work arrays, one per thread of numba's pool: a lane record and a substep truth.

    The lane record as ``lanes.new_lane_record``, the substep truth (``LANES``, n_sub, ``N_TRUTH``). Allocated once
    per env: allocating these 180 KiB per block and step made glibc return and re-fault the memory (the kernel at 8
    envs 107 against 97 µs a step with ``MALLOC_TRIM_THRESHOLD_`` raised, one process).
    """
    n = max_threads()
    return np.empty((n, *lane_record_shape(n_sub))), np.empty((n, LANES, n_sub, N_TRUTH))


_CHUNK = 16  # vehicles per parallel task (one scratch allocation each)

INFO_COLUMNS = (
    "time_s",
    "heading_error_deg",
    "speed_error_mps",
    "true_roll_deg",
    "true_pitch_deg",
    "attitude_error_deg",
)


@jit
def _outcome_rows(v_start: int, v_stop: int, scoring: tuple[Any, ...], outcomes: tuple[np.ndarray, ...]) -> None:
    """Each vehicle's reward, flags and ``INFO_COLUMNS`` after a step (a single env's ``step`` return).

    Vehicles ``v_start`` … ``v_stop − 1``.

    ``scoring`` = (truth, est, cmd, terms, failure, streak, steps, skip, success_window, terminate_on_success,
    max_episode_steps, cycle_s, applied, prev_action, rate_weight): the step's rows, counters and settings.
    ``outcomes`` = (rewards, terminated, truncated, success, info) receive the rows. The last reward term is the
    shared ``action_rate`` (weight ``rate_weight``; zero for a failed or skipped vehicle, as the task's terms are),
    from ``applied`` and the previous action ``prev_action``. The tuples are unpacked once per call: unpacking
    references each array (two atomic reference-count updates each, see ``lanes._lane_derivative``).
    """
    (
        truth,
        est,
        cmd,
        terms,
        failure,
        streak,
        steps,
        skip,
        success_window,
        terminate_on_success,
        max_episode_steps,
        cycle_s,
        applied,
        prev_action,
        rate_weight,
    ) = scoring
    rewards, terminated, truncated, success, info = outcomes
    deg = 180.0 / math.pi
    last = terms.shape[1] - 1
    for v in range(v_start, v_stop):
        failed = failure[v] > 0
        if failed or skip[v]:
            terms[v, last] = 0.0
        else:
            terms[v, last] = -rate_weight * action_rate(row_view(applied, v), row_view(prev_action, v))
        success[v] = streak[v] >= success_window and not failed and not skip[v]
        terminated[v] = failed or (success[v] and terminate_on_success)
        truncated[v] = steps[v] >= max_episode_steps
        total = 0.0
        for k in range(terms.shape[1]):
            total += terms[v, k]
        rewards[v] = total - (10.0 if failed else 0.0)
        info[v, 0] = steps[v] * cycle_s
        info[v, 1] = deg * wrap(cmd[v, CMD_HEADING] - truth[v, NAV_HEADING])
        info[v, 2] = cmd[v, CMD_SPEED] - truth[v, NAV_SPEED]
        info[v, 3] = deg * truth[v, NAV_ROLL]
        info[v, 4] = deg * truth[v, NAV_PITCH]
        info[v, 5] = deg * math.hypot(est[v, NAV_ROLL] - truth[v, NAV_ROLL], est[v, NAV_PITCH] - truth[v, NAV_PITCH])


@jit
def _outcomes_batch(scoring: tuple[Any, ...], outcomes: tuple[np.ndarray, ...]) -> None:
    """``_outcome_rows`` of every vehicle (the staged path; the batched INS kernels do it per block)."""
    _outcome_rows(0, outcomes[0].shape[0], scoring, outcomes)


class _RowPlant:
    """The view of row ``v`` of a ``BatchPlant`` that ``InertialNavigation`` reads (state, record, time)."""

    def __init__(self, plant: BatchPlant) -> None:
        self._plant = plant
        self.n_sub = plant.n_sub
        self.cycle_s = plant.cycle_s
        self.row = 0

    @property
    def state(self) -> np.ndarray:
        return self._plant.states[self.row]

    @property
    def record_x(self) -> np.ndarray:
        return self._plant.record_x[self.row]

    @property
    def record_xdot(self) -> np.ndarray:
        return self._plant.record_xdot[self.row]

    @property
    def time_s(self) -> float:
        return float(self._plant.time_s[self.row])

    @property
    def position_ned_m(self) -> np.ndarray:
        return self._plant.states[self.row, 0:3].copy()


class _LoopINS:
    """The onboard INS of every vehicle as N ``InertialNavigation`` objects (the path for any INS configuration)."""

    def __init__(self, template: FinUUVEnv, plant: BatchPlant) -> None:
        from fin_env.sensing.ins import InertialNavigation

        self._view = _RowPlant(plant)
        raw = template.obs_mode == "raw_sensors"
        self._ins = [
            InertialNavigation(template.vehicle, template._ins.config, raw_attitude=raw)
            for _ in range(plant.n_vehicles)
        ]

    def reset_rows(
        self, rows: np.ndarray, sensor_rngs: Any, fix_rngs: Any, noise_scales: Any, states: np.ndarray, est: np.ndarray
    ) -> None:
        for v, sensor_rng, fix_rng, scale in zip(rows.tolist(), sensor_rngs, fix_rngs, noise_scales, strict=True):
            self._view.row = v
            self._ins[v].reset_row(self._view, sensor_rng, fix_rng, scale, est[v])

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
        est: np.ndarray,
    ) -> None:
        for v in np.flatnonzero(active):
            self._view.row = int(v)
            self._ins[v].update_row(self._view, thrust[v], lift[v], issued_bias_rad[v], est[v])  # type: ignore[arg-type]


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
        self._ins: _LoopINS | BatchInertialNavigation | None = None
        if t.obs_mode != "truth":
            config = t._ins.config
            raw = t.obs_mode == "raw_sensors"
            batched = supports(config)
            self._ins = (
                BatchInertialNavigation(t.vehicle, config, n, raw, max_cycles=self.max_episode_steps)
                if batched
                else _LoopINS(t, self.plant)
            )
        self._term_names = t._term_names
        self._weights = t._weights.copy()
        assert self._term_names[-1] == "action_rate"  # the shared term _outcomes_batch computes
        self._rate_weight = float(t.reward_weights["action_rate"])
        self._error_decay = t._error_decay
        self._truth = np.zeros((n, N_NAV))
        self._est = np.zeros((n, N_NAV))
        self._cmd = np.zeros((n, N_CMD))
        self._integrals = np.zeros((n, 2))
        self._applied = np.zeros((n, 3 * nf))
        self._command = np.zeros((n, 3 * nf))
        self._has_delay = False
        self._prev_action = np.zeros((n, 3 * nf))
        self._bad = np.zeros(n, dtype=np.int64)
        self._thrust, self._lift, self._bias = np.zeros((n, nf)), np.zeros((n, nf)), np.zeros((n, nf))
        self._efficiency = np.ones((n, nf))
        self._stuck = np.zeros((n, nf), dtype=np.bool_)
        self._stuck_action = np.zeros((n, nf, 3))
        self._bias_offset = np.zeros((n, nf))
        self._delay: list[deque[np.ndarray] | None] = [None] * n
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
        self._post_args: tuple[Any, ...] | None = None
        self._post_args_samples = -1
        self._lane_scratch = _lane_scratch(self.plant.n_sub)  # _cycle_batch's per-thread work arrays
        self._commands = (  # _cycle_batch's command arguments (the actions' fin commands and issued bias)
            True,
            self._applied,
            self._command,
            self._stuck,
            self._stuck_action,
            float(t.bias_limit_rad),
            self._bias_offset,
            self._thrust,
            self._lift,
            self._bias,
            self._issued_bias,
            self._steps,
            self.plant.time_s,
            float(self.cycle_s),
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
            if deg.delay_cycles:
                self._delay[v] = deque(np.zeros(3 * self.n_fins) for _ in range(deg.delay_cycles))
                self._has_delay = True
            else:
                self._delay[v] = None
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
            self._efficiency[rows], self._stuck[rows], self._stuck_action[rows], self._bias_offset[rows] = 1, 0, 0, 0
            self.plant.set_modifiers(nominal.modifiers, indices=rows)
        else:
            self._efficiency[rows] = [d.efficiency for d in degradations]
            self._stuck[rows] = [d.stuck for d in degradations]
            self._stuck_action[rows] = [d.stuck_action for d in degradations]
            self._bias_offset[rows] = [d.bias_offset_rad for d in degradations]
            self.plant.set_modifiers([d.modifiers for d in degradations], indices=rows)
        self.plant.reset(np.array(positions, float), np.array(eulers, float), np.array(nus, float), indices=rows)
        _truth_rows_at_rest(
            rows, self.plant.states, self.cycle_s, self._gravity, self._ins is None, self._truth, self._est
        )
        if self._ins is not None:
            scales = [d.sensor_noise_scale for d in degradations]
            self._ins.reset_rows(rows, episode_rngs, episode_rngs, scales, self.plant.states, self._est)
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

        Returns:
            (rewards, terminated, truncated, success, ``INFO_COLUMNS``) of the step, the number of sub-envs that
            failed and the number whose episode ended. The reward terms are in ``self._terms``, the failure codes in
            ``self._failure``, the observations in ``self._obs``.
        """
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, got {a.shape}")
        a = np.ascontiguousarray(a)
        fused = isinstance(self._ins, BatchInertialNavigation) and self.num_envs > 1
        command = self._command
        if not fused or self._has_delay:
            first_bad = _commands_batch(a, self._bad, self._commands)
            if first_bad >= 0:
                check_action_finite(a[first_bad], int(self._bad[first_bad]))
            if self._has_delay:
                command = self._delayed_commands()
        skip = self._skip  # NEXT_STEP: the sub-envs this step resets instead of stepping (SAME_STEP: none, ever)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            skip[:] = self._needs_reset
        n = self.num_envs
        rewards, success = np.empty(n), np.empty(n, dtype=np.bool_)
        terminated, truncated = np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.bool_)
        columns = np.empty((n, len(INFO_COLUMNS)))
        outcomes = (rewards, terminated, truncated, success, columns)
        # the batched INS kernels also score each vehicle, take its action as the previous one and fill its
        # observation; the staged path does those three below
        if fused:
            # commands, plant and everything after it in one parallel loop over blocks of vehicles (the record in cache)
            commands = self._commands
            if self._has_delay:  # split beforehand: the kernel only writes the issued bias of the delayed command
                commands = (False, *commands[1:2], command, *commands[3:])
            plant_args = self.plant.lane_arguments(self._thrust, self._lift, self._bias, self._efficiency)
            post = self._post_plant_arguments()
            n_failed, n_done = _cycle_batch(a, commands, plant_args, outcomes, post, self._lane_scratch)
            if n_failed < 0:  # a non-finite action, found before anything moved
                self._raise_non_finite(a, n_done)
            return outcomes, n_failed, n_done
        self._steps += 1
        np.multiply(command[:, 2::3], self.template.bias_limit_rad, out=self._issued_bias)
        self.plant.step_cycle(self._thrust, self._lift, self._bias, self._efficiency)
        if isinstance(self._ins, BatchInertialNavigation):
            n_failed, n_done = _post_plant_batch(outcomes, self._post_plant_arguments())
            return outcomes, n_failed, n_done
        self._post_plant_staged(skip)
        n_failed, n_done = self._outcomes_staged(skip, outcomes)
        self._prev_action[:] = self._applied
        fill_observation_batch(self._est, self._cmd, self._integrals, self._prev_action, self._obs)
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

    def _outcomes_staged(self, skip: np.ndarray, outcomes: tuple[np.ndarray, ...]) -> tuple[int, int]:
        """The staged path's ``_outcome_rows`` of every vehicle; returns the numbers that failed and that are done."""
        scoring = (
            self._truth,
            self._est,
            self._cmd,
            self._terms,
            self._failure,
            self._streak,
            self._steps,
            skip,
            self.env_cls.success_window,
            self.env_cls.terminate_on_success,
            self.max_episode_steps,
            self.cycle_s,
            self._applied,
            self._prev_action,
            self._rate_weight,
        )
        _outcomes_batch(scoring, outcomes)
        _, terminated, truncated, _, _ = outcomes
        return int(np.count_nonzero(self._failure)), int(np.count_nonzero(terminated | truncated))

    def _post_plant_arguments(self) -> tuple[Any, ...]:
        """``_post_plant_rows``'s arguments after the vehicle range (``post`` of the batch kernels), for this step.

        Every array is one the env owns and updates in place (the issued bias of the step is written into its
        buffer, the rows to skip are ``self._skip``), so the tuple is built once and again only when the sensors'
        samples per cycle change (a reset).
        """
        ins = self._ins
        assert isinstance(ins, BatchInertialNavigation)
        if self._post_args is None or self._post_args_samples != ins._n_samples:
            self._post_args, self._post_args_samples = self._build_post_plant_arguments(ins), ins._n_samples
        return self._post_args

    def _build_post_plant_arguments(self, ins: BatchInertialNavigation) -> tuple[Any, ...]:
        skip, issued_bias = self._skip, self._issued_bias
        return (
            self.plant.states,
            self.plant.record_x,
            self.plant.record_xdot,
            self.cycle_s,
            self.template.max_attitude_rad,
            self.template.max_depth_m,
            skip,
            self.plant.time_s,
            self._thrust,
            self._lift,
            issued_bias,
            ins.sensor_params,
            ins.sensor_state,
            ins.keys,
            ins.aggregates,
            ins.noise_params,
            ins._n_samples,
            ins.alignment,
            ins.x,
            ins.p,
            ins.prev_half,
            ins.cycles,
            ins.attitude,
            ins.covariance,
            ins.library.tables,
            ins.composition,
            ins.library.speed_grid,
            ins.surge_mass_kg,
            ins.vehicle.damping.X_u,
            ins.vehicle.damping.X_uu,
            ins._ones,
            ins.speed,
            ins.raw_attitude,
            ins._dr,
            ins.fix_noise,
            ins.fix_count,
            ins.depth_prev,
            ins.position,
            ins.variance,
            ins.next_fix_s,
            self._task_code,
            self._applied,
            self._weights,
            self._error_decay,
            self._cmd,
            self._truth,
            self._failure,
            self._est,
            self._streak,
            self._terms,
            self._integrals,
            self._obs,
            self._steps,
            self.env_cls.success_window,
            self.env_cls.terminate_on_success,
            self.max_episode_steps,
            self._rate_weight,
            self._prev_action,
        )

    def _post_plant_staged(self, skip: np.ndarray) -> None:
        """The same stages as ``_post_plant_batch``, one batched call each (truth observation, per-vehicle INS)."""
        _after_plant_batch(
            self.plant.states,
            self.plant.record_x,
            self.plant.record_xdot,
            self.cycle_s,
            self._gravity,
            self._ins is None,
            self.template.max_attitude_rad,
            self.template.max_depth_m,
            self._truth,
            self._failure,
        )
        active = (self._failure == 0) & ~skip
        if self._ins is None:
            self._est[active] = self._truth[active]
        else:
            self._ins.update(
                active,
                self.plant.record_x,
                self.plant.record_xdot,
                self._thrust,
                self._lift,
                self._issued_bias,
                self.plant.time_s,
                self.plant.states,
                self._est,
            )
        task_step_batch(
            self._task_code, self._truth, self._cmd, self._applied, self._weights, active, self._streak, self._terms
        )
        _integrate_errors_batch(self._est, self._cmd, self._error_decay, self.cycle_s, active, self._integrals)

    def _delayed_commands(self) -> np.ndarray:
        command = self._command.copy()
        for v, queue in enumerate(self._delay):
            if queue is None:
                continue
            queue.append(command[v].copy())
            command[v] = queue.popleft()
            split_command(
                command[v],
                self.template.bias_limit_rad,
                self._bias_offset[v],
                self._thrust[v],
                self._lift[v],
                self._bias[v],
            )
        return command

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


def make_straight(num_envs: int = 1, **kwargs: Any) -> FinUUVVectorEnv:
    """``vector_entry_point`` of FinUUV-Straight-v0."""
    from fin_env.envs.straight import StraightEnv

    return FinUUVVectorEnv(StraightEnv, num_envs=num_envs, **kwargs)


def make_turn(num_envs: int = 1, **kwargs: Any) -> FinUUVVectorEnv:
    """``vector_entry_point`` of FinUUV-Turn-v0."""
    from fin_env.envs.turn import TurnEnv

    return FinUUVVectorEnv(TurnEnv, num_envs=num_envs, **kwargs)


def make_climb(num_envs: int = 1, **kwargs: Any) -> FinUUVVectorEnv:
    """``vector_entry_point`` of FinUUV-Climb-v0."""
    from fin_env.envs.climb import ClimbEnv

    return FinUUVVectorEnv(ClimbEnv, num_envs=num_envs, **kwargs)
