"""The reference table of the shipped training recipe: every task and algorithm over several training seeds.

Like rl-zoo3's benchmark page, written by a command (``fin-env reference-table``), never by hand. For each env ID
and training seed the run of ``fin-env train --algo ALGO --env ID --seed S`` is reused when a finished one with the
same seed, budget and hyperparameters (its ``config.yml`` equal to the recipe's entry now) is already under
``logs/<algo>/`` (so an interrupted table resumes, and a run of an older recipe is trained again), else trained.
Each final model then flies the same seeded nominal evaluation episodes (seeds from 10 000 000, never a training
seed), and the table gives, per task and algorithm, steps, wall time, final return, success and the mean absolute
heading and speed errors, as mean and 95 % Student-t interval over the training seeds, with learning curves (mean
and 95 % band over the seeds) as PNG: the runs' own ``evaluations.npz``, or with ``curves="checkpoints"`` every
``curve_every`` steps' checkpoint flown on the same seeded nominal episodes (runs trained before
``SameEpisodesEvalCallback`` met a new draw of episodes at every evaluation, so their ``evaluations.npz`` is noise;
the points are kept in ``<run>/curve_checkpoints.json`` and reused). The paper's controller (``membership``) flies
the same episodes, one row per task beside the learner's, so the table reads against the hand design.

With ``grid=True`` every seed's model also flies the task's cells of the robustness grid (``fin-env robustness``,
``configs/robustness.yaml`` or ``grid_config``) beside the controller, and the table gives each seed's verdict
(``agents.acceptance``): cells passed and cells strictly better, so the acceptance targets read per training seed.
The grid of each task is written under ``<log_folder>/grid_<algo>/<env>`` (report, CSVs, plots) and resumed from
there.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from fin_env.config import ConfigError

__all__ = [
    "CURVES",
    "EVAL_SEED",
    "checkpoint_curve",
    "find_run",
    "run_reference_table",
    "t_interval",
    "training_faults",
]

CURVES = ("evaluations", "checkpoints")  # where a learning curve's points come from

EVAL_SEED = 10_000_000  # the robustness grid's first evaluation seed
COLUMNS = (
    ("timesteps", "steps", ".0f"),
    ("wall_time_s", "wall time (s)", ".0f"),
    ("mean_reward", "return", ".2f"),
    ("success_rate", "success", ".2f"),
    ("mean_heading_error_deg", "mean abs heading error (deg)", ".3f"),
    ("mean_speed_error_mps", "mean abs speed error (m/s)", ".4f"),
)


def t_interval(values: Sequence[float] | np.ndarray, confidence: float = 0.95) -> tuple[float, float, float]:
    """(mean, low, high): the Student-t interval of the mean; one value gives (x, nan, nan)."""
    from scipy import stats

    x = np.asarray(values, dtype=float)
    mean = float(x.mean())
    if x.size < 2:
        return mean, math.nan, math.nan
    half = float(stats.t.ppf(0.5 + confidence / 2, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    return mean, mean - half, mean + half


def find_run(
    log_folder: Path, algo: str, env_id: str, seed: int, timesteps: int, config: dict[str, Any] | None = None
) -> Path | None:
    """The newest finished run of ``algo`` on ``env_id`` with this seed and budget (its ``result.yml`` written).

    ``config``: the hyperparameters (``Hyperparams.model_dump()``) the run must have been trained with, as its
    ``config.yml`` records them (``n_timesteps`` aside: the budget is ``timesteps``); ``None`` accepts any.
    """
    root = Path(log_folder) / algo
    runs = []
    for path in root.glob(f"{env_id}_*"):
        match = re.fullmatch(rf"{re.escape(env_id)}_(\d+)", path.name)
        if match is None or not all((path / name).is_file() for name in ("result.yml", "args.yml", "config.yml")):
            continue
        args = yaml.safe_load((path / "args.yml").read_text()) or {}
        if args.get("seed") != seed or args.get("n_timesteps") != timesteps:
            continue
        if config is not None and _without_budget(
            (yaml.safe_load((path / "config.yml").read_text()) or {}).get(env_id)
        ) != _without_budget(config):
            continue
        runs.append((int(match.group(1)), path))
    return max(runs)[1] if runs else None


def _without_budget(config: Any) -> Any:
    return {k: v for k, v in config.items() if k != "n_timesteps"} if isinstance(config, dict) else config


def _learning_curve(run: Path) -> tuple[np.ndarray, np.ndarray]:
    data = np.load(run / "evaluations.npz")
    return np.asarray(data["timesteps"], dtype=float), np.asarray(data["results"], dtype=float).mean(axis=1)


def _checkpoints(run: Path, every: int) -> list[tuple[int, Path]]:
    """(steps, path) of the run's checkpoints at multiples of ``every`` steps, in order; none is an error."""
    found = []
    for path in (run / "checkpoints").glob("rl_model_*_steps.zip"):
        match = re.fullmatch(r"rl_model_(\d+)_steps\.zip", path.name)
        if match is not None and int(match.group(1)) % every == 0:
            found.append((int(match.group(1)), path))
    if not found:
        raise ConfigError(f"{run}: --curves checkpoints needs a checkpoint at a multiple of {every} steps, none found")
    return sorted(found)


def training_faults(run: Path, env_id: str) -> list[Any]:
    """The degradation distribution the run trained on (its ``config.yml``'s ``env_kwargs.degradation``)."""
    entry = (yaml.safe_load((run / "config.yml").read_text()) or {}).get(env_id) or {}
    faults = (entry.get("env_kwargs") or {}).get("degradation")
    if not faults:
        raise ConfigError(f"{run}: --curve-faults needs the run's training faults, and its config.yml names none")
    return list(faults)


def checkpoint_curve(
    run: Path, env_id: str, every: int, episodes: int, seed: int = EVAL_SEED, faults: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """(steps, mean return): the run's checkpoints at multiples of ``every`` steps on the same seeded episodes.

    Each checkpoint (``checkpoints/rl_model_<n>_steps.zip``, with its VecNormalize statistics and the run's residual)
    flies ``episodes`` deterministic episodes from ``seed``: nominal ones, or with ``faults`` episodes drawn from the
    run's training faults (``training_faults``; the same draw for every checkpoint, the episode seed fixes it). The
    points are written to ``curve_checkpoints.json`` (``curve_checkpoints_faults.json``) as they are measured and
    reused by a later call with the same ``every``, ``episodes`` and ``seed``.
    """
    from agents.evaluation import evaluate
    from fin_env.trajectory import atomic_write_text

    found = _checkpoints(run, every)
    key = {"every": every, "episodes": episodes, "seed": seed}
    cache = run / ("curve_checkpoints_faults.json" if faults else "curve_checkpoints.json")
    degradation = training_faults(run, env_id) if faults else None
    stored = json.loads(cache.read_text()) if cache.is_file() else {}
    points = {int(n): float(v) for n, v in stored.get("points", {}).items()} if stored.get("key") == key else {}
    for steps, path in found:
        if steps not in points:
            flown = evaluate(str(path), env_id, episodes=episodes, seed=seed, degradation=degradation)
            points[steps] = float(flown["mean_reward"])
            atomic_write_text(cache, json.dumps({"key": key, "points": points}, indent=1) + "\n")
    order = sorted(n for n, _ in found)
    return np.array(order, dtype=float), np.array([points[n] for n in order])


def _plot(
    curves: dict[str, list[tuple[np.ndarray, np.ndarray]]],
    algo: str,
    path: Path,
    source: str,
    controller: dict[str, float] | None = None,
) -> Path:
    """Mean and 95 % band over the seeds per task; ``controller``: its return on the same episodes, dashed."""
    from fin_env.rendering import plt, save_figure

    fig, axes = plt.subplots(1, len(curves), figsize=(4.0 * len(curves), 3.2), squeeze=False)
    for ax, (env_id, runs) in zip(axes[0], curves.items(), strict=True):
        n = min(len(t) for t, _ in runs)
        steps = runs[0][0][:n]
        values = np.stack([r[:n] for _, r in runs])
        mean = values.mean(axis=0)
        ax.plot(steps, mean, color="C0", label=f"mean of {len(runs)} seeds")
        if len(runs) > 1:
            bands = [t_interval(values[:, i]) for i in range(n)]
            ax.fill_between(
                steps, [b[1] for b in bands], [b[2] for b in bands], color="C0", alpha=0.25, label="95 % CI"
            )
        if controller is not None:
            ax.axhline(controller[env_id], color="k", ls="--", lw=1.0, label="controller (membership)")
        ax.set_title(env_id, fontsize=10)
        ax.set_xlabel("timesteps")
        ax.set_ylabel("evaluation return")
        ax.ticklabel_format(axis="y", useOffset=False)  # flat curves (a dead zone) read as returns, not offsets
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{algo.upper()} learning curves ({source}, deterministic policy)")
    fig.tight_layout()
    return save_figure(fig, path)


def run_reference_table(
    algo: str,
    env_ids: Sequence[str],
    seeds: Sequence[int] = (0, 1, 2),
    n_timesteps: int | None = None,
    log_folder: str | Path = "logs",
    out: str | Path = "docs/reference",
    episodes: int = 20,
    conf_file: str | Path | None = None,
    progress: bool = False,
    eval_freq: int = 10_000,
    grid: bool = False,
    grid_config: str | Path | None = None,
    grid_episodes: int | None = None,
    jobs: int = 1,
    curves: str = "evaluations",
    curve_every: int = 50_000,
    curve_episodes: int = 10,
    curve_faults: bool = False,
) -> dict[str, Any]:
    """Train (or reuse) every env × seed, evaluate the final models, write the table, JSON and learning curves.

    ``curves``: ``"evaluations"`` (each run's ``evaluations.npz``) or ``"checkpoints"`` (``checkpoint_curve``: the
    checkpoints every ``curve_every`` steps, each on ``curve_episodes`` episodes from ``EVAL_SEED``: nominal, or with
    ``curve_faults`` drawn from the run's training faults).

    Returns:
        ``{"algo", "seeds", "episodes", "rows": [per env: env, runs and for each column its mean, ci_low, ci_high,
        controller, and with ``grid`` the grid's ``cells``, ``cells_passed``, ``strictly_better`` and ``failing``
        per seed], "table", "json", "figure"}``.
    """
    from agents.evaluation import evaluate
    from agents.train import load_hyperparams, train
    from fin_env.trajectory import atomic_write_text

    if not env_ids or not seeds:
        raise ConfigError("reference-table: give at least one --env and one --seeds value")
    if curves not in CURVES:
        raise ConfigError(f"--curves {curves!r}: must be one of {list(CURVES)}")
    if curve_faults and curves != "checkpoints":
        raise ConfigError("--curve-faults: only with --curves checkpoints")
    counts = {"--episodes": episodes, "--eval-freq": eval_freq, "--jobs": jobs}
    counts |= {"--curve-every": curve_every, "--curve-episodes": curve_episodes}
    for flag, value in counts.items():
        if value < 1:  # checked before any training, not after it
            raise ConfigError(f"{flag} {value}: must be ≥ 1")
    if grid_episodes is not None and grid_episodes < 1:
        raise ConfigError(f"--grid-episodes {grid_episodes}: must be ≥ 1")
    out = Path(out)
    rows: list[dict[str, Any]] = []
    runs: dict[str, list[Path]] = {}
    for env_id in env_ids:
        params = load_hyperparams(algo, env_id, conf_file)
        budget = int(n_timesteps if n_timesteps is not None else params.n_timesteps)
        per_seed, runs[env_id], models = [], [], []
        for seed in seeds:
            run = find_run(Path(log_folder), algo, env_id, seed, budget, params.model_dump())
            if run is None:
                result = train(
                    algo,
                    env_id,
                    budget,
                    seed=seed,
                    log_folder=log_folder,
                    conf_file=conf_file,
                    progress=progress,
                    eval_freq=eval_freq,
                    save_freq=eval_freq,  # a checkpoint at every learning-curve point (curves="checkpoints")
                )
                run = Path(result.run_dir)
            trained = yaml.safe_load((run / "result.yml").read_text())
            models.append(str(run / f"{env_id}.zip"))
            metrics = evaluate(models[-1], env_id, episodes=episodes, seed=EVAL_SEED)
            per_seed.append({"timesteps": trained["timesteps"], "wall_time_s": trained["wall_time_s"], **metrics})
            runs[env_id].append(run)
        row: dict[str, Any] = {"env": env_id, "runs": len(per_seed)}
        for key, _, _ in COLUMNS:
            row[key], row[f"{key}_ci_low"], row[f"{key}_ci_high"] = t_interval([s[key] for s in per_seed])
        controller = evaluate("membership", env_id, episodes=episodes, seed=EVAL_SEED)
        row["controller"] = {key: controller[key] for key, _, _ in COLUMNS if key in controller}
        if grid:
            grid_out = Path(log_folder) / f"grid_{algo}" / env_id
            row["grid"] = _grid_verdicts(env_id, models, grid_out, grid_config, grid_episodes, jobs)
        rows.append(row)
    if curves == "checkpoints":
        points = _checkpoint_curves(runs, curve_every, curve_episodes, jobs, curve_faults)
        kind = "episodes of the training faults" if curve_faults else "nominal episodes"
        source = f"checkpoints every {curve_every} steps, {curve_episodes} {kind}"
        hand: dict[str, float] | None = {  # the controller on the curves' episodes, for the dashed line
            env_id: evaluate(
                "membership",
                env_id,
                episodes=curve_episodes,
                seed=EVAL_SEED,
                degradation=training_faults(env_runs[0], env_id) if curve_faults else None,
            )["mean_reward"]
            for env_id, env_runs in runs.items()
        }
    else:
        points = {env_id: [_learning_curve(run) for run in env_runs] for env_id, env_runs in runs.items()}
        source, hand = "EvalCallback", None  # the training faults' episodes: no controller line to compare
    out.mkdir(parents=True, exist_ok=True)
    figure = _plot(points, algo, out / f"learning_curves_{algo}.png", source, hand)
    table = out / f"reference_{algo}.md"
    atomic_write_text(table, _markdown(algo, rows, seeds, episodes, figure, source))
    summary = {"algo": algo, "seeds": list(seeds), "episodes": episodes, "curves": curves, "rows": rows}
    if curves == "checkpoints":
        summary.update(curve_every=curve_every, curve_episodes=curve_episodes, curve_faults=curve_faults)
        summary["curve_controller"] = hand
    atomic_write_text(out / f"reference_{algo}.json", json.dumps(summary, indent=2) + "\n")
    return {**summary, "table": str(table), "json": str(out / f"reference_{algo}.json"), "figure": str(figure)}


def _checkpoint_curves(
    runs: dict[str, list[Path]], every: int, episodes: int, jobs: int, faults: bool
) -> dict[str, list[tuple[np.ndarray, np.ndarray]]]:
    """``checkpoint_curve`` of every run, one bar over the runs; ``jobs`` > 1: in worker processes (never forked)."""
    import sys

    from tqdm import tqdm

    from agents.robustness import map_local

    work = [
        (env_id, k, run, every, episodes, faults) for env_id, env_runs in runs.items() for k, run in enumerate(env_runs)
    ]
    for env_id, _, run, _, _, _ in work:  # every run has its checkpoints (and faults) before any flies
        _checkpoints(run, every)
        if faults:
            training_faults(run, env_id)
    found: dict[tuple[str, int], tuple[np.ndarray, np.ndarray]] = {}
    bar = tqdm(total=len(work), desc="checkpoint curves", unit="run", file=sys.stderr, disable=None)
    for env_id, k, curve in map_local(work, jobs, _curve_job):
        found[env_id, k] = curve
        bar.update(1)
    bar.close()
    return {env_id: [found[env_id, k] for k in range(len(env_runs))] for env_id, env_runs in runs.items()}


def _curve_job(job: tuple[str, int, Path, int, int, bool]) -> tuple[str, int, tuple[np.ndarray, np.ndarray]]:
    env_id, k, run, every, episodes, faults = job
    return env_id, k, checkpoint_curve(run, env_id, every, episodes, faults=faults)


def _grid_verdicts(
    env_id: str, models: list[str], out: Path, config: str | Path | None, episodes: int | None, jobs: int
) -> dict[str, Any]:
    """Each model's verdict against the controller on the task's grid cells, in the order of ``models``."""
    from agents.robustness import load_robustness_config, run_robustness

    grid = load_robustness_config(config, policies=["membership", *models], tasks=[env_id], episodes=episodes)
    verdicts = run_robustness(grid, out, jobs=jobs, resume=True)["verdicts"]
    per_model = [verdicts[model] for model in models]
    return {
        "cells": per_model[0]["cells"],
        "episodes_per_cell": grid.episodes,
        "cells_passed": [v["cells_passed"] for v in per_model],
        "strictly_better": [v["strictly_better"] for v in per_model],
        "failing": [v["failing"] for v in per_model],
        "report": str(out / "report.md"),
    }


def _markdown(
    algo: str, rows: list[dict[str, Any]], seeds: Sequence[int], episodes: int, figure: Path, source: str
) -> str:
    def cell(row: dict[str, Any], key: str, fmt: str) -> str:
        mean, low, high = row[key], row[f"{key}_ci_low"], row[f"{key}_ci_high"]
        return f"{mean:{fmt}}" if math.isnan(low) else f"{mean:{fmt}} [{low:{fmt}}, {high:{fmt}}]"

    lines = [
        f"# {algo.upper()} reference table",
        "",
        f"Written by `fin-env reference-table --algo {algo}`: `fin-env train --algo {algo} --env ID --seed S` for "
        f"seeds {', '.join(map(str, seeds))} with the shipped config, each final model evaluated on {episodes} "
        f"nominal episodes (seeds {EVAL_SEED}…{EVAL_SEED + episodes - 1}, deterministic). Mean [95 % Student-t "
        "interval over the training seeds]; wall time on the machine that ran the command. Under each task, the "
        "paper's controller on the same episodes.",
        "",
        "| env | seeds | " + " | ".join(label for _, label, _ in COLUMNS) + " |",
        "|---|---|" + "---|" * len(COLUMNS),
    ]
    for row in rows:
        lines.append(f"| `{row['env']}` | {row['runs']} | " + " | ".join(cell(row, k, f) for k, _, f in COLUMNS) + " |")
        hand = row["controller"]
        lines.append(
            "| controller (`membership`) | — | "
            + " | ".join(f"{hand[k]:{f}}" if k in hand else "—" for k, _, f in COLUMNS)
            + " |"
        )
    gridded = [row for row in rows if "grid" in row]
    if gridded:
        lines += [
            "",
            "On the robustness grid's cells of each task (`fin-env robustness`, paired episodes per cell, verdicts of "
            "`agents.acceptance` against the controller), per training seed: cells passed (strictly better).",
            "",
            "| env | cells | " + " | ".join(f"seed {seed}" for seed in seeds) + " |",
            "|---|---|" + "---|" * len(seeds),
        ]
        for row in gridded:
            g = row["grid"]
            per_seed = [f"{p} ({b})" for p, b in zip(g["cells_passed"], g["strictly_better"], strict=True)]
            lines.append(f"| `{row['env']}` | {g['cells']} | " + " | ".join(per_seed) + " |")
    lines += ["", f"Learning curves: mean return and 95 % band over the seeds ({source}).", ""]
    lines += [f"![learning curves]({figure.name})", ""]
    return "\n".join(lines)
