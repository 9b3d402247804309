"""One fin cycle of all four sensors and the cycle aggregates, compiled: the kernel behind every sensor path.

``_sense`` runs the sensor models (each equation a function of ``fin_env.sensing.sensors`` / ``compass``) on a
substep truth table (``fin_env.sensing.sensor_truth``) and a vehicle's rows (``fin_env.sensing.sensor_rows``),
drawing its noise from counter-based streams in the reference classes' order (``fin_env.sensing.suite`` describes
the order). ``measure_cycle`` also keeps every sample (``SensorSuite``); ``sense_cycle``, ``sense_row`` and
``sense_truth_row`` keep only the aggregates (one vehicle; in fused kernels); ``sense_cycles_batch`` runs N vehicles
in parallel.
"""

from __future__ import annotations

import math

import numpy as np

from fin_env._compile import jit, prange
from fin_env.sensing.compass import compass_reading, compass_yaw_rate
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
    fill_standard_normal_at,
    standard_normal,
    uniform,
)
from fin_env.sensing.sensor_rows import (
    B_ACC,
    B_AGG,
    B_DEPTH,
    B_HEADING,
    B_RATE,
    B_T,
    B_TRUTH,
    B_YAW,
    K_ACCEL,
    K_COMPASS,
    K_DEPTH,
    K_GYRO,
    MODE_GAUSSIAN,
    MODE_HARDWARE,
    MODE_IDEAL,
    P_ACC_A,
    P_ACC_LIMIT,
    P_ACC_LSB,
    P_ACC_MODE,
    P_ACC_STD,
    P_CMP_BOUND,
    P_CMP_GM_A,
    P_CMP_GM_GAIN,
    P_CMP_MODE,
    P_CMP_RESOLUTION,
    P_CMP_UPDATE_DT,
    P_CMP_UPDATE_OFFSET,
    P_CMP_UPDATE_STRIDE,
    P_DEP_BIAS,
    P_DEP_LSB,
    P_DEP_MAX_COUNT,
    P_DEP_MODE,
    P_DEP_STD,
    P_DEP_ZERO,
    P_DT,
    P_GRAVITY,
    P_GYR_A,
    P_GYR_COUNT_STD,
    P_GYR_K,
    P_GYR_LIMIT,
    P_GYR_MODE,
    P_GYR_N_MAX,
    P_GYR_RATE_BIAS,
    P_GYR_STD,
    P_HALF,
    P_N_SAMPLES,
    P_OFFSET,
    P_STRIDE,
    S_ACC_BIAS,
    S_ACC_PRIMED,
    S_ACC_Y,
    S_CMP,
    S_CTR_ACC,
    S_CTR_CMP,
    S_CTR_DEP,
    S_CTR_GYR,
    S_GYR_PRIMED,
    S_GYR_Y,
    S_GYR_ZCE,
)
from fin_env.sensing.sensor_truth import (
    N_TRUTH,
    T_FX,
    T_P,
    T_PHI,
    T_PSI,
    T_THETA,
    T_Z,
    euler_at,
    truth_at,
)
from fin_env.sensing.sensors import (
    accelerometer_sample,
    depth_sample,
    filter_noise_step,
    gyro_rate,
)

__all__ = ["measure_cycle", "sense_cycle", "sense_cycles_batch", "sense_row", "sense_scratch", "sense_truth_row"]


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
        truth_at(record_x, record_xdot, k, gravity, truth)
        if full:
            euler_at(record_x, k, truth)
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
            buf[B_T * n + j] = cycle_start_s + float(j * stride + offset) * dt
            kk = j * stride + offset
            for col in range(N_TRUTH):
                buf[B_TRUTH * n + j * N_TRUTH + col] = truth[kk, col]
    analog = scratch  # its first 3·n_sub entries (indexed, not sliced: a slice is a reference-counted view)

    # accelerometer
    mode = params[P_ACC_MODE]
    key = keys[K_ACCEL]
    ctr = state[S_CTR_ACC]
    out = B_ACC * n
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
    out = B_RATE * n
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
    out = B_DEPTH * n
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
            euler_at(record_x, k, truth)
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
    out_h, out_r = B_HEADING * n, B_YAW * n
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
            total += buf[B_ACC * n + 3 * j + c]
        agg[A_ACCEL_MEAN + c] = total / n
    for c in range(2):
        first = 0.0
        second = 0.0
        for j in range(half):
            first += buf[B_RATE * n + 2 * j + c]
        for j in range(half, n):
            second += buf[B_RATE * n + 2 * j + c]
        agg[A_RATE_MEAN + c] = (first + second) / n
        agg[A_RATE_HALF0 + c] = first / half
        agg[A_RATE_HALF1 + c] = second / (n - half)
    total = 0.0
    for j in range(n):
        total += buf[B_DEPTH * n + j]
    agg[A_DEPTH_MEAN] = total / n
    agg[A_DEPTH_LAST] = buf[B_DEPTH * n + n - 1]


@jit
def measure_cycle(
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
        buf[B_AGG * n : B_AGG * n + N_AGGREGATES],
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
    buf = np.empty(B_AGG * n)
    scratch = np.empty(4 * n_sub + 1)
    _sense(record_x, record_xdot, params, state, keys, False, 0.0, truth, buf, scratch, aggregates_out)


@jit
def sense_scratch(n_sub: int, n_samples: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scratch arrays (truth, buf, scratch) ``sense_row`` needs for ``n_sub`` substeps and ``n_samples`` samples."""
    return np.empty((n_sub, N_TRUTH)), np.empty(B_AGG * max(1, n_samples)), np.empty(4 * n_sub + 1)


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
        buf = np.empty(B_AGG * n_max)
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
