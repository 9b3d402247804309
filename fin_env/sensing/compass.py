"""Tilt-compensated digital compass and the yaw rate derived from it (docs/model.md §3.4).

The heading is updated at 10 Hz and held in between; each update's error is uniform in ±e_max, with
e_max = 1° below 15° of tilt (tilt = max(|φ|, |θ|)), growing 1° per 30° beyond, capped at 2° [SEED, ASSUME]; an
optional first-order Gauss-Markov part models the slowly varying error of a real tilt compensation; the output is
rounded to 0.1°. The gyro has no yaw axis, so the EKF's r is the derivative of this output [SEED].
"""

from __future__ import annotations

import math

import numpy as np

from fin_env._compile import jit
from fin_env.config import CompassConfig
from fin_env.sensing.noise import NoiseSource

__all__ = [
    "COMPASS_GAUSSIAN",
    "COMPASS_HARDWARE",
    "COMPASS_IDEAL",
    "Compass",
    "compass_reading",
    "compass_yaw_rate",
    "wrap",
]

COMPASS_HARDWARE, COMPASS_GAUSSIAN, COMPASS_IDEAL = 0, 1, 2


@jit(inline=True)
def wrap(angle: float) -> float:
    """Wrap to [−π, π) as (angle + π) mod 2π − π, with Python's float modulo.

    Within one turn of the range the modulo is a subtraction or addition of 2π that gives the same bits (fmod is
    exact, and x − 2π is exact for x in [2π, 4π)); only other angles call it.
    """
    x = angle + math.pi
    turn = 2.0 * math.pi
    if 0.0 <= x < turn:
        return x - math.pi
    if turn <= x < 2.0 * turn:
        return (x - turn) - math.pi
    if -turn <= x < 0.0:
        return (x + turn) - math.pi
    return x % turn - math.pi


@jit(inline=True)
def compass_reading(
    psi: float,
    phi: float,
    theta: float,
    uniform: float,
    normal: float,
    accuracy: float,
    accuracy_max: float,
    tilt_threshold: float,
    tilt_ramp: float,
    resolution: float,
    gm_a: float,
    gm_gain: float,
    mode: float,
    gm_error: float,
) -> tuple[float, float]:
    """One compass update: the heading it reads (wrapped to [−π, π)) and the new Gauss-Markov error.

    e_max = min(accuracy + max(0, tilt − threshold)/ramp · 1°, accuracy_max) with tilt = max(|φ|, |θ|); the hardware
    reading is ψ + e_max·(2·uniform − 1) + the Gauss-Markov error (advanced by ``normal``), rounded to ``resolution``
    (0: none); the Gaussian one ψ + e_max/√3·normal; the ideal one ψ.

    Args:
        psi: the true heading ψ at the update (rad).
        phi: the true roll φ (rad).
        theta: the true pitch θ (rad).
        uniform: a U[0, 1) draw (hardware only).
        normal: a standard normal draw (the Gauss-Markov innovation, or the Gaussian error).
        accuracy: the error bound below the tilt threshold (rad).
        accuracy_max: the largest error bound (rad).
        tilt_threshold: the tilt beyond which the bound grows (rad).
        tilt_ramp: the tilt per 1° of growth (rad).
        resolution: the output resolution (rad).
        gm_a: the Gauss-Markov decay per update.
        gm_gain: the Gauss-Markov innovation gain (rad).
        mode: ``COMPASS_HARDWARE``, ``COMPASS_GAUSSIAN`` or ``COMPASS_IDEAL`` (int or float).
        gm_error: the Gauss-Markov error before this update (rad).
    """
    value = psi
    if mode != COMPASS_IDEAL:
        tilt = max(abs(phi), abs(theta))
        e_max = min(accuracy + max(0.0, tilt - tilt_threshold) / tilt_ramp * (math.pi / 180.0), accuracy_max)
        if mode == COMPASS_GAUSSIAN:
            value += e_max / math.sqrt(3.0) * normal
        else:
            gm_error = gm_a * gm_error + gm_gain * normal
            value += e_max * (2.0 * uniform - 1.0) + gm_error
            if resolution > 0.0:
                value = math.floor(value / resolution + 0.5) * resolution
    return wrap(value), gm_error


@jit(inline=True)
def compass_yaw_rate(heading: float, previous: float, interval_s: float) -> float:
    """The yaw rate derived from two compass headings ``interval_s`` apart: wrap(ψ − ψ_prev)/Δt (rad/s)."""
    return wrap(heading - previous) / interval_s


@jit
def _compass_block(
    psi: np.ndarray,
    phi: np.ndarray,
    theta: np.ndarray,
    updates: np.ndarray,
    hold: np.ndarray,
    uniform: np.ndarray,
    normal: np.ndarray,
    bound: np.ndarray,
    resolution: float,
    gm_a: float,
    gm_gain: float,
    update_dt: float,
    mode: int,
    state: np.ndarray,
    heading: np.ndarray,
    out_heading: np.ndarray,
    out_rate: np.ndarray,
) -> float:
    """One block of compass updates, held onto the samples; returns the block's yaw rate (rad/s).

    ``bound`` = (accuracy, max accuracy, tilt threshold, tilt per 1° growth), all rad; ``state`` = (last heading,
    1 if there is one, Gauss-Markov error, last update's rate). ``heading`` is scratch of length len(updates) + 1.
    """
    n_upd = updates.shape[0]
    for i in range(n_upd):
        k = updates[i]
        heading[i + 1], state[2] = compass_reading(
            psi[k],
            phi[k],
            theta[k],
            uniform[i],
            normal[i],
            bound[0],
            bound[1],
            bound[2],
            bound[3],
            resolution,
            gm_a,
            gm_gain,
            mode,
            state[2],
        )
    first_block = state[1] == 0.0
    heading[0] = heading[1] if first_block else state[0]
    for j in range(hold.shape[0]):
        i = hold[j]
        out_heading[j] = heading[i]
        out_rate[j] = state[3] if i == 0 else compass_yaw_rate(heading[i], heading[i - 1], update_dt)
    n_intervals = n_upd - 1 if first_block else n_upd
    state[3] = compass_yaw_rate(heading[n_upd], heading[n_upd - 1], update_dt)
    state[0] = heading[n_upd]
    state[1] = 1.0
    return compass_yaw_rate(heading[n_upd], heading[0], n_intervals * update_dt) if n_intervals > 0 else 0.0


class Compass:
    """Tilt-compensated compass: heading updated at 10 Hz, error uniform in ±e_max(tilt), 0.1° resolution, held.

    The yaw rate the EKF needs is the derivative of this output: per update, wrap(ψ_m − ψ_m,prev)/Δt_update, held
    between updates; per block, ``block_rate_rad_s`` = wrap(last update − last update of the previous block)/block
    duration (docs/model.md §3.4). With ``ideal`` or ``gaussian_only`` the compass updates at every sample.

    Args:
        config: the compass configuration.
        rng: this sensor's generator.
        dt_s: spacing of the true input (s).
        stride, offset: the samples taken from an input block.
        update_stride: inputs between compass updates (the hardware chain only).
    """

    def __init__(
        self,
        config: CompassConfig,
        rng: NoiseSource,
        dt_s: float,
        stride: int = 1,
        offset: int = 0,
        update_stride: int = 1,
    ) -> None:
        self.config = config
        self.rng = rng
        self.dt_s = dt_s
        self.stride = stride
        self.offset = offset
        held = not (config.ideal or config.gaussian_only)
        self.mode = COMPASS_IDEAL if config.ideal else COMPASS_GAUSSIAN if config.gaussian_only else COMPASS_HARDWARE
        self.update_stride = update_stride if held else stride
        self.update_offset = update_stride // 2 if held else offset
        self.update_dt_s = self.update_stride * dt_s
        self._gm_a = math.exp(-self.update_dt_s / config.correlation_time_s)
        self._gm_gain = math.radians(config.correlated_std_deg) * math.sqrt(1.0 - self._gm_a**2)
        self._bound = np.radians(
            [config.accuracy_deg, config.accuracy_max_deg, config.tilt_threshold_deg, config.tilt_ramp_deg]
        )
        self._resolution = math.radians(config.resolution_deg)
        self._state = np.zeros(4)
        self._blocks: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
        self.block_rate_rad_s = 0.0

    def reset(self) -> None:
        """Forget the held heading and the slowly varying error."""
        self._state[:] = 0.0
        self.block_rate_rad_s = 0.0

    def _block(self, n_in: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Update indices, hold map (per sample, index into [previous, updates...]) and buffers for ``n_in``."""
        if n_in not in self._blocks:
            updates = np.arange(self.update_offset, n_in, self.update_stride)
            samples = np.arange(self.offset, n_in, self.stride)
            hold = np.searchsorted(updates, samples, side="right")
            n = len(samples)
            self._blocks[n_in] = (updates, hold, np.zeros(len(updates) + 1), np.zeros(n), np.zeros(n))
        return self._blocks[n_in]

    def measure(self, psi: np.ndarray, phi: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Heading samples (rad, in [−π, π)) and yaw-rate samples (rad/s) of a block of true ZYX Euler angles.

        Both are buffers reused by the next call; ``block_rate_rad_s`` is set to the block's yaw rate.
        """
        updates, hold, scratch, heading, rate = self._block(psi.shape[0])
        shape = (updates.shape[0],)
        uniform: np.ndarray = self.rng.random(shape) if self.mode == COMPASS_HARDWARE else np.zeros(shape)
        draw_normal = self.mode == COMPASS_GAUSSIAN or (self.mode == COMPASS_HARDWARE and self._gm_gain > 0)
        normal: np.ndarray = self.rng.standard_normal(shape) if draw_normal else np.zeros(shape)
        self.block_rate_rad_s = _compass_block(
            psi,
            phi,
            theta,
            updates,
            hold,
            uniform,
            normal,
            self._bound,
            self._resolution,
            self._gm_a,
            self._gm_gain,
            self.update_dt_s,
            self.mode,
            self._state,
            scratch,
            heading,
            rate,
        )
        return heading, rate
