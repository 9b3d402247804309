"""Actuator degradation and domain randomisation: typed, validated specs and what each does to the vehicle.

A degradation is a list of typed items (safe-control-gym's per-channel disturbance specs are the pattern). Every
numeric value is either fixed or a distribution ``{"uniform": [low, high]}`` sampled once per episode, and every
item may carry a ``probability`` of being active in an episode, so one list describes both a fixed test condition
(``left`` fin at 2/3 thrust) and a training distribution (U(0.3, 1) on a randomly chosen fin, half of the episodes)::

    [{"kind": "fin_efficiency", "fin": "random", "efficiency": {"uniform": [0.3, 1.0]}, "probability": 0.5},
     {"kind": "drag_scale", "scale": {"uniform": [1.0, 1.85]}}]

``sample_degradation`` resolves a spec with a generator into an ``ActiveDegradation``: per-fin arrays and plant
modifiers the environment applies. Fin names are checked against the vehicle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, TypeAdapter, ValidationError, model_validator

from fin_env.config import ConfigError, StrictModel, format_validation_error
from fin_env.dynamics.packing import PlantModifiers
from fin_env.seeding import uniform

__all__ = [
    "ActiveDegradation",
    "DegradationItem",
    "nominal_degradation",
    "parse_degradation",
    "parse_fin_efficiency_shorthand",
    "sample_degradation",
]


MAX_DELAY_CYCLES = 10  # the longest actuator delay a spec may ask (the actuator path keeps this many in flight)


class Uniform(StrictModel):
    """A value drawn uniformly in [low, high] once per episode."""

    uniform: tuple[float, float] = Field(description="[low, high] of the uniform distribution.")

    @model_validator(mode="after")
    def _ordered(self) -> Uniform:
        if self.uniform[0] > self.uniform[1]:
            raise ValueError(f"uniform: low {self.uniform[0]} must be ≤ high {self.uniform[1]}")
        return self


Value = float | Uniform


def _draw(value: Value, rng: np.random.Generator) -> float:
    if isinstance(value, Uniform):
        return uniform(rng, *value.uniform)
    return float(value)


def _bounds(value: Value) -> tuple[float, float]:
    return value.uniform if isinstance(value, Uniform) else (float(value), float(value))


class _Item(StrictModel):
    probability: float = Field(default=1.0, ge=0, le=1, description="Chance the item is active in an episode.")

    def _check_range(self, name: str, value: Value, low: float, high: float) -> None:
        lo, hi = _bounds(value)
        if lo < low or hi > high:
            raise ValueError(f"{name} = {value!r} must lie in [{low}, {high}]")


class FinEfficiency(_Item):
    """Thrust efficiency η of one fin: all of its forces are multiplied by η (the paper's 2/3-thrust test)."""

    kind: Literal["fin_efficiency"] = "fin_efficiency"
    fin: str = Field(description="Fin name, or 'random' for one fin drawn per episode.")
    efficiency: Value = Field(description="η in [0, 1] (-).")

    @model_validator(mode="after")
    def _in_range(self) -> FinEfficiency:
        self._check_range("efficiency", self.efficiency, 0.0, 1.0)
        return self


class StuckFin(_Item):
    """A fin frozen at a fixed command (memberships and bias) whatever the policy asks."""

    kind: Literal["stuck_fin"] = "stuck_fin"
    fin: str = Field(description="Fin name, or 'random'.")
    thrust: float = Field(default=0.0, ge=-1, le=1, description="Frozen signed thrust membership (-).")
    lift: float = Field(default=0.0, ge=-1, le=1, description="Frozen signed lift membership (-).")
    bias: float = Field(default=0.0, ge=-1, le=1, description="Frozen normalised bias (-).")


class DeadFin(_Item):
    """A fin that produces no force at all (η = 0)."""

    kind: Literal["dead_fin"] = "dead_fin"
    fin: str = Field(description="Fin name, or 'random'.")


class ActuatorDelay(_Item):
    """Transport delay: the command computed in cycle k acts in cycle k + cycles (docs/model.md §4.2)."""

    kind: Literal["actuator_delay"] = "actuator_delay"
    cycles: int = Field(default=1, ge=1, le=MAX_DELAY_CYCLES, description="Delay in fin cycles (-).")


class BiasOffset(_Item):
    """A constant error added to one fin's bias angle (a mis-mounted fin)."""

    kind: Literal["bias_offset"] = "bias_offset"
    fin: str = Field(description="Fin name, or 'random'.")
    offset_deg: Value = Field(description="Bias error (deg), within ±30.")

    @model_validator(mode="after")
    def _in_range(self) -> BiasOffset:
        self._check_range("offset_deg", self.offset_deg, -30.0, 30.0)
        return self


class DragScale(_Item):
    """Hull drag multiplier (the experiment's Styrofoam and wiring: about 1.85)."""

    kind: Literal["drag_scale"] = "drag_scale"
    scale: Value = Field(description="Multiplier on every hull damping derivative, in [0.1, 5] (-).")

    @model_validator(mode="after")
    def _in_range(self) -> DragScale:
        self._check_range("scale", self.scale, 0.1, 5.0)
        return self


class MassError(_Item):
    """Mass/inertia error and buoyancy error (mis-trimmed vehicle)."""

    kind: Literal["mass_error"] = "mass_error"
    mass_scale: Value = Field(default=1.0, description="Multiplier on mass, weight and inertia, in [0.5, 2] (-).")
    buoyancy_offset_n: Value = Field(default=0.0, description="Added buoyancy (N), within ±1; positive floats up.")

    @model_validator(mode="after")
    def _in_range(self) -> MassError:
        self._check_range("mass_scale", self.mass_scale, 0.5, 2.0)
        self._check_range("buoyancy_offset_n", self.buoyancy_offset_n, -1.0, 1.0)
        return self


class WaterCurrent(_Item):
    """A constant, irrotational water current."""

    kind: Literal["water_current"] = "water_current"
    speed_mps: Value = Field(description="Current speed (m/s), in [0, 1].")
    direction_deg: Value = Field(
        default=90.0,
        description="Direction the water flows towards, clockwise from north (deg); 90 = a cross current "
        "for a vehicle heading north.",
    )

    @model_validator(mode="after")
    def _in_range(self) -> WaterCurrent:
        self._check_range("speed_mps", self.speed_mps, 0.0, 1.0)
        return self


class SensorNoise(_Item):
    """Scale on every sensor noise standard deviation (quantisation is unchanged)."""

    kind: Literal["sensor_noise"] = "sensor_noise"
    scale: Value = Field(description="Noise multiplier in [0, 10] (-).")

    @model_validator(mode="after")
    def _in_range(self) -> SensorNoise:
        self._check_range("scale", self.scale, 0.0, 10.0)
        return self


DegradationItem = Annotated[
    FinEfficiency
    | StuckFin
    | DeadFin
    | ActuatorDelay
    | BiasOffset
    | DragScale
    | MassError
    | WaterCurrent
    | SensorNoise,
    Field(discriminator="kind"),
]
_SPEC = TypeAdapter(list[DegradationItem])
FIN_ITEMS = (FinEfficiency, StuckFin, DeadFin, BiasOffset)


@dataclass(frozen=True)
class ActiveDegradation:
    """A degradation resolved for one episode.

    Attributes:
        efficiency: per-fin thrust efficiency η.
        stuck: per-fin flag; a stuck fin ignores the policy.
        stuck_action: per-fin (thrust, lift, bias) a stuck fin holds, shape (n_fins, 3).
        bias_offset_rad: per-fin bias error (rad).
        delay_cycles: actuator transport delay (cycles).
        sensor_noise_scale: multiplier on sensor noise.
        modifiers: plant modifiers (drag, mass, buoyancy, current).
        fin_names: the vehicle's fins, in action order.
    """

    efficiency: np.ndarray
    stuck: np.ndarray
    stuck_action: np.ndarray
    bias_offset_rad: np.ndarray
    delay_cycles: int
    sensor_noise_scale: float
    modifiers: PlantModifiers
    fin_names: tuple[str, ...] = field(default=())

    @classmethod
    def nominal(cls, fin_names: tuple[str, ...]) -> ActiveDegradation:
        """No degradation."""
        n = len(fin_names)
        return cls(np.ones(n), np.zeros(n, bool), np.zeros((n, 3)), np.zeros(n), 0, 1.0, PlantModifiers(), fin_names)

    @classmethod
    def from_state(cls, state: dict[str, Any], fin_names: tuple[str, ...]) -> ActiveDegradation:
        """The degradation of ``dataclasses.asdict`` of one (a snapshot's), the shared nominal one if it is that."""
        scalars = {"delay_cycles": int(state["delay_cycles"]), "sensor_noise_scale": state["sensor_noise_scale"]}
        arrays: dict[str, Any] = {
            f.name: np.array(state[f.name], dtype=bool if f.name == "stuck" else np.float64)
            for f in fields(cls)
            if f.name not in ("modifiers", "fin_names", *scalars)
        }
        modifiers = dict(state["modifiers"])
        modifiers["current_ned_mps"] = tuple(float(c) for c in modifiers["current_ned_mps"])
        deg = cls(**arrays, **scalars, modifiers=PlantModifiers(**modifiers), fin_names=fin_names)
        nominal = nominal_degradation(fin_names)
        return nominal if deg.as_dict() == nominal.as_dict() else deg

    @property
    def is_nominal(self) -> bool:
        """True when nothing is degraded."""
        return self.as_dict() == ActiveDegradation.nominal(self.fin_names).as_dict()

    def as_dict(self) -> dict[str, Any]:
        """A flat, JSON-friendly description (what ``info["degradation"]`` reports)."""
        out: dict[str, Any] = {
            f"efficiency_{n}": float(e) for n, e in zip(self.fin_names, self.efficiency, strict=True)
        }
        out["stuck_fins"] = [n for n, s in zip(self.fin_names, self.stuck, strict=True) if s]
        out.update(
            {f"bias_offset_deg_{n}": math.degrees(b) for n, b in zip(self.fin_names, self.bias_offset_rad, strict=True)}
        )
        out["delay_cycles"] = self.delay_cycles
        out["sensor_noise_scale"] = self.sensor_noise_scale
        out["drag_scale"] = self.modifiers.drag_scale
        out["mass_scale"] = self.modifiers.mass_scale
        out["buoyancy_offset_n"] = self.modifiers.buoyancy_offset_n
        out["current_ned_mps"] = list(self.modifiers.current_ned_mps)
        return out


def parse_degradation(spec: Any, fin_names: Sequence[str]) -> list[Any]:
    """Validate a degradation spec (a list of items, one item, or None) against the vehicle's fin names.

    Raises:
        ConfigError: naming the item, field and value (an unknown fin or key, a value out of range).
    """
    if spec is None:
        return []
    if isinstance(spec, dict) or isinstance(spec, StrictModel):
        spec = [spec]
    try:
        items = _SPEC.validate_python(list(spec))
    except ValidationError as exc:
        raise ConfigError(format_validation_error("degradation", exc)) from None
    for i, item in enumerate(items):
        if isinstance(item, FIN_ITEMS) and item.fin != "random" and item.fin not in fin_names:
            raise ConfigError(
                f"degradation: {i}.{item.kind}.fin: unknown fin {item.fin!r}; the vehicle has {list(fin_names)} "
                "(or use 'random')"
            )
    return items


def parse_fin_efficiency_shorthand(texts: Sequence[str], fin_names: Sequence[str]) -> list[Any]:
    """CLI shorthand ``left=0.667`` (one per fin) into fin-efficiency items."""
    items = []
    for text in texts:
        name, sep, value = text.partition("=")
        if not sep:
            raise ConfigError(f"--degrade {text!r}: expected FIN=EFFICIENCY, e.g. left=0.667")
        try:
            efficiency = float(value)
        except ValueError:
            raise ConfigError(f"--degrade {text!r}: efficiency {value!r} is not a number") from None
        items.append({"kind": "fin_efficiency", "fin": name, "efficiency": efficiency})
    return parse_degradation(items, fin_names)


_NOMINAL: dict[tuple[str, ...], ActiveDegradation] = {}


def nominal_degradation(fin_names: tuple[str, ...]) -> ActiveDegradation:
    """The shared no-degradation episode of a vehicle's fins (its arrays are read-only)."""
    nominal = _NOMINAL.get(fin_names)
    if nominal is None:
        nominal = ActiveDegradation.nominal(tuple(fin_names))
        for array in (nominal.efficiency, nominal.stuck, nominal.stuck_action, nominal.bias_offset_rad):
            array.setflags(write=False)
        _NOMINAL[fin_names] = nominal
    return nominal


def sample_degradation(items: Sequence[Any], fin_names: tuple[str, ...], rng: np.random.Generator) -> ActiveDegradation:
    """Resolve validated items for one episode. Draws happen in a fixed order, so a seed fixes the episode.

    With no items nothing is drawn and the shared ``nominal_degradation`` is returned.
    """
    if not items:
        return nominal_degradation(fin_names)
    n = len(fin_names)
    efficiency, stuck = np.ones(n), np.zeros(n, bool)
    stuck_action, bias_offset = np.zeros((n, 3)), np.zeros(n)
    delay, noise = 0, 1.0
    drag, mass, buoyancy, current = 1.0, 1.0, 0.0, (0.0, 0.0, 0.0)
    for item in items:
        active = rng.random() < item.probability
        fin = int(rng.integers(n)) if getattr(item, "fin", None) == "random" else None
        if not active:
            continue
        if fin is None and hasattr(item, "fin"):
            fin = fin_names.index(item.fin)
        if isinstance(item, FinEfficiency):
            efficiency[fin] *= _draw(item.efficiency, rng)
        elif isinstance(item, DeadFin):
            efficiency[fin] = 0.0
        elif isinstance(item, StuckFin):
            stuck[fin] = True
            stuck_action[fin] = (item.thrust, item.lift, item.bias)
        elif isinstance(item, BiasOffset):
            bias_offset[fin] += math.radians(_draw(item.offset_deg, rng))
        elif isinstance(item, ActuatorDelay):
            delay = max(delay, item.cycles)
        elif isinstance(item, DragScale):
            drag *= _draw(item.scale, rng)
        elif isinstance(item, MassError):
            mass *= _draw(item.mass_scale, rng)
            buoyancy += _draw(item.buoyancy_offset_n, rng)
        elif isinstance(item, WaterCurrent):
            speed, direction = _draw(item.speed_mps, rng), math.radians(_draw(item.direction_deg, rng))
            current = (current[0] + speed * math.cos(direction), current[1] + speed * math.sin(direction), current[2])
        elif isinstance(item, SensorNoise):
            noise *= _draw(item.scale, rng)
    return ActiveDegradation(
        efficiency,
        stuck,
        stuck_action,
        bias_offset,
        delay,
        noise,
        PlantModifiers(drag, mass, buoyancy, current),
        fin_names,
    )
