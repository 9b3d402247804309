"""INS sensor models: ADXL330 accelerometer, IDG300 square-law gyro, pressure depth sensor, tilt-compensated compass.

Each model turns a block of true values at the plant's substep rate (uniform spacing ``dt_s``) into the samples the
microcontroller reads, taken at every ``stride``-th substep starting at ``offset``. The analog parts run at the
substep rate, the ADC parts at the sample instants (docs/model.md §3):

- **Filters** (the accelerometer's 50 Hz RC, the gyro's 140 Hz) are single-pole low-passes, discretised exactly for
  an input that is linear between substeps (first-order hold): y_k = a·y_{k−1} + b₀·u_{k−1} + b₁·u_k,
  a = exp(−dt/τ), τ = 1/(2π f_c). Exact at any step, so the cutoff is the configured one even at a 100 Hz substep.
- **White noise** of one-sided density N₀ passed through that filter is an Ornstein-Uhlenbeck process; it is
  advanced exactly at the substep, n_k = a·n_{k−1} + √(1 − a²)·σ·ξ_k with stationary σ² = N₀²·(π/2)·f_c (the
  filter's equivalent noise bandwidth). Samples 20 ms apart are then practically independent.
- **ADC**: saturation, then round-half-up to counts, then the on-board conversion back to SI units.

The compass lives in ``fin_env.sensing.compass`` and is re-exported here.

Each equation has one home, a compiled scalar function here (``filter_noise_step``, ``accelerometer_sample``,
``gyro_rate``, ``depth_sample``; the compass's in ``fin_env.sensing.compass``), called both by these classes and by
the compiled suite (``fin_env.sensing.suite``), which runs all four sensors in one kernel and draws the same values
in the same order from counter-based streams; a test drives these classes with those streams
(``fin_env.sensing.noise.CounterStream``) to check the kernel's bookkeeping (sampling, draw order, state) against
them, and ``tests/sensing/test_sensor_chain_reference.py`` checks the equations against an independent transcription.
Every random draw comes from the source the model is given (a ``numpy.random.Generator`` or a ``CounterStream``),
never from ``np.random``. Per-run constants (random biases) are drawn at ``reset``.
With ``ideal`` the sample is the true value; with ``gaussian_only`` it is the true value plus white Gaussian noise
of the hardware chain's variance (see ``fin_env.config.sensing``).
"""

from __future__ import annotations

import math

import numpy as np

from fin_env._compile import jit
from fin_env.config import AccelerometerConfig, DepthSensorConfig, GyroConfig
from fin_env.sensing.compass import Compass
from fin_env.sensing.noise import NoiseSource

__all__ = [
    "STANDARD_GRAVITY",
    "Accelerometer",
    "Compass",
    "DepthSensor",
    "Gyro",
    "accelerometer_noise_std",
    "accelerometer_sample",
    "depth_sample",
    "filter_noise_step",
    "gyro_max_count",
    "gyro_noise_std",
    "gyro_rate",
    "lowpass_coefficients",
    "ou_gain",
    "wrap_angle",
]

STANDARD_GRAVITY = 9.80665  # m/s², the g of "±3 g" and "µg/√Hz"
DEG = math.pi / 180.0


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Wrap angles to [−π, π)."""
    return (np.asarray(angle) + math.pi) % (2.0 * math.pi) - math.pi


def lowpass_coefficients(cutoff_hz: float, dt_s: float) -> tuple[float, float, float]:
    """(a, b₀, b₁) of the exact first-order-hold discretisation of a single-pole low-pass at ``cutoff_hz``."""
    tau = 1.0 / (2.0 * math.pi * cutoff_hz)
    a = math.exp(-dt_s / tau)
    b1 = 1.0 - tau / dt_s * (1.0 - a)
    return a, (1.0 - a) - b1, b1


def ou_gain(a: float) -> float:
    """The innovation gain √(1 − a²) of the Ornstein-Uhlenbeck noise behind a filter of pole ``a``."""
    return math.sqrt(max(0.0, 1.0 - a * a))


def _stationary_std(density: np.ndarray, cutoff_hz: float) -> np.ndarray:
    """σ of white noise of one-sided density ``density`` after a single-pole filter at ``cutoff_hz``."""
    return np.asarray(density, dtype=float) * math.sqrt(0.5 * math.pi * cutoff_hz)


def _sample_slice(n_in: int, stride: int, offset: int) -> slice:
    return slice(offset, n_in, stride)


def accelerometer_noise_std(config: AccelerometerConfig) -> np.ndarray:
    """Stationary σ per axis (m/s²) of the accelerometer's noise after its RC filter."""
    density = np.asarray(config.noise_density_ug_per_rthz) * 1e-6 * STANDARD_GRAVITY
    return _stationary_std(density, config.cutoff_hz)


def gyro_noise_std(config: GyroConfig) -> np.ndarray:
    """Stationary σ of p and q (rad/s) of the gyro's noise after its internal filter."""
    return _stationary_std(np.full(2, config.noise_density_dps_per_rthz * DEG), config.cutoff_hz)


def gyro_max_count(config: GyroConfig) -> float:
    """The largest count of the square-law ADC: ⌊√(range/k)⌋."""
    return float(math.floor(math.sqrt(config.range_dps / config.square_law_constant_dps)))


# ---------------------------------------------------------------------------------------------------------------------
# the sensor equations: one compiled scalar function each, called by the reference classes below and by the compiled
# suite (fin_env.sensing.suite), so that a change of a model is a change of one function


@jit(inline=True)
def filter_noise_step(
    a: float, b0: float, b1: float, g: float, std: float, y: float, u_prev: float, u: float, n: float, xi: float
) -> tuple[float, float]:
    """One substep of an analog chain: the single-pole low-pass and its Ornstein-Uhlenbeck noise.

    Args:
        a: the filter's pole e^(−dt/τ) (``lowpass_coefficients``).
        b0: its weight of the previous input.
        b1: its weight of this input.
        g: the noise's innovation gain √(1 − a²) (``ou_gain``).
        std: the noise's stationary σ.
        y: the filter output of the previous substep.
        u_prev: the previous substep's input.
        u: this substep's input.
        n: the noise of the previous substep.
        xi: this substep's standard normal draw.

    Returns:
        The filter output y_k = a·y + b₀·u_prev + b₁·u and the noise n_k = a·n + g·σ·ξ; the analog value is their sum.
    """
    return a * y + b0 * u_prev + b1 * u, a * n + g * std * xi


@jit(inline=True)
def accelerometer_sample(analog: float, bias: float, lsb: float, limit: float) -> float:
    """The ADXL330 ADC: saturate analog + bias at ±limit, quantise (round half up) to ``lsb`` and convert back."""
    x = min(limit, max(-limit, analog + bias))
    return lsb * math.floor(x / lsb + 0.5)


@jit(inline=True)
def gyro_rate(
    analog: float,
    rate_bias: float,
    zero_count_error: float,
    count_noise: float,
    k_law: float,
    limit: float,
    n_max: float,
) -> float:
    """Square-law gyro ADC: n = round(sign(ω)√(|ω|/k) + δn₀ + noise), clipped to ±n_max, ω̂ = k·n·|n| (rad/s).

    ω is analog + rate bias, saturated at ±limit.
    """
    w = min(limit, max(-limit, analog + rate_bias))
    n_true = math.copysign(math.sqrt(abs(w) / k_law), w)
    counts = math.floor(n_true + zero_count_error + count_noise + 0.5)
    n = min(n_max, max(-n_max, counts))
    return k_law * n * abs(n)


@jit(inline=True)
def depth_sample(depth: float, noise: float, bias: float, lsb: float, zero: float, max_count: float) -> float:
    """Pressure-sensor ADC: counts = clip(round(zero + (d + noise + bias)/lsb), 0, max); depth = lsb·(counts − zero)."""
    counts = math.floor(zero + (depth + noise + bias) / lsb + 0.5)
    return lsb * (min(max_count, max(0.0, counts)) - zero)


@jit
def _filter_with_noise(
    u: np.ndarray,
    xi: np.ndarray,
    a: float,
    b0: float,
    b1: float,
    g: float,
    noise_std: np.ndarray,
    y_state: np.ndarray,
    u_state: np.ndarray,
    n_state: np.ndarray,
    out: np.ndarray,
) -> None:
    """Low-pass ``u`` (n, m) and add filtered white noise, advancing the carried states; ``out`` (n, m)."""
    for k in range(u.shape[0]):
        for c in range(u.shape[1]):
            y, nz = filter_noise_step(a, b0, b1, g, noise_std[c], y_state[c], u_state[c], u[k, c], n_state[c], xi[k, c])
            y_state[c] = y
            u_state[c] = u[k, c]
            n_state[c] = nz
            out[k, c] = y + nz


@jit
def _accelerometer_adc(
    analog: np.ndarray, bias: np.ndarray, lsb: float, limit: float, stride: int, offset: int, out: np.ndarray
) -> None:
    """The samples of ``analog`` (n, 3) through the ADC (``accelerometer_sample``) into ``out``."""
    j = 0
    for k in range(offset, analog.shape[0], stride):
        for c in range(analog.shape[1]):
            out[j, c] = accelerometer_sample(analog[k, c], bias[c], lsb, limit)
        j += 1


@jit
def _gyro_adc(
    analog: np.ndarray,
    rate_bias: np.ndarray,
    zero_count_error: np.ndarray,
    count_noise: np.ndarray,
    k_law: float,
    limit: float,
    n_max: float,
    stride: int,
    offset: int,
    out: np.ndarray,
) -> None:
    """The samples of ``analog`` (n, 2) through the square-law ADC (``gyro_rate``) into ``out``."""
    j = 0
    for k in range(offset, analog.shape[0], stride):
        for c in range(analog.shape[1]):
            out[j, c] = gyro_rate(
                analog[k, c], rate_bias[c], zero_count_error[c], count_noise[j, c], k_law, limit, n_max
            )
        j += 1


class _FilteredSensor:
    """Shared machinery of the two analog-filtered sensors: filter states, noise, sample buffers."""

    def __init__(
        self,
        n_channels: int,
        cutoff_hz: float,
        noise_std: np.ndarray,
        rng: NoiseSource,
        dt_s: float,
        stride: int,
        offset: int,
    ) -> None:
        if stride < 1 or not 0 <= offset < stride:
            raise ValueError(f"sampling stride {stride} and offset {offset} must satisfy 0 ≤ offset < stride")
        self.rng = rng
        self.dt_s = dt_s
        self.stride = stride
        self.offset = offset
        self.n_channels = n_channels
        self.cutoff_hz = cutoff_hz
        self.a, self.b0, self.b1 = lowpass_coefficients(cutoff_hz, dt_s)
        self.g = ou_gain(self.a)
        self.noise_std = noise_std  # stationary σ per channel after the filter
        self._y = np.zeros(n_channels)
        self._u = np.zeros(n_channels)
        self._n = np.zeros(n_channels)
        self._primed = False
        self._analog = np.zeros((0, n_channels))
        self._out = np.zeros((0, n_channels))

    def _reset_filter(self) -> None:
        self._primed = False

    def _per_run_constant(
        self, nominal: tuple[float, ...], std: float, switches: AccelerometerConfig | GyroConfig
    ) -> np.ndarray:
        """A per-channel constant for this run: nominal, plus N(0, std²) unless the sensor is ideal or Gaussian."""
        value = np.array(nominal, dtype=float)
        if std > 0 and not (switches.ideal or switches.gaussian_only):
            value += std * self.rng.standard_normal(value.shape)
        return value

    def _buffers(self, n_in: int) -> tuple[np.ndarray, np.ndarray]:
        n_out = len(range(self.offset, n_in, self.stride))
        if self._analog.shape[0] != n_in:
            self._analog = np.zeros((n_in, self.n_channels))
        if self._out.shape[0] != n_out:
            self._out = np.zeros((n_out, self.n_channels))
        return self._analog, self._out

    def _analog_path(self, truth: np.ndarray, analog: np.ndarray) -> None:
        """Filter plus filtered noise at the substep rate; the filter starts in steady state on the first block."""
        if not self._primed:
            self._y[:] = truth[0]
            self._u[:] = truth[0]
            self._n[:] = self.noise_std * self.rng.standard_normal(self.n_channels)
            self._primed = True
        xi = self.rng.standard_normal(truth.shape)
        _filter_with_noise(
            truth, xi, self.a, self.b0, self.b1, self.g, self.noise_std, self._y, self._u, self._n, analog
        )

    def _simple_path(self, truth: np.ndarray, out: np.ndarray, noisy: bool) -> None:
        out[:] = truth[_sample_slice(truth.shape[0], self.stride, self.offset)]
        if noisy:
            out += self.noise_std * self.rng.standard_normal(out.shape)


class Accelerometer(_FilteredSensor):
    """ADXL330: body specific force → 50 Hz RC → + noise → + bias → ±3 g → 0.46 m/s² counts → m/s².

    Args:
        config: the accelerometer's configuration.
        rng: this sensor's generator.
        dt_s: spacing of the true input (the plant substep, s).
        stride: take a sample every ``stride`` inputs.
        offset: index of the first sample in a block (``0 ≤ offset < stride``).
    """

    def __init__(
        self, config: AccelerometerConfig, rng: NoiseSource, dt_s: float, stride: int = 1, offset: int = 0
    ) -> None:
        super().__init__(3, config.cutoff_hz, accelerometer_noise_std(config), rng, dt_s, stride, offset)
        self.config = config
        self.limit_m_s2 = config.range_g * STANDARD_GRAVITY
        self.bias_m_s2 = np.zeros(3)
        self.reset()

    def reset(self) -> None:
        """Forget the filter state and draw this run's random bias."""
        self._reset_filter()
        self.bias_m_s2 = self._per_run_constant(self.config.bias_m_s2, self.config.bias_std_m_s2, self.config)

    def measure(self, specific_force: np.ndarray) -> np.ndarray:
        """Samples (m/s²) of a block of true body specific force, shape (n, 3) → (n_samples, 3).

        The returned array is a buffer reused by the next call.
        """
        analog, out = self._buffers(specific_force.shape[0])
        if self.config.ideal or self.config.gaussian_only:
            self._simple_path(specific_force, out, noisy=self.config.gaussian_only)
            return out
        self._analog_path(specific_force, analog)
        _accelerometer_adc(analog, self.bias_m_s2, self.config.lsb_m_s2, self.limit_m_s2, self.stride, self.offset, out)
        return out


class Gyro(_FilteredSensor):
    """IDG300 (p and q): rate → 140 Hz low-pass → + noise → ±500 °/s → square-law counts → ω̂ = k·n·|n| (rad/s).

    The zero-count error δn₀ is added before rounding; near zero rate it reads as a bias of about k·(2|n|·δn₀),
    the drift that pure gyro integration accumulates (docs/model.md §3.2). Args as for ``Accelerometer``.
    """

    def __init__(self, config: GyroConfig, rng: NoiseSource, dt_s: float, stride: int = 1, offset: int = 0) -> None:
        super().__init__(2, config.cutoff_hz, gyro_noise_std(config), rng, dt_s, stride, offset)
        self.config = config
        self.k_rad_s = config.square_law_constant_dps * DEG
        self.limit_rad_s = config.range_dps * DEG
        self.n_max = gyro_max_count(config)
        self.rate_bias_rad_s = np.asarray(config.rate_bias_dps, dtype=float) * DEG
        self.zero_count_error = np.zeros(2)
        self._count_noise: np.ndarray = np.zeros((0, 2))
        self.reset()

    def reset(self) -> None:
        """Forget the filter state and draw this run's random zero-count error."""
        self._reset_filter()
        cfg = self.config
        self.zero_count_error = self._per_run_constant(cfg.zero_count_error, cfg.zero_count_error_std, cfg)

    def counts_to_rate(self, counts: np.ndarray) -> np.ndarray:
        """The on-board conversion ω̂ = k·n·|n| (rad/s)."""
        counts = np.asarray(counts, dtype=float)
        return self.k_rad_s * counts * np.abs(counts)

    def measure(self, rate: np.ndarray) -> np.ndarray:
        """Samples (rad/s) of a block of true body rates [p, q], shape (n, 2) → (n_samples, 2); a reused buffer."""
        analog, out = self._buffers(rate.shape[0])
        if self.config.ideal or self.config.gaussian_only:
            self._simple_path(rate, out, noisy=self.config.gaussian_only)
            return out
        self._analog_path(rate, analog)
        if self.config.count_noise_std > 0:
            count_noise = self.config.count_noise_std * self.rng.standard_normal(out.shape)
        else:
            if self._count_noise.shape != out.shape:
                self._count_noise = np.zeros(out.shape)
            count_noise = self._count_noise
        _gyro_adc(
            analog,
            self.rate_bias_rad_s,
            self.zero_count_error,
            count_noise,
            self.k_rad_s,
            self.limit_rad_s,
            self.n_max,
            self.stride,
            self.offset,
            out,
        )
        return out


@jit
def _depth_adc(
    depth: np.ndarray,
    noise: np.ndarray,
    bias: float,
    lsb: float,
    zero: float,
    max_count: float,
    stride: int,
    offset: int,
    out: np.ndarray,
) -> None:
    """The samples of ``depth`` (n,) plus ``noise`` (n_samples,) through the ADC (``depth_sample``) into ``out``."""
    j = 0
    for k in range(offset, depth.shape[0], stride):
        out[j] = depth_sample(depth[k], noise[j], bias, lsb, zero, max_count)
        j += 1


class DepthSensor:
    """Pressure sensor: depth → + noise → + bias → 8-bit counts (offset 10.2) → 0.044 m per count (no filter).

    Args:
        config: the depth sensor's configuration.
        rng: this sensor's generator.
        stride, offset: sampling of the input block, as for ``Accelerometer``.
    """

    def __init__(self, config: DepthSensorConfig, rng: NoiseSource, stride: int = 1, offset: int = 0) -> None:
        self.config = config
        self.rng = rng
        self.stride = stride
        self.offset = offset
        self.max_count = float(2**config.adc_bits - 1)
        self._out = np.zeros(0)
        self._noise = np.zeros(0)

    def reset(self) -> None:
        """Nothing is carried between runs."""

    def measure(self, depth_m: np.ndarray) -> np.ndarray:
        """Samples (m) of a block of true depth of the CG (NED z), shape (n,) → (n_samples,); a reused buffer."""
        cfg = self.config
        n_out = len(range(self.offset, depth_m.shape[0], self.stride))
        if self._out.shape[0] != n_out:
            self._out = np.zeros(n_out)
            self._noise = np.zeros(n_out)
        out = self._out
        if cfg.ideal or cfg.gaussian_only:
            out[:] = depth_m[_sample_slice(depth_m.shape[0], self.stride, self.offset)]
            if cfg.gaussian_only and cfg.noise_std_m > 0:
                out += cfg.noise_std_m * self.rng.standard_normal(n_out)
            return out
        noise = cfg.noise_std_m * self.rng.standard_normal(n_out) if cfg.noise_std_m > 0 else self._noise
        _depth_adc(
            depth_m, noise, cfg.bias_m, cfg.lsb_m, cfg.zero_offset_count, self.max_count, self.stride, self.offset, out
        )
        return out
