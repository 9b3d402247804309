"""The INS sensor suite: all four sensors sampled from the plant's substep record in one compiled call per fin cycle.

``SensorSuite.measure_cycle`` reads ``Plant.record_x`` / ``record_xdot`` (the state and its derivative at the start
of each RK4 substep) and, in one compiled call, computes the true sensed quantities at every substep, runs the four
sensor models (each equation is a compiled function in ``fin_env.sensing.sensors`` / ``compass``, shared with the
readable reference classes there; this module holds the sampling, the draw order and the state) and the cycle
aggregates (``fin_env.sensing.layout``). The analog filters run at the substep rate (100 Hz by default, exact
discretisation); samples are taken at ``sample_rate_hz`` (50 Hz: every second substep). Sample j of a cycle is taken
at substep j·stride + stride//2, the middle of its sampling interval, so the average of a cycle's samples is centred
on mid-cycle; the attitude EKF relies on that (``EKFConfig.alignment``).

True body specific force at the CG (the accelerometer sits at the CG):
f_b = ν̇₁ + ω × ν₁ − g·R(q)ᵀ e₃, with ν̇₁ from the record, so the flapping-induced accelerations are included.

**Noise.** Every random value comes from a counter-based stream (``fin_env.sensing.noise``): one uint64 key per
sensor (``K_*``), drawn from the run's ``Generator`` when the suite is built, and one counter per sensor carried in
the state row. A sensor consumes its stream in exactly the order its reference class draws from its generator
(per-run constants at reset; per cycle: the filter priming on the first cycle, the substep white noise in
row-major (substep, channel) order, then the count-domain noise; the compass: the uniforms of its updates, then the
normals). Switching one sensor to ideal therefore leaves the other sensors' noise unchanged.

**Flat rows.** A vehicle's sensors are three flat rows, so a vector env can hold N of them as (N, ·) arrays:

- ``params`` (``N_PARAMS`` float64, ``pack_sensor_params``): the sampling structure and every sensor constant,
  indices ``P_*``. Mode fields hold ``MODE_HARDWARE``, ``MODE_GAUSSIAN`` or ``MODE_IDEAL``.
- ``state`` (``N_STATE`` float64): the carried per-run state, indices ``S_*``: the filter states y, u and the
  Ornstein-Uhlenbeck noise n of the accelerometer (3 each) and the gyro (2 each), their primed flags, the per-run
  accelerometer bias (3, m/s²) and gyro zero-count error (2, counts), the compass state (last heading, has-one
  flag, Gauss-Markov error, last update's rate) and the four stream counters.
- ``keys`` (``N_KEYS`` uint64): the four stream keys, indices ``K_*``.

``init_sensor_row`` fills one vehicle's rows exactly as ``SensorSuite(config, vehicle, rng)`` starts;
``sense_cycle`` (one row) and ``sense_cycles_batch`` (N rows, parallel) advance them by one fin cycle and write the
aggregates; ``SensorSuite.measure_cycle`` runs the same inner function and also returns every sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fin_env._compile import jit, prange
from fin_env.config import (
    AccelerometerConfig,
    CompassConfig,
    ConfigError,
    DepthSensorConfig,
    GyroConfig,
    SensorsConfig,
    VehicleConfig,
)
from fin_env.dynamics.lanes import LANES, NARROW_LANES
from fin_env.dynamics.packing import I_NU, I_POS, I_QUAT
from fin_env.dynamics.rigid_body import euler_from_quaternion, specific_force_body
from fin_env.sensing.compass import Compass, compass_reading, compass_yaw_rate
from fin_env.sensing.layout import (
    A_ACCEL_MEAN,
    A_DEPTH_LAST,
    A_DEPTH_MEAN,
    A_HEADING_LAST,
    A_HEADING_MEAN,
    A_RATE_HALF0,
    A_RATE_HALF1,
    A_RATE_MEAN,
    A_YAW_RATE_CYCLE,
    N_AGGREGATES,
)
from fin_env.sensing.noise import (
    CounterStream,
    fill_standard_normal_at,
    standard_normal,
    uniform,
)
from fin_env.sensing.sensors import (
    DEG,
    STANDARD_GRAVITY,
    accelerometer_noise_std,
    accelerometer_sample,
    depth_sample,
    filter_noise_step,
    gyro_max_count,
    gyro_noise_std,
    gyro_rate,
    lowpass_coefficients,
    ou_gain,
)

__all__ = [
    "K_ACCEL",
    "K_COMPASS",
    "K_DEPTH",
    "K_GYRO",
    "MODE_GAUSSIAN",
    "MODE_HARDWARE",
    "MODE_IDEAL",
    "N_KEYS",
    "N_PARAMS",
    "N_STATE",
    "N_TRUTH",
    "T_FX",
    "T_P",
    "T_PHI",
    "T_PSI",
    "T_Q",
    "T_THETA",
    "T_Z",
    "CycleSamples",
    "SensorSuite",
    "draw_sensor_keys",
    "init_sensor_row",
    "lane_substep_truth",
    "pack_sensor_params",
    "reset_sensor_state",
    "restart_sensor_row",
    "sense_cycle",
    "sense_cycles_batch",
    "sense_row",
    "sense_scratch",
    "sense_truth_row",
    "substep_truth",
]

# columns of the truth table
T_FX, T_FY, T_FZ, T_P, T_Q, T_Z, T_PHI, T_THETA, T_PSI = range(9)
N_TRUTH = 9

MODE_HARDWARE, MODE_GAUSSIAN, MODE_IDEAL = 0.0, 1.0, 2.0

# ---------------------------------------------------------------------------------------------------------------------
# params row (float64): sampling structure, then per sensor its mode and constants (SI units, angles in rad)
P_N_SUB = 0  # substeps per cycle
P_STRIDE = 1  # substeps per sample
P_OFFSET = 2  # substep of the first sample
P_N_SAMPLES = 3  # samples per cycle
P_HALF = 4  # samples in the first half of the cycle
P_DT = 5  # substep (s)
P_GRAVITY = 6  # g of the plant (m/s²)
P_ACC_MODE = 7
P_ACC_A, P_ACC_B0, P_ACC_B1 = 8, 9, 10  # the low-pass's first-order-hold coefficients
P_ACC_G = 11  # √(1 − a²), the OU innovation gain
P_ACC_STD = 12  # 3: stationary noise σ per axis (m/s²)
P_ACC_LSB = 15  # ADC step (m/s²)
P_ACC_LIMIT = 16  # saturation (m/s²)
P_ACC_BIAS = 17  # 3: nominal bias (m/s²)
P_ACC_BIAS_STD = 20  # std of the per-run random bias (m/s²)
P_GYR_MODE = 21
P_GYR_A, P_GYR_B0, P_GYR_B1, P_GYR_G = 22, 23, 24, 25
P_GYR_STD = 26  # 2: stationary noise σ of p, q (rad/s)
P_GYR_RATE_BIAS = 28  # 2: constant rate bias (rad/s)
P_GYR_K = 30  # square-law constant (rad/s per count²)
P_GYR_LIMIT = 31  # saturation (rad/s)
P_GYR_N_MAX = 32  # largest count
P_GYR_COUNT_STD = 33  # count-domain noise (counts)
P_GYR_ZCE = 34  # 2: nominal zero-count error (counts)
P_GYR_ZCE_STD = 36  # std of the per-run random zero-count error (counts)
P_DEP_MODE = 37
P_DEP_STD = 38  # white noise (m)
P_DEP_BIAS = 39  # bias (m)
P_DEP_LSB = 40  # depth per count (m)
P_DEP_ZERO = 41  # count at zero depth
P_DEP_MAX_COUNT = 42  # 2^bits − 1
P_CMP_MODE = 43
P_CMP_BOUND = 44  # 4: accuracy, max accuracy, tilt threshold, tilt per 1° growth (rad)
P_CMP_RESOLUTION = 48  # output resolution (rad), 0 = none
P_CMP_GM_A = 49  # Gauss-Markov decay per update
P_CMP_GM_GAIN = 50  # Gauss-Markov innovation gain (rad)
P_CMP_UPDATE_STRIDE = 51  # substeps per compass update
P_CMP_UPDATE_OFFSET = 52  # substep of the first update
P_CMP_UPDATE_DT = 53  # time between updates (s)
N_PARAMS = 54

# state row (float64)
S_ACC_Y, S_ACC_U, S_ACC_N = 0, 3, 6  # 3 each: filter output, last input, OU noise (m/s²)
S_ACC_BIAS = 9  # 3: this run's bias (m/s²)
S_ACC_PRIMED = 12  # 1 once the filter has started
S_GYR_Y, S_GYR_U, S_GYR_N = 13, 15, 17  # 2 each (rad/s)
S_GYR_ZCE = 19  # 2: this run's zero-count error (counts)
S_GYR_PRIMED = 21
S_CMP = 22  # 4: last heading (rad), 1 if there is one, Gauss-Markov error (rad), last update's rate (rad/s)
S_CTR_ACC, S_CTR_GYR, S_CTR_DEP, S_CTR_CMP = 26, 27, 28, 29  # stream counters (whole numbers)
N_STATE = 30

# keys row (uint64)
K_ACCEL, K_GYRO, K_DEPTH, K_COMPASS = 0, 1, 2, 3
N_KEYS = 4

# the per-sample buffer of SensorSuite: segments of a flat float64 array, each a C-contiguous view
_B_T, _B_ACC, _B_RATE, _B_DEPTH, _B_HEADING, _B_YAW, _B_TRUTH, _B_AGG = 0, 1, 4, 6, 7, 8, 9, 18  # × n_samples


# ---------------------------------------------------------------------------------------------------------------------
# compiled kernels


@jit
def _truth_at(record_x: np.ndarray, record_xdot: np.ndarray, s: int, gravity: float, out: np.ndarray) -> None:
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
def _euler_at(record_x: np.ndarray, s: int, out: np.ndarray) -> None:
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
        _truth_at(record_x, record_xdot, s, gravity, out)
        _euler_at(record_x, s, out)


@jit
def _filter_block(
    truth: np.ndarray,
    col: int,
    n_ch: int,
    params: np.ndarray,
    p_coef: int,
    p_std: int,
    state: np.ndarray,
    s_y: int,
    key: int,
    ctr: float,
    analog: np.ndarray,
) -> None:
    """Low-pass plus OU noise of ``n_ch`` channels at every substep into ``analog`` (n_sub·n_ch, row-major).

    The noise of substep k, channel c is stream value ``ctr`` + k·n_ch + c. Channels are the inner loop, so their
    independent recursions overlap in the CPU.
    """
    a, b0, b1, g = params[p_coef], params[p_coef + 1], params[p_coef + 2], params[p_coef + 3]
    n_sub = truth.shape[0]
    fill_standard_normal_at(key, ctr, analog, 0, n_sub * n_ch)  # the draws first (they overlap), then the recursions
    for k in range(n_sub):
        for c in range(n_ch):
            x = truth[k, col + c]
            y, nz = filter_noise_step(
                a,
                b0,
                b1,
                g,
                params[p_std + c],
                state[s_y + c],
                state[s_y + n_ch + c],
                x,
                state[s_y + 2 * n_ch + c],
                analog[k * n_ch + c],
            )
            state[s_y + c] = y
            state[s_y + n_ch + c] = x
            state[s_y + 2 * n_ch + c] = nz
            analog[k * n_ch + c] = y + nz


@jit
def _prime(
    truth: np.ndarray,
    col: int,
    n_ch: int,
    params: np.ndarray,
    p_std: int,
    state: np.ndarray,
    s_y: int,
    key: int,
    ctr: float,
) -> None:
    """Start a filter in steady state on the first substep, its noise at a stationary draw."""
    for c in range(n_ch):
        state[s_y + c] = truth[0, col + c]
        state[s_y + n_ch + c] = truth[0, col + c]
        state[s_y + 2 * n_ch + c] = params[p_std + c] * standard_normal(key, ctr + c)


@jit
def _sense(
    record_x: np.ndarray,
    record_xdot: np.ndarray,
    params: np.ndarray,
    state: np.ndarray,
    keys: np.ndarray,
    full: bool,
    cycle_start_s: float,
    truth: np.ndarray,
    buf: np.ndarray,
    scratch: np.ndarray,
    agg: np.ndarray,
) -> None:
    """One fin cycle of all four sensors and the aggregates; the inner function of every public kernel.

    Args:
        record_x: the substep record of the state, (n_sub, 13).
        record_xdot: the state derivative at the substeps, (n_sub, 13).
        params: the vehicle's parameter row (``P_*``).
        state: its state row (``S_*``), advanced.
        keys: its stream keys (``K_*``).
        full: also fill the Euler angles of every substep in ``truth`` and the truth and times of the samples in
            ``buf`` (``SensorSuite``); otherwise only what the sensors need.
        cycle_start_s: start of the cycle (s), for the sample times.
        truth: scratch (n_sub, 9), the substep truth (``T_*``).
        buf: the per-sample buffer (≥ 18·n float64, segments ``_B_*``·n).
        scratch: ≥ 4·n_sub + 1 float64.
        agg: the aggregates row (``N_AGGREGATES``), written.
    """
    gravity = params[P_GRAVITY]
    for k in range(record_x.shape[0]):
        _truth_at(record_x, record_xdot, k, gravity, truth)
        if full:
            _euler_at(record_x, k, truth)
    _sense_truth(record_x, params, state, keys, full, cycle_start_s, truth, buf, scratch, agg)


@jit
def _sense_truth(
    record_x: np.ndarray,
    params: np.ndarray,
    state: np.ndarray,
    keys: np.ndarray,
    full: bool,
    cycle_start_s: float,
    truth: np.ndarray,
    buf: np.ndarray,
    scratch: np.ndarray,
    agg: np.ndarray,
) -> None:
    """``_sense`` after the substep truth.

    ``truth`` holds columns ``T_FX`` … ``T_Z`` of every substep (with ``full`` the Euler angles too); ``record_x`` is
    read only for the Euler angles at the compass updates.
    """
    n_sub = record_x.shape[0]
    stride = int(params[P_STRIDE])
    offset = int(params[P_OFFSET])
    n = int(params[P_N_SAMPLES])
    if full:
        dt = params[P_DT]
        for j in range(n):
            buf[_B_T * n + j] = cycle_start_s + float(j * stride + offset) * dt
            kk = j * stride + offset
            for col in range(N_TRUTH):
                buf[_B_TRUTH * n + j * N_TRUTH + col] = truth[kk, col]
    analog = scratch  # its first 3·n_sub entries (indexed, not sliced: a slice is a reference-counted view)

    # accelerometer
    mode = params[P_ACC_MODE]
    key = keys[K_ACCEL]
    ctr = state[S_CTR_ACC]
    out = _B_ACC * n
    if mode == MODE_HARDWARE:
        if state[S_ACC_PRIMED] == 0.0:
            _prime(truth, T_FX, 3, params, P_ACC_STD, state, S_ACC_Y, key, ctr)
            state[S_ACC_PRIMED] = 1.0
            ctr += 3.0
        lsb, limit = params[P_ACC_LSB], params[P_ACC_LIMIT]
        _filter_block(truth, T_FX, 3, params, P_ACC_A, P_ACC_STD, state, S_ACC_Y, key, ctr, analog)
        for j in range(n):
            for c in range(3):
                x = analog[3 * (j * stride + offset) + c]
                buf[out + 3 * j + c] = accelerometer_sample(x, state[S_ACC_BIAS + c], lsb, limit)
        ctr += 3.0 * n_sub
    else:
        for j in range(n):
            for c in range(3):
                value = truth[j * stride + offset, T_FX + c]
                if mode == MODE_GAUSSIAN:
                    value += params[P_ACC_STD + c] * standard_normal(key, ctr + (3 * j + c))
                buf[out + 3 * j + c] = value
        if mode == MODE_GAUSSIAN:
            ctr += 3.0 * n
    state[S_CTR_ACC] = ctr

    # gyro
    mode = params[P_GYR_MODE]
    key = keys[K_GYRO]
    ctr = state[S_CTR_GYR]
    out = _B_RATE * n
    if mode == MODE_HARDWARE:
        if state[S_GYR_PRIMED] == 0.0:
            _prime(truth, T_P, 2, params, P_GYR_STD, state, S_GYR_Y, key, ctr)
            state[S_GYR_PRIMED] = 1.0
            ctr += 2.0
        k_law, limit, n_max = params[P_GYR_K], params[P_GYR_LIMIT], params[P_GYR_N_MAX]
        count_std = params[P_GYR_COUNT_STD]
        ctr_count = ctr + 2.0 * n_sub
        _filter_block(truth, T_P, 2, params, P_GYR_A, P_GYR_STD, state, S_GYR_Y, key, ctr, analog)
        for j in range(n):
            for c in range(2):
                count_noise = 0.0
                if count_std > 0.0:
                    count_noise = count_std * standard_normal(key, ctr_count + (2 * j + c))
                buf[out + 2 * j + c] = gyro_rate(
                    analog[2 * (j * stride + offset) + c],
                    params[P_GYR_RATE_BIAS + c],
                    state[S_GYR_ZCE + c],
                    count_noise,
                    k_law,
                    limit,
                    n_max,
                )
        ctr = ctr_count + (2.0 * n if count_std > 0.0 else 0.0)
    else:
        for j in range(n):
            for c in range(2):
                value = truth[j * stride + offset, T_P + c]
                if mode == MODE_GAUSSIAN:
                    value += params[P_GYR_STD + c] * standard_normal(key, ctr + (2 * j + c))
                buf[out + 2 * j + c] = value
        if mode == MODE_GAUSSIAN:
            ctr += 2.0 * n
    state[S_CTR_GYR] = ctr

    # depth
    mode = params[P_DEP_MODE]
    key = keys[K_DEPTH]
    ctr = state[S_CTR_DEP]
    out = _B_DEPTH * n
    std = params[P_DEP_STD]
    noisy = std > 0.0 and mode != MODE_IDEAL
    lsb, zero, max_count, bias = params[P_DEP_LSB], params[P_DEP_ZERO], params[P_DEP_MAX_COUNT], params[P_DEP_BIAS]
    for j in range(n):
        d = truth[j * stride + offset, T_Z]
        noise = std * standard_normal(key, ctr + j) if noisy else 0.0
        if mode == MODE_HARDWARE:
            d = depth_sample(d, noise, bias, lsb, zero, max_count)
        elif mode == MODE_GAUSSIAN and noisy:
            d = d + noise
        buf[out + j] = d
    if noisy:
        state[S_CTR_DEP] = ctr + n

    # compass (see fin_env.sensing.compass for the readable reference)
    mode = params[P_CMP_MODE]
    key = keys[K_COMPASS]
    ctr = state[S_CTR_CMP]
    up_stride, up_offset = int(params[P_CMP_UPDATE_STRIDE]), int(params[P_CMP_UPDATE_OFFSET])
    update_dt = params[P_CMP_UPDATE_DT]
    gm_a, gm_gain = params[P_CMP_GM_A], params[P_CMP_GM_GAIN]
    n_upd = (n_sub - up_offset + up_stride - 1) // up_stride
    draw_uniform = mode == MODE_HARDWARE
    draw_normal = mode == MODE_GAUSSIAN or (mode == MODE_HARDWARE and gm_gain > 0.0)
    ctr_normal = ctr + n_upd if draw_uniform else ctr
    h0 = 3 * n_sub  # the headings at the updates: scratch[h0 + i], i = 0 … n_upd
    for i in range(n_upd):
        k = up_offset + i * up_stride
        if not full:
            _euler_at(record_x, k, truth)
        scratch[h0 + i + 1], state[S_CMP + 2] = compass_reading(
            truth[k, T_PSI],
            truth[k, T_PHI],
            truth[k, T_THETA],
            uniform(key, ctr + i) if draw_uniform else 0.0,
            standard_normal(key, ctr_normal + i) if draw_normal else 0.0,
            params[P_CMP_BOUND],
            params[P_CMP_BOUND + 1],
            params[P_CMP_BOUND + 2],
            params[P_CMP_BOUND + 3],
            params[P_CMP_RESOLUTION],
            gm_a,
            gm_gain,
            mode,
            state[S_CMP + 2],
        )
    state[S_CTR_CMP] = ctr_normal + n_upd if draw_normal else ctr_normal
    first_block = state[S_CMP + 1] == 0.0
    scratch[h0] = scratch[h0 + 1] if first_block else state[S_CMP]
    out_h, out_r = _B_HEADING * n, _B_YAW * n
    sin_sum = 0.0
    cos_sum = 0.0
    last = -1
    sin_h = cos_h = rate = 0.0
    for j in range(n):  # held values: sin, cos and the rate once per update, not per sample
        kk = j * stride + offset
        i = min(n_upd, (kk - up_offset) // up_stride + 1) if kk >= up_offset else 0
        if i != last:
            last = i
            sin_h = math.sin(scratch[h0 + i])
            cos_h = math.cos(scratch[h0 + i])
            rate = state[S_CMP + 3] if i == 0 else compass_yaw_rate(scratch[h0 + i], scratch[h0 + i - 1], update_dt)
        buf[out_h + j] = scratch[h0 + i]
        buf[out_r + j] = rate
        sin_sum += sin_h
        cos_sum += cos_h
    n_intervals = n_upd - 1 if first_block else n_upd
    block_s = n_intervals * update_dt
    state[S_CMP + 3] = compass_yaw_rate(scratch[h0 + n_upd], scratch[h0 + n_upd - 1], update_dt)
    state[S_CMP] = scratch[h0 + n_upd]
    state[S_CMP + 1] = 1.0
    agg[A_YAW_RATE_CYCLE] = compass_yaw_rate(scratch[h0 + n_upd], scratch[h0], block_s) if n_intervals > 0 else 0.0
    agg[A_HEADING_MEAN] = math.atan2(sin_sum, cos_sum)
    agg[A_HEADING_LAST] = buf[out_h + n - 1]

    # the remaining aggregates
    half = int(params[P_HALF])
    for c in range(3):
        total = 0.0
        for j in range(n):
            total += buf[_B_ACC * n + 3 * j + c]
        agg[A_ACCEL_MEAN + c] = total / n
    for c in range(2):
        first = 0.0
        second = 0.0
        for j in range(half):
            first += buf[_B_RATE * n + 2 * j + c]
        for j in range(half, n):
            second += buf[_B_RATE * n + 2 * j + c]
        agg[A_RATE_MEAN + c] = (first + second) / n
        agg[A_RATE_HALF0 + c] = first / half
        agg[A_RATE_HALF1 + c] = second / (n - half)
    total = 0.0
    for j in range(n):
        total += buf[_B_DEPTH * n + j]
    agg[A_DEPTH_MEAN] = total / n
    agg[A_DEPTH_LAST] = buf[_B_DEPTH * n + n - 1]


@jit
def _measure_cycle(
    record_x: np.ndarray,
    record_xdot: np.ndarray,
    params: np.ndarray,
    state: np.ndarray,
    keys: np.ndarray,
    cycle_start_s: float,
    truth: np.ndarray,
    buf: np.ndarray,
    scratch: np.ndarray,
) -> None:
    """``SensorSuite.measure_cycle``: every sample, the sample truth and times, and the aggregates into ``buf``."""
    n = int(params[P_N_SAMPLES])
    _sense(
        record_x,
        record_xdot,
        params,
        state,
        keys,
        True,
        cycle_start_s,
        truth,
        buf,
        scratch,
        buf[_B_AGG * n : _B_AGG * n + N_AGGREGATES],
    )


@jit
def sense_cycle(
    record_x: np.ndarray,
    record_xdot: np.ndarray,
    params: np.ndarray,
    state: np.ndarray,
    keys: np.ndarray,
    aggregates_out: np.ndarray,
) -> None:
    """One fin cycle of one vehicle's sensors: advance ``state``, write the aggregates.

    The row-v step of ``sense_cycles_batch`` (bit for bit), e.g. for the held pre-launch cycle of one vehicle at
    reset (a record whose every substep is the initial state, with xdot = 0).

    Args:
        record_x: the substep record of the state, (n_sub, 13).
        record_xdot: the state derivative at the substeps, (n_sub, 13).
        params: the vehicle's parameter row (``N_PARAMS``).
        state: its state row (``N_STATE``), advanced in place.
        keys: its stream keys (``N_KEYS`` uint64).
        aggregates_out: (``N_AGGREGATES``,), the cycle aggregates in the ``fin_env.sensing.layout`` order.
    """
    n_sub = record_x.shape[0]
    n = int(params[P_N_SAMPLES])
    truth = np.empty((n_sub, N_TRUTH))
    buf = np.empty(_B_AGG * n)
    scratch = np.empty(4 * n_sub + 1)
    _sense(record_x, record_xdot, params, state, keys, False, 0.0, truth, buf, scratch, aggregates_out)


@jit
def sense_scratch(n_sub: int, n_samples: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scratch arrays (truth, buf, scratch) ``sense_row`` needs for ``n_sub`` substeps and ``n_samples`` samples."""
    return np.empty((n_sub, N_TRUTH)), np.empty(_B_AGG * max(1, n_samples)), np.empty(4 * n_sub + 1)


@jit(inline=True)
def sense_row(
    record_x: np.ndarray,
    record_xdot: np.ndarray,
    params: np.ndarray,
    state: np.ndarray,
    keys: np.ndarray,
    truth: np.ndarray,
    buf: np.ndarray,
    scratch: np.ndarray,
    aggregates_out: np.ndarray,
) -> None:
    """One vehicle's row of ``sense_cycles_batch`` with caller-owned scratch (``sense_scratch``), for fused kernels."""
    _sense(record_x, record_xdot, params, state, keys, False, 0.0, truth, buf, scratch, aggregates_out)


@jit(inline=True)
def sense_truth_row(
    record_x: np.ndarray,
    truth: np.ndarray,
    params: np.ndarray,
    state: np.ndarray,
    keys: np.ndarray,
    buf: np.ndarray,
    scratch: np.ndarray,
    aggregates_out: np.ndarray,
) -> None:
    """``sense_row`` on a substep truth already in ``truth`` (n_sub, 9), e.g. from ``lane_substep_truth``.

    The same numbers as ``sense_row`` on the record the truth came from; ``record_x`` is read only at the compass
    updates (their Euler angles go into ``truth``).
    """
    _sense_truth(record_x, params, state, keys, False, 0.0, truth, buf, scratch, aggregates_out)


@jit
def lane_substep_truth(lane_record: np.ndarray, v0: int, n_valid: int, params: np.ndarray, out: np.ndarray) -> None:
    """The substep truth of a block of ``LANES`` vehicles, from its lane record, one vehicle per SIMD lane.

    ``out[ln, s]`` gets columns ``T_FX`` … ``T_Z`` of substep s of vehicle v0 + ln, as ``_truth_at`` computes them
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


_CHUNK = 16  # vehicles per parallel task (one scratch allocation each)


@jit(parallel=True)
def sense_cycles_batch(
    record_x: np.ndarray,
    record_xdot: np.ndarray,
    params: np.ndarray,
    states: np.ndarray,
    keys: np.ndarray,
    aggregates_out: np.ndarray,
) -> None:
    """One fin cycle of N vehicles' sensors in parallel; row v equals ``sense_cycle`` on row v, bit for bit.

    Args:
        record_x: the substep records of the states, (N, n_sub, 13).
        record_xdot: the state derivatives at the substeps, (N, n_sub, 13).
        params: parameter rows (N, ``N_PARAMS``), one per vehicle (noise levels may differ per vehicle).
        states: state rows (N, ``N_STATE``), advanced in place.
        keys: stream keys (N, ``N_KEYS``) uint64.
        aggregates_out: (N, ``N_AGGREGATES``), the cycle aggregates.
    """
    n_veh = record_x.shape[0]
    n_sub = record_x.shape[1]
    n_max = 1
    for v in range(n_veh):
        n_max = max(n_max, int(params[v, P_N_SAMPLES]))
    n_chunks = (n_veh + _CHUNK - 1) // _CHUNK
    for chunk in prange(n_chunks):
        truth = np.empty((n_sub, N_TRUTH))
        buf = np.empty(_B_AGG * n_max)
        scratch = np.empty(4 * n_sub + 1)
        for v in range(chunk * _CHUNK, min(n_veh, (chunk + 1) * _CHUNK)):
            _sense(
                record_x[v],
                record_xdot[v],
                params[v],
                states[v],
                keys[v],
                False,
                0.0,
                truth,
                buf,
                scratch,
                aggregates_out[v],
            )


@jit
def reset_sensor_state(params: np.ndarray, state: np.ndarray, keys: np.ndarray) -> None:
    """Start a new run on a state row: clear the filters and the compass, draw the per-run constants.

    The accelerometer bias and the gyro zero-count error are their nominal values plus N(0, std²) from the
    sensor's stream at its current counter (only for a hardware sensor with std > 0), as the reference classes'
    ``reset`` draws them. The counters carry on.
    """
    state[S_ACC_PRIMED] = 0.0
    state[S_GYR_PRIMED] = 0.0
    for i in range(4):
        state[S_CMP + i] = 0.0
    draw = params[P_ACC_MODE] == MODE_HARDWARE and params[P_ACC_BIAS_STD] > 0.0
    ctr = state[S_CTR_ACC]
    for c in range(3):
        value = params[P_ACC_BIAS + c]
        if draw:
            value += params[P_ACC_BIAS_STD] * standard_normal(keys[K_ACCEL], ctr + c)
        state[S_ACC_BIAS + c] = value
    if draw:
        state[S_CTR_ACC] = ctr + 3.0
    draw = params[P_GYR_MODE] == MODE_HARDWARE and params[P_GYR_ZCE_STD] > 0.0
    ctr = state[S_CTR_GYR]
    for c in range(2):
        value = params[P_GYR_ZCE + c]
        if draw:
            value += params[P_GYR_ZCE_STD] * standard_normal(keys[K_GYRO], ctr + c)
        state[S_GYR_ZCE + c] = value
    if draw:
        state[S_CTR_GYR] = ctr + 2.0


# ---------------------------------------------------------------------------------------------------------------------
# building the rows


def _whole(ratio: float) -> int | None:
    n = round(ratio)
    return n if n >= 1 and abs(ratio - n) < 1e-9 else None


def _per_cycle(field: str, rate_hz: float, cycle_s: float, n_sub: int) -> int:
    per_cycle = _whole(cycle_s * rate_hz)
    if per_cycle is None or n_sub % per_cycle:
        raise ConfigError(
            f"sensors.{field} = {rate_hz!r} Hz must give a whole number of samples per fin cycle "
            f"({cycle_s} s) that divides its {n_sub} substeps"
        )
    return per_cycle


def _mode(switches: AccelerometerConfig | GyroConfig | DepthSensorConfig | CompassConfig) -> float:
    return MODE_IDEAL if switches.ideal else MODE_GAUSSIAN if switches.gaussian_only else MODE_HARDWARE


def pack_sensor_params(config: SensorsConfig, vehicle: VehicleConfig) -> np.ndarray:
    """The parameter row of a vehicle's sensors (layout ``P_*``), with the constants the reference classes derive.

    Args:
        config: the sensor configuration (a degraded vehicle's, e.g. ``scale_sensor_noise``, for its own row).
        vehicle: the vehicle (fin cycle, substeps per cycle, g).

    Returns:
        (``N_PARAMS``,) float64.

    Raises:
        ConfigError: if the sample rate or the compass rate does not divide the cycle and its substeps.
    """
    cycle_s = vehicle.fin_model.cycle_s
    n_sub = vehicle.substeps_per_cycle
    dt = cycle_s / n_sub
    n = _per_cycle("sample_rate_hz", config.sample_rate_hz, cycle_s, n_sub)
    n_updates = _per_cycle("compass.update_rate_hz", config.compass.update_rate_hz, cycle_s, n_sub)
    stride = n_sub // n
    offset = stride // 2
    p = np.zeros(N_PARAMS)
    p[[P_N_SUB, P_STRIDE, P_OFFSET, P_N_SAMPLES, P_HALF]] = n_sub, stride, offset, n, n // 2
    p[P_DT] = dt
    p[P_GRAVITY] = vehicle.water.gravity_m_s2

    acc = config.accelerometer
    p[P_ACC_MODE] = _mode(acc)
    a, b0, b1 = lowpass_coefficients(acc.cutoff_hz, dt)
    p[P_ACC_A : P_ACC_G + 1] = a, b0, b1, ou_gain(a)
    p[P_ACC_STD : P_ACC_STD + 3] = accelerometer_noise_std(acc)
    p[P_ACC_LSB] = acc.lsb_m_s2
    p[P_ACC_LIMIT] = acc.range_g * STANDARD_GRAVITY
    p[P_ACC_BIAS : P_ACC_BIAS + 3] = acc.bias_m_s2
    p[P_ACC_BIAS_STD] = acc.bias_std_m_s2

    gyr = config.gyro
    p[P_GYR_MODE] = _mode(gyr)
    a, b0, b1 = lowpass_coefficients(gyr.cutoff_hz, dt)
    p[P_GYR_A : P_GYR_G + 1] = a, b0, b1, ou_gain(a)
    p[P_GYR_STD : P_GYR_STD + 2] = gyro_noise_std(gyr)
    p[P_GYR_RATE_BIAS : P_GYR_RATE_BIAS + 2] = np.asarray(gyr.rate_bias_dps, dtype=float) * DEG
    p[P_GYR_K] = gyr.square_law_constant_dps * DEG
    p[P_GYR_LIMIT] = gyr.range_dps * DEG
    p[P_GYR_N_MAX] = gyro_max_count(gyr)
    p[P_GYR_COUNT_STD] = gyr.count_noise_std
    p[P_GYR_ZCE : P_GYR_ZCE + 2] = gyr.zero_count_error
    p[P_GYR_ZCE_STD] = gyr.zero_count_error_std

    dep = config.depth
    p[P_DEP_MODE] = _mode(dep)
    p[P_DEP_STD] = dep.noise_std_m
    p[P_DEP_BIAS] = dep.bias_m
    p[P_DEP_LSB] = dep.lsb_m
    p[P_DEP_ZERO] = dep.zero_offset_count
    p[P_DEP_MAX_COUNT] = float(2**dep.adc_bits - 1)

    cmp = config.compass
    compass = Compass(cmp, CounterStream(0), dt, stride, offset, update_stride=n_sub // n_updates)
    p[P_CMP_MODE] = _mode(cmp)
    p[P_CMP_BOUND : P_CMP_BOUND + 4] = compass._bound
    p[P_CMP_RESOLUTION] = compass._resolution
    p[P_CMP_GM_A] = compass._gm_a
    p[P_CMP_GM_GAIN] = compass._gm_gain
    p[P_CMP_UPDATE_STRIDE] = compass.update_stride
    p[P_CMP_UPDATE_OFFSET] = compass.update_offset
    p[P_CMP_UPDATE_DT] = compass.update_dt_s
    return p


def draw_sensor_keys(rng: np.random.Generator) -> np.ndarray:
    """The four stream keys (``K_*``) of a run: the next four raw 64-bit words of ``rng``'s bit generator.

    The sensors' configs play no part. Raw words are what ``integers(0, 2**64)`` would give, without its bounded-range
    machinery (10× cheaper; a vector env draws keys at every reset).
    """
    return np.asarray(rng.bit_generator.random_raw(N_KEYS), dtype=np.uint64)


def init_sensor_row(
    config: SensorsConfig,
    vehicle: VehicleConfig,
    rng: np.random.Generator,
    params_row: np.ndarray,
    state_row: np.ndarray,
    keys_row: np.ndarray,
) -> None:
    """Fill one vehicle's rows exactly as ``SensorSuite(config, vehicle, rng)`` starts (for a vector env's reset).

    Args:
        config: the sensor configuration of this vehicle's episode.
        vehicle: the vehicle.
        rng: the episode's generator, the one a ``SensorSuite`` would get (four uint64 are drawn from it).
        params_row: (``N_PARAMS``,) float64, written.
        state_row: (``N_STATE``,) float64, written (counters from 0, per-run constants drawn).
        keys_row: (``N_KEYS``,) uint64, written.
    """
    params_row[:] = pack_sensor_params(config, vehicle)
    restart_sensor_row(rng, params_row, state_row, keys_row)


def restart_sensor_row(
    rng: np.random.Generator, params_row: np.ndarray, state_row: np.ndarray, keys_row: np.ndarray
) -> None:
    """``init_sensor_row`` on rows whose parameters are packed already: new stream keys from ``rng``, state from 0."""
    keys_row[:] = draw_sensor_keys(rng)
    state_row[:] = 0.0
    reset_sensor_state(params_row, state_row, keys_row)


# ---------------------------------------------------------------------------------------------------------------------
# the single-vehicle suite


@dataclass
class CycleSamples:
    """One fin cycle of sensor samples and their cycle aggregates. Arrays are overwritten by the next cycle.

    Attributes:
        t_s: sample times (s), shape (n,).
        accel_m_s2: accelerometer samples, body x, y, z (m/s²), shape (n, 3).
        rate_rad_s: gyro samples [p̂, q̂] (rad/s), shape (n, 2).
        depth_m: depth samples (m), shape (n,).
        heading_rad: compass heading samples in [−π, π) (rad), shape (n,).
        yaw_rate_rad_s: compass-derivative yaw rate r̂ per sample (rad/s), shape (n,).
        truth: the true values at the sample instants, columns ``T_*`` (shape (n, 9)).
        accel_mean: cycle mean of the accelerometer samples (m/s²), shape (3,) (a view of ``aggregates``).
        rate_mean: cycle mean of the gyro samples (rad/s), shape (2,) (a view of ``aggregates``).
        rate_mean_halves: means over the first and second half of the cycle (rad/s), shape (2, 2) (a view).
        aggregates: the cycle aggregates in the ``fin_env.sensing.layout`` order, shape (``N_AGGREGATES``,).
        yaw_rate_cycle: compass derivative over the cycle (rad/s).
        heading_mean_rad: circular mean of the heading samples (rad).
        depth_mean_m: mean of the depth samples (m).
        t_end_s: end of the cycle (s).
    """

    t_s: np.ndarray
    accel_m_s2: np.ndarray
    rate_rad_s: np.ndarray
    depth_m: np.ndarray
    heading_rad: np.ndarray
    yaw_rate_rad_s: np.ndarray
    truth: np.ndarray
    accel_mean: np.ndarray
    rate_mean: np.ndarray
    rate_mean_halves: np.ndarray
    aggregates: np.ndarray
    yaw_rate_cycle: float = 0.0
    heading_mean_rad: float = 0.0
    depth_mean_m: float = 0.0
    t_end_s: float = 0.0

    @property
    def n(self) -> int:
        """Samples per cycle."""
        return int(self.t_s.shape[0])


class SensorSuite:
    """Accelerometer, gyro, depth sensor and compass of one vehicle, sampled after each fin cycle.

    Args:
        config: the sensor configuration.
        vehicle: the vehicle (fin cycle, substep and g).
        rng: the run's generator; the four stream keys are drawn from it (``draw_sensor_keys``), one per sensor,
            so switching one sensor to ideal leaves the other sensors' noise unchanged.

    Attributes:
        params, state, keys: the vehicle's flat rows (see the module docstring); ``state`` advances every cycle.
        compass: the compass reference model with this suite's configuration (its ``update_dt_s`` is what the EKF
            needs); ``measure_cycle`` does not step it.

    Raises:
        ConfigError: if the sample rate or the compass rate does not divide the cycle and its substeps.
    """

    def __init__(self, config: SensorsConfig, vehicle: VehicleConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.cycle_s = vehicle.fin_model.cycle_s
        self.n_sub = vehicle.substeps_per_cycle
        self.dt_s = self.cycle_s / self.n_sub
        self.gravity_m_s2 = vehicle.water.gravity_m_s2
        self.params = np.zeros(N_PARAMS)
        self.state = np.zeros(N_STATE)
        self.keys = np.zeros(N_KEYS, dtype=np.uint64)
        init_sensor_row(config, vehicle, rng, self.params, self.state, self.keys)
        self.n_samples = int(self.params[P_N_SAMPLES])
        self.stride = int(self.params[P_STRIDE])
        self.offset = int(self.params[P_OFFSET])
        self.sample_dt_s = self.stride * self.dt_s
        self.compass = self._reference_compass()
        self._truth = np.zeros((self.n_sub, N_TRUTH))
        self._scratch = np.zeros(4 * self.n_sub + 1)
        n = self.n_samples
        self._buf = np.zeros(_B_AGG * n + N_AGGREGATES)
        b = self._buf
        aggregates = b[_B_AGG * n :]
        self.samples = CycleSamples(
            t_s=b[_B_T * n : _B_ACC * n],
            accel_m_s2=b[_B_ACC * n : _B_RATE * n].reshape(n, 3),
            rate_rad_s=b[_B_RATE * n : _B_DEPTH * n].reshape(n, 2),
            depth_m=b[_B_DEPTH * n : _B_HEADING * n],
            heading_rad=b[_B_HEADING * n : _B_YAW * n],
            yaw_rate_rad_s=b[_B_YAW * n : _B_TRUTH * n],
            truth=b[_B_TRUTH * n : _B_AGG * n].reshape(n, N_TRUTH),
            accel_mean=aggregates[A_ACCEL_MEAN : A_ACCEL_MEAN + 3],
            rate_mean=aggregates[A_RATE_MEAN : A_RATE_MEAN + 2],
            rate_mean_halves=aggregates[A_RATE_HALF0 : A_RATE_HALF1 + 2].reshape(2, 2),
            aggregates=aggregates,
        )

    @property
    def substep_truth(self) -> np.ndarray:
        """The true values of the last cycle at every substep, columns ``T_*`` (a buffer reused by the next cycle)."""
        return self._truth

    def _reference_compass(self) -> Compass:
        return Compass(
            self.config.compass,
            CounterStream(int(self.keys[K_COMPASS])),
            self.dt_s,
            self.stride,
            self.offset,
            update_stride=int(self.params[P_CMP_UPDATE_STRIDE]),
        )

    def reset(self) -> None:
        """Start a new run: clear filter states and held values, redraw per-run constants (biases)."""
        reset_sensor_state(self.params, self.state, self.keys)

    def restart(self, rng: np.random.Generator) -> None:
        """Start a new run with new stream keys from ``rng``: the same state as ``SensorSuite(config, vehicle, rng)``.

        The packed parameters are kept (they depend on the configuration only), so an episode reset costs four
        raw draws and the state reset instead of a repack.
        """
        restart_sensor_row(rng, self.params, self.state, self.keys)
        self.compass = self._reference_compass()

    def get_rows(self) -> dict[str, np.ndarray]:
        """Copies of the flat rows (``params``, ``state``, ``keys``) and of the last cycle's sample buffer."""
        rows = {"params": self.params, "state": self.state, "keys": self.keys, "buf": self._buf}
        return {name: row.copy() for name, row in rows.items()}

    def set_rows(self, rows: dict[str, np.ndarray]) -> None:
        """Continue from ``get_rows``'s copies (written in place; the compass reference follows the keys).

        Raises:
            ValueError: if a row's shape differs from this suite's (another sensor configuration).
        """
        for name, target in (("params", self.params), ("state", self.state), ("keys", self.keys), ("buf", self._buf)):
            value = np.asarray(rows[name])
            if value.shape != target.shape:
                raise ValueError(f"sensor rows: {name} has shape {value.shape}, this suite's has {target.shape}")
            target[...] = value
        self.compass = self._reference_compass()

    def measure_cycle(self, record_x: np.ndarray, record_xdot: np.ndarray, cycle_start_s: float) -> CycleSamples:
        """Sample one fin cycle from the plant's substep record (``Plant.record_x``, ``Plant.record_xdot``).

        Args:
            record_x: the substep record of the state (``Plant.record_x``), (n_sub, 13).
            record_xdot: the state derivative at the substeps (``Plant.record_xdot``), (n_sub, 13).
            cycle_start_s: time of the cycle's first substep (s).

        Returns:
            The samples (``self.samples``, overwritten by the next call).
        """
        _measure_cycle(
            record_x,
            record_xdot,
            self.params,
            self.state,
            self.keys,
            cycle_start_s,
            self._truth,
            self._buf,
            self._scratch,
        )
        s = self.samples
        agg = s.aggregates
        s.t_end_s = cycle_start_s + self.cycle_s
        s.yaw_rate_cycle = float(agg[A_YAW_RATE_CYCLE])
        s.heading_mean_rad = float(agg[A_HEADING_MEAN])
        s.depth_mean_m = float(agg[A_DEPTH_MEAN])
        return s
