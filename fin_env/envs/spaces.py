"""The action and observation layouts every policy shares (RL agents and the membership controller alike).

Action (``Box(-1, 1, (3·n_fins,))``), per fin in the vehicle's fin order:

| index     | meaning                                                                  | maps to                    |
|-----------|--------------------------------------------------------------------------|----------------------------|
| 3·i       | signed thrust membership: > 0 max-thrust set, < 0 reverse set            | μ_T ∈ [−1, 1]              |
| 3·i + 1   | signed lift membership: > 0 up-lift set, < 0 down-lift set               | μ_L ∈ [−1, 1]              |
| 3·i + 2   | fin rotation bias                                                        | β = a·bias_limit (rad)     |

Values outside [−1, 1] are clipped; NaN/inf or a wrong shape is a ``ValueError``.

Observation: the named slots of ``observation_names`` (physical units: rad, rad/s, m, m/s, m/s²), followed by the
previous action. In ``ekf`` mode attitude comes from the attitude EKF, heading from the compass, depth from the depth
sensor, speed and position from dead reckoning; ``truth`` puts the true values in the same slots; ``raw_sensors``
replaces the EKF attitude by the accelerometer tilt of the cycle-averaged specific force.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np
from gymnasium import spaces

from fin_env._compile import jit

__all__ = [
    "ACTION_FIELDS",
    "Obs",
    "OBSERVATION_NAMES",
    "action_names",
    "action_space",
    "check_action_finite",
    "clip_action",
    "decode_action",
    "encode_action",
    "observation_names",
    "observation_space",
]

ACTION_FIELDS = ("thrust", "lift", "bias")


class Obs(IntEnum):
    """Named slots of the observation vector (``obs[..., Obs.PITCH]``)."""

    ROLL = 0  # φ̂ (rad)
    PITCH = 1  # θ̂ (rad)
    SIN_HEADING_ERROR = 2  # sin(ψ_d − ψ_m)
    COS_HEADING_ERROR = 3  # cos(ψ_d − ψ_m)
    ROLL_RATE = 4  # p̂ (rad/s), gyro, cycle average
    PITCH_RATE = 5  # q̂ (rad/s), gyro, cycle average
    YAW_RATE = 6  # r̂ (rad/s), compass derivative
    DEPTH_ERROR = 7  # d_d − d̂ (m), 0 when the task holds no depth
    DEPTH_RATE = 8  # ḋ (m/s), depth-sensor derivative
    SPEED_ERROR = 9  # u_d − û (m/s)
    SPEED = 10  # û (m/s)
    ACCEL_X = 11  # cycle-averaged specific force, body x (m/s²)
    ACCEL_Y = 12
    ACCEL_Z = 13
    PITCH_COMMAND = 14  # θ_d (rad) the task asks for
    POSITION_ERROR_X = 15  # target minus position in body x (m), 0 when the task holds no position
    POSITION_ERROR_Y = 16  # body y (m)
    POSITION_ERROR_Z = 17  # body z (m)
    HEADING_ERROR_INTEGRAL = 18  # leaky integral of the observed heading error (rad·s), time constant 10 s
    SPEED_ERROR_INTEGRAL = 19  # leaky integral of the observed speed error (m), time constant 10 s


OBSERVATION_NAMES = tuple(slot.name.lower() for slot in Obs)
OBS_BOUND = 1.0e3  # finite bounds of every slot (Gymnasium/SB3 checkers prefer finite boxes)


def action_names(fin_names: tuple[str, ...]) -> list[str]:
    """``thrust_left, lift_left, bias_left, ...``."""
    return [f"{field}_{fin}" for fin in fin_names for field in ACTION_FIELDS]


def observation_names(fin_names: tuple[str, ...]) -> list[str]:
    """Every observation slot, the previous action last (``prev_thrust_left`` ...)."""
    return [*OBSERVATION_NAMES, *(f"prev_{name}" for name in action_names(fin_names))]


def action_space(n_fins: int) -> spaces.Box:
    """The continuous action space."""
    return spaces.Box(-1.0, 1.0, shape=(3 * n_fins,), dtype=np.float32)


def observation_space(n_fins: int) -> spaces.Box:
    """The observation space (finite float32 bounds)."""
    n = len(OBSERVATION_NAMES) + 3 * n_fins
    return spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(n,), dtype=np.float32)


def decode_action(
    action: np.ndarray, n_fins: int, bias_limit_rad: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Validate, clip and split an action.

    Returns:
        (clipped action float64, thrust membership, lift membership, bias (rad)), each per fin.

    Raises:
        ValueError: wrong shape, or a NaN/inf entry (named by index and field).
    """
    a = np.asarray(action, dtype=np.float64)
    if a.shape != (3 * n_fins,):
        raise ValueError(f"action must have shape ({3 * n_fins},) = 3 values per fin, got shape {a.shape}")
    clipped = np.empty(3 * n_fins)
    check_action_finite(a, clip_action(a, clipped))
    per_fin = clipped.reshape(n_fins, 3)
    return clipped, per_fin[:, 0].copy(), per_fin[:, 1].copy(), per_fin[:, 2] * bias_limit_rad


@jit
def clip_action(action: np.ndarray, out: np.ndarray) -> int:
    """Clip ``action`` to [−1, 1] into ``out``; returns the index of the first non-finite entry, or −1."""
    bad = -1
    for i in range(action.shape[0]):
        a = action[i]
        if bad < 0 and not np.isfinite(a):
            bad = i
        out[i] = min(1.0, max(-1.0, a))
    return bad


def check_action_finite(action: np.ndarray, bad: int) -> None:
    """Raise the ``ValueError`` naming entry ``bad`` (index, field and fin) unless ``bad`` is −1."""
    if bad >= 0:
        raise ValueError(
            f"action[{bad}] ({ACTION_FIELDS[bad % 3]} of fin {bad // 3}) is {action[bad]}: actions must be finite"
        )


def encode_action(thrust: np.ndarray, lift: np.ndarray, bias_rad: np.ndarray, bias_limit_rad: float) -> np.ndarray:
    """Inverse of ``decode_action`` for commands already in range (float32 vector)."""
    bias = (
        np.zeros_like(np.asarray(bias_rad, dtype=float))
        if bias_limit_rad == 0
        else np.asarray(bias_rad) / bias_limit_rad
    )
    return np.column_stack([thrust, lift, bias]).ravel().astype(np.float32)
