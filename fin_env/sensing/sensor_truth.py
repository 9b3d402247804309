"""The true sensed quantities at every substep of a fin cycle: the truth table the sensor models read.

Columns ``T_*``: body specific force at the CG f_b = ν̇₁ + ω × ν₁ − g·R(q)ᵀ e₃ (3), p, q, depth z and the Euler
angles φ, θ, ψ. ``truth_at`` / ``euler_at`` fill one substep from the plant's record, ``substep_truth`` a whole cycle,
and ``lane_substep_truth`` a block of vehicles from its SIMD lane record, bit for bit the same.
"""

from __future__ import annotations

import numpy as np

from fin_env._compile import jit
from fin_env.dynamics.lanes import LANES, NARROW_LANES
from fin_env.dynamics.packing import I_NU, I_POS, I_QUAT
from fin_env.dynamics.rigid_body import euler_from_quaternion, specific_force_body
from fin_env.sensing.sensor_rows import P_GRAVITY

__all__ = [
    "N_TRUTH",
    "T_FX",
    "T_FY",
    "T_FZ",
    "T_P",
    "T_PHI",
    "T_PSI",
    "T_Q",
    "T_THETA",
    "T_Z",
    "euler_at",
    "lane_substep_truth",
    "substep_truth",
    "truth_at",
]


# columns of the truth table
T_FX, T_FY, T_FZ, T_P, T_Q, T_Z, T_PHI, T_THETA, T_PSI = range(9)
N_TRUTH = 9


@jit
def truth_at(record_x: np.ndarray, record_xdot: np.ndarray, s: int, gravity: float, out: np.ndarray) -> None:
    """Specific force (3), p, q and depth z of substep ``s`` into row ``s`` of ``out`` (n_sub, 9)."""
    q0, q1, q2, q3 = record_x[s, I_QUAT], record_x[s, I_QUAT + 1], record_x[s, I_QUAT + 2], record_x[s, I_QUAT + 3]
    u, v, w = record_x[s, I_NU], record_x[s, I_NU + 1], record_x[s, I_NU + 2]
    p, q, r = record_x[s, I_NU + 3], record_x[s, I_NU + 4], record_x[s, I_NU + 5]
    du, dv, dw = record_xdot[s, I_NU], record_xdot[s, I_NU + 1], record_xdot[s, I_NU + 2]
    fx, fy, fz = specific_force_body(q0, q1, q2, q3, u, v, w, p, q, r, du, dv, dw, gravity)
    out[s, T_FX], out[s, T_FY], out[s, T_FZ] = fx, fy, fz
    out[s, T_P] = p
    out[s, T_Q] = q
    out[s, T_Z] = record_x[s, I_POS + 2]


@jit
def euler_at(record_x: np.ndarray, s: int, out: np.ndarray) -> None:
    """φ, θ, ψ of substep ``s`` into row ``s`` of ``out`` (n_sub, 9)."""
    phi, theta, psi = euler_from_quaternion(
        record_x[s, I_QUAT], record_x[s, I_QUAT + 1], record_x[s, I_QUAT + 2], record_x[s, I_QUAT + 3]
    )
    out[s, T_PHI] = phi
    out[s, T_THETA] = theta
    out[s, T_PSI] = psi


@jit
def substep_truth(record_x: np.ndarray, record_xdot: np.ndarray, gravity: float, out: np.ndarray) -> None:
    """Per substep: specific force (3), p, q, depth z, φ, θ, ψ into ``out`` (n_sub, 9)."""
    for s in range(record_x.shape[0]):
        truth_at(record_x, record_xdot, s, gravity, out)
        euler_at(record_x, s, out)


@jit
def lane_substep_truth(lane_record: np.ndarray, v0: int, n_valid: int, params: np.ndarray, out: np.ndarray) -> None:
    """The substep truth of a block of ``LANES`` vehicles, from its lane record, one vehicle per SIMD lane.

    ``out[ln, s]`` gets columns ``T_FX`` … ``T_Z`` of substep s of vehicle v0 + ln, as ``truth_at`` computes them
    from that vehicle's record, bit for bit (the same expressions, no fused multiply-add); rows ln ≥ ``n_valid``
    (idle lanes) hold what their lanes held; beyond a narrow block's ``NARROW_LANES`` they are left as they were.

    Args:
        lane_record: the block's record in the lane layout (``lanes.new_lane_record``, written by
            ``lanes.lane_block``).
        v0: the block's first vehicle.
        n_valid: its number of vehicles.
        params: the sensor parameter rows of all vehicles (N, ``N_PARAMS``): the gravity of each.
        out: (``LANES``, n_sub, ``N_TRUTH``), written.
    """
    n_lanes = LANES if n_valid > NARROW_LANES else NARROW_LANES  # the lanes the block's kernel wrote
    gravity = np.empty(LANES)
    for ln in range(n_lanes):
        gravity[ln] = params[v0 + min(ln, n_valid - 1), P_GRAVITY]
    x = lane_record[0]
    xdot = lane_record[1]
    for s in range(lane_record.shape[1]):
        for ln in range(n_lanes):
            q0 = x[s, I_QUAT * LANES + ln]
            q1 = x[s, (I_QUAT + 1) * LANES + ln]
            q2 = x[s, (I_QUAT + 2) * LANES + ln]
            q3 = x[s, (I_QUAT + 3) * LANES + ln]
            u = x[s, I_NU * LANES + ln]
            v = x[s, (I_NU + 1) * LANES + ln]
            w = x[s, (I_NU + 2) * LANES + ln]
            p = x[s, (I_NU + 3) * LANES + ln]
            q = x[s, (I_NU + 4) * LANES + ln]
            r = x[s, (I_NU + 5) * LANES + ln]
            du = xdot[s, I_NU * LANES + ln]
            dv = xdot[s, (I_NU + 1) * LANES + ln]
            dw = xdot[s, (I_NU + 2) * LANES + ln]
            fx, fy, fz = specific_force_body(q0, q1, q2, q3, u, v, w, p, q, r, du, dv, dw, gravity[ln])
            out[ln, s, T_FX] = fx
            out[ln, s, T_FY] = fy
            out[ln, s, T_FZ] = fz
            out[ln, s, T_P] = p
            out[ln, s, T_Q] = q
            out[ln, s, T_Z] = x[s, (I_POS + 2) * LANES + ln]
