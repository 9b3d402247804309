"""Small, bounded reward shapes shared by the tasks (compiled: the task kernels call them per row)."""

from __future__ import annotations

import numpy as np

from fin_env._compile import jit

__all__ = ["SHARED_REWARD_WEIGHTS", "action_rate", "bounded_square", "effort"]

# Reward terms every task has after its own (default weights): ``action_rate`` = −w·mean((a_t − a_{t−1})²) over the
# applied (clipped) actions, a_{−1} = 0 at reset (the observation's previous action). Off by default; a weight of
# order 0.5 smooths a learned policy's fin chatter.
SHARED_REWARD_WEIGHTS: dict[str, float] = {"action_rate": 0.0}


@jit
def bounded_square(error: float, scale: float, cap: float = 4.0) -> float:
    """min((error/scale)², cap): quadratic near the target, bounded far from it."""
    return min((error / scale) ** 2, cap)


@jit
def effort(action: np.ndarray) -> float:
    """Mean squared action (a proxy for fin energy)."""
    total = 0.0
    for i in range(action.shape[0]):
        total += action[i] * action[i]
    return total / action.shape[0]


@jit
def action_rate(action: np.ndarray, previous: np.ndarray) -> float:
    """Mean squared change of the action since the previous cycle (fin chatter; the observation holds ``previous``)."""
    total = 0.0
    for i in range(action.shape[0]):
        change = action[i] - previous[i]
        total += change * change
    return total / action.shape[0]
