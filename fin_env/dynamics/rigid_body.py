"""Fossen 6-DOF rigid body: M ν̇ + C_RB(ν)ν + C_A(ν_r)ν_r + D(ν_r)ν_r + g(η) = τ_fins + τ_tails.

The kinematics live here: rotations, the quaternion rate, Euler angles, gravity and specific force, scalar
arithmetic over the flat state laid out in ``packing``, compiled by numba (see ``fin_env._compile``). The wrench
(Coriolis, damping, restoring, tails and fins) has one home, the plant's derivative ``lane_derivative.lane_derivative``.
Attitude is a unit quaternion (scalar first, body to NED), so nothing is singular at θ = ±90°. Euler angles are
derived only for output.

Notation (Fossen 2021): η = [x, y, z, φ, θ, ψ] NED, ν = [u, v, w, p, q, r] body. ν_r = ν − ν_c is the velocity
relative to a constant, irrotational water current ν_c. C(ν) follows Fossen's ``m2c`` form
C = [[0, −S(M11 ν1 + M12 ν2)], [−S(M11 ν1 + M12 ν2), −S(M21 ν1 + M22 ν2)]]; the Munk block of C_A (moment rows ×
linear velocity) is scaled by ``k_munk`` (docs/model.md §5.2, §12.4).
"""

from __future__ import annotations

import math

from fin_env._compile import jit

__all__ = [
    "euler_from_quaternion",
    "gravity_direction_body",
    "quaternion_from_euler",
    "quaternion_rate",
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
