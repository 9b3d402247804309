"""The native vector env's fused step: per block of vehicles, commands, plant, INS and scoring in one parallel loop.

``post_plant_rows`` is everything after the plant for a range of vehicles (sensors, attitude EKF, fin-model speed,
dead reckoning, the task's reward terms, the error integrals, the outcome and the observation), with the single env's
row kernels in its order. ``cycle_batch`` (every native vector env, of any number of envs)
runs each ``lanes.LANES`` block's commands, plant cycle and ``post_plant_rows`` while its substep record is still in
cache, with per-thread work arrays from ``lane_scratch``: the vector env's one step path, for every observation mode.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from fin_env._compile import borrow, jit, max_threads, prange, retain, row_view, thread_id
from fin_env.dynamics.lanes import LANES, lane_block, lane_record_rows, lane_record_shape, n_lane_blocks
from fin_env.envs.rows import (
    fill_observation_into,
    integrate_errors,
    mean_specific_force,
    physical_failure,
    truth_row,
)
from fin_env.envs.task_kernels import task_step_row
from fin_env.envs.vector_commands import Actuation, command_rows, first_non_finite_row
from fin_env.envs.vector_outcomes import TaskRows, outcome_rows
from fin_env.sensing.attitude_batch import attitude_row
from fin_env.sensing.ins_batch import (
    FIN_MODEL_SUBSTEPS,
    AttitudeRows,
    FinModelRows,
    NavigationRows,
    SensorRows,
    navigation_row,
)
from fin_env.sensing.navigation import fin_model_speed_row
from fin_env.sensing.sensor_cycle import sense_row, sense_scratch, sense_truth_row
from fin_env.sensing.sensor_truth import N_TRUTH, lane_substep_truth

__all__ = ["PlantRows", "PostPlant", "cycle_batch", "lane_scratch", "post_plant_rows"]


class PlantRows(NamedTuple):
    """The plant side of N vehicles' step after the plant cycle: states, substep record, clock, limits, fin commands.

    ``thrust``, ``lift`` and ``issued_bias`` are the cycle's fin commands as dead reckoning's fin model takes them.
    ``truth_obs``: the observation is the truth (``obs_mode="truth"``): the true row gets its cycle-mean specific
    force (gravity ``gravity``) and is the estimate; no INS runs (its groups may then hold no vehicle).
    """

    states: np.ndarray
    record_x: np.ndarray
    record_xdot: np.ndarray
    time_s: np.ndarray
    cycle_s: float
    max_attitude_rad: float
    max_depth_m: float
    thrust: np.ndarray
    lift: np.ndarray
    issued_bias: np.ndarray
    gravity: float
    truth_obs: bool


class PostPlant(NamedTuple):
    """Everything after the plant, in named groups.

    The arguments ``post_plant_rows`` and ``cycle_batch`` end with, one by one: numba's
    parallel loops take flat groups, not a group of groups.
    """

    plant: PlantRows
    sensors: SensorRows
    ekf: AttitudeRows
    fin_model: FinModelRows
    dead_reckoning: NavigationRows
    task: TaskRows


@jit
def post_plant_rows(
    v_start: int,
    v_stop: int,
    outcomes: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    record_x: np.ndarray,
    record_xdot: np.ndarray,
    lane_record: np.ndarray,
    substep_truth: np.ndarray,
    plant: PlantRows,
    sensors: SensorRows,
    ekf: AttitudeRows,
    fin_model: FinModelRows,
    dead_reckoning: NavigationRows,
    rows: TaskRows,
) -> tuple[int, int]:
    """Everything after the plant for vehicles ``v_start`` … ``v_stop − 1`` (the groups of ``PostPlant``).

    ``record_x`` and ``record_xdot`` are these rows' substep records (row 0 is vehicle ``v_start``): slices of the
    plant's, or in the fused kernel the views ``lanes.lane_record_rows`` of the block's ``lane_record``, from which
    the sensors' substep truth is computed for the whole block at once (``suite.lane_substep_truth``) into
    ``substep_truth`` (``LANES``, n_sub, ``N_TRUTH``); an empty ``lane_record`` (shape (0, 0, 0)): each vehicle's
    sensors compute theirs from its record.

    Per vehicle: the true row and failure code; unless it failed or is about to be reset (``skip``): sensors,
    attitude EKF, fin-model speed and dead reckoning into its estimate row (with ``plant.truth_obs``: the true row,
    with its specific force, is the estimate), the task's reward terms and streak, and
    the error integrals; then its reward, flags and info columns (``outcome_rows`` into ``outcomes`` = this step's
    rewards, terminated, truncated, success and ``INFO_COLUMNS`` arrays), ``applied`` as its previous action, and
    its observation. The single env's row kernels, in its order. One call per
    block of vehicles, so the per-vehicle loop has no call boundary (numba prunes the array reference counting);
    the groups are unpacked once, before the loop (each unpacked array is one reference-count update).

    Returns:
        (vehicles that failed, vehicles whose episode ended) among the rows.
    """
    states, time_s, cycle_s = plant.states, plant.time_s, plant.cycle_s
    max_attitude_rad, max_depth_m = plant.max_attitude_rad, plant.max_depth_m
    thrust, lift, issued_bias = plant.thrust, plant.lift, plant.issued_bias
    gravity, truth_obs = plant.gravity, plant.truth_obs
    sensor_params, sensor_state, keys, aggregates = sensors
    noise_params, n_samples, alignment, x, p, prev_half, cycles, attitude, covariance = ekf
    library, composition, speed_grid, surge_mass_kg, x_u, x_uu, ones, speed = fin_model
    raw_attitude, dr, fix_noise, fix_count, depth_prev, position, variance, next_fix_s = dead_reckoning
    task, weights, decay, cmd, truth, failure, est = (
        rows.task, rows.weights, rows.decay, rows.cmd, rows.truth, rows.failure, rows.est,
    )  # fmt: skip
    streak, terms, integrals, obs, skip = rows.streak, rows.terms, rows.integrals, rows.obs, rows.skip
    applied, prev_action = rows.applied, rows.prev_action
    # scratch, passed to the per-vehicle calls as borrowed views (``_compile.borrow``; released by ``retain`` below)
    truth_own, buf_own, scratch_own = sense_scratch(record_x.shape[1], n_samples)
    obs_own, weights_own, total_own = np.empty(obs.shape[1]), np.empty(library.shape[0]), np.empty(library.shape[1])
    truth_buf, buf, scratch = borrow(truth_own), borrow(buf_own), borrow(scratch_own)
    obs_buf, weights_buf, total_x = borrow(obs_own), borrow(weights_own), borrow(total_own)
    from_lanes = lane_record.shape[0] > 0
    if from_lanes and not truth_obs:
        lane_substep_truth(lane_record, v_start, v_stop - v_start, sensor_params, substep_truth)
    _, terminated, truncated, _, _ = outcomes
    n_failed = 0
    n_done = 0
    for v in range(v_start, v_stop):
        # the rows as views that are not reference-counted (``_compile.row_view``; see lane_derivative.lane_derivative)
        state_v, truth_v, agg_v = row_view(states, v), row_view(truth, v), row_view(aggregates, v)
        attitude_v, est_v, cmd_v = row_view(attitude, v), row_view(est, v), row_view(cmd, v)
        applied_v, integrals_v = row_view(applied, v), row_view(integrals, v)
        rec_v = row_view(record_x, v - v_start)
        truth_row(state_v, rec_v, cycle_s, truth_v)
        if truth_obs:
            mean_specific_force(rec_v, row_view(record_xdot, v - v_start), gravity, truth_v)
        failure[v] = physical_failure(state_v, truth_v, max_attitude_rad, max_depth_m)
        active = failure[v] == 0 and not skip[v]
        if active and truth_obs:
            for i in range(est.shape[1]):
                est_v[i] = truth_v[i]
        elif active:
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
        if active:
            streak[v] = task_step_row(task, truth_v, cmd_v, applied_v, weights, streak[v], row_view(terms, v))
            integrate_errors(est_v, cmd_v, decay, cycle_s, integrals_v)
        else:
            for k in range(terms.shape[1]):
                terms[v, k] = 0.0
    outcome_rows(v_start, v_stop, rows, outcomes)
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
def cycle_batch(
    actions: np.ndarray,
    commands: Actuation,
    plant: tuple[Any, ...],
    outcomes: tuple[Any, ...],
    post_plant: PlantRows,
    sensors: SensorRows,
    ekf: AttitudeRows,
    fin_model: FinModelRows,
    dead_reckoning: NavigationRows,
    rows: TaskRows,
    scratch: tuple[np.ndarray, np.ndarray],
) -> tuple[int, int]:
    """Each block's commands, plant cycle and ``post_plant_rows`` in one parallel loop, the record in cache.

    ``commands``: each row's step count and clock (the plant's ``time_s``) advance and its action becomes its fin
    commands (``command_rows``: ``actuators.actuate``); ``plant`` is ``lanes.lane_cycles``'s arguments
    (``BatchPlant.lane_arguments``, whose command arrays are ``commands``' thrust, lift and bias); ``outcomes`` and
    the ``PostPlant`` groups (``post_plant``: its ``PlantRows``). Each block of
    ``lanes.LANES`` vehicles is commanded, integrated (``lanes.lane_block``) and then sensed, filtered and scored
    while its substep record is still in cache. The record stays in the block's lane layout
    (``lanes.new_lane_record``): the plant's ``record_x`` and ``record_xdot`` are not written by this kernel.
    ``scratch`` (``lane_scratch``) holds each thread's lane record and substep truth.

    Returns:
        (vehicles that failed, vehicles whose episode ended); or (−1, row) and nothing changed when that row of
        ``actions`` has a NaN or infinite entry.
    """
    bad = first_non_finite_row(actions)
    if bad >= 0:
        return -1, bad
    n_veh = actions.shape[0]
    n_failed = 0
    n_done = 0
    for b in prange(n_lane_blocks(n_veh)):
        command_rows(b * LANES, min(n_veh, (b + 1) * LANES), actions, commands)
        t = thread_id()
        lane_record = scratch[0][t]
        v0, n_valid = lane_block(b, plant, lane_record)
        record_x, record_xdot = lane_record_rows(lane_record)
        failed, done = post_plant_rows(
            v0, v0 + n_valid, outcomes, record_x, record_xdot, lane_record, scratch[1][t],
            post_plant, sensors, ekf, fin_model, dead_reckoning, rows,
        )  # fmt: skip
        n_failed += failed
        n_done += done
    return n_failed, n_done


def lane_scratch(n_sub: int) -> tuple[np.ndarray, np.ndarray]:
    """``cycle_batch``'s work arrays, one per thread of numba's pool: a lane record and a substep truth.

    The lane record as ``lanes.new_lane_record``, the substep truth (``LANES``, n_sub, ``N_TRUTH``). Allocated once
    per env: allocating these 180 KiB per block and step made glibc return and re-fault the memory (the kernel at 8
    envs 107 against 97 µs a step with ``MALLOC_TRIM_THRESHOLD_`` raised, one process).
    """
    n = max_threads()
    return np.empty((n, *lane_record_shape(n_sub))), np.empty((n, LANES, n_sub, N_TRUTH))
