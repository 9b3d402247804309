"""The vehicle description and how it is loaded.

Every number that describes a vehicle lives in a YAML file under ``fin_env/vehicles/`` (or a user's own file) and is
validated here once, at the edge. Code below this module receives typed, frozen objects and never re-checks them.

Field names follow the paper and Fossen's notation (``X_u``, ``Z_wdot``, ...). Units are SI and radians unless the
field name says otherwise (``bias_limit_deg``); every field's description states its unit.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    Discriminator,
    Field,
    PrivateAttr,
    Tag,
    ValidationError,
    ValidationInfo,
    model_validator,
)

from fin_env.config.base import ConfigError, StrictModel, format_validation_error, read_yaml, require_mapping

__all__ = [
    "AddedMass",
    "AnalyticKinematicsSet",
    "Damping",
    "FinModel",
    "FinMount",
    "Hull",
    "Integration",
    "KinematicsSets",
    "TabulatedKinematicsSet",
    "Tail",
    "Tails",
    "VehicleConfig",
    "WaterProperties",
    "builtin_vehicles",
    "load_vehicle",
]

VEHICLE_DIR = Path(__file__).resolve().parent.parent / "vehicles"
KINEMATICS_SET_NAMES = ("max_thrust", "up_lift", "down_lift", "reverse", "idle")

Vec3 = tuple[float, float, float]
NonPositive = Annotated[float, Field(le=0.0)]


class Hull(StrictModel):
    """Rigid body and hydrostatics of the hull (docs/model.md §5.2). The body origin is the centre of gravity (CG)."""

    length_m: float = Field(gt=0, description="Hull length L (m).")
    beam_m: float = Field(gt=0, description="Hull beam B (m).")
    height_m: float = Field(gt=0, description="Hull height H (m).")
    mass_kg: float = Field(gt=0, description="Dry mass m (kg).")
    inertia_kg_m2: Vec3 = Field(description="Rigid-body principal inertia (I_x, I_y, I_z) about the CG (kg·m²).")
    r_b_m: Vec3 = Field(
        description="Centre of buoyancy relative to the CG in body axes (m); z is down, so (0, 0, -0.002) puts the "
        "CB 2 mm above the CG (BG = 2 mm, [ASSUME])."
    )
    net_buoyancy_n: float = Field(
        default=0.0,
        description="Buoyancy minus weight, B - W (N); positive floats up. The paper trims to B = W.",
    )

    @model_validator(mode="after")
    def _positive_inertia(self) -> Hull:
        for axis, value in zip("xyz", self.inertia_kg_m2, strict=True):
            if value <= 0:
                raise ValueError(f"inertia_kg_m2: I_{axis} = {value!r} must be > 0 kg·m²")
        return self


class AddedMass(StrictModel):
    """Diagonal added-mass derivatives (Fossen sign convention: all ≤ 0). M_A = -diag(...)."""

    X_udot: NonPositive = Field(description="Surge added mass X_u̇ (kg).")
    Y_vdot: NonPositive = Field(description="Sway added mass Y_v̇ (kg).")
    Z_wdot: NonPositive = Field(description="Heave added mass Z_ẇ (kg).")
    K_pdot: NonPositive = Field(description="Roll added inertia K_ṗ (kg·m²).")
    M_qdot: NonPositive = Field(description="Pitch added inertia M_q̇ (kg·m²).")
    N_rdot: NonPositive = Field(description="Yaw added inertia N_ṙ (kg·m²).")

    def as_array(self) -> np.ndarray:
        """The six derivatives in ν order (u, v, w, p, q, r)."""
        return np.array(
            [
                self.X_udot,
                self.Y_vdot,
                self.Z_wdot,
                self.K_pdot,
                self.M_qdot,
                self.N_rdot,
            ]
        )


class Damping(StrictModel):
    """Linear and quadratic hull damping derivatives (all ≤ 0, so damping only dissipates).

    Fin and tail drag are lumped into the hull drag (docs/model.md §4.2).
    """

    X_u: NonPositive = Field(description="Linear surge damping X_u (N·s/m).")
    Y_v: NonPositive = Field(description="Linear sway damping Y_v (N·s/m).")
    Z_w: NonPositive = Field(description="Linear heave damping Z_w (N·s/m).")
    K_p: NonPositive = Field(description="Linear roll damping K_p (N·m·s).")
    M_q: NonPositive = Field(description="Linear pitch damping M_q (N·m·s).")
    N_r: NonPositive = Field(description="Linear yaw damping N_r (N·m·s).")
    X_uu: NonPositive = Field(description="Quadratic surge damping X_|u|u (N·s²/m²).")
    Y_vv: NonPositive = Field(description="Quadratic sway damping Y_|v|v (N·s²/m²).")
    Z_ww: NonPositive = Field(description="Quadratic heave damping Z_|w|w (N·s²/m²).")
    K_pp: NonPositive = Field(description="Quadratic roll damping K_|p|p (N·m·s²).")
    M_qq: NonPositive = Field(description="Quadratic pitch damping M_|q|q (N·m·s²).")
    N_rr: NonPositive = Field(description="Quadratic yaw damping N_|r|r (N·m·s²).")

    def linear(self) -> np.ndarray:
        """Linear derivatives in ν order."""
        return np.array([self.X_u, self.Y_v, self.Z_w, self.K_p, self.M_q, self.N_r])

    def quadratic(self) -> np.ndarray:
        """Quadratic derivatives in ν order."""
        return np.array([self.X_uu, self.Y_vv, self.Z_ww, self.K_pp, self.M_qq, self.N_rr])


class Tail(StrictModel):
    """One fixed tail surface: lift ½ρU²·S·CL_α·α plus cross-flow drag ½ρ·C_D·S·v|v| at its position."""

    area_m2: float = Field(ge=0, description="Planform area S (m²).")
    position_m: Vec3 = Field(description="Centre of pressure relative to the CG in body axes (m).")


class Tails(StrictModel):
    """The fixed vertical and horizontal stern tails (docs/model.md §5.2, all [ASSUME])."""

    vertical: Tail = Field(description="Vertical tail: resists sway at the stern (yaw damping, weather-vaning).")
    horizontal: Tail = Field(description="Horizontal tail: resists heave at the stern (pitch damping).")
    lift_slope_per_rad: float = Field(ge=0, description="Lift-curve slope CL_α of both tails (1/rad).")
    crossflow_drag_coefficient: float = Field(ge=0, description="Cross-flow drag coefficient C_D of both tails (-).")


class AnalyticKinematicsSet(StrictModel):
    """A kinematics set described by its cycle-mean forces and an analytic intra-cycle shape (docs/model.md §4.2).

    Thrust (body +x) and lift (body -z) at zero bias, per fin, at inflow speed U:

    ``T(τ, U) = T̄·s(U)·(1 - a_T·cos(2π·n_T·τ))`` and ``L(τ) = L̄ + A_L·sin(2π·n_L·τ + φ_L)``,

    with ``s(U) = max(0, 1 - U/U_z)`` for forward thrust (T̄ > 0) and ``max(0, 1 + U/U_z)`` for reverse thrust.
    """

    kind: Literal["analytic"] = "analytic"
    mean_thrust_n: float = Field(description="Cycle-mean thrust T̄ at U = 0 (N); negative for a reverse set.")
    mean_lift_n: float = Field(default=0.0, description="Cycle-mean lift L̄ (N, upward = body -z).")
    thrust_zero_speed_mps: float = Field(
        default=0.6,
        gt=0,
        description="Inflow speed U_z at which the thrust falls linearly to zero (m/s).",
    )
    thrust_ripple_fraction: float = Field(
        default=1.0,
        ge=0,
        description="Relative thrust ripple a_T (-): 1 gives zero thrust at stroke reversal.",
    )
    thrust_ripple_harmonic: int = Field(default=2, ge=1, description="Harmonic n_T of the thrust ripple (-).")
    lift_ripple_n: float = Field(default=0.0, ge=0, description="Lift ripple amplitude A_L (N).")
    lift_ripple_harmonic: int = Field(default=1, ge=1, description="Harmonic n_L of the lift ripple (-).")
    lift_ripple_phase_rad: float = Field(
        default=0.0,
        description="Phase φ_L of the lift ripple (rad); π/2 gives a cos-phased ripple with no start-up "
        "impulse (docs/model.md §12.5).",
    )


class TabulatedKinematicsSet(StrictModel):
    """A kinematics set loaded from a user's CSV of phase-resolved forces (CFD or tank data).

    The CSV has a header row and the columns ``phase, fx_n, fz_n`` (one inflow speed, taken as valid at every speed)
    or ``inflow_speed_mps, phase, fx_n, fz_n``. ``phase`` is the flap phase τ in [0, 1); ``fx_n`` is the body-x
    (forward) force and ``fz_n`` the body-z (downward) force of one fin at zero bias, in newtons. Between listed
    speeds the forces are interpolated linearly; beyond them they are held at the nearest listed speed. Each speed's
    phase history is fitted (least squares) by its first ``n_harmonics`` Fourier harmonics.
    """

    kind: Literal["csv"] = "csv"
    path: str = Field(description="CSV file, absolute or relative to the vehicle YAML's folder.")
    n_harmonics: int = Field(
        default=8,
        ge=1,
        le=32,
        description="Fourier harmonics kept from the phase history (-).",
    )

    _speeds: np.ndarray = PrivateAttr()
    _phase: list[np.ndarray] = PrivateAttr()
    _fx: list[np.ndarray] = PrivateAttr()
    _fz: list[np.ndarray] = PrivateAttr()

    @model_validator(mode="after")
    def _load_table(self, info: ValidationInfo) -> TabulatedKinematicsSet:
        base = Path((info.context or {}).get("base_dir", "."))
        path = Path(self.path)
        if not path.is_absolute():
            path = base / path
        speeds, phase, fx, fz = read_force_csv(path)
        self._speeds, self._phase, self._fx, self._fz = speeds, phase, fx, fz
        return self

    def table(
        self,
    ) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
        """The parsed table: sorted speeds and, per speed, phase, fx and fz arrays."""
        return self._speeds, self._phase, self._fx, self._fz


def _kinematics_set_kind(value: Any) -> str:
    """``csv`` when a table path is given, else ``analytic``; an explicit ``kind`` wins."""
    if isinstance(value, dict):
        return str(value.get("kind", "csv" if "path" in value else "analytic"))
    return str(getattr(value, "kind", "analytic"))


KinematicsSet = Annotated[
    Annotated[AnalyticKinematicsSet, Tag("analytic")] | Annotated[TabulatedKinematicsSet, Tag("csv")],
    Discriminator(_kinematics_set_kind),
]


class KinematicsSets(StrictModel):
    """The library of kinematics sets (gaits) every fin can blend (docs/model.md §4.2)."""

    max_thrust: KinematicsSet = Field(description="S_T, maximum forward thrust.")
    up_lift: KinematicsSet = Field(description="S_L+, maximum up-lift (climb / nose-up when forward of the CG).")
    down_lift: KinematicsSet = Field(description="S_L-, maximum down-lift.")
    reverse: KinematicsSet = Field(description="S_R, reverse thrust (braking, turning in place).")
    idle: KinematicsSet = Field(description="S_0, fin held still.")

    def ordered(self) -> list[AnalyticKinematicsSet | TabulatedKinematicsSet]:
        """The sets in the fixed library order ``KINEMATICS_SET_NAMES``."""
        return [getattr(self, name) for name in KINEMATICS_SET_NAMES]


class FinMount(StrictModel):
    """Where one pectoral fin acts on the hull."""

    name: str = Field(
        pattern=r"^[a-z][a-z0-9_]*$",
        description="Fin name used on the CLI and in degradation specs.",
    )
    position_m: Vec3 = Field(description="Force application point relative to the CG in body axes (m).")


class FinModel(StrictModel):
    """Fins, their kinematics-set library and how memberships compose (docs/model.md §4)."""

    flap_frequency_hz: float = Field(default=2.5, gt=0, description="Flap frequency; one fin cycle is 1/f (Hz).")
    bias_limit_deg: float = Field(
        default=30.0,
        ge=0,
        le=90,
        description="Largest fin rotation bias |β| (deg); a bias action of ±1 maps here.",
    )
    composition: Literal["lift_priority", "normalize"] = Field(
        default="lift_priority",
        description="How a fin's |thrust| and |lift| memberships share one fin when they sum past 1: lift first "
        "(docs/model.md §12.3) or both scaled down (§6.0 step 5).",
    )
    kinematics_sets: KinematicsSets
    fins: tuple[FinMount, ...] = Field(min_length=1, description="The fins, in action order.")

    @model_validator(mode="after")
    def _unique_names(self) -> FinModel:
        names = [fin.name for fin in self.fins]
        if len(set(names)) != len(names):
            raise ValueError(f"fins: fin names must be unique, got {names}")
        return self

    @property
    def fin_names(self) -> tuple[str, ...]:
        """Fin names in action order."""
        return tuple(fin.name for fin in self.fins)

    @property
    def cycle_s(self) -> float:
        """Duration of one fin cycle (s)."""
        return 1.0 / self.flap_frequency_hz


class WaterProperties(StrictModel):
    """The medium."""

    density_kg_m3: float = Field(default=1000.0, gt=0, description="Water density ρ (kg/m³); a fresh-water tank.")
    gravity_m_s2: float = Field(default=9.81, gt=0, description="Gravitational acceleration g (m/s²).")


class Integration(StrictModel):
    """Fixed-step RK4 settings of the plant."""

    dt_s: float = Field(
        default=0.01,
        gt=0,
        le=0.1,
        description="RK4 substep (s); must divide the fin cycle.",
    )


class VehicleConfig(StrictModel):
    """A complete vehicle: hull, hydrodynamics, tails, fins. One YAML file is one vehicle."""

    name: str = Field(description="Vehicle name.")
    description: str = Field(default="", description="Free text.")
    hull: Hull
    added_mass: AddedMass
    damping: Damping
    munk_scale: float = Field(
        ge=0,
        le=1,
        description="Scale k_munk on the Munk block of C_A (moment rows × linear velocity); 0 zeroes it as in "
        "Fossen's REMUS-100, 1 is full potential flow (docs/model.md §5.2, §12.4). Calibrated together with the "
        "horizontal tail area.",
    )
    tails: Tails
    fin_model: FinModel
    water: WaterProperties = WaterProperties()
    integration: Integration = Integration()

    @model_validator(mode="after")
    def _substeps_divide_cycle(self) -> VehicleConfig:
        ratio = self.fin_model.cycle_s / self.integration.dt_s
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(
                f"integration.dt_s = {self.integration.dt_s!r} must divide the fin cycle "
                f"{self.fin_model.cycle_s!r} s into a whole number of substeps"
            )
        return self

    @property
    def substeps_per_cycle(self) -> int:
        """RK4 substeps in one fin cycle."""
        return round(self.fin_model.cycle_s / self.integration.dt_s)

    @property
    def weight_n(self) -> float:
        """Weight W = m·g (N)."""
        return self.hull.mass_kg * self.water.gravity_m_s2

    @property
    def buoyancy_n(self) -> float:
        """Buoyancy B = W + net buoyancy (N)."""
        return self.weight_n + self.hull.net_buoyancy_n


# --------------------------------------------------------------------------------------------------------------------
# Loading


def builtin_vehicles() -> list[str]:
    """Names of the vehicles shipped as package data."""
    return sorted(p.stem for p in VEHICLE_DIR.glob("*.yaml"))


def _deep_merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """Merge ``override`` into ``base``.

    A mapping naming its own ``kind`` or ``path`` (a kinematics set of another kind) replaces the base's mapping
    whole instead of merging into it.
    """
    merged = dict(base)
    for key, value in override.items():
        replaces = isinstance(value, dict) and ("kind" in value or "path" in value)
        if isinstance(value, dict) and isinstance(merged.get(key), dict) and not replaces:
            merged[key] = _deep_merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def _resolve_source(vehicle: str | Path) -> Path:
    path = Path(vehicle)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.is_file():
            raise ConfigError(f"vehicle file {str(path)!r} does not exist")
        return path
    if str(vehicle) in builtin_vehicles():
        return VEHICLE_DIR / f"{vehicle}.yaml"
    raise ConfigError(f"unknown vehicle {str(vehicle)!r}: use one of {builtin_vehicles()} or a path to a YAML file")


def _read_yaml_mapping(path: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """Read a vehicle YAML, resolving ``base:`` (another vehicle it extends) by deep merge."""
    data = require_mapping(read_yaml(path), path, "a vehicle file")
    base = data.pop("base", None)
    if base is None:
        return data
    base_path = _resolve_source(base if str(base) in builtin_vehicles() else path.parent / str(base))
    if base_path.resolve() in seen:
        raise ConfigError(f"{path}: base {base!r} forms a cycle")
    return _deep_merge(_read_yaml_mapping(base_path, (*seen, base_path.resolve())), data)


def load_vehicle(vehicle: str | Path | VehicleConfig = "two_fin", **overrides: Any) -> VehicleConfig:
    """Load and validate a vehicle by built-in name or YAML path.

    Args:
        vehicle: a built-in name (``two_fin``, ``four_fin``), a path to a YAML file, or an already-validated config.
        **overrides: top-level fields to override (deep-merged), e.g. ``munk_scale=0.0``.

    Returns:
        The validated, frozen vehicle.

    Raises:
        ConfigError: naming the file, field and value that were rejected. Nothing is half-loaded.
    """
    if isinstance(vehicle, VehicleConfig):
        if not overrides:
            return vehicle
        data, source, base_dir = vehicle.model_dump(), vehicle.name, Path(".")
    else:
        path = _resolve_source(vehicle)
        data, source, base_dir = _read_yaml_mapping(path), str(path), path.parent
    data = _deep_merge(data, overrides)
    try:
        return VehicleConfig.model_validate(data, context={"base_dir": base_dir})
    except ValidationError as exc:
        raise ConfigError(format_validation_error(source, exc)) from None


# --------------------------------------------------------------------------------------------------------------------
# Force CSV


def read_force_csv(
    path: Path,
) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """Parse a phase-resolved fin-force CSV (see ``TabulatedKinematicsSet``).

    Returns:
        Sorted inflow speeds, and per speed the phases, fx and fz, each sorted by phase.

    Raises:
        ValueError: naming the file and line of the first problem.
    """
    if not path.is_file():
        raise ValueError(f"force table {str(path)!r} does not exist")
    with path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    if not rows:
        raise ValueError(f"{path}: empty file")
    header = [h.strip() for h in rows[0]]
    layouts = (["phase", "fx_n", "fz_n"], ["inflow_speed_mps", "phase", "fx_n", "fz_n"])
    if header not in layouts:
        raise ValueError(f"{path}:1: header must be {layouts[0]} or {layouts[1]}, got {header}")
    with_speed = len(header) == 4
    by_speed: dict[float, list[tuple[float, float, float]]] = {}
    for line_no, row in enumerate(rows[1:], start=2):
        if not row or all(not cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise ValueError(f"{path}:{line_no}: expected {len(header)} values, got {len(row)}")
        try:
            values = [float(cell) for cell in row]
        except ValueError:
            raise ValueError(f"{path}:{line_no}: not a number in {row}") from None
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"{path}:{line_no}: non-finite value in {row}")
        speed, phase, fx, fz = values if with_speed else (0.0, *values)
        if not 0.0 <= phase < 1.0:
            raise ValueError(f"{path}:{line_no}: phase {phase!r} must be in [0, 1)")
        by_speed.setdefault(speed, []).append((phase, fx, fz))
    if not by_speed:
        raise ValueError(f"{path}: no data rows")
    speeds = np.array(sorted(by_speed))
    phases: list[np.ndarray] = []
    fxs: list[np.ndarray] = []
    fzs: list[np.ndarray] = []
    for speed in speeds:
        samples = sorted(by_speed[float(speed)])
        phase_samples = np.array([s[0] for s in samples])
        if len(phase_samples) < 4:
            raise ValueError(
                f"{path}: inflow speed {speed} m/s has {len(phase_samples)} phase samples; at least 4 are needed"
            )
        if np.any(np.diff(phase_samples) <= 0):
            raise ValueError(f"{path}: inflow speed {speed} m/s lists a phase twice")
        phases.append(phase_samples)
        fxs.append(np.array([s[1] for s in samples]))
        fzs.append(np.array([s[2] for s in samples]))
    return speeds, phases, fxs, fzs
