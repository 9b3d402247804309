"""The flat rows of a vehicle's sensors: their layout, packing and per-run reset.

A vehicle's four sensors are three flat rows, so a vector env can hold N of them as (N, ·) arrays
(``fin_env.sensing.suite`` describes them): ``params`` (``N_PARAMS`` float64, indices ``P_*``, mode fields
``MODE_*``), ``state`` (``N_STATE`` float64, ``S_*``) and ``keys`` (``N_KEYS`` uint64, ``K_*``); ``B_*`` are the
segments of ``SensorSuite``'s per-sample buffer. ``pack_sensor_params`` derives the constants as the reference classes
do (the same helpers of ``fin_env.sensing.sensors``); ``init_sensor_row`` / ``restart_sensor_row`` start a run and
``reset_sensor_state`` (compiled) draws the per-run constants.
"""

from __future__ import annotations

import numpy as np

from fin_env._compile import jit
from fin_env.config import (
    AccelerometerConfig,
    CompassConfig,
    ConfigError,
    DepthSensorConfig,
    GyroConfig,
    SensorsConfig,
    VehicleConfig,
)
from fin_env.sensing.compass import Compass
from fin_env.sensing.noise import (
    CounterStream,
    standard_normal,
)
from fin_env.sensing.sensors import (
    DEG,
    STANDARD_GRAVITY,
    accelerometer_noise_std,
    gyro_max_count,
    gyro_noise_std,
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
    "draw_sensor_keys",
    "init_sensor_row",
    "pack_sensor_params",
    "reset_sensor_state",
    "restart_sensor_row",
]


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
B_T, B_ACC, B_RATE, B_DEPTH, B_HEADING, B_YAW, B_TRUTH, B_AGG = 0, 1, 4, 6, 7, 8, 9, 18  # × n_samples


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
