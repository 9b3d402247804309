"""The native vector env's actuator path: each vehicle's action to its fin commands (clip, then ``actuators.actuate``).

``command_row`` is one row (also used by planners that model the actuators); ``command_rows`` runs it over a block
inside the fused kernel (``vector_fused.cycle_batch``), which first looks for a non-finite action
(``first_non_finite_row``) so that nothing moves before the error.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from fin_env._compile import jit, row_view
from fin_env.envs.actuators import actuate
from fin_env.envs.spaces import clip_action

__all__ = ["Actuation", "command_row", "command_rows", "first_non_finite_row"]


class Actuation(NamedTuple):
    """The actuator side of N vehicles' step (``command_rows`` in the fused ``cycle_batch``).

    ``applied`` the clipped actions, ``command`` what acts at the fins this cycle, ``actuators`` / ``queue`` /
    ``delay`` / ``head`` each row's actuator table and commands in flight (``actuators.actuate``), ``thrust``,
    ``lift``, ``bias_rad`` the fin commands, ``issued_bias`` the bias the vehicle believes it commanded (dead
    reckoning's), ``steps`` and ``time_s`` (the plant's clock) advanced by ``cycle_s`` per step.
    """

    applied: np.ndarray
    command: np.ndarray
    actuators: np.ndarray
    queue: np.ndarray
    delay: np.ndarray
    head: np.ndarray
    bias_limit_rad: float
    thrust: np.ndarray
    lift: np.ndarray
    bias_rad: np.ndarray
    issued_bias: np.ndarray
    steps: np.ndarray
    time_s: np.ndarray
    cycle_s: float


@jit
def command_row(
    v: int,
    actions: np.ndarray,
    applied: np.ndarray,
    command: np.ndarray,
    actuators: np.ndarray,
    queue: np.ndarray,
    delay: np.ndarray,
    head: np.ndarray,
    bias_limit_rad: float,
    thrust: np.ndarray,
    lift: np.ndarray,
    bias_rad: np.ndarray,
) -> int:
    """Row v: clip the action into ``applied``, then ``actuators.actuate`` it into ``command`` and fin commands.

    ``actuators`` (N, n_fins, ``ACTUATOR_COLUMNS``) are the rows' actuator tables, ``queue`` (N, ``MAX_DELAY_CYCLES``,
    3·n_fins) their commands in flight, ``delay`` and ``head`` (N,) int64 their delays and oldest rows (``head[v]``
    is updated). Returns the index of the action's first non-finite entry, or −1.
    """
    bad = clip_action(row_view(actions, v), row_view(applied, v))
    head[v] = actuate(
        row_view(applied, v),
        row_view(actuators, v),
        row_view(queue, v),
        delay[v],
        head[v],
        bias_limit_rad,
        row_view(command, v),
        row_view(thrust, v),
        row_view(lift, v),
        row_view(bias_rad, v),
    )
    return bad


@jit
def command_rows(v_start: int, v_stop: int, actions: np.ndarray, a: Actuation) -> None:
    """The fused kernel's start of the step for vehicles ``v_start`` … ``v_stop − 1``.

    Counts the step, advances the clock, turns each action into its fin commands (``command_row``) and writes the
    issued bias of the command that acts.
    """
    applied, command, actuators, queue, delay, head, bias_limit_rad = (
        a.applied, a.command, a.actuators, a.queue, a.delay, a.head, a.bias_limit_rad,
    )  # fmt: skip
    thrust, lift, bias_rad, issued_bias = a.thrust, a.lift, a.bias_rad, a.issued_bias
    steps, time_s, cycle_s = a.steps, a.time_s, a.cycle_s
    for v in range(v_start, v_stop):  # the tuple unpacked once, not per row (see outcome_rows)
        steps[v] += 1
        time_s[v] += cycle_s  # the clock first: dead reckoning reads the cycle-end time
        command_row(v, actions, applied, command, actuators, queue, delay, head, bias_limit_rad, thrust, lift, bias_rad)
        for f in range(issued_bias.shape[1]):
            issued_bias[v, f] = command[v, 3 * f + 2] * bias_limit_rad


@jit
def first_non_finite_row(actions: np.ndarray) -> int:
    """The first row of ``actions`` with a NaN or infinite entry, or −1."""
    for v in range(actions.shape[0]):
        for i in range(actions.shape[1]):
            if not np.isfinite(actions[v, i]):
                return v
    return -1
