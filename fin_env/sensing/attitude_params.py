"""The parameter and work rows of the compiled attitude EKF: alignment codes, the noise-policy row and its packing.

A noise-policy row (``N_NOISE_PARAMS`` float64, columns ``NP_*``, ``pack_noise_policy``) holds one vehicle's
precomputed variances, so a degradation may scale one vehicle's sensor noise; the staging buffer (``N_WORK``
float64, slices ``W_*``) is what ``attitude_batch.stage_cycle`` writes for filterpy. ``alignment_code`` checks the
EKF mode the compiled filter runs.
"""

from __future__ import annotations

import numpy as np

from fin_env.config import ConfigError, EKFConfig
from fin_env.sensing.noise_policy import R_FLOOR_M_S2, NoisePolicy
from fin_env.sensing.sensors import DEG

__all__ = [
    "ALIGNMENT_CODES",
    "ALIGN_CYCLE_END",
    "ALIGN_MID_CYCLE",
    "N_NOISE_PARAMS",
    "N_WORK",
    "R_FLOOR_M_S2",
    "alignment_code",
    "pack_noise_policy",
]

ALIGN_MID_CYCLE, ALIGN_CYCLE_END = 0, 1
ALIGNMENT_CODES = {"mid_cycle": ALIGN_MID_CYCLE, "cycle_end": ALIGN_CYCLE_END}

# columns of a noise-policy row (pack_noise_policy)
NP_RATE_VAR = 0  # gyro white-noise variance of one sample (rad²/s²)
NP_HEADING_VAR = 1  # compass heading variance σ_ψ² (rad²)
NP_MODEL_VAR = 2  # model noise σ_m² per reference interval (rad²)
NP_MODEL_INTERVAL = 3  # reference interval of the model noise, the fin cycle (s)
NP_HONEST = 4  # 1.0 for the 'honest' policy, 0.0 for 'paper'
NP_RATE_FLOOR_VAR = 5  # honest rate floor variance (rad²/s²)
NP_HARDWARE_GYRO = 6  # 1.0 if the gyro has the square-law count chain
NP_SQUARE_LAW_K = 7  # square-law constant k (rad/s)
NP_ACCEL_VAR = 8  # accelerometer white-noise variance of one sample, x, y, z (m²/s⁴), 3 columns
NP_ACCEL_QUANT_VAR = 11  # ADC floor LSB²/12 (m²/s⁴)
NP_DYNAMIC_VAR = 12  # honest unmodelled-acceleration variance (m²/s⁴)
NP_FLAPPING_VAR = 13  # honest flapping variance of one raw sample (m²/s⁴), sensor-rate mode only
NP_NORM_GAIN = 14  # honest k_a of k_a·(‖z‖ − g)²
NP_GRAVITY = 15  # g of h(x) and of the norm term (m/s²)
NP_P0_VAR = 16  # initial variance of φ and θ (rad²)
N_NOISE_PARAMS = 17

# the lean single-vehicle path's staging buffer (stage_cycle): filterpy reads views of these slices
W_U = 0  # rate input [p, q, r] (3)
W_PHI = 3  # Φ (2×2, row-major)
W_Q = 7  # Q (2×2)
W_X_PRIOR = 11  # x⁻ (2)
W_H = 13  # H at x⁻ (3×2)
W_HX = 19  # h(x⁻) (3)
W_R = 22  # R (3×3)
W_GYRO = 31  # the gyro-only integrator's next state (2)
N_WORK = 33


def alignment_code(ekf: EKFConfig) -> int:
    """The kernel code of ``ekf.alignment``, after checking that ``ekf.mode`` is one the compiled EKF runs.

    Raises:
        ConfigError: if ``ekf.mode`` is not ``'cycle'`` (the batched EKF has no sensor-rate mode).
    """
    if ekf.mode != "cycle":
        raise ConfigError(
            f"ekf.mode = {ekf.mode!r} is not supported by the batched attitude EKF: allowed values are 'cycle' "
            "(one predict/update per fin cycle on the aggregate row); 'sensor_rate' needs the per-sample streams, "
            "use AttitudeEstimator"
        )
    return ALIGNMENT_CODES[ekf.alignment]


def pack_noise_policy(policy: NoisePolicy, out: np.ndarray | None = None) -> np.ndarray:
    """One noise-policy row (``N_NOISE_PARAMS``,) of the compiled EKF from a ``NoisePolicy``.

    The row holds the precomputed variances of the policy (σ² = density² × bandwidth per sensor, the honest terms)
    and P₀; stack one row per vehicle for ``attitude_cycles_batch`` (rows may differ, e.g. scaled sensor noise).

    Args:
        policy: the noise policy (its ``ekf`` configuration must be in cycle mode).
        out: an array of shape (``N_NOISE_PARAMS``,) to write into (e.g. one row of the batch's (N, P) array).

    Returns:
        ``out`` (or a new array), float64.

    Raises:
        ConfigError: if the policy's ``ekf.mode`` is not ``'cycle'``.
    """
    alignment_code(policy.ekf)
    row = np.zeros(N_NOISE_PARAMS) if out is None else out
    ekf = policy.ekf
    row[NP_RATE_VAR] = policy.rate_var
    row[NP_HEADING_VAR] = policy.heading_var
    row[NP_MODEL_VAR] = policy.model_var
    row[NP_MODEL_INTERVAL] = policy.cycle_s
    row[NP_HONEST] = 1.0 if ekf.policy == "honest" else 0.0
    row[NP_RATE_FLOOR_VAR] = (ekf.honest_rate_floor_dps * DEG) ** 2
    row[NP_HARDWARE_GYRO] = 1.0 if policy.hardware_gyro else 0.0
    row[NP_SQUARE_LAW_K] = policy.k_rad_s
    row[NP_ACCEL_VAR : NP_ACCEL_VAR + 3] = policy.accel_var
    row[NP_ACCEL_QUANT_VAR] = policy.accel_quant_var
    row[NP_DYNAMIC_VAR] = ekf.honest_dynamic_accel_std_m_s2**2
    row[NP_FLAPPING_VAR] = ekf.honest_flapping_accel_std_m_s2**2
    row[NP_NORM_GAIN] = ekf.honest_accel_norm_gain
    row[NP_GRAVITY] = policy.gravity_m_s2
    row[NP_P0_VAR] = (ekf.initial_std_deg * DEG) ** 2
    return row
