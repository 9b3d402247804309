"""Validated gains and limits of the membership controller (the numbers live in ``membership_gains.yaml``)."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, ValidationError, model_validator

from fin_env.config import ConfigError, StrictModel, format_validation_error, read_yaml

__all__ = ["CruiseGains", "HoverGains", "LoopGains", "MembershipGains", "load_gains"]

GAINS_FILE = Path(__file__).resolve().parent / "membership_gains.yaml"


class LoopGains(StrictModel):
    """One PID loop: u = sat(kp·e + ki·∫e + kd·ė, low, high), integrating only while unsaturated.

    ė is the rate of the error from a measured rate (e.g. ė = −r for the heading error ψ_d − ψ).
    """

    kp: float = Field(ge=0, description="Proportional gain (membership per unit error).")
    ki: float = Field(ge=0, description="Integral gain (membership per unit error·s).")
    kd: float = Field(ge=0, description="Derivative gain (membership per unit error/s), on the measured rate.")
    low: float = Field(description="Lower output limit.")
    high: float = Field(description="Upper output limit.")

    @model_validator(mode="after")
    def _ordered(self) -> LoopGains:
        if not self.low < self.high:
            raise ValueError(f"low = {self.low} must be < high = {self.high}")
        return self


class CruiseGains(StrictModel):
    """Two-fin cruise laws (docs/model.md §6.0, §12.3)."""

    speed: LoopGains
    heading: LoopGains
    pitch: LoopGains
    roll: LoopGains
    depth: LoopGains
    reverse_scale: float = Field(ge=0, le=1, description="c_rev, weight of the reverse set per unit negative μ.")
    gravity_feedforward: bool = Field(description="Add the pitch-hold lift feed-forward BG·B·sin θ_d / Σ L̄·x_i.")


class HoverGains(StrictModel):
    """Four-fin station-keeping laws (docs/model.md §7, §12.3)."""

    heave: LoopGains
    pitch: LoopGains
    roll: LoopGains
    surge: LoopGains
    yaw: LoopGains


class MembershipGains(StrictModel):
    """Every gain and limit of the membership controller."""

    cruise: CruiseGains
    hover: HoverGains
    yaw_rate_filter_s: float = Field(
        ge=0, description="Time constant of a first-order low-pass on the compass-derivative yaw rate (s); 0 = off."
    )
    rate_bias_time_s: float = Field(
        ge=0,
        description="Time constant (s) of the gyro-bias observer: the slow mean of gyro rate minus the EKF attitude "
        "rate is taken off the rates the loops damp with; 0 = off.",
    )
    delay_compensation: bool = Field(
        description="Extrapolate the cycle-mean rates to the cycle end and lead the attitude by half a cycle."
    )


def load_gains(path: str | Path | None = None) -> MembershipGains:
    """Load and validate the gains (default: the shipped ``membership_gains.yaml``)."""
    source = Path(path) if path is not None else GAINS_FILE
    if not source.is_file():
        raise ConfigError(f"gains file {str(source)!r} does not exist")
    try:
        return MembershipGains.model_validate(read_yaml(source))
    except ValidationError as exc:
        raise ConfigError(format_validation_error(str(source), exc)) from None
