"""The native vector env's actuator path: each vehicle's action to its fin commands (clip, stuck fins, split).

``command_row`` is one row (also used by planners that model the actuators); ``commands_batch`` runs it over every
vehicle (the staged path), ``command_rows`` over a block inside the fused kernel (``vector_fused.cycle_batch``),
which first looks for a non-finite action (``first_non_finite_row``) so that nothing moves before the error.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fin_env._compile import jit, row_view
from fin_env.envs.base import split_command
from fin_env.envs.spaces import clip_action

__all__ = ["command_row", "command_rows", "commands_batch", "first_non_finite_row"]


@jit
def command_row(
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

    The actuator path of one row, public for planners that model the actuators (``baselines``).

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


@jit
def commands_batch(actions: np.ndarray, bad: np.ndarray, commands: tuple[Any, ...]) -> int:
    """``command_row`` of every vehicle (``commands`` as for ``cycle_batch``; only its fin-command arrays are used).

    ``bad[v]`` is the first non-finite index of row v's action, or −1. Returns the first row with one, or −1.
    """
    first_bad = -1
    for v in range(actions.shape[0]):
        bad[v] = command_row(v, actions, *commands[1:10])
        if bad[v] >= 0 and first_bad < 0:
            first_bad = v
    return first_bad


@jit
def command_rows(v_start: int, v_stop: int, actions: np.ndarray, commands: tuple[Any, ...]) -> None:
    """The fused kernel's start of the step for vehicles ``v_start`` … ``v_stop − 1``.

    Counts the step, advances the clock and turns each action into its fin commands (``commands`` as for
    ``cycle_batch``). With ``commands[0]`` (``with_commands``) each row's action becomes its fin commands
    (``command_row``); without (a delayed command, split beforehand) only the issued bias is written.
    """
    with_commands, applied, command, stuck, stuck_action, bias_limit_rad, bias_offset_rad = commands[:7]
    thrust, lift, bias_rad, issued_bias, steps, time_s, cycle_s = commands[7:]
    for v in range(v_start, v_stop):  # the tuple unpacked once, not per row (see outcome_rows)
        steps[v] += 1
        time_s[v] += cycle_s  # the clock first: dead reckoning reads the cycle-end time
        if with_commands:
            command_row(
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
def first_non_finite_row(actions: np.ndarray) -> int:
    """The first row of ``actions`` with a NaN or infinite entry, or −1."""
    for v in range(actions.shape[0]):
        for i in range(actions.shape[1]):
            if not np.isfinite(actions[v, i]):
                return v
    return -1
