"""One cell of the robustness benchmark: its episodes flown by every policy, in whichever process runs it.

``_run_cell`` is what every backend maps over the cells' jobs (worker processes, Ray tasks); ``GridResult`` holds
what the grid returns and ``rows_to_csv`` writes its rows. See ``agents.robustness`` for the benchmark itself.
"""

from __future__ import annotations

import csv
import io
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.robustness_grid import (
    BUILTIN_POLICIES,
    CSV_COLUMNS,
    FAILURE_REASONS,
    Cell,
    RobustnessConfig,
    Severity,
    _load_model,
    _task_short_name,
    format_severity,
    resolve_policy_name,
)
from fin_env.config import ConfigError

__all__ = ["CellResult", "GridResult", "rows_to_csv", "run_episode", "split_cell_job"]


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
    resumed_cells: int = 0  # cells loaded from checkpoints rather than flown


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
