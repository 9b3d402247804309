"""The native vector env's rows around the fused step: the true rows at reset, and the outcome of a step.

The true navigation rows of freshly reset vehicles (``truth_rows_at_rest``) and each vehicle's reward, flags and
``INFO_COLUMNS`` (``outcome_rows``, a single env's ``step`` return), which the fused step (``vector_fused``) calls per
block of vehicles; ``TaskRows``, the task side of the step.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from fin_env._compile import jit, row_view
from fin_env.envs.rewards import action_rate
from fin_env.envs.rows import (
    CMD_HEADING,
    CMD_SPEED,
    NAV_HEADING,
    NAV_PITCH,
    NAV_ROLL,
    NAV_SPEED,
    mean_specific_force,
    truth_row,
    wrap,
)

__all__ = [
    "INFO_COLUMNS",
    "TaskRows",
    "outcome_rows",
    "truth_rows_at_rest",
]


@jit
def truth_rows_at_rest(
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


INFO_COLUMNS = (
    "time_s",
    "heading_error_deg",
    "speed_error_mps",
    "true_roll_deg",
    "true_pitch_deg",
    "attitude_error_deg",
)


class TaskRows(NamedTuple):
    """The task side of N vehicles' step: rows, counters and settings (``outcome_rows``, ``post_plant_rows``).

    ``task`` is the task code of ``task_kernels``; ``skip`` the rows this step leaves out (NEXT_STEP: resetting).
    """

    task: int
    weights: np.ndarray
    decay: float
    cmd: np.ndarray
    truth: np.ndarray
    failure: np.ndarray
    est: np.ndarray
    streak: np.ndarray
    terms: np.ndarray
    integrals: np.ndarray
    obs: np.ndarray
    steps: np.ndarray
    skip: np.ndarray
    success_window: int
    terminate_on_success: bool
    max_episode_steps: int
    cycle_s: float
    applied: np.ndarray
    prev_action: np.ndarray
    rate_weight: float


@jit
def outcome_rows(v_start: int, v_stop: int, rows: TaskRows, outcomes: tuple[np.ndarray, ...]) -> None:
    """Each vehicle's reward, flags and ``INFO_COLUMNS`` after a step (a single env's ``step`` return).

    Vehicles ``v_start`` … ``v_stop − 1``.

    ``rows``: the step's rows, counters and settings. ``outcomes`` = (rewards, terminated, truncated, success,
    info) receive the rows. The last reward term is the
    shared ``action_rate`` (weight ``rate_weight``; zero for a failed or skipped vehicle, as the task's terms are),
    from ``applied`` and the previous action ``prev_action``. The tuples are unpacked once per call: unpacking
    references each array (two atomic reference-count updates each, see ``lane_derivative.lane_derivative``).
    """
    truth, est, cmd, terms, failure, streak, steps, skip = (
        rows.truth,
        rows.est,
        rows.cmd,
        rows.terms,
        rows.failure,
        rows.streak,
        rows.steps,
        rows.skip,
    )
    success_window, terminate_on_success, max_episode_steps = (
        rows.success_window,
        rows.terminate_on_success,
        rows.max_episode_steps,
    )
    cycle_s, applied, prev_action, rate_weight = rows.cycle_s, rows.applied, rows.prev_action, rows.rate_weight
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
