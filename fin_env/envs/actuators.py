"""The actuator path: what a clipped action becomes at the fins, with the episode's actuator degradation.

One home for every actuator effect, used by every path that flies the vehicle: the single env
(``FinUUVEnv.step``), the native vector env (``vector_commands``, staged and fused), the planners' rollouts
(``baselines.rollout``) and the export checks (``agents.export``). In the order they act:

1. **stuck fins** hold their command (memberships and bias) whatever the policy asks (``hold_stuck``);
2. an **actuator delay** of d cycles: the command issued in cycle k acts in cycle k + d; the d commands in flight
   start at zero (``delay_command``, a ring of ``MAX_DELAY_CYCLES`` rows per vehicle, ``head`` its oldest);
3. the **fin commands**: per-fin memberships and the applied bias clip(a·β_max + offset, ±π/2), the offset being
   the fin's bias error (``fin_commands``).

The per-fin parameters of 1 and 3 are one float64 table per vehicle, ``(n_fins, ACTUATOR_COLUMNS)``, packed once
per episode from its ``ActiveDegradation`` by ``actuator_table``; callers pass it through without reading it. A new
actuator effect is a column here, its step in one of the functions below, and its kind in ``fin_env.degradation``.
Fin efficiency is a plant effect (the thrust it scales is the plant's), not an actuator one.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fin_env._compile import jit
from fin_env.degradation import MAX_DELAY_CYCLES

__all__ = [
    "ACTUATOR_COLUMNS",
    "BIAS_OFFSET",
    "MAX_DELAY_CYCLES",
    "STUCK",
    "STUCK_ACTION",
    "actuate",
    "actuator_table",
    "delay_command",
    "fin_commands",
    "hold_stuck",
    "queue_in_order",
]

STUCK = 0  # 1.0 where the fin is stuck
STUCK_ACTION = 1  # … 3: the (thrust, lift, bias) command a stuck fin holds
BIAS_OFFSET = 4  # the fin's bias error (rad), added to its commanded bias
ACTUATOR_COLUMNS = 5


def actuator_table(degradation: Any) -> np.ndarray:
    """The (n_fins, ``ACTUATOR_COLUMNS``) actuator table of an ``ActiveDegradation``."""
    n = degradation.efficiency.shape[0]
    table = np.zeros((n, ACTUATOR_COLUMNS))
    table[:, STUCK] = degradation.stuck
    table[:, STUCK_ACTION : STUCK_ACTION + 3] = degradation.stuck_action
    table[:, BIAS_OFFSET] = degradation.bias_offset_rad
    return table


@jit
def hold_stuck(applied: np.ndarray, table: np.ndarray, command: np.ndarray) -> None:
    """``command`` = the (3·n_fins,) ``applied`` action with every stuck fin's three values replaced by its hold."""
    for f in range(table.shape[0]):
        stuck = table[f, STUCK] != 0.0
        for k in range(3):
            command[3 * f + k] = table[f, STUCK_ACTION + k] if stuck else applied[3 * f + k]


@jit
def delay_command(command: np.ndarray, queue: np.ndarray, delay: int, head: int) -> int:
    """Swap ``command`` with the oldest of the ``delay`` commands in flight in ``queue``; returns the new head.

    ``queue`` is (≥ delay, 3·n_fins), its oldest row at ``head``; ``delay`` 0 leaves everything as it is.
    """
    if delay == 0:
        return head
    for i in range(command.shape[0]):
        oldest = queue[head, i]
        queue[head, i] = command[i]
        command[i] = oldest
    return (head + 1) % delay


@jit
def fin_commands(
    command: np.ndarray,
    table: np.ndarray,
    bias_limit_rad: float,
    thrust: np.ndarray,
    lift: np.ndarray,
    bias_rad: np.ndarray,
) -> None:
    """Per-fin memberships and applied bias clip(a·β_max + offset, ±π/2) of a (3·n_fins,) command."""
    half_pi = 0.5 * math.pi
    for f in range(thrust.shape[0]):
        thrust[f] = command[3 * f]
        lift[f] = command[3 * f + 1]
        bias_rad[f] = min(half_pi, max(-half_pi, command[3 * f + 2] * bias_limit_rad + table[f, BIAS_OFFSET]))


@jit
def actuate(
    applied: np.ndarray,
    table: np.ndarray,
    queue: np.ndarray,
    delay: int,
    head: int,
    bias_limit_rad: float,
    command: np.ndarray,
    thrust: np.ndarray,
    lift: np.ndarray,
    bias_rad: np.ndarray,
) -> int:
    """The whole path of one vehicle: ``applied`` (clipped) → ``command`` (what acts this cycle) → fin commands.

    Returns the delay queue's new head.
    """
    hold_stuck(applied, table, command)
    head = delay_command(command, queue, delay, head)
    fin_commands(command, table, bias_limit_rad, thrust, lift, bias_rad)
    return head


def queue_in_order(queue: np.ndarray, delay: int, head: int) -> np.ndarray:
    """The ``delay`` commands in flight, oldest first (a copy; what snapshots and planners read)."""
    return np.roll(queue[:delay], -head, axis=0) if delay else np.zeros((0, queue.shape[-1]))
