"""Flat per-vehicle rows of the env step and the compiled kernels that fill them, shared by the single and vector envs.

A fin-cycle step of a FinUUV env reduces, per vehicle, to a few float64 rows:

- a **navigation row** (``NAV_*``, ``N_NAV`` columns; the layout is the ``Estimate``'s, ``fin_env.sensing.estimate``)
  for the true state (rewards, metrics, failures) and, in the same layout, for what the vehicle estimates (the
  observation);
- a **command row** (``CMD_*``, ``N_CMD``): what the task asks for this cycle; NaN marks a quantity the task does not
  hold (depth, target position);
- the **observation** (``spaces.Obs`` slots, then the previous action).

``FinUUVEnv`` calls the scalar kernels on one row; ``FinUUVVectorEnv`` calls the ``*_batch`` forms, which loop the
same scalar kernels over rows, so both envs compute every quantity with the same arithmetic. Only the heavier batched
forms are parallel loops; the vector env runs small batches on one thread (``_compile.threads_for``).
"""

from __future__ import annotations

import math

import numpy as np

from fin_env._compile import jit, prange
from fin_env.dynamics.packing import I_NU, I_POS, I_QUAT
from fin_env.dynamics.rigid_body import (
    euler_from_quaternion,
    quaternion_from_euler,
    rotate_ned_to_body,
    specific_force_body,
)
from fin_env.envs.spaces import OBS_BOUND, Obs
from fin_env.sensing.estimate import (
    N_NAV,
    NAV_ACCEL,
    NAV_DEPTH,
    NAV_DEPTH_RATE,
    NAV_HEADING,
    NAV_P,
    NAV_PITCH,
    NAV_POS,
    NAV_Q,
    NAV_R,
    NAV_ROLL,
    NAV_SPEED,
    estimate_from_row,
    row_from_estimate,
)

__all__ = [
    "CMD_DEPTH",
    "CMD_HEADING",
    "CMD_PITCH",
    "CMD_SPEED",
    "CMD_TARGET",
    "FAILURES",
    "NAV_ACCEL",
    "NAV_DEPTH",
    "NAV_DEPTH_RATE",
    "NAV_HEADING",
    "NAV_P",
    "NAV_PITCH",
    "NAV_POS",
    "NAV_Q",
    "NAV_R",
    "NAV_ROLL",
    "NAV_SPEED",
    "N_CMD",
    "N_NAV",
    "estimate_from_row",
    "fill_observation",
    "fill_observation_batch",
    "fill_observation_into",
    "fill_observation_rows",
    "integrate_errors",
    "mean_specific_force",
    "physical_failure",
    "row_from_estimate",
    "truth_row",
    "wrap",
]

CMD_SPEED, CMD_HEADING, CMD_PITCH, CMD_DEPTH = 0, 1, 2, 3  # m/s, rad, rad, m (NaN: not held)
CMD_TARGET = 4  # 3 columns: target NED position (m), NaN when the task holds none
N_CMD = 7

# physical_failure codes → the ``termination_reason`` the envs report
FAILURES = (None, "numerical", "attitude", "surfaced", "too_deep")

ERROR_INTEGRAL_LIMIT = 10.0
N_SLOTS = len(Obs)  # named observation slots before the previous action


@jit(inline=True)
def wrap(angle: float) -> float:
    """Wrap to (−π, π]; NaN for a NaN or infinite angle.

    An angle already in range is returned unchanged (the usual case: a difference of two wrapped headings), any
    other is shifted by whole turns. No transcendental call (``atan2(sin, cos)`` took three, four times a vehicle
    and cycle).
    """
    if -math.pi < angle <= math.pi:
        return angle
    if not math.isfinite(angle):
        return math.nan
    turn = 2.0 * math.pi
    r = angle % turn  # in [0, 2π]
    return r - turn if r > math.pi else r


@jit
def truth_row(state: np.ndarray, record_x: np.ndarray, cycle_s: float, out: np.ndarray) -> None:
    """The true navigation row after a cycle: end-of-cycle attitude, position and depth; cycle-mean rates and speed.

    Args:
        state: (13,) state at the end of the cycle.
        record_x: (n_sub, 13) state at the start of each substep of the cycle.
        cycle_s: fin cycle T (s); the depth rate is (z_end − z_start)/T.
        out: (``N_NAV``,) row; the specific-force columns are left as they are (``mean_specific_force``).
    """
    phi, theta, psi = euler_from_quaternion(state[I_QUAT], state[I_QUAT + 1], state[I_QUAT + 2], state[I_QUAT + 3])
    n = record_x.shape[0]
    sp, sq, sr, su = 0.0, 0.0, 0.0, 0.0
    for s in range(n):
        su += record_x[s, I_NU]
        sp += record_x[s, I_NU + 3]
        sq += record_x[s, I_NU + 4]
        sr += record_x[s, I_NU + 5]
    out[NAV_ROLL], out[NAV_PITCH], out[NAV_HEADING] = phi, theta, psi
    out[NAV_P], out[NAV_Q], out[NAV_R] = sp / n, sq / n, sr / n
    out[NAV_DEPTH] = state[I_POS + 2]
    out[NAV_DEPTH_RATE] = (state[I_POS + 2] - record_x[0, I_POS + 2]) / cycle_s
    out[NAV_SPEED] = su / n
    for i in range(3):
        out[NAV_POS + i] = state[I_POS + i]


@jit
def mean_specific_force(record_x: np.ndarray, record_xdot: np.ndarray, gravity: float, out: np.ndarray) -> None:
    """Cycle mean of the body specific force f_b = ν̇₁ + ω × ν₁ − g·Rᵀe₃ into ``out[NAV_ACCEL:NAV_ACCEL+3]``."""
    n = record_x.shape[0]
    fx, fy, fz = 0.0, 0.0, 0.0
    for s in range(n):
        x = record_x[s]
        u, v, w = x[I_NU], x[I_NU + 1], x[I_NU + 2]
        p, q, r = x[I_NU + 3], x[I_NU + 4], x[I_NU + 5]
        ax, ay, az = specific_force_body(
            x[I_QUAT],
            x[I_QUAT + 1],
            x[I_QUAT + 2],
            x[I_QUAT + 3],
            u,
            v,
            w,
            p,
            q,
            r,
            record_xdot[s, I_NU],
            record_xdot[s, I_NU + 1],
            record_xdot[s, I_NU + 2],
            gravity,
        )
        fx += ax
        fy += ay
        fz += az
    out[NAV_ACCEL], out[NAV_ACCEL + 1], out[NAV_ACCEL + 2] = fx / n, fy / n, fz / n


@jit
def physical_failure(state: np.ndarray, truth: np.ndarray, max_attitude_rad: float, max_depth_m: float) -> int:
    """0 if the vehicle is fine, else the index into ``FAILURES`` (numerical, attitude, surfaced, too deep)."""
    for i in range(state.shape[0]):
        if not math.isfinite(state[i]):
            return 1
    if abs(truth[NAV_ROLL]) > max_attitude_rad or abs(truth[NAV_PITCH]) > max_attitude_rad:
        return 2
    if truth[NAV_DEPTH] < 0.0:
        return 3
    if truth[NAV_DEPTH] > max_depth_m:
        return 4
    return 0


@jit
def integrate_errors(est: np.ndarray, cmd: np.ndarray, decay: float, cycle_s: float, integrals: np.ndarray) -> None:
    """Leaky integrals of the observed heading and speed errors, in place: I ← clip(decay·I + T·e, ±10)."""
    e_heading = wrap(cmd[CMD_HEADING] - est[NAV_HEADING])
    e_speed = cmd[CMD_SPEED] - est[NAV_SPEED]
    lim = ERROR_INTEGRAL_LIMIT
    integrals[0] = min(lim, max(-lim, decay * integrals[0] + cycle_s * e_heading))
    integrals[1] = min(lim, max(-lim, decay * integrals[1] + cycle_s * e_speed))


@jit
def fill_observation(
    est: np.ndarray, cmd: np.ndarray, integrals: np.ndarray, prev_action: np.ndarray, out: np.ndarray
) -> None:
    """The observation (``spaces.Obs`` slots, then the previous action) into ``out`` (float32 or float64).

    The target position is rotated into body axes with the estimated attitude. A non-finite value anywhere zeroes the
    whole observation (it never reaches a policy); every slot is clipped to ±``OBS_BOUND``.
    """
    fill_observation_into(est, cmd, integrals, prev_action, np.empty(out.shape[0]), out)


@jit
def fill_observation_into(
    est: np.ndarray, cmd: np.ndarray, integrals: np.ndarray, prev_action: np.ndarray, buf: np.ndarray, out: np.ndarray
) -> None:
    """``fill_observation`` with the caller's float64 scratch ``buf`` (at least ``out``'s length), for row loops."""
    heading_error = cmd[CMD_HEADING] - est[NAV_HEADING]
    buf[Obs.ROLL], buf[Obs.PITCH] = est[NAV_ROLL], est[NAV_PITCH]
    buf[Obs.SIN_HEADING_ERROR], buf[Obs.COS_HEADING_ERROR] = math.sin(heading_error), math.cos(heading_error)
    buf[Obs.ROLL_RATE], buf[Obs.PITCH_RATE], buf[Obs.YAW_RATE] = est[NAV_P], est[NAV_Q], est[NAV_R]
    buf[Obs.DEPTH_ERROR] = 0.0 if math.isnan(cmd[CMD_DEPTH]) else cmd[CMD_DEPTH] - est[NAV_DEPTH]
    buf[Obs.DEPTH_RATE] = est[NAV_DEPTH_RATE]
    buf[Obs.SPEED_ERROR], buf[Obs.SPEED] = cmd[CMD_SPEED] - est[NAV_SPEED], est[NAV_SPEED]
    for i in range(3):
        buf[Obs.ACCEL_X + i] = est[NAV_ACCEL + i]
    buf[Obs.PITCH_COMMAND] = cmd[CMD_PITCH]
    if math.isnan(cmd[CMD_TARGET]):
        bx, by, bz = 0.0, 0.0, 0.0
    else:
        q0, q1, q2, q3 = quaternion_from_euler(est[NAV_ROLL], est[NAV_PITCH], est[NAV_HEADING])
        bx, by, bz = rotate_ned_to_body(
            q0,
            q1,
            q2,
            q3,
            cmd[CMD_TARGET] - est[NAV_POS],
            cmd[CMD_TARGET + 1] - est[NAV_POS + 1],
            cmd[CMD_TARGET + 2] - est[NAV_POS + 2],
        )
    buf[Obs.POSITION_ERROR_X], buf[Obs.POSITION_ERROR_Y], buf[Obs.POSITION_ERROR_Z] = bx, by, bz
    buf[Obs.HEADING_ERROR_INTEGRAL], buf[Obs.SPEED_ERROR_INTEGRAL] = integrals[0], integrals[1]
    for i in range(prev_action.shape[0]):
        buf[N_SLOTS + i] = prev_action[i]
    finite = True
    for i in range(out.shape[0]):
        if not math.isfinite(buf[i]):
            finite = False
    for i in range(out.shape[0]):
        out[i] = min(OBS_BOUND, max(-OBS_BOUND, buf[i])) if finite else 0.0


@jit(parallel=True)
def fill_observation_batch(
    est: np.ndarray, cmd: np.ndarray, integrals: np.ndarray, prev_action: np.ndarray, out: np.ndarray
) -> None:
    """``fill_observation`` for every row: est (N, ``N_NAV``), cmd (N, ``N_CMD``), integrals (N, 2), actions (N, A)."""
    for v in prange(est.shape[0]):
        fill_observation(est[v], cmd[v], integrals[v], prev_action[v], out[v])


@jit
def fill_observation_rows(
    rows: np.ndarray, est: np.ndarray, cmd: np.ndarray, integrals: np.ndarray, prev_action: np.ndarray, out: np.ndarray
) -> None:
    """``fill_observation`` for the rows ``rows`` (indices) only, arrays as in ``fill_observation_batch``."""
    buf = np.empty(out.shape[1])
    for v in rows:
        fill_observation_into(est[v], cmd[v], integrals[v], prev_action[v], buf, out[v])
