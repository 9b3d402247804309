"""The compiled reward terms and success conditions of the tracking tasks, one scalar kernel per task.

Each task's reward terms (in the order of its ``default_reward_weights``) and its per-cycle success condition are
written once here, over the flat rows of ``fin_env.envs.rows`` (true navigation row, command row, applied action).
``FinUUVEnv`` calls ``task_row`` on its one row (the task's kernels by task code) and then, for every task,
``finish_step_row`` (the rest of the step's arithmetic); ``FinUUVVectorEnv``'s fused step calls ``task_step_row``,
which dispatches on the task code, for each vehicle. Tasks with state beyond a success streak
(hover, waypoint) score in Python (their ``_score_task``) and have no native vector env.

A status kernel returns the new success streak: ``streak + 1`` when the cycle meets the task's condition, else 0;
the task succeeds once the streak reaches its window.
"""

from __future__ import annotations

import math

import numpy as np

from fin_env._compile import jit
from fin_env.envs.rewards import action_rate, bounded_square, effort
from fin_env.envs.rows import (
    CMD_HEADING,
    CMD_PITCH,
    CMD_SPEED,
    NAV_HEADING,
    NAV_PITCH,
    NAV_R,
    NAV_ROLL,
    NAV_SPEED,
    fill_observation,
    integrate_errors,
    wrap,
)

__all__ = [
    "TASK_CLIMB",
    "TASK_STRAIGHT",
    "TASK_TURN",
    "climb_reward",
    "climb_status",
    "finish_step_row",
    "straight_reward",
    "straight_status",
    "task_row",
    "task_step_row",
    "turn_reward",
    "turn_status",
]

TASK_STRAIGHT, TASK_TURN, TASK_CLIMB = 0, 1, 2
DEG = math.pi / 180.0


@jit
def straight_reward(truth: np.ndarray, cmd: np.ndarray, action: np.ndarray, w: np.ndarray, out: np.ndarray) -> None:
    """heading, speed, attitude, effort (``StraightEnv``)."""
    out[0] = -w[0] * bounded_square(wrap(cmd[CMD_HEADING] - truth[NAV_HEADING]), 10.0 * DEG)
    out[1] = -w[1] * bounded_square(cmd[CMD_SPEED] - truth[NAV_SPEED], 0.05)
    out[2] = -w[2] * bounded_square(math.hypot(truth[NAV_ROLL], truth[NAV_PITCH]), 5.0 * DEG)
    out[3] = -w[3] * effort(action)


@jit
def straight_status(truth: np.ndarray, cmd: np.ndarray, streak: int) -> int:
    """Within 5° of heading, 0.05 m/s of speed and 2° of attitude."""
    ok = (
        abs(wrap(cmd[CMD_HEADING] - truth[NAV_HEADING])) < 5.0 * DEG
        and abs(cmd[CMD_SPEED] - truth[NAV_SPEED]) < 0.05
        and max(abs(truth[NAV_ROLL]), abs(truth[NAV_PITCH])) < 2.0 * DEG
    )
    return streak + 1 if ok else 0


@jit
def turn_reward(truth: np.ndarray, cmd: np.ndarray, action: np.ndarray, w: np.ndarray, out: np.ndarray) -> None:
    """heading, attitude, drift, effort (``TurnEnv``)."""
    out[0] = -w[0] * bounded_square(wrap(cmd[CMD_HEADING] - truth[NAV_HEADING]), 30.0 * DEG)
    out[1] = -w[1] * bounded_square(math.hypot(truth[NAV_ROLL], truth[NAV_PITCH]), 5.0 * DEG)
    out[2] = -w[2] * bounded_square(truth[NAV_SPEED], 0.1)
    out[3] = -w[3] * effort(action)


@jit
def turn_status(truth: np.ndarray, cmd: np.ndarray, streak: int) -> int:
    """Within 5° of the target heading and below 5°/s of yaw rate."""
    ok = abs(wrap(cmd[CMD_HEADING] - truth[NAV_HEADING])) < 5.0 * DEG and abs(truth[NAV_R]) < 5.0 * DEG
    return streak + 1 if ok else 0


@jit
def climb_reward(truth: np.ndarray, cmd: np.ndarray, action: np.ndarray, w: np.ndarray, out: np.ndarray) -> None:
    """pitch, roll, heading, effort (``ClimbEnv``)."""
    out[0] = -w[0] * bounded_square(cmd[CMD_PITCH] - truth[NAV_PITCH], 3.0 * DEG)
    out[1] = -w[1] * bounded_square(truth[NAV_ROLL], 5.0 * DEG)
    out[2] = -w[2] * bounded_square(wrap(cmd[CMD_HEADING] - truth[NAV_HEADING]), 10.0 * DEG)
    out[3] = -w[3] * effort(action)


@jit
def climb_status(truth: np.ndarray, cmd: np.ndarray, streak: int) -> int:
    """Within 2° of the commanded pitch with less than 2° of roll."""
    ok = abs(cmd[CMD_PITCH] - truth[NAV_PITCH]) < 2.0 * DEG and abs(truth[NAV_ROLL]) < 2.0 * DEG
    return streak + 1 if ok else 0


@jit(inline=True)
def task_step_row(
    task: int, truth: np.ndarray, cmd: np.ndarray, action: np.ndarray, w: np.ndarray, streak: int, terms: np.ndarray
) -> int:
    """One vehicle's reward terms (into ``terms``) and new success streak (returned) for task code ``task``."""
    if task == TASK_STRAIGHT:
        straight_reward(truth, cmd, action, w, terms)
        return straight_status(truth, cmd, streak)
    if task == TASK_TURN:
        turn_reward(truth, cmd, action, w, terms)
        return turn_status(truth, cmd, streak)
    climb_reward(truth, cmd, action, w, terms)
    return climb_status(truth, cmd, streak)


@jit
def task_row(
    task: int, truth: np.ndarray, cmd: np.ndarray, action: np.ndarray, w: np.ndarray, streak: int, terms: np.ndarray
) -> int:
    """``task_step_row`` called from Python: the single env's scoring of a task with kernels (``FinUUVEnv``)."""
    return task_step_row(task, truth, cmd, action, w, streak, terms)


@jit
def finish_step_row(
    failed: bool,
    applied: np.ndarray,
    previous: np.ndarray,
    rate_weight: float,
    est: np.ndarray,
    cmd: np.ndarray,
    decay: float,
    cycle_s: float,
    integrals: np.ndarray,
    terms: np.ndarray,
    obs: np.ndarray,
) -> None:
    """The rest of a single env's step after the task scored it (``FinUUVEnv.step``), in one call.

    Writes the shared term (the last of ``terms``: ``action_rate`` = −``rate_weight``·``action_rate``), or zeros every
    term of a ``failed`` step, advances the error ``integrals`` on the estimate and fills the observation ``obs``
    (with ``applied`` as its previous action).
    """
    if failed:
        for k in range(terms.shape[0]):
            terms[k] = 0.0
    else:
        terms[terms.shape[0] - 1] = -rate_weight * action_rate(applied, previous)
    integrate_errors(est, cmd, decay, cycle_s, integrals)
    fill_observation(est, cmd, integrals, applied, obs)
