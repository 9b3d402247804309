"""Sensor, attitude-EKF and dead-reckoning configuration (docs/model.md §2, §3).

Every sensor number of the INS lives here with its unit in the field description and its source tag as in
docs/model.md: [SEED] stated in the paper, [INFER] derived, [ASSUME] engineering assumption, [RECALL] unverified.
Angles in these models are in degrees where the field name says so (``_deg``, ``_dps``); the sensing code converts
them to radians once, when it is built.

Every sensor has two switches for tests and ablations:

- ``ideal``: the sensor returns the true value at the sample instant (no filter, noise, bias, quantisation,
  saturation or hold).
- ``gaussian_only``: only the sensor's white noise is kept (Gaussian, with the variance the hardware chain has),
  without filter lag, bias, zero-count error, quantisation, saturation or hold: the noise model the EKF assumes.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from fin_env.config.base import StrictModel

__all__ = [
    "AccelerometerConfig",
    "CompassConfig",
    "DeadReckoningConfig",
    "DepthSensorConfig",
    "EKFConfig",
    "ExcitationConfig",
    "GyroConfig",
    "InsConfig",
    "SensorsConfig",
]

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]


class _SensorSwitches(StrictModel):
    """The two simplifying switches every sensor has."""

    ideal: bool = Field(
        default=False,
        description="Return the true value at each sample: no filter, noise, bias, quantisation, saturation or hold.",
    )
    gaussian_only: bool = Field(
        default=False,
        description="Keep only the white noise (Gaussian, same variance as the hardware chain): no filter lag, bias, "
        "quantisation, saturation or hold. The EKF's own noise model, for consistency (NEES) tests.",
    )

    @model_validator(mode="after")
    def _one_switch(self) -> _SensorSwitches:
        if self.ideal and self.gaussian_only:
            raise ValueError("ideal and gaussian_only are exclusive: ideal has no noise at all")
        return self


class AccelerometerConfig(_SensorSwitches):
    """ADXL330 three-axis accelerometer on an 8-bit ADC (docs/model.md §3.1). Axes are the body u, v, w axes."""

    lsb_m_s2: float = Field(default=0.46, gt=0, description="ADC step: specific force per count (m/s²) [SEED].")
    range_g: float = Field(default=3.0, gt=0, description="Saturation ±range in units of g = 9.80665 m/s² [SEED].")
    cutoff_hz: float = Field(
        default=50.0,
        gt=0,
        description="Single-pole RC low-pass cutoff (Hz): 32 kΩ on chip with 0.1 µF added [SEED].",
    )
    noise_density_ug_per_rthz: Vec3 = Field(
        default=(280.0, 280.0, 350.0),
        description="White-noise density of the x, y, z axes (µg/√Hz), datasheet typical [SRC: ADXL330 Rev. A].",
    )
    bias_m_s2: Vec3 = Field(default=(0.0, 0.0, 0.0), description="Constant bias per axis (m/s²) [ASSUME].")
    bias_std_m_s2: float = Field(
        default=0.0,
        ge=0,
        description="Standard deviation of a random constant bias per axis, drawn at each reset (m/s²) [ASSUME].",
    )

    @model_validator(mode="after")
    def _non_negative_density(self) -> AccelerometerConfig:
        if min(self.noise_density_ug_per_rthz) < 0:
            raise ValueError(f"noise_density_ug_per_rthz = {self.noise_density_ug_per_rthz} must be ≥ 0 µg/√Hz")
        return self


class GyroConfig(_SensorSwitches):
    """IDG300 two-axis gyro (p and q only) with the paper's square-law count conversion (docs/model.md §3.2).

    The on-board conversion is ω = k·n·|n| (°/s) with n the signed count from the zero-rate count; the seed's
    "sensitivity 0.85·(gyro output) °/s" is the slope dω/dn = 2k·|n|, so k = 0.425 [INFER]; 0.85 is the alternative
    reading of the same sentence.
    """

    square_law_constant_dps: float = Field(
        default=0.425,
        gt=0,
        description="k in ω = k·n·|n| (°/s per count²); 0.425 is the derivative reading of the seed, 0.85 the "
        "alternative [SEED, INFER].",
    )
    cutoff_hz: float = Field(default=140.0, gt=0, description="Internal single-pole low-pass cutoff (Hz) [SEED].")
    noise_density_dps_per_rthz: float = Field(
        default=0.014,
        ge=0,
        description="Rate white-noise density (°/s/√Hz) [RECALL, unverified; 0.014-0.05 is the plausible range].",
    )
    zero_count_error: Vec2 = Field(
        default=(0.5, 0.5),
        description="Zero-rate count calibration error δn₀ of the p and q channels (counts): the measurement bias "
        "that makes pure gyro integration drift [SEED; 0.4-0.6 ASSUME].",
    )
    zero_count_error_std: float = Field(
        default=0.0,
        ge=0,
        description="Standard deviation of a random extra zero-count error per channel, drawn at each reset (counts).",
    )
    count_noise_std: float = Field(
        default=0.0,
        ge=0,
        description="ADC noise added in the count domain before rounding (counts) [ASSUME].",
    )
    rate_bias_dps: Vec2 = Field(default=(0.0, 0.0), description="Constant rate bias of p and q (°/s) [ASSUME].")
    range_dps: float = Field(default=500.0, gt=0, description="Saturation ±range of the rate (°/s) [SRC: IDG300].")


class DepthSensorConfig(_SensorSwitches):
    """Analog pressure sensor on an 8-bit ADC (docs/model.md §3.3; the part fits an MPX5100 gauge sensor)."""

    lsb_m: float = Field(default=0.044, gt=0, description="Depth per ADC count (m) [SEED].")
    zero_offset_count: float = Field(
        default=10.2,
        ge=0,
        description="ADC count at zero depth (the sensor's 0.04·V_s offset on 8 bits); the conversion is "
        "depth = lsb·(count − zero_offset_count) [INFER, reconstructed eq. 2].",
    )
    adc_bits: int = Field(default=8, ge=1, le=24, description="ADC resolution (bits) [SEED].")
    bias_m: float = Field(default=0.0, description="Constant depth bias (m); the datasheet's ±2.5 % FS [ASSUME].")
    noise_std_m: float = Field(default=0.0, ge=0, description="White noise before the ADC (m) [ASSUME].")


class CompassConfig(_SensorSwitches):
    """Digital tilt-compensated compass (docs/model.md §3.4).

    The heading error of each update is uniform in ±e_max, e_max = accuracy below the tilt threshold, growing
    linearly beyond it up to the maximum; tilt = max(|φ|, |θ|).
    """

    accuracy_deg: float = Field(default=1.0, ge=0, description="Error bound for tilt below the threshold (°) [SEED].")
    accuracy_max_deg: float = Field(default=2.0, ge=0, description="Largest error bound at high tilt (°) [SEED].")
    tilt_threshold_deg: float = Field(
        default=15.0, ge=0, le=90, description="Tilt below which the accuracy holds (°) [SEED]."
    )
    tilt_ramp_deg: float = Field(
        default=30.0,
        gt=0,
        description="Tilt beyond the threshold over which the bound grows by 1° (°) [ASSUME].",
    )
    resolution_deg: float = Field(default=0.1, ge=0, description="Output resolution (°); 0 disables [ASSUME].")
    update_rate_hz: float = Field(default=10.0, gt=0, description="Heading update rate; held in between (Hz) [ASSUME].")
    correlated_std_deg: float = Field(
        default=0.0,
        ge=0,
        description="Stationary std of an optional first-order Gauss-Markov (slowly varying) error (°) [ASSUME].",
    )
    correlation_time_s: float = Field(default=10.0, gt=0, description="Time constant of that error (s) [ASSUME].")

    @model_validator(mode="after")
    def _bounds_ordered(self) -> CompassConfig:
        if self.accuracy_max_deg < self.accuracy_deg:
            raise ValueError(
                f"accuracy_max_deg = {self.accuracy_max_deg} must be ≥ accuracy_deg = {self.accuracy_deg} (°)"
            )
        return self


class SensorsConfig(StrictModel):
    """The INS sensor suite and its sampling.

    Samples are taken from the plant's substep record at ``sample_rate_hz``; the sample rate must divide the fin
    cycle into whole samples and the substeps of a cycle into whole samples (checked when the suite is built).
    """

    sample_rate_hz: float = Field(default=50.0, gt=0, description="Sensor sample rate of the microcontroller (Hz).")
    accelerometer: AccelerometerConfig = AccelerometerConfig()
    gyro: GyroConfig = GyroConfig()
    depth: DepthSensorConfig = DepthSensorConfig()
    compass: CompassConfig = CompassConfig()


class EKFConfig(StrictModel):
    """The two-state attitude EKF (docs/model.md §2) and its noise policy (§2.6)."""

    policy: Literal["paper", "honest"] = Field(
        default="paper",
        description="Q and R: 'paper' = white noise density × bandwidth of the sensors only; 'honest' adds the "
        "quantisation floors, the square-law rate resolution, unmodelled accelerations and an inflated rate floor.",
    )
    mode: Literal["cycle", "sensor_rate"] = Field(
        default="cycle",
        description="'cycle' = one predict/update per fin cycle on cycle-averaged data (the paper's 0.4 s output); "
        "'sensor_rate' = one predict/update per sensor sample, output once per cycle.",
    )
    alignment: Literal["mid_cycle", "cycle_end"] = Field(
        default="mid_cycle",
        description="Cycle mode only: 'mid_cycle' keeps the filter state at mid-cycle, where a cycle-averaged "
        "measurement is centred, and extrapolates to the cycle end for output; 'cycle_end' updates the end state "
        "with the cycle average directly (a half-cycle lag).",
    )
    noise_bandwidth: Literal["equivalent", "cutoff"] = Field(
        default="equivalent",
        description="Bandwidth in σ² = density² × bandwidth: 'equivalent' = π/2 × cutoff (a single-pole filter's "
        "noise bandwidth, what the sensor model produces), 'cutoff' = the cutoff itself.",
    )
    initial_std_deg: float = Field(default=5.0, gt=0, description="P₀ = diag(σ², σ²) of φ and θ (°) [ASSUME §2.5].")
    model_noise_deg: float = Field(
        default=0.1,
        ge=0,
        description="Extra process noise std per fin cycle on φ and θ (°) [ASSUME §2.5]; scaled by √(Δt/cycle).",
    )
    honest_rate_floor_dps: float = Field(
        default=2.0,
        ge=0,
        description="'honest': rate-input noise floor on p, q, r (°/s) [ASSUME §2.6 (b)].",
    )
    honest_dynamic_accel_std_m_s2: float = Field(
        default=0.05,
        ge=0,
        description="'honest': std of the unmodelled (non-gravity) acceleration in a measurement (m/s²); sensor-rate "
        "mode adds the fin-flapping ripple on top.",
    )
    honest_flapping_accel_std_m_s2: float = Field(
        default=0.15,
        ge=0,
        description="'honest', sensor-rate mode: std of the intra-cycle flapping acceleration in one raw sample "
        "(m/s²) [INFER §4.2: about ±0.14 m/s² surge ripple].",
    )
    honest_accel_norm_gain: float = Field(
        default=1.0,
        ge=0,
        description="'honest': k_a in R += k_a·(‖a‖ − g)²·I (dimensionless) [INFER §2.6].",
    )


class DeadReckoningConfig(StrictModel):
    """Dead reckoning from compass heading, depth and a speed estimate, with optional position fixes (§1)."""

    speed_source: Literal["fin_model", "accelerometer"] = Field(
        default="fin_model",
        description="Surge speed estimate: 'fin_model' integrates the surge equation with the commanded "
        "memberships' cycle-mean thrust and the nominal hull drag; 'accelerometer' integrates a_x − g·sin θ̂.",
    )
    fix_interval_s: float | None = Field(
        default=10.0,
        gt=0,
        description="Period of external position fixes (s); None disables them.",
    )
    fix_std_m: float = Field(default=0.05, gt=0, description="Std of one position fix, per horizontal axis (m).")
    speed_error_std_mps: float = Field(
        default=0.03,
        ge=0,
        description="Std of the speed estimate used to grow the position covariance (m/s) [ASSUME].",
    )
    heading_error_std_deg: float = Field(
        default=1.0,
        ge=0,
        description="Std of the heading used to grow the position covariance (°) [ASSUME, compass ±1°].",
    )


class InsConfig(StrictModel):
    """Everything the vehicle's INS consists of: sensors, the attitude EKF and dead reckoning."""

    sensors: SensorsConfig = SensorsConfig()
    ekf: EKFConfig = EKFConfig()
    dead_reckoning: DeadReckoningConfig = DeadReckoningConfig()


class ExcitationConfig(StrictModel):
    """Scripted open-loop fin commands that excite pitch and roll (the Fig. 5 run, docs/model.md §8 row 10).

    Per fin: thrust membership μ_T ± differential (left +, right −); lift membership
    μ_L = a_θ·A_θ·sin(2πt/T_θ) ± a_φ·A_φ·sin(2πt/T_φ) (left +, right −), latched once per fin cycle. The arm factors
    a_θ = reference pitch arm / Σ|x_i| and a_φ = reference roll arm / Σ|y_i| give every vehicle the pitching and
    rolling moment the two-fin vehicle gets (its fins at x = 0.05 m, y = ±0.10 m).
    """

    thrust_membership: float = Field(default=0.5, ge=-1, le=1, description="Common thrust membership.")
    thrust_differential: float = Field(
        default=0.1,
        ge=-1,
        le=1,
        description="Added to the left fin's and subtracted from the right fin's thrust membership (a gentle turn).",
    )
    pitch_lift_amplitude: float = Field(default=0.42, ge=0, le=1, description="Common lift membership amplitude A_θ.")
    pitch_period_s: float = Field(default=10.0, gt=0, description="Period of the common lift sinusoid T_θ (s).")
    roll_lift_amplitude: float = Field(
        default=0.06, ge=0, le=1, description="Differential lift membership amplitude A_φ."
    )
    roll_period_s: float = Field(default=6.0, gt=0, description="Period of the differential lift sinusoid T_φ (s).")
    pitch_reference_arm_m: float = Field(
        default=0.1, gt=0, description="Σ|x_i| of the fins at which A_θ applies unscaled (m): the two-fin vehicle's."
    )
    roll_reference_arm_m: float = Field(
        default=0.2, gt=0, description="Σ|y_i| of the fins at which A_φ applies unscaled (m): the two-fin vehicle's."
    )
