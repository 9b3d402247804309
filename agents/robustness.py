"""The robustness benchmark: policies against a grid of degradations × severities × tasks, seeded episodes per cell.

A *cell* is one task, one degradation sweep and one severity (a value of the swept parameter). Every policy flies
the same ``episodes`` episodes in every cell: episode ``k`` uses seed ``seed_base + k`` whatever the policy, the
degradation or the severity (common random numbers), so policy differences and severity trends are paired
comparisons. Evaluation seeds start at ``seed_base`` ≥ ``TRAINING_SEED_LIMIT`` (1 000 000); training seeds stay
below it, so the two never overlap.

Episodes run in a plain loop through ``gym.make(task)`` (its ``TimeLimit`` applies): ``reset(seed=s,
options={"degradation": items})``, then step until terminated or truncated. Cells run in worker processes
(``jobs > 1``, a ``ProcessPoolExecutor``), in-process (``jobs = 1``) or as Ray tasks (``backend="ray"``,
``agents.ray_backend``); every backend maps ``_run_cell`` over the same jobs and rows are sorted into config order,
so the CSV is byte-identical for any ``jobs`` and backend.

Outputs (``run_robustness``): ``episodes.csv`` (one tidy row per episode), ``summary.csv`` and ``report.md`` (means
with 95 % bootstrap confidence intervals), ``trajectories.csv`` and PNG plots (``agents.robustness_report``), and
``config.yaml`` (the grid that ran). Every file is written atomically.
"""

from __future__ import annotations

import csv
import io
import math
import multiprocessing
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml
from pydantic import Field, ValidationError, field_validator, model_validator

from agents.shipped import CONFIG_DIR
from fin_env.config import ConfigError, StrictModel, format_validation_error, read_yaml

__all__ = [
    "BACKENDS",
    "CSV_COLUMNS",
    "DEFAULT_CONFIG",
    "TRAINING_SEED_LIMIT",
    "BootstrapConfig",
    "Cell",
    "CellMapper",
    "CellResult",
    "GridResult",
    "RobustnessConfig",
    "Sweep",
    "build_cells",
    "check_policies",
    "evaluation_seeds",
    "load_robustness_config",
    "resolve_policy_name",
    "rows_to_csv",
    "run_grid",
    "run_robustness",
    "split_cell_job",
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
    from agents.robustness_report import format_severity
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


class _Actor:
    """One policy on one environment: ``start(seed)`` before each episode, then ``act(obs)`` every step."""

    def __init__(self, name: str, env: gym.Env[Any, Any]) -> None:
        from agents.evaluation import RandomPolicy, load_policy

        self.name = name
        self.model: Any = load_policy(name, env) if name in BUILTIN_POLICIES else _load_model(name)
        self.is_random = isinstance(self.model, RandomPolicy)
        self.normalizer = getattr(self.model, "vec_normalize", None)
        self.first = True
        self.state: Any = None

    def start(self, seed: int) -> None:
        """A new episode: reset integrators/recurrent state; the random policy draws from the episode seed."""
        self.first, self.state = True, None
        if self.is_random:
            self.model.action_space.seed(seed)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic action for one observation."""
        batch = obs[None]
        if self.normalizer is not None:
            batch = self.normalizer.normalize_obs(batch)
        action, self.state = self.model.predict(
            batch, state=self.state, episode_start=np.array([self.first]), deterministic=True
        )
        self.first = False
        return np.asarray(action)[0]


@dataclass
class CellResult:
    """What one cell returns from a worker: its rows and the representative episodes' traces."""

    cell: Cell
    rows: list[dict[str, Any]]
    traces: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)  # policy label → channels


def run_episode(
    env: gym.Env[Any, Any], actor: _Actor, seed: int, items: Sequence[dict[str, Any]], trace: bool = False
) -> tuple[dict[str, Any], dict[str, np.ndarray] | None]:
    """One seeded episode; returns the per-episode metrics and (if ``trace``) per-step channels.

    Metrics: return, success (``is_success`` at the last step), failed (a physical failure ended it), termination
    (``success``, a failure reason, or ``time_limit``), steps, duration_s, heading_rms_deg and speed_error_rms_mps
    (RMS over the steps of the true errors), heading_mean_abs_deg and speed_error_mean_abs_mps (their mean absolute
    values, ``fin-env evaluate``'s statistic), max_attitude_deg (max over steps of max(|roll|, |pitch|)),
    final_heading_error_deg (|error| at the end), energy (Σ over cycles and fins of μ_T² + μ_L², the clipped
    commanded memberships) and energy_per_cycle.
    """
    obs, info = env.reset(seed=seed, options={"degradation": list(items)})
    actor.start(seed)
    n_fins = int(env.unwrapped.n_fins)  # type: ignore[attr-defined]
    heading, speed, attitude, rewards, energy = [], [], [], [], 0.0
    channels: dict[str, list[float]] = {k: [] for k in ("time_s", "north_m", "east_m", "depth_m", "heading_error_deg")}

    def record(i: dict[str, Any]) -> None:
        pos = i["position_ned_m"] or [math.nan] * 3
        for key, value in zip(("north_m", "east_m", "depth_m"), pos, strict=True):
            channels[key].append(float(value))
        channels["time_s"].append(float(i["time_s"]))
        channels["heading_error_deg"].append(float(i["heading_error_deg"]))

    if trace:
        record(info)
    terminated = truncated = False
    while not (terminated or truncated):
        action = actor.act(obs)
        memberships = np.clip(np.asarray(action, dtype=float).reshape(n_fins, 3)[:, :2], -1.0, 1.0)
        energy += float(np.sum(memberships**2))
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(float(reward))
        heading.append(float(info["heading_error_deg"]))
        speed.append(float(info["speed_error_mps"]))
        attitude.append(max(abs(info["true_roll_deg"]), abs(info["true_pitch_deg"])))
        if trace:
            record(info)
    reason = info.get("termination_reason") or ("time_limit" if truncated else "")
    steps = len(rewards)
    metrics = {
        "return": float(np.sum(rewards)),
        "success": int(bool(info.get("is_success", False))),
        "failed": int(reason in FAILURE_REASONS),
        "termination": reason,
        "steps": steps,
        "duration_s": float(info["time_s"]),
        "heading_rms_deg": float(np.sqrt(np.mean(np.square(heading)))),
        "speed_error_rms_mps": float(np.sqrt(np.mean(np.square(speed)))),
        "heading_mean_abs_deg": float(np.mean(np.abs(heading))),
        "speed_error_mean_abs_mps": float(np.mean(np.abs(speed))),
        "max_attitude_deg": float(np.max(attitude)),
        "final_heading_error_deg": abs(heading[-1]),
        "energy": energy,
        "energy_per_cycle": energy / steps,
    }
    return metrics, ({k: np.asarray(v) for k, v in channels.items()} if trace else None)


@dataclass(frozen=True)
class _CellJob:
    cell: Cell
    policies: tuple[str, ...]
    seeds: tuple[int, ...]  # the seeds of episodes first_episode, first_episode + 1, ...
    representative_episode: int
    first_episode: int = 0  # > 0 when the job is a later batch of the cell's episodes (split_cell_job)
    record_dir: str | None = None  # save every episode there (fin_env.envs.record.RecordEpisode)


def split_cell_job(job: _CellJob, episodes_per_task: int) -> list[_CellJob]:
    """A cell's job as consecutive batches of at most ``episodes_per_task`` episodes (same rows, merged later)."""
    if episodes_per_task < 1:
        raise ConfigError(f"episodes_per_task = {episodes_per_task}: must be ≥ 1")
    return [
        _CellJob(
            job.cell,
            job.policies,
            job.seeds[i : i + episodes_per_task],
            job.representative_episode,
            job.first_episode + i,
            job.record_dir,
        )
        for i in range(0, len(job.seeds), episodes_per_task)
    ]


def _run_cell(job: _CellJob) -> CellResult:
    """Every policy over the job's seeds (one environment, reused): a whole cell or one batch of its episodes."""
    cell = job.cell
    env = gym.make(cell.task)
    result = CellResult(cell, [])
    actors = [(label, _Actor(resolve_policy_name(label, cell.task), env)) for label in job.policies]
    torch = sys.modules.get("torch")  # imported when a trained model was loaded
    threads = torch.get_num_threads() if torch is not None else 0
    if torch is not None:  # one thread: fastest for a small MLP, and the same arithmetic in every process
        torch.set_num_threads(1)
    try:
        for p, (label, actor) in enumerate(actors):
            for k, seed in enumerate(job.seeds, start=job.first_episode):
                flown = env if job.record_dir is None else _recorder(env, job.record_dir, cell, label, seed)
                metrics, channels = run_episode(flown, actor, seed, cell.items, trace=k == job.representative_episode)
                row: dict[str, Any] = {
                    "policy": label,
                    "task": cell.task,
                    "degradation": cell.degradation,
                    "parameter": cell.parameter,
                    "severity": cell.severity,
                    "episode": k,
                    "seed": seed,
                    **metrics,
                    "_order": (p, *cell.order, k),
                }
                result.rows.append(row)
                if channels is not None:
                    result.traces[label] = channels
    finally:
        env.close()
        if torch is not None:
            torch.set_num_threads(threads)
    return result


def _recorder(env: gym.Env[Any, Any], root: str, cell: Cell, label: str, seed: int) -> gym.Env[Any, Any]:
    """``env`` recording its next episode to ``root/<task>/<degradation>_<severity>/<policy>_seed<seed>-0000.npz``."""
    import re

    from agents.robustness_report import format_severity
    from fin_env.envs.record import RecordEpisode

    folder = Path(root) / _task_short_name(cell.task) / f"{cell.degradation}_{format_severity(cell.severity)}"
    policy = re.sub(r"[^A-Za-z0-9_.-]+", "_", resolve_policy_name(label, cell.task).removesuffix(".zip"))
    return RecordEpisode(env, folder, prefix=f"{policy.strip('_.')}_seed{seed}")


@dataclass
class GridResult:
    """The benchmark's raw results: tidy rows in config order and the representative traces per cell."""

    config: RobustnessConfig
    rows: list[dict[str, Any]]
    traces: dict[tuple[str, str, Severity], dict[str, dict[str, np.ndarray]]]  # (task, degradation, severity) → policy
    wall_time_s: float = 0.0


def _pool_context() -> Any:
    """Forkserver where available (workers start clean, with fin_env preloaded), else spawn; never fork."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


CellMapper = Callable[[Sequence[_CellJob]], Iterator[CellResult]]
"""A backend: runs ``_run_cell`` over the jobs (in any order, any batching) and yields each result once."""


def _map_local(job_list: Sequence[_CellJob], jobs: int) -> Iterator[CellResult]:
    """The local backend: in this process (``jobs = 1``) or a pool of worker processes."""
    if jobs == 1:
        for job in job_list:
            yield _run_cell(job)
        return
    with ProcessPoolExecutor(max_workers=min(jobs, len(job_list)), mp_context=_pool_context()) as pool:
        futures = [pool.submit(_run_cell, job) for job in job_list]
        for future in as_completed(futures):
            yield future.result()


def _cell_mapper(backend: str | CellMapper, jobs: int, address: str | None) -> CellMapper:
    """The mapper of a backend name (``local`` or ``ray``), or ``backend`` itself when it is already one."""
    if callable(backend):
        return backend
    if backend == "local":
        if address is not None:
            raise ConfigError(f"--address {address!r}: only used with --backend ray")
        return lambda job_list: _map_local(job_list, jobs)
    if backend == "ray":
        from agents.ray_backend import RayBackend

        return RayBackend(address=address, num_cpus=jobs if jobs > 1 else None)
    raise ConfigError(f"--backend {backend!r}: use one of {list(BACKENDS)}")


def run_grid(
    config: RobustnessConfig,
    jobs: int = 1,
    progress: bool = False,
    backend: str | CellMapper = "local",
    address: str | None = None,
    record_dir: str | Path | None = None,
) -> GridResult:
    """Run every cell of the grid for every policy.

    Args:
        config: the validated grid.
        jobs: worker processes; 1 runs in this process. With ``backend="ray"`` and no ``address``, the CPUs of the
            local Ray instance it starts (1: every core). The result does not depend on it.
        progress: show a progress bar over episodes (tqdm, on stderr).
        backend: ``local`` (processes on this machine), ``ray`` (Ray tasks, ``agents.ray_backend.RayBackend``), or
            a ``CellMapper`` (e.g. a configured ``RayBackend``). The result does not depend on it.
        address: the Ray cluster to join (``ray://host:10001``, ``host:6379``, ``auto``); ``None`` starts a local
            Ray instance. Only with ``backend="ray"``.
        record_dir: save every episode flown there, one ``.npz`` recording each (``fin-env replay`` checks one),
            under ``<task>/<degradation>_<severity>/<policy>_seed<seed>-0000.npz``; workers write them, so with Ray
            it must be storage every node shares.

    Raises:
        ConfigError: ``jobs`` < 1, an unknown backend, Ray not installed, or a policy that cannot be loaded (checked
            before any episode runs).
    """
    from tqdm import tqdm

    if jobs < 1:
        raise ConfigError(f"--jobs {jobs}: must be ≥ 1")
    mapper = _cell_mapper(backend, jobs, address)
    check_policies(config.policies, config.tasks)
    seeds = tuple(evaluation_seeds(config))
    job_list = [
        _CellJob(
            cell,
            tuple(config.policies),
            seeds,
            config.representative_episode,
            record_dir=None if record_dir is None else str(record_dir),
        )
        for cell in build_cells(config)
    ]
    start = time.perf_counter()
    results: list[CellResult] = []
    total = len(job_list) * len(config.policies) * len(seeds)
    bar = tqdm(total=total, desc="robustness episodes", unit="episode", disable=not progress, file=sys.stderr)
    try:
        for result in mapper(job_list):
            results.append(result)
            bar.update(len(result.rows))  # a cell, or a batch of its episodes
    finally:
        bar.close()
    rows = sorted((row for r in results for row in r.rows), key=lambda row: row["_order"])
    for row in rows:
        del row["_order"]
    traces: dict[tuple[str, str, Severity], dict[str, dict[str, np.ndarray]]] = {}
    for r in results:  # a cell split into batches: only the batch with the representative episode has traces
        traces.setdefault((r.cell.task, r.cell.degradation, r.cell.severity), {}).update(r.traces)
    return GridResult(config, rows, traces, time.perf_counter() - start)


# --------------------------------------------------------------------------------------------------------------------
# files


def _format(value: Any) -> str:
    if isinstance(value, float):
        return "nan" if math.isnan(value) else format(value, ".10g")
    return str(value)


def rows_to_csv(rows: Sequence[dict[str, Any]], columns: Sequence[str] = CSV_COLUMNS) -> str:
    """Tidy CSV text (header + one line per row); floats with 10 significant digits."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_format(row[c]) for c in columns])
    return buffer.getvalue()


def traces_to_csv(grid: GridResult) -> str:
    """The representative episodes, one row per step: cell, policy, seed and the per-step channels."""
    seed = evaluation_seeds(grid.config)[grid.config.representative_episode]
    columns = ["policy", "task", "degradation", "severity", "seed", "step", "time_s", "north_m", "east_m", "depth_m"]
    columns.append("heading_error_deg")
    rows = []
    for cell in build_cells(grid.config):
        per_policy = grid.traces.get((cell.task, cell.degradation, cell.severity), {})
        for label in grid.config.policies:
            ch = per_policy.get(label)
            if ch is None:
                continue
            for i in range(len(ch["time_s"])):
                rows.append(
                    {
                        "policy": label,
                        "task": cell.task,
                        "degradation": cell.degradation,
                        "severity": cell.severity,
                        "seed": seed,
                        "step": i,
                        **{k: float(v[i]) for k, v in ch.items()},
                    }
                )
    return rows_to_csv(rows, columns)


def run_robustness(
    config: RobustnessConfig,
    out: str | Path,
    jobs: int = 1,
    progress: bool = False,
    backend: str | CellMapper = "local",
    address: str | None = None,
    record_dir: str | Path | None = None,
) -> dict[str, Any]:
    """Run the grid and write every output into ``out``; returns what was written and a few counts.

    ``backend``, ``address`` and ``record_dir`` are ``run_grid``'s: the files in ``out`` do not depend on them.

    Returns:
        ``rows, cells, policies, tasks, episodes_per_cell, seeds, jobs, backend, wall_time_s``, the paths
        ``csv, summary_csv, trajectories_csv, report, config, figures`` and ``verdicts`` (per policy after the
        first, ``agents.acceptance.grid_verdict``: cells passed, strictly better, failing cells, pass).
    """
    from agents.robustness_report import write_report
    from fin_env.trajectory import atomic_write_text

    out = Path(out)
    grid = run_grid(config, jobs=jobs, progress=progress, backend=backend, address=address, record_dir=record_dir)
    atomic_write_text(out / "episodes.csv", rows_to_csv(grid.rows))
    atomic_write_text(out / "trajectories.csv", traces_to_csv(grid))
    atomic_write_text(out / "config.yaml", yaml.safe_dump(config.model_dump(), sort_keys=False))
    from agents.acceptance import grid_verdict

    written = write_report(grid, out)
    seeds = evaluation_seeds(config)
    return {
        "rows": len(grid.rows),
        "cells": len(build_cells(config)),
        "policies": list(config.policies),
        "tasks": list(config.tasks),
        "episodes_per_cell": config.episodes,
        "seeds": f"{seeds[0]}..{seeds[-1]}",
        "jobs": jobs,
        "backend": backend if isinstance(backend, str) else type(backend).__name__,
        "wall_time_s": round(grid.wall_time_s, 2),
        "csv": str(out / "episodes.csv"),
        "summary_csv": str(written["summary_csv"]),
        "trajectories_csv": str(out / "trajectories.csv"),
        "config": str(out / "config.yaml"),
        "report": str(written["report"]),
        "figures": [str(p) for p in written["figures"]],
        "verdicts": grid_verdict(written["verdicts"]),
        **({"recordings": str(record_dir)} if record_dir is not None else {}),
    }
