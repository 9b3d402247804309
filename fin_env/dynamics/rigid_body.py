"""Fossen 6-DOF rigid body: M ν̇ + C_RB(ν)ν + C_A(ν_r)ν_r + D(ν_r)ν_r + g(η) = τ_fins + τ_tails.

All functions here are the hot loop: scalar arithmetic over the flat state and parameter vectors laid out in
``packing``, compiled by numba (see ``fin_env._compile``). Attitude is a unit quaternion (scalar first, body to NED),
so nothing is singular at θ = ±90°. Euler angles are derived only for output.

Notation (Fossen 2021): η = [x, y, z, φ, θ, ψ] NED, ν = [u, v, w, p, q, r] body. ν_r = ν − ν_c is the velocity
relative to a constant, irrotational water current ν_c. C(ν) follows Fossen's ``m2c`` form
C = [[0, −S(M11 ν1 + M12 ν2)], [−S(M11 ν1 + M12 ν2), −S(M21 ν1 + M22 ν2)]]; the Munk block of C_A (moment rows ×
linear velocity) is scaled by ``k_munk`` (docs/model.md §5.2, §12.4).
"""

from __future__ import annotations

import math

import numpy as np

from fin_env._compile import jit
from fin_env.dynamics.packing import (
    I_NU,
    I_QUAT,
    P_B,
    P_CDC,
    P_CLA,
    P_CURRENT,
    P_DLIN,
    P_DQUAD,
    P_MA,
    P_MRB,
    P_MUNK,
    P_RB,
    P_RG,
    P_RH,
    P_RHO,
    P_RV,
    P_SH,
    P_SV,
    P_W,
)

__all__ = [
    "euler_from_quaternion",
    "gravity_direction_body",
    "hull_wrench",
    "quaternion_from_euler",
    "quaternion_rate",
    "relative_velocity",
    "rotate_body_to_ned",
    "specific_force_body",
]


@jit
def rotate_body_to_ned(
    q0: float, q1: float, q2: float, q3: float, a: float, b: float, c: float
) -> tuple[float, float, float]:
    """R(q)·[a, b, c]: rotate a body-axes vector into NED."""
    x = (1.0 - 2.0 * (q2 * q2 + q3 * q3)) * a + 2.0 * (q1 * q2 - q0 * q3) * b + 2.0 * (q1 * q3 + q0 * q2) * c
    y = 2.0 * (q1 * q2 + q0 * q3) * a + (1.0 - 2.0 * (q1 * q1 + q3 * q3)) * b + 2.0 * (q2 * q3 - q0 * q1) * c
    z = 2.0 * (q1 * q3 - q0 * q2) * a + 2.0 * (q2 * q3 + q0 * q1) * b + (1.0 - 2.0 * (q1 * q1 + q2 * q2)) * c
    return x, y, z


@jit
def rotate_ned_to_body(
    q0: float, q1: float, q2: float, q3: float, a: float, b: float, c: float
) -> tuple[float, float, float]:
    """R(q)ᵀ·[a, b, c]: rotate an NED vector into body axes."""
    return rotate_body_to_ned(q0, -q1, -q2, -q3, a, b, c)


@jit
def gravity_direction_body(q0: float, q1: float, q2: float, q3: float) -> tuple[float, float, float]:
    """R(q)ᵀ·[0, 0, 1]: the NED down direction in body axes, (−sin θ, cos θ sin φ, cos θ cos φ)."""
    return 2.0 * (q1 * q3 - q0 * q2), 2.0 * (q2 * q3 + q0 * q1), 1.0 - 2.0 * (q1 * q1 + q2 * q2)


@jit
def specific_force_body(
    q0: float,
    q1: float,
    q2: float,
    q3: float,
    u: float,
    v: float,
    w: float,
    p: float,
    q: float,
    r: float,
    u_dot: float,
    v_dot: float,
    w_dot: float,
    gravity: float,
) -> tuple[float, float, float]:
    """Body specific force at the origin, f_b = ν̇₁ + ω × ν₁ − g·R(q)ᵀe₃ (what an accelerometer there senses)."""
    dx, dy, dz = gravity_direction_body(q0, q1, q2, q3)
    return (
        u_dot + q * w - r * v - gravity * dx,
        v_dot + r * u - p * w - gravity * dy,
        w_dot + p * v - q * u - gravity * dz,
    )


@jit
def quaternion_rate(
    q0: float, q1: float, q2: float, q3: float, p: float, q: float, r: float
) -> tuple[float, float, float, float]:
    """q̇ = ½ q ⊗ [0, ω] for body rates ω = [p, q, r]."""
    return (
        0.5 * (-q1 * p - q2 * q - q3 * r),
        0.5 * (q0 * p + q2 * r - q3 * q),
        0.5 * (q0 * q + q3 * p - q1 * r),
        0.5 * (q0 * r + q1 * q - q2 * p),
    )


@jit
def euler_from_quaternion(q0: float, q1: float, q2: float, q3: float) -> tuple[float, float, float]:
    """ZYX Euler angles (φ, θ, ψ) of a unit quaternion; θ is clipped to [−π/2, π/2] at the pole."""
    phi = math.atan2(2.0 * (q0 * q1 + q2 * q3), 1.0 - 2.0 * (q1 * q1 + q2 * q2))
    s = 2.0 * (q0 * q2 - q1 * q3)
    s = min(1.0, max(-1.0, s))
    theta = math.asin(s)
    psi = math.atan2(2.0 * (q0 * q3 + q1 * q2), 1.0 - 2.0 * (q2 * q2 + q3 * q3))
    return phi, theta, psi


@jit
def quaternion_from_euler(phi: float, theta: float, psi: float) -> tuple[float, float, float, float]:
    """Unit quaternion (scalar first) of ZYX Euler angles."""
    cr, sr = math.cos(0.5 * phi), math.sin(0.5 * phi)
    cp, sp = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cy, sy = math.cos(0.5 * psi), math.sin(0.5 * psi)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


@jit
def relative_velocity(x: np.ndarray, params: np.ndarray, nu_r: np.ndarray) -> None:
    """ν_r = ν − [R(q)ᵀ v_c, 0]: velocity relative to the water current, written into ``nu_r``."""
    cu, cv, cw = rotate_ned_to_body(
        x[I_QUAT],
        x[I_QUAT + 1],
        x[I_QUAT + 2],
        x[I_QUAT + 3],
        params[P_CURRENT],
        params[P_CURRENT + 1],
        params[P_CURRENT + 2],
    )
    nu_r[0] = x[I_NU] - cu
    nu_r[1] = x[I_NU + 1] - cv
    nu_r[2] = x[I_NU + 2] - cw
    for i in range(3, 6):
        nu_r[i] = x[I_NU + i]


@jit
def _add_coriolis(params: np.ndarray, offset: int, nu: np.ndarray, munk: float, out: np.ndarray) -> None:
    """Out −= C(ν)ν for the 6×6 mass matrix at ``params[offset:offset+36]`` (Fossen ``m2c``), Munk block × munk."""
    a1x = a1y = a1z = a2x = a2y = a2z = 0.0
    for j in range(6):
        a1x += params[offset + j] * nu[j]
        a1y += params[offset + 6 + j] * nu[j]
        a1z += params[offset + 12 + j] * nu[j]
        a2x += params[offset + 18 + j] * nu[j]
        a2y += params[offset + 24 + j] * nu[j]
        a2z += params[offset + 30 + j] * nu[j]
    u, v, w, p, q, r = nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]
    # C ν = [−a1 × ν2, −(a1 × ν1)·munk − a2 × ν2]
    out[0] += a1y * r - a1z * q
    out[1] += a1z * p - a1x * r
    out[2] += a1x * q - a1y * p
    out[3] += munk * (a1y * w - a1z * v) + (a2y * r - a2z * q)
    out[4] += munk * (a1z * u - a1x * w) + (a2z * p - a2x * r)
    out[5] += munk * (a1x * v - a1y * u) + (a2x * q - a2y * p)


@jit
def _add_tail(params: np.ndarray, i_area: int, i_pos: int, axis: int, nu_r: np.ndarray, out: np.ndarray) -> None:
    """Lift (½ρ S CL_α |u| v_⊥) plus cross-flow drag (½ρ C_D S v_⊥|v_⊥|) of one tail; ``axis`` 1 = sway, 2 = heave."""
    area = params[i_area]
    if area == 0.0:
        return
    rx, ry, rz = params[i_pos], params[i_pos + 1], params[i_pos + 2]
    u, v, w, p, q, r = nu_r[0], nu_r[1], nu_r[2], nu_r[3], nu_r[4], nu_r[5]
    half_rho_s = 0.5 * params[P_RHO] * area
    if axis == 1:
        vel = v + r * rx - p * rz
    else:
        vel = w + p * ry - q * rx
    force = -half_rho_s * (params[P_CLA] * abs(u) * vel + params[P_CDC] * abs(vel) * vel)
    fy = force if axis == 1 else 0.0
    fz = force if axis == 2 else 0.0
    out[1] += fy
    out[2] += fz
    out[3] += ry * fz - rz * fy
    out[4] += -rx * fz
    out[5] += rx * fy


@jit
def hull_wrench(x: np.ndarray, params: np.ndarray, nu_r: np.ndarray, out: np.ndarray) -> None:
    """Add everything but the fins to ``out`` (a 6-vector in ν order): −C_RB ν − C_A ν_r − D ν_r − g(η) + τ_tails."""
    q0, q1, q2, q3 = x[I_QUAT], x[I_QUAT + 1], x[I_QUAT + 2], x[I_QUAT + 3]
    nu = x[I_NU : I_NU + 6]
    for i in range(6):
        out[i] = 0.0
    _add_coriolis(params, P_MRB, nu, 1.0, out)
    _add_coriolis(params, P_MA, nu_r, params[P_MUNK], out)
    for i in range(6):
        out[i] += (params[P_DLIN + i] + params[P_DQUAD + i] * abs(nu_r[i])) * nu_r[i]
    # restoring: weight W at r_g and buoyancy B at r_b, both along the NED down direction
    dx, dy, dz = gravity_direction_body(q0, q1, q2, q3)
    w_net = params[P_W] - params[P_B]
    out[0] += w_net * dx
    out[1] += w_net * dy
    out[2] += w_net * dz
    for i_r, mag in ((P_RG, params[P_W]), (P_RB, -params[P_B])):
        rx, ry, rz = params[i_r], params[i_r + 1], params[i_r + 2]
        fx, fy, fz = mag * dx, mag * dy, mag * dz
        out[3] += ry * fz - rz * fy
        out[4] += rz * fx - rx * fz
        out[5] += rx * fy - ry * fx
    _add_tail(params, P_SV, P_RV, 1, nu_r, out)
    _add_tail(params, P_SH, P_RH, 2, nu_r, out)
