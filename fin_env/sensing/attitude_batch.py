"""The attitude EKF's cycle mode compiled, for one vehicle's lean filterpy path and for N vehicles at once.

``attitude_cycles_batch`` does, for every selected row of a batch, exactly what ``AttitudeEstimator.step_cycle``
does in cycle mode (``EKFConfig.mode = "cycle"``, both alignments, both noise policies) with filterpy's algebra
written out: Φ = I + T·∂f/∂x and Q at the prior state, x⁻ = x + T·f(x, u), P⁻ = Φ P Φᵀ + Q, then the Joseph-form
update S = H P⁻ Hᵀ + R, K = P⁻ Hᵀ S⁻¹, x = x⁻ + K (z − h(x⁻)), P = (I − KH) P⁻ (I − KH)ᵀ + K R Kᵀ, and with
``mid_cycle`` the half-cycle extrapolation of the output. The first cycle of a row (``cycles[v] == 0``) initialises
from the accelerometer. The only difference from filterpy is S⁻¹, here the adjugate over the determinant instead of
LAPACK's LU, which agrees to rounding (≤ 1e-12 rad over hundreds of cycles).

Inputs per row: the cycle's aggregate row (``fin_env.sensing.layout``, ``N_AGGREGATES`` columns; the accelerometer
mean, the rate mean, the rate halves and the compass yaw rate are read) and a noise-policy row of ``N_NOISE_PARAMS``
parameters (``pack_noise_policy``), so a degradation may scale one vehicle's sensor noise. State per row: x (2,),
P (2, 2), the previous cycle's second-half rate (2,) and the cycle count. Reset a row by setting its cycle count to
0: its next cycle initialises x, P and the previous half-rate from that cycle's data.

The scalar helpers below (process noise, measurement noise, Jacobians, Euler step, extrapolation) are the ones the
single-vehicle ``AttitudeEstimator`` stages for filterpy (``stage_cycle``, ``extrapolate_cycle``), so the two paths
share every expression except the filter update itself.

The row layouts (``NP_*``, ``W_*``), the alignment codes and ``pack_noise_policy`` live in
``fin_env.sensing.attitude_params`` (re-exported here).
"""

from __future__ import annotations

import math

import numpy as np

from fin_env._compile import jit, prange
from fin_env.config import ConfigError
from fin_env.sensing.attitude_params import (
    ALIGN_CYCLE_END,
    ALIGN_MID_CYCLE,
    ALIGNMENT_CODES,
    N_NOISE_PARAMS,
    NP_ACCEL_QUANT_VAR,
    NP_ACCEL_VAR,
    NP_DYNAMIC_VAR,
    NP_GRAVITY,
    NP_HARDWARE_GYRO,
    NP_HEADING_VAR,
    NP_HONEST,
    NP_MODEL_INTERVAL,
    NP_MODEL_VAR,
    NP_NORM_GAIN,
    NP_P0_VAR,
    NP_RATE_FLOOR_VAR,
    NP_RATE_VAR,
    NP_SQUARE_LAW_K,
    W_GYRO,
    W_H,
    W_HX,
    W_PHI,
    W_Q,
    W_R,
    W_U,
    W_X_PRIOR,
    alignment_code,
    pack_noise_policy,
)
from fin_env.sensing.layout import (
    A_ACCEL_MEAN,
    A_RATE_HALF0,
    A_RATE_HALF1,
    A_RATE_MEAN,
    A_YAW_RATE_CYCLE,
    N_AGGREGATES,
)
from fin_env.sensing.noise_policy import R_FLOOR_M_S2, NoisePolicy

__all__ = [
    "ALIGNMENT_CODES",
    "ALIGN_CYCLE_END",
    "ALIGN_MID_CYCLE",
    "N_NOISE_PARAMS",
    "R_FLOOR_M_S2",
    "AttitudeBatch",
    "alignment_code",
    "attitude_cycles_batch",
    "attitude_row",
    "extrapolate_cycle",
    "pack_noise_policy",
    "stage_cycle",
]

# ---------------------------------------------------------------------------------------------------------------------
# scalar helpers (the expressions of ekf.py and NoisePolicy, in the same order of operations)


@jit(inline=True)
def _rate_input_var(
    par: np.ndarray, rate_p: float, rate_q: float, n_avg: int, yaw_interval_s: float
) -> tuple[float, float, float]:
    """(σ_p², σ_q², σ_r²) of ``NoisePolicy.rate_input_var``."""
    var_p = par[NP_RATE_VAR] / n_avg
    var_q = var_p
    var_r = 2.0 * par[NP_HEADING_VAR] / yaw_interval_s**2
    if par[NP_HONEST] != 0.0:
        floor = par[NP_RATE_FLOOR_VAR]
        var_p, var_q, var_r = var_p + floor, var_q + floor, var_r + floor
        if par[NP_HARDWARE_GYRO] != 0.0:
            k = par[NP_SQUARE_LAW_K]
            var_p += (k * (2.0 * math.sqrt(abs(rate_p) / k) + 1.0)) ** 2 / 12.0
            var_q += (k * (2.0 * math.sqrt(abs(rate_q) / k) + 1.0)) ** 2 / 12.0
    return var_p, var_q, var_r


@jit(inline=True)
def _process_cov(
    par: np.ndarray,
    phi: float,
    theta: float,
    rate_p: float,
    rate_q: float,
    dt_s: float,
    n_avg: int,
    yaw_interval_s: float,
) -> tuple[float, float, float]:
    """(Q₀₀, Q₀₁, Q₁₁) of ``NoisePolicy.process_cov`` at x = [φ, θ] for the input rates p, q."""
    var_p, var_q, var_r = _rate_input_var(par, rate_p, rate_q, n_avg, yaw_interval_s)
    s, c, t = math.sin(phi), math.cos(phi), math.tan(theta)
    dt2 = dt_s * dt_s
    model = par[NP_MODEL_VAR] * dt_s / par[NP_MODEL_INTERVAL]
    q00 = dt2 * (var_p + t * t * (s * s * var_q + c * c * var_r)) + model
    q01 = dt2 * s * c * t * (var_q - var_r)
    q11 = dt2 * (c * c * var_q + s * s * var_r) + model
    return q00, q01, q11


@jit(inline=True)
def _measurement_var(par: np.ndarray, ax: float, ay: float, az: float, n_avg: int) -> tuple[float, float, float]:
    """The diagonal of R of ``NoisePolicy.measurement_cov`` for a cycle average of ``n_avg`` samples (not raw)."""
    floor = R_FLOOR_M_S2**2
    r0 = par[NP_ACCEL_VAR] / n_avg + floor
    r1 = par[NP_ACCEL_VAR + 1] / n_avg + floor
    r2 = par[NP_ACCEL_VAR + 2] / n_avg + floor
    if par[NP_HONEST] != 0.0:
        extra = par[NP_ACCEL_QUANT_VAR]
        dyn = par[NP_DYNAMIC_VAR]
        r0 = r0 + extra + dyn
        r1 = r1 + extra + dyn
        r2 = r2 + extra + dyn
        dev = math.sqrt(ax * ax + ay * ay + az * az) - par[NP_GRAVITY]
        norm = par[NP_NORM_GAIN] * dev**2
        r0 = r0 + norm
        r1 = r1 + norm
        r2 = r2 + norm
    return r0, r1, r2


@jit(inline=True)
def _euler_step(phi: float, theta: float, p: float, q: float, r: float, dt_s: float) -> tuple[float, float]:
    """The Euler step x + Δt·f(x, u) (``ekf.process_model``)."""
    s, c, t = math.sin(phi), math.cos(phi), math.tan(theta)
    return phi + dt_s * (p + q * s * t + r * c * t), theta + dt_s * (q * c - r * s)


@jit(inline=True)
def _transition(phi: float, theta: float, q: float, r: float, dt_s: float) -> tuple[float, float, float, float]:
    """Φ = I + Δt·∂f/∂x (``ekf.process_jacobian``), as (Φ₀₀, Φ₀₁, Φ₁₀, Φ₁₁)."""
    s, c = math.sin(phi), math.cos(phi)
    t, sec2 = math.tan(theta), 1.0 / math.cos(theta) ** 2
    return 1.0 + dt_s * ((q * c - r * s) * t), dt_s * ((q * s + r * c) * sec2), dt_s * (-q * s - r * c), 1.0


@jit(inline=True)
def _covariance_step(
    f00: float,
    f01: float,
    f10: float,
    f11: float,
    p00: float,
    p01: float,
    p10: float,
    p11: float,
    q00: float,
    q01: float,
    q11: float,
) -> tuple[float, float, float, float]:
    """Φ P Φᵀ + Q, evaluated as (Φ P) Φᵀ like ``numpy.dot``."""
    a00 = f00 * p00 + f01 * p10
    a01 = f00 * p01 + f01 * p11
    a10 = f10 * p00 + f11 * p10
    a11 = f10 * p01 + f11 * p11
    return (
        a00 * f00 + a01 * f01 + q00,
        a00 * f10 + a01 * f11 + q01,
        a10 * f00 + a11 * f01 + q01,
        a10 * f10 + a11 * f11 + q11,
    )


@jit(inline=True)
def _from_accel(ax: float, ay: float, az: float) -> tuple[float, float]:
    """[φ, θ] of a specific force taken as gravity (``ekf.attitude_from_accel``)."""
    return math.atan2(-ay, -az), math.atan2(ax, math.hypot(ay, az))


@jit(inline=True)
def _joseph_update(
    x: np.ndarray,
    p: np.ndarray,
    ax: float,
    ay: float,
    az: float,
    r0: float,
    r1: float,
    r2: float,
    g: float,
) -> None:
    """The filterpy EKF update of (x, P) in place with z = [a_x, a_y, a_z] and R = diag(r0, r1, r2)."""
    phi, theta = x[0], x[1]
    sp, cp, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    # H (3×2) and h(x)
    h00, h01 = 0.0, g * ct
    h10, h11 = -g * cp * ct, g * sp * st
    h20, h21 = g * sp * ct, g * cp * st
    y0 = ax - g * st
    y1 = ay - (-g * ct * sp)
    y2 = az - (-g * ct * cp)
    p00, p01, p10, p11 = p[0, 0], p[0, 1], p[1, 0], p[1, 1]
    # PHᵀ (2×3)
    b00 = p00 * h00 + p01 * h01
    b01 = p00 * h10 + p01 * h11
    b02 = p00 * h20 + p01 * h21
    b10 = p10 * h00 + p11 * h01
    b11 = p10 * h10 + p11 * h11
    b12 = p10 * h20 + p11 * h21
    # S = H PHᵀ + R (3×3)
    s00 = h00 * b00 + h01 * b10 + r0
    s01 = h00 * b01 + h01 * b11
    s02 = h00 * b02 + h01 * b12
    s10 = h10 * b00 + h11 * b10
    s11 = h10 * b01 + h11 * b11 + r1
    s12 = h10 * b02 + h11 * b12
    s20 = h20 * b00 + h21 * b10
    s21 = h20 * b01 + h21 * b11
    s22 = h20 * b02 + h21 * b12 + r2
    # S⁻¹ = adj(S)/det(S)
    c00 = s11 * s22 - s12 * s21
    c01 = s02 * s21 - s01 * s22
    c02 = s01 * s12 - s02 * s11
    c10 = s12 * s20 - s10 * s22
    c11 = s00 * s22 - s02 * s20
    c12 = s02 * s10 - s00 * s12
    c20 = s10 * s21 - s11 * s20
    c21 = s01 * s20 - s00 * s21
    c22 = s00 * s11 - s01 * s10
    inv_det = 1.0 / (s00 * c00 + s01 * c10 + s02 * c20)
    i00, i01, i02 = c00 * inv_det, c01 * inv_det, c02 * inv_det
    i10, i11, i12 = c10 * inv_det, c11 * inv_det, c12 * inv_det
    i20, i21, i22 = c20 * inv_det, c21 * inv_det, c22 * inv_det
    # K = PHᵀ S⁻¹ (2×3)
    k00 = b00 * i00 + b01 * i10 + b02 * i20
    k01 = b00 * i01 + b01 * i11 + b02 * i21
    k02 = b00 * i02 + b01 * i12 + b02 * i22
    k10 = b10 * i00 + b11 * i10 + b12 * i20
    k11 = b10 * i01 + b11 * i11 + b12 * i21
    k12 = b10 * i02 + b11 * i12 + b12 * i22
    x[0] = phi + (k00 * y0 + k01 * y1 + k02 * y2)
    x[1] = theta + (k10 * y0 + k11 * y1 + k12 * y2)
    # I − KH (2×2)
    m00 = 1.0 - (k00 * h00 + k01 * h10 + k02 * h20)
    m01 = 0.0 - (k00 * h01 + k01 * h11 + k02 * h21)
    m10 = 0.0 - (k10 * h00 + k11 * h10 + k12 * h20)
    m11 = 1.0 - (k10 * h01 + k11 * h11 + k12 * h21)
    # (I − KH) P (I − KH)ᵀ + K R Kᵀ
    a00 = m00 * p00 + m01 * p10
    a01 = m00 * p01 + m01 * p11
    a10 = m10 * p00 + m11 * p10
    a11 = m10 * p01 + m11 * p11
    kr00, kr01, kr02 = k00 * r0, k01 * r1, k02 * r2
    kr10, kr11, kr12 = k10 * r0, k11 * r1, k12 * r2
    p[0, 0] = (a00 * m00 + a01 * m01) + (kr00 * k00 + kr01 * k01 + kr02 * k02)
    p[0, 1] = (a00 * m10 + a01 * m11) + (kr00 * k10 + kr01 * k11 + kr02 * k12)
    p[1, 0] = (a10 * m00 + a11 * m01) + (kr10 * k00 + kr11 * k01 + kr12 * k02)
    p[1, 1] = (a10 * m10 + a11 * m11) + (kr10 * k10 + kr11 * k11 + kr12 * k12)


@jit(inline=True)
def _extrapolate(
    par: np.ndarray,
    x: np.ndarray,
    p: np.ndarray,
    rate_p: float,
    rate_q: float,
    r: float,
    dt_s: float,
    n_avg: int,
    yaw_interval_s: float,
    estimate: np.ndarray,
    covariance: np.ndarray,
) -> None:
    """The state carried ``dt_s`` ahead on the rates (not fed back) and Φ P Φᵀ + Q, into the outputs."""
    phi, theta = x[0], x[1]
    f00, f01, f10, f11 = _transition(phi, theta, rate_q, r, dt_s)
    q00, q01, q11 = _process_cov(par, phi, theta, rate_p, rate_q, dt_s, n_avg, yaw_interval_s)
    c00, c01, c10, c11 = _covariance_step(f00, f01, f10, f11, p[0, 0], p[0, 1], p[1, 0], p[1, 1], q00, q01, q11)
    estimate[0], estimate[1] = _euler_step(phi, theta, rate_p, rate_q, r, dt_s)
    covariance[0, 0], covariance[0, 1], covariance[1, 0], covariance[1, 1] = c00, c01, c10, c11


@jit(inline=True)
def _attitude_cycle(
    agg: np.ndarray,
    par: np.ndarray,
    n: int,
    cycle_s: float,
    alignment: int,
    first: bool,
    x: np.ndarray,
    p: np.ndarray,
    prev_half: np.ndarray,
    estimate: np.ndarray,
    covariance: np.ndarray,
) -> None:
    """One cycle of one vehicle (the body of ``attitude_cycles_batch``)."""
    ax, ay, az = agg[A_ACCEL_MEAN], agg[A_ACCEL_MEAN + 1], agg[A_ACCEL_MEAN + 2]
    r = agg[A_YAW_RATE_CYCLE]
    if first:
        x[0], x[1] = _from_accel(ax, ay, az)
        p[0, 0], p[0, 1], p[1, 0], p[1, 1] = par[NP_P0_VAR], 0.0, 0.0, par[NP_P0_VAR]
    else:
        if alignment == ALIGN_CYCLE_END:
            up, uq = agg[A_RATE_MEAN], agg[A_RATE_MEAN + 1]
        else:
            up = 0.5 * (prev_half[0] + agg[A_RATE_HALF0])
            uq = 0.5 * (prev_half[1] + agg[A_RATE_HALF0 + 1])
        phi, theta = x[0], x[1]
        f00, f01, f10, f11 = _transition(phi, theta, uq, r, cycle_s)
        q00, q01, q11 = _process_cov(par, phi, theta, up, uq, cycle_s, n, cycle_s)
        x[0], x[1] = _euler_step(phi, theta, up, uq, r, cycle_s)
        p[0, 0], p[0, 1], p[1, 0], p[1, 1] = _covariance_step(
            f00, f01, f10, f11, p[0, 0], p[0, 1], p[1, 0], p[1, 1], q00, q01, q11
        )
        r0, r1, r2 = _measurement_var(par, ax, ay, az, n)
        _joseph_update(x, p, ax, ay, az, r0, r1, r2, par[NP_GRAVITY])
    if alignment == ALIGN_CYCLE_END:
        estimate[0], estimate[1] = x[0], x[1]
        covariance[0, 0], covariance[0, 1], covariance[1, 0], covariance[1, 1] = p[0, 0], p[0, 1], p[1, 0], p[1, 1]
    else:
        h1p, h1q = agg[A_RATE_HALF1], agg[A_RATE_HALF1 + 1]
        prev_half[0], prev_half[1] = h1p, h1q
        _extrapolate(par, x, p, h1p, h1q, r, 0.5 * cycle_s, max(1, n - n // 2), cycle_s, estimate, covariance)


attitude_row = _attitude_cycle  # one vehicle's row of ``attitude_cycles_batch`` (for fused kernels)


@jit(parallel=True)
def attitude_cycles_batch(
    aggregates: np.ndarray,
    params: np.ndarray,
    n_samples: int,
    cycle_s: float,
    alignment: int,
    active: np.ndarray,
    x: np.ndarray,
    p: np.ndarray,
    prev_half: np.ndarray,
    cycles: np.ndarray,
    estimate: np.ndarray,
    covariance: np.ndarray,
) -> None:
    """One fin cycle of the cycle-mode attitude EKF for every active row, in parallel over rows.

    Row v does what ``AttitudeEstimator.step_cycle`` does in cycle mode: on its first cycle (``cycles[v] == 0``)
    x = the accelerometer tilt of the cycle mean and P = P₀; afterwards one predict over the cycle (from mid-cycle to
    mid-cycle on the averaged half-cycle rates with ``mid_cycle``, on the cycle mean rate with ``cycle_end``) and one
    Joseph-form update with the cycle-mean specific force. Inactive rows are left untouched (state and outputs).

    Args:
        aggregates: the cycle's aggregate rows (N, ``N_AGGREGATES``) (``fin_env.sensing.layout``).
        params: noise-policy rows (N, ``N_NOISE_PARAMS``) (``pack_noise_policy``).
        n_samples: sensor samples per cycle (the averages' sample count).
        cycle_s: fin cycle T (s).
        alignment: ``ALIGN_MID_CYCLE`` or ``ALIGN_CYCLE_END`` (``alignment_code``).
        active: rows to step, bool (N,).
        x: filter state [φ, θ] (rad), (N, 2), updated in place (the posterior).
        p: its covariance (rad²), (N, 2, 2), updated in place.
        prev_half: second-half mean rate [p̂, q̂] of each row's previous cycle (rad/s), (N, 2), updated in place.
        cycles: cycles processed per row, int64 (N,), incremented; set a row to 0 to reinitialise it.
        estimate: out, the cycle-end estimate [φ̂, θ̂] (rad), (N, 2).
        covariance: out, its covariance (rad²), (N, 2, 2).
    """
    for v in prange(aggregates.shape[0]):
        if active[v]:
            _attitude_cycle(
                aggregates[v],
                params[v],
                n_samples,
                cycle_s,
                alignment,
                cycles[v] == 0,
                x[v],
                p[v],
                prev_half[v],
                estimate[v],
                covariance[v],
            )
            cycles[v] += 1


# ---------------------------------------------------------------------------------------------------------------------
# the single-vehicle filterpy path's staging (AttitudeEstimator, cycle mode after the first cycle)


@jit
def stage_cycle(
    accel_mean: np.ndarray,
    rate_mean: np.ndarray,
    rate_halves: np.ndarray,
    yaw_rate: float,
    par: np.ndarray,
    n: int,
    cycle_s: float,
    alignment: int,
    x: np.ndarray,
    prev_half: np.ndarray,
    gyro_x: np.ndarray,
    work: np.ndarray,
) -> None:
    """Everything filterpy's predict and update need for one cycle, evaluated at the current state, into ``work``.

    Writes the rate input u, Φ, Q, x⁻ = x + T·f(x, u), H and h at x⁻, R (the ``W_*`` slices of ``work``, float64
    (``N_WORK``,)) and the gyro-only integrator's next state; with ``mid_cycle`` also ``prev_half`` ← the cycle's
    second-half rate.

    Args:
        accel_mean: cycle-mean specific force (m/s²), (3,).
        rate_mean: cycle-mean rate [p̂, q̂] (rad/s), (2,).
        rate_halves: half-cycle mean rates (rad/s), (2, 2).
        yaw_rate: compass yaw rate of the cycle (rad/s).
        par: noise-policy row (``N_NOISE_PARAMS``,).
        n: samples per cycle.
        cycle_s: fin cycle T (s).
        alignment: ``ALIGN_MID_CYCLE`` or ``ALIGN_CYCLE_END``.
        x: the filter's posterior [φ, θ] (rad), (2,).
        prev_half: previous cycle's second-half rate (rad/s), (2,), updated with ``mid_cycle``.
        gyro_x: the gyro-only integrator's state (rad), (2,), read only.
        work: the staging buffer, (``N_WORK``,).
    """
    r = yaw_rate
    if alignment == ALIGN_CYCLE_END:
        up, uq = rate_mean[0], rate_mean[1]
    else:
        up = 0.5 * (prev_half[0] + rate_halves[0, 0])
        uq = 0.5 * (prev_half[1] + rate_halves[0, 1])
        prev_half[0], prev_half[1] = rate_halves[1, 0], rate_halves[1, 1]
    phi, theta = x[0], x[1]
    work[W_U], work[W_U + 1], work[W_U + 2] = up, uq, r
    work[W_PHI], work[W_PHI + 1], work[W_PHI + 2], work[W_PHI + 3] = _transition(phi, theta, uq, r, cycle_s)
    q00, q01, q11 = _process_cov(par, phi, theta, up, uq, cycle_s, n, cycle_s)
    work[W_Q], work[W_Q + 1], work[W_Q + 2], work[W_Q + 3] = q00, q01, q01, q11
    xp, tp = _euler_step(phi, theta, up, uq, r, cycle_s)
    work[W_X_PRIOR], work[W_X_PRIOR + 1] = xp, tp
    g = par[NP_GRAVITY]
    sp, cp, st, ct = math.sin(xp), math.cos(xp), math.sin(tp), math.cos(tp)
    work[W_H], work[W_H + 1] = 0.0, g * ct
    work[W_H + 2], work[W_H + 3] = -g * cp * ct, g * sp * st
    work[W_H + 4], work[W_H + 5] = g * sp * ct, g * cp * st
    work[W_HX], work[W_HX + 1], work[W_HX + 2] = g * st, -g * ct * sp, -g * ct * cp
    r0, r1, r2 = _measurement_var(par, accel_mean[0], accel_mean[1], accel_mean[2], n)
    for i in range(9):
        work[W_R + i] = 0.0
    work[W_R], work[W_R + 4], work[W_R + 8] = r0, r1, r2
    work[W_GYRO], work[W_GYRO + 1] = _euler_step(gyro_x[0], gyro_x[1], rate_mean[0], rate_mean[1], r, cycle_s)


@jit
def extrapolate_cycle(
    par: np.ndarray,
    x: np.ndarray,
    p: np.ndarray,
    rate_halves: np.ndarray,
    yaw_rate: float,
    n: int,
    cycle_s: float,
    estimate: np.ndarray,
    covariance: np.ndarray,
) -> None:
    """The ``mid_cycle`` output: the posterior carried half a cycle ahead on the second-half rate, not fed back.

    Args:
        par: noise-policy row (``N_NOISE_PARAMS``,).
        x: the posterior [φ, θ] at mid-cycle (rad), (2,).
        p: its covariance (rad²), (2, 2).
        rate_halves: half-cycle mean rates (rad/s), (2, 2); the second half is used.
        yaw_rate: compass yaw rate of the cycle (rad/s).
        n: samples per cycle.
        cycle_s: fin cycle T (s).
        estimate: out, the cycle-end [φ̂, θ̂] (rad), (2,).
        covariance: out, its covariance (rad²), (2, 2).
    """
    _extrapolate(
        par,
        x,
        p,
        rate_halves[1, 0],
        rate_halves[1, 1],
        yaw_rate,
        0.5 * cycle_s,
        max(1, n - n // 2),
        cycle_s,
        estimate,
        covariance,
    )


class AttitudeBatch:
    """State arrays of N cycle-mode attitude EKFs and their per-cycle step (a thin owner of the compiled kernel).

    Args:
        policies: one noise policy per vehicle, or one for all (all in cycle mode, one alignment).
        n_vehicles: N.
        n_samples: sensor samples per cycle.
        cycle_s: fin cycle T (s).

    Attributes:
        params: noise-policy rows (N, ``N_NOISE_PARAMS``); rewrite a row with ``pack_noise_policy(p, params[v])``.
        x, p, prev_half, cycles: the filter states (see ``attitude_cycles_batch``).
        estimate, covariance: the cycle-end outputs of the last step.

    Raises:
        ConfigError: if a policy is not in cycle mode, or the alignments differ.
    """

    def __init__(self, policies: NoisePolicy | list[NoisePolicy], n_vehicles: int, n_samples: int, cycle_s: float):
        rows = policies if isinstance(policies, list) else [policies] * n_vehicles
        if len(rows) != n_vehicles:
            raise ValueError(f"{len(rows)} noise policies for {n_vehicles} vehicles")
        codes = {alignment_code(policy.ekf) for policy in rows}
        if len(codes) != 1:
            raise ConfigError("ekf.alignment must be the same for every vehicle of a batch")
        self.alignment = codes.pop()
        self.n_samples = n_samples
        self.cycle_s = cycle_s
        self.params = np.zeros((n_vehicles, N_NOISE_PARAMS))
        for v, policy in enumerate(rows):
            pack_noise_policy(policy, self.params[v])
        self.x = np.zeros((n_vehicles, 2))
        self.p = np.zeros((n_vehicles, 2, 2))
        self.prev_half = np.zeros((n_vehicles, 2))
        self.cycles = np.zeros(n_vehicles, dtype=np.int64)
        self.estimate = np.zeros((n_vehicles, 2))
        self.covariance = np.zeros((n_vehicles, 2, 2))
        self._all = np.ones(n_vehicles, dtype=np.bool_)

    def reset(self, rows: np.ndarray | None = None) -> None:
        """Make the selected rows (a bool mask or indices; all if None) initialise from their next cycle."""
        if rows is None:
            self.cycles[:] = 0
        else:
            self.cycles[rows] = 0

    def step(self, aggregates: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        """Step the active rows (bool (N,), all if None) on ``aggregates`` (N, ``N_AGGREGATES``); returns estimate."""
        if aggregates.shape != (self.x.shape[0], N_AGGREGATES):
            raise ValueError(f"aggregates has shape {aggregates.shape}, expected {(self.x.shape[0], N_AGGREGATES)}")
        attitude_cycles_batch(
            np.ascontiguousarray(aggregates, dtype=np.float64),
            self.params,
            self.n_samples,
            self.cycle_s,
            self.alignment,
            self._all if active is None else np.ascontiguousarray(active, dtype=np.bool_),
            self.x,
            self.p,
            self.prev_half,
            self.cycles,
            self.estimate,
            self.covariance,
        )
        return self.estimate
