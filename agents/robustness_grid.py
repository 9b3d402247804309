"""The robustness benchmark's grid: its configuration, cells, evaluation seeds and policy names.

What the benchmark runs (``agents.robustness``) and what it reports (``agents.robustness_report``) both read the
grid from here; see ``agents.robustness`` for the benchmark itself.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
from pydantic import Field, ValidationError, field_validator, model_validator

from agents.shipped import CONFIG_DIR
from fin_env.config import ConfigError, StrictModel, format_validation_error, read_yaml

__all__ = [
    "BACKENDS",
    "BUILTIN_POLICIES",
    "CSV_COLUMNS",
    "DEFAULT_CONFIG",
    "FAILURE_REASONS",
    "TRAINING_SEED_LIMIT",
    "BootstrapConfig",
    "Cell",
    "RobustnessConfig",
    "Severity",
    "Sweep",
    "build_cells",
    "check_policies",
    "evaluation_seeds",
    "format_severity",
    "load_robustness_config",
    "resolve_policy_name",
]


TRAINING_SEED_LIMIT = 1_000_000  # training seeds are < this (agents.train.TRAIN_SEED_LIMIT); evaluation seeds ≥ it
DEFAULT_SEED_BASE = 10_000_000
DEFAULT_CONFIG = CONFIG_DIR / "robustness.yaml"
BUILTIN_POLICIES = ("membership", "random", "mpc", "mpc-oracle")  # built from the env (the MPCs read its state)
BACKENDS = ("local", "ray")  # how cells are run: worker processes on this machine, or Ray tasks
FAILURE_REASONS = ("numerical", "attitude", "surfaced", "too_deep")
# one row per episode; the order is the file's column order
CSV_COLUMNS = (
    "policy",
    "task",
    "degradation",
    "parameter",
    "severity",
    "episode",
    "seed",
    "return",
    "success",
    "failed",
    "termination",
    "steps",
    "duration_s",
    "heading_rms_deg",
    "speed_error_rms_mps",
    "heading_mean_abs_deg",
    "speed_error_mean_abs_mps",
    "max_attitude_deg",
    "final_heading_error_deg",
    "energy",
    "energy_per_cycle",
)


# --------------------------------------------------------------------------------------------------------------------
# configuration


Severity = float | str  # a value of the swept parameter: a number, or a fin name (``dead_fin``'s ``fin``)


class Sweep(StrictModel):
    """One degradation item with one of its parameters set to each severity in turn (mild to severe)."""

    name: str = Field(pattern=r"^[A-Za-z0-9_]+$", description="Label in the CSV and report (letters, digits, _).")
    description: str = Field(default="", description="One line for the report.")
    item: dict[str, Any] = Field(description="A fin_env.degradation item without the swept parameter.")
    parameter: str = Field(description="The item field the severities set (e.g. 'efficiency').")
    severities: list[float] | list[str] = Field(
        min_length=1, description="Values of the parameter, mild to severe: numbers, or fin names for 'fin'."
    )
    tasks: list[str] | None = Field(
        default=None, description="The tasks the sweep runs on (default: every task of the grid)."
    )

    @model_validator(mode="after")
    def _parameter_not_in_item(self) -> Sweep:
        if "kind" not in self.item:
            raise ValueError(f"item = {self.item!r}: needs a 'kind' (a fin_env.degradation item kind)")
        if self.parameter in self.item:
            raise ValueError(f"parameter {self.parameter!r} is also set in item {self.item!r}; set it in one place")
        if len(set(self.severities)) != len(self.severities):
            raise ValueError(f"severities = {self.severities}: values must be distinct")
        if isinstance(self.severities[0], str) and self.parameter != "fin":
            raise ValueError(f"severities = {self.severities}: names are only allowed for parameter 'fin'")
        return self

    @property
    def numeric(self) -> bool:
        """True when the severities are numbers (they can be plotted on an axis)."""
        return not isinstance(self.severities[0], str)

    def runs_on(self, task: str) -> bool:
        """True when the sweep has cells on ``task``."""
        return self.tasks is None or task in self.tasks

    def items_at(self, severity: Severity) -> list[dict[str, Any]]:
        """The degradation spec of the cell at ``severity`` (one item)."""
        return [{**self.item, self.parameter: severity}]


class BootstrapConfig(StrictModel):
    """The bootstrap confidence intervals of the report (``scipy.stats.bootstrap``, BCa)."""

    confidence: float = Field(default=0.95, gt=0.5, lt=1.0, description="Confidence level, in (0.5, 1) (-).")
    resamples: int = Field(default=2000, ge=100, le=100_000, description="Bootstrap resamples, in [100, 100 000].")
    seed: int = Field(default=0, ge=0, description="Seed of the bootstrap generator (≥ 0).")


class RobustnessConfig(StrictModel):
    """A benchmark grid (the shipped one is ``configs/robustness.yaml``, read by ``load_robustness_config``)."""

    policies: list[str] = Field(
        default_factory=lambda: ["membership", "ppo-{task}"],
        min_length=1,
        description="Policy names: membership, random, a bundled policy, a model .zip; '{task}' expands per task.",
    )
    tasks: list[str] = Field(min_length=1, description="Env IDs.")
    episodes: int = Field(default=20, ge=1, le=100_000, description="Episodes per cell and policy, in [1, 100 000].")
    seed_base: int = Field(
        default=DEFAULT_SEED_BASE,
        ge=TRAINING_SEED_LIMIT,
        le=2**31 - 1,
        description=f"First evaluation seed, in [{TRAINING_SEED_LIMIT}, 2**31 - 1] (training seeds are below).",
    )
    degradations: list[Sweep] = Field(min_length=1, description="Sweeps (every task needs one).")
    bootstrap: BootstrapConfig = Field(default_factory=BootstrapConfig, description="Confidence intervals.")
    representative_episode: int = Field(default=0, ge=0, description="Episode index whose trajectories are plotted.")

    @field_validator("policies", "tasks")
    @classmethod
    def _distinct(cls, values: list[str]) -> list[str]:
        if len(set(values)) != len(values) or any(not v for v in values):
            raise ValueError(f"{values}: entries must be distinct, non-empty names")
        return values

    @field_validator("tasks")
    @classmethod
    def _registered(cls, tasks: list[str]) -> list[str]:
        import fin_env  # noqa: F401  (registers the IDs)

        for task in tasks:
            if task not in gym.registry:
                known = [k for k in gym.registry if k.startswith("FinUUV")]
                raise ValueError(f"unknown environment {task!r}; use one of {known}")
        return tasks

    @model_validator(mode="after")
    def _consistent(self) -> RobustnessConfig:
        names = [s.name for s in self.degradations]
        if len(set(names)) != len(names):
            raise ValueError(f"degradations: names {names} must be distinct")
        if self.seed_base + self.episodes - 1 > 2**31 - 1:
            raise ValueError(f"seed_base + episodes - 1 = {self.seed_base + self.episodes - 1} exceeds 2**31 - 1")
        for sweep in self.degradations:
            unknown = sorted(set(sweep.tasks or ()) - set(self.tasks))
            if unknown:
                raise ValueError(f"degradations: {sweep.name}: tasks {unknown} are not in the grid's tasks")
        if not all(any(s.runs_on(t) for s in self.degradations) for t in self.tasks):
            raise ValueError("degradations: every task needs at least one sweep")
        if self.representative_episode >= self.episodes:
            raise ValueError(
                f"representative_episode = {self.representative_episode} must be < episodes = {self.episodes}"
            )
        return self


def _validate(data: Any, source: str) -> RobustnessConfig:
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a mapping of settings, got {type(data).__name__}")
    try:
        config = RobustnessConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(source, exc)) from None
    _check_degradations(config, source)
    return config


def _check_degradations(config: RobustnessConfig, source: str) -> None:
    """Every cell's degradation must be valid for every task's vehicle (fin names, ranges)."""
    from fin_env.degradation import parse_degradation

    for task in config.tasks:
        fin_names = _task_fin_names(task)
        for i, sweep in enumerate(config.degradations):
            if not sweep.runs_on(task):
                continue
            for severity in sweep.severities:
                try:
                    parse_degradation(sweep.items_at(severity), fin_names)
                except ConfigError as exc:
                    raise ConfigError(
                        f"{source}: degradations.{i} ({sweep.name}), {sweep.parameter} = {format_severity(severity)} "
                        f"on {task}: {exc}"
                    ) from None


def format_severity(severity: float | str) -> str:
    """A severity as the report prints it (``0.4``, ``left``)."""
    return severity if isinstance(severity, str) else f"{severity:g}"


def _task_fin_names(task: str) -> tuple[str, ...]:
    env = gym.make(task)
    try:
        return tuple(env.unwrapped.fin_names)  # type: ignore[attr-defined]
    finally:
        env.close()


def load_robustness_config(path: str | Path | None = None, **overrides: Any) -> RobustnessConfig:
    """Read and validate a benchmark config (``yaml.safe_load``; unknown keys are errors).

    Args:
        path: a YAML file; ``None`` reads the shipped ``configs/robustness.yaml``.
        **overrides: top-level fields replacing the file's (``episodes=3``, ``policies=[...]``); ``None`` values are
            ignored. ``tasks=[...]`` (a subset of the grid's) keeps the sweeps that run on them.

    Raises:
        ConfigError: naming the file, the field, the value and the allowed range.
    """
    file = Path(path) if path is not None else DEFAULT_CONFIG
    source = str(file)
    if not file.is_file():
        raise ConfigError(f"--config {file}: no such file")
    data: Any = read_yaml(file)
    data = {} if data is None else data
    if isinstance(data, dict):
        data = {**data, **{k: v for k, v in overrides.items() if v is not None}}
        if overrides.get("tasks") is not None and isinstance(data.get("degradations"), list):
            data["degradations"] = _sweeps_on(data["degradations"], list(data["tasks"]))
    return _validate(data, source)


def _sweeps_on(sweeps: list[Any], tasks: list[str]) -> list[Any]:
    """The sweeps (raw mappings) that run on any of ``tasks``, their ``tasks`` lists cut to those."""
    kept = []
    for sweep in sweeps:
        limited = sweep.get("tasks") if isinstance(sweep, dict) else None
        if limited is None:
            kept.append(sweep)
        elif here := [t for t in limited if t in tasks]:
            kept.append({**sweep, "tasks": here})
    return kept


# --------------------------------------------------------------------------------------------------------------------
# grid


@dataclass(frozen=True)
class Cell:
    """One task × degradation × severity, with its place in the config (the row sort order)."""

    task: str
    degradation: str
    parameter: str
    severity: Severity
    items: tuple[dict[str, Any], ...]
    order: tuple[int, int, int]  # (task index, degradation index, severity index)


def build_cells(config: RobustnessConfig) -> list[Cell]:
    """Every cell of the grid, in config order (task, then degradation, then severity)."""
    cells = []
    for t, task in enumerate(config.tasks):
        for d, sweep in enumerate(config.degradations):
            if not sweep.runs_on(task):
                continue
            severities: list[Severity] = list(sweep.severities)
            for s, severity in enumerate(severities):
                items = tuple(sweep.items_at(severity))
                value = severity if isinstance(severity, str) else float(severity)
                cells.append(Cell(task, sweep.name, sweep.parameter, value, items, (t, d, s)))
    return cells


def evaluation_seeds(config: RobustnessConfig) -> list[int]:
    """The episode seeds of every cell and policy: ``seed_base + k`` for k < episodes (common random numbers)."""
    return [config.seed_base + k for k in range(config.episodes)]


def _task_short_name(task: str) -> str:
    """``FinUUV-Straight-v0`` → ``straight`` (what ``{task}`` in a policy name expands to)."""
    name = task.split(":")[-1]
    name = name.removeprefix("FinUUV-")
    return name.rsplit("-v", 1)[0].lower()


def resolve_policy_name(name: str, task: str) -> str:
    """A policy name for one task: ``{task}`` becomes the task's short name (``ppo-{task}`` → ``ppo-straight``)."""
    return name.replace("{task}", _task_short_name(task))


def check_policies(policies: Sequence[str], tasks: Sequence[str]) -> None:
    """Fail early, in one line, on a policy that cannot be loaded or does not fit a task's spaces.

    Raises:
        ConfigError: an unknown name or path, or an observation/action shape mismatch.
    """
    for label in policies:
        for task in tasks:
            name = resolve_policy_name(label, task)
            if name in BUILTIN_POLICIES:
                continue
            model = _load_model(name)
            env = gym.make(task)
            try:
                for space in ("observation_space", "action_space"):
                    want, got = getattr(env, space).shape, getattr(model, space, None)
                    if got is not None and got.shape != want:
                        raise ConfigError(f"policy {name!r}: {space} shape {got.shape} does not match {task}'s {want}")
            finally:
                env.close()


_MODEL_CACHE: dict[str, Any] = {}


def _load_model(name: str) -> Any:
    """A trained SB3 model by bundled name or .zip path, loaded once per process."""
    if name not in _MODEL_CACHE:
        from agents.policies import load_trained_policy

        _MODEL_CACHE[name] = load_trained_policy(name)
    return _MODEL_CACHE[name]
