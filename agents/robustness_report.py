"""The robustness benchmark's summary: bootstrap confidence intervals, the Markdown report and the PNG plots.

``summarise`` gives the mean and a BCa bootstrap interval (``scipy.stats.bootstrap``) of every main metric per
policy × task × degradation × severity; ``paired_differences`` gives, per cell, each policy's mean paired difference
to the first (reference) policy over the shared seeds, with its interval (common random numbers make this the sharp
comparison). ``write_report`` writes ``summary.csv``, ``report.md``, one ``severity_<sweep>.png`` per sweep with two
or more severities (metric against severity per policy, interval error bars) and one ``trajectories_<task>.png`` per
task (the representative seed for every policy at nominal and at each sweep's worst severity), all atomically.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from agents.robustness import BootstrapConfig, GridResult

__all__ = ["METRICS", "Metric", "bootstrap_ci", "paired_differences", "summarise", "write_report"]


@dataclass(frozen=True)
class Metric:
    """A per-episode CSV column summarised in the report."""

    column: str
    label: str
    unit: str
    fmt: str


METRICS = (
    Metric("success", "success rate", "", ".2f"),
    Metric("return", "return", "", ".1f"),
    Metric("heading_rms_deg", "heading RMS", "deg", ".2f"),
    Metric("speed_error_rms_mps", "speed error RMS", "m/s", ".4f"),
    Metric("max_attitude_deg", "max attitude", "deg", ".2f"),
    Metric("energy_per_cycle", "energy per cycle", "", ".3f"),
    Metric("duration_s", "episode length", "s", ".1f"),
)
PAIRED_METRICS = ("heading_rms_deg", "speed_error_rms_mps")
PLOT_METRICS = ("heading_rms_deg", "speed_error_rms_mps", "success", "return")


def bootstrap_ci(values: Sequence[float] | np.ndarray, config: BootstrapConfig) -> tuple[float, float, float]:
    """Mean and BCa bootstrap confidence interval of the mean.

    A constant sample (or a single value) has the degenerate interval [mean, mean]; if BCa cannot be formed (a
    nearly constant sample), the percentile interval is used.

    Returns:
        (mean, low, high).
    """
    from scipy import stats

    x = np.asarray(values, dtype=float)
    mean = float(np.mean(x))
    if x.size < 2 or np.ptp(x) == 0.0:
        return mean, mean, mean
    low = high = float("nan")
    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = stats.bootstrap(
                (x,),
                np.mean,
                confidence_level=config.confidence,
                n_resamples=config.resamples,
                method=method,
                random_state=np.random.default_rng(config.seed),
            )
        low, high = (float(v) for v in result.confidence_interval)
        if np.isfinite(low) and np.isfinite(high):
            break
    return mean, low, high


def _cell_key(row: dict[str, Any]) -> tuple[str, str, str, float]:
    return row["policy"], row["task"], row["degradation"], float(row["severity"])


def _groups(rows: Sequence[dict[str, Any]]) -> dict[tuple[str, str, str, float], list[dict[str, Any]]]:
    """Rows grouped by policy × task × degradation × severity, in first-seen (config) order."""
    groups: dict[tuple[str, str, str, float], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault(_cell_key(row), []).append(row)
    return groups


def summarise(rows: Sequence[dict[str, Any]], config: BootstrapConfig) -> list[dict[str, Any]]:
    """One row per policy × task × degradation × severity: episodes, failures and mean/CI of every metric."""
    out = []
    for (policy, task, degradation, severity), group in _groups(rows).items():
        row: dict[str, Any] = {
            "policy": policy,
            "task": task,
            "degradation": degradation,
            "parameter": group[0]["parameter"],
            "severity": severity,
            "episodes": len(group),
            "failures": int(sum(r["failed"] for r in group)),
        }
        for metric in METRICS:
            mean, low, high = bootstrap_ci([r[metric.column] for r in group], config)
            row[f"{metric.column}_mean"] = mean
            row[f"{metric.column}_ci_low"] = low
            row[f"{metric.column}_ci_high"] = high
        out.append(row)
    return out


def paired_differences(rows: Sequence[dict[str, Any]], reference: str, config: BootstrapConfig) -> list[dict[str, Any]]:
    """Per cell and non-reference policy: mean of (policy − reference) over the shared seeds, with its interval.

    Raises:
        ValueError: a cell whose seeds differ between the policies (the common-random-numbers contract broken).
    """
    groups = _groups(rows)
    out = []
    for (policy, task, degradation, severity), group in groups.items():
        if policy == reference:
            continue
        ref = {r["seed"]: r for r in groups.get((reference, task, degradation, severity), [])}
        if sorted(ref) != sorted(r["seed"] for r in group):
            raise ValueError(f"{task} {degradation} {severity:g}: {policy} and {reference} ran different seeds")
        row: dict[str, Any] = {"policy": policy, "task": task, "degradation": degradation, "severity": severity}
        for column in PAIRED_METRICS:
            diff = [r[column] - ref[r["seed"]][column] for r in group]
            row[column], row[f"{column}_ci_low"], row[f"{column}_ci_high"] = bootstrap_ci(diff, config)
        out.append(row)
    return out


# --------------------------------------------------------------------------------------------------------------------
# Markdown


def _ci(row: dict[str, Any], column: str, fmt: str) -> str:
    mean, low, high = row[f"{column}_mean"], row[f"{column}_ci_low"], row[f"{column}_ci_high"]
    return f"{mean:{fmt}} [{low:{fmt}}, {high:{fmt}}]"


def _slug(task: str) -> str:
    from agents.robustness import _task_short_name

    return _task_short_name(task)


def _markdown(
    grid: GridResult, summary: list[dict[str, Any]], paired: list[dict[str, Any]], figures: list[Path]
) -> str:
    from agents.robustness import build_cells, evaluation_seeds

    config = grid.config
    seeds = evaluation_seeds(config)
    level = f"{config.bootstrap.confidence:.0%}"
    lines = [
        "# Robustness benchmark",
        "",
        f"Policies {', '.join(f'`{p}`' for p in config.policies)} on {', '.join(f'`{t}`' for t in config.tasks)}: "
        f"{len(build_cells(config))} cells (task × degradation × severity), {config.episodes} episodes per cell and "
        f"policy, {len(grid.rows)} episodes in all.",
        "",
        f"Seeds: episode k of every cell uses seed {config.seed_base} + k ({seeds[0]}–{seeds[-1]}), the same for "
        "every policy, degradation and severity (common random numbers: differences are paired). Training uses "
        "seeds below 1 000 000, so evaluation and training episodes never share a seed.",
        "",
        f"Intervals: {level} BCa bootstrap of the mean (`scipy.stats.bootstrap`, {config.bootstrap.resamples} "
        f"resamples, seed {config.bootstrap.seed}). Metrics per episode: heading RMS and speed error RMS over the "
        "steps of the true errors; max attitude = max over steps of max(|roll|, |pitch|); energy per cycle = mean "
        "over cycles of Σ over fins of (thrust membership² + lift membership²); success = the task's `is_success` "
        "at the last step; episode length = time to settle where the task ends on success (Turn), else the limit; "
        "failures = episodes ended by a physical failure (attitude, surfaced, too deep).",
        "",
        "## Grid",
        "",
        "| degradation | item | parameter | severities (mild → severe) | description |",
        "|---|---|---|---|---|",
    ]
    for sweep in config.degradations:
        item = ", ".join(f"{k}: {v}" for k, v in sweep.item.items())
        severities = ", ".join(f"{s:g}" for s in sweep.severities)
        lines.append(f"| `{sweep.name}` | {item} | `{sweep.parameter}` | {severities} | {sweep.description} |")
    lines += ["", f"## Summary: mean [{level} CI]", ""]
    for task in config.tasks:
        lines += [f"### {task}", ""]
        header = [
            "policy",
            "degradation",
            "severity",
            *(f"{m.label}" + (f" ({m.unit})" if m.unit else "") for m in METRICS),
        ]
        lines += ["| " + " | ".join([*header, "failures"]) + " |", "|" + "---|" * (len(header) + 1)]
        for row in (r for r in summary if r["task"] == task):
            cells = [f"`{row['policy']}`", row["degradation"], f"{row['severity']:g}"]
            cells += [_ci(row, m.column, m.fmt) for m in METRICS]
            cells.append(f"{row['failures']}/{row['episodes']}")
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    if paired:
        reference = config.policies[0]
        lines += [
            f"## Paired differences against `{reference}`: mean [{level} CI]",
            "",
            f"Per cell, the mean over the shared seeds of (policy − `{reference}`); negative is better. **Bold**: "
            "the interval excludes 0.",
            "",
        ]
        for task in config.tasks:
            lines += [
                f"### {task}",
                "",
                "| policy | degradation | severity | Δ heading RMS (deg) | Δ speed error RMS (m/s) |",
                "|---|---|---|---|---|",
            ]
            for row in (r for r in paired if r["task"] == task):
                cells = [f"`{row['policy']}`", row["degradation"], f"{row['severity']:g}"]
                for column, fmt in zip(PAIRED_METRICS, (".2f", ".4f"), strict=True):
                    low, high = row[f"{column}_ci_low"], row[f"{column}_ci_high"]
                    text = f"{row[column]:+{fmt}} [{low:+{fmt}}, {high:+{fmt}}]"
                    cells.append(f"**{text}**" if low > 0 or high < 0 else text)
                lines.append("| " + " | ".join(cells) + " |")
            lines.append("")
    lines += ["## Figures", ""]
    for figure in figures:
        lines += [f"![{figure.stem}]({figure.name})", ""]
    lines += [
        "## Files",
        "",
        "- `episodes.csv`: one row per episode (policy, task, degradation, parameter, severity, episode, seed and the "
        "metrics).",
        "- `summary.csv`: the summary above, machine-readable (`<metric>_mean`, `_ci_low`, `_ci_high`).",
        f"- `trajectories.csv`: the representative episode (seed {seeds[config.representative_episode]}) of every "
        "policy in every cell, one row per step.",
        "- `config.yaml`: the grid that ran.",
        "",
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------------------------------
# plots


def _lookup(summary: list[dict[str, Any]]) -> dict[tuple[str, str, str, float], dict[str, Any]]:
    return {(r["policy"], r["task"], r["degradation"], float(r["severity"])): r for r in summary}


def plot_severity(grid: GridResult, summary: list[dict[str, Any]], sweep_index: int, path: Path) -> Path:
    """Metric against severity per policy (mean with CI error bars), one row per task."""
    from fin_env.rendering import plt, save_figure

    config = grid.config
    sweep = config.degradations[sweep_index]
    table = _lookup(summary)
    metrics = [m for m in METRICS if m.column in PLOT_METRICS]
    fig, axes = plt.subplots(
        len(config.tasks), len(metrics), figsize=(3.6 * len(metrics), 3.0 * len(config.tasks)), squeeze=False
    )
    x = np.asarray(sweep.severities, dtype=float)
    span = float(np.ptp(x)) or 1.0
    for t, task in enumerate(config.tasks):
        for j, metric in enumerate(metrics):
            ax = axes[t, j]
            for p, policy in enumerate(config.policies):
                rows = [table[(policy, task, sweep.name, float(s))] for s in sweep.severities]
                mean = np.array([r[f"{metric.column}_mean"] for r in rows])
                low = np.array([r[f"{metric.column}_ci_low"] for r in rows])
                high = np.array([r[f"{metric.column}_ci_high"] for r in rows])
                offset = (p - (len(config.policies) - 1) / 2) * 0.012 * span
                ax.errorbar(x + offset, mean, yerr=[mean - low, high - mean], marker="o", ms=4, capsize=3, label=policy)
            if x[0] > x[-1]:
                ax.invert_xaxis()  # severity grows to the right
            ax.set_xlabel(sweep.parameter)
            ax.set_ylabel(metric.label + (f" ({metric.unit})" if metric.unit else ""))
            ax.set_title(f"{_slug(task)}: {metric.label}", fontsize=10)
            ax.grid(alpha=0.3)
            if t == 0 and j == 0:
                ax.legend(fontsize=8)
    level = f"{config.bootstrap.confidence:.0%}"
    fig.suptitle(f"{sweep.name}: mean over {config.episodes} episodes per point, {level} bootstrap CI")
    fig.tight_layout()
    return save_figure(fig, path)


def _trajectory_cases(grid: GridResult) -> list[tuple[str, float, str]]:
    """(degradation, severity, title) columns: nominal, the first sweep's worst, every other sweep's worst."""
    sweeps = grid.config.degradations
    first = sweeps[0]
    cases = [(first.name, first.severities[0], f"{first.name} {first.parameter}={first.severities[0]:g}")]
    for sweep in sweeps:
        if sweep is first and len(sweep.severities) < 2:
            continue
        worst = sweep.severities[-1]
        cases.append((sweep.name, worst, f"{sweep.name} {sweep.parameter}={worst:g}"))
    return cases


def plot_trajectories(grid: GridResult, task: str, path: Path) -> Path:
    """Top-view paths and heading error against time of the representative seed, every policy, per case."""
    from agents.robustness import evaluation_seeds
    from fin_env.rendering import plt, save_figure

    cases = _trajectory_cases(grid)
    fig, axes = plt.subplots(2, len(cases), figsize=(3.4 * len(cases), 6.4), squeeze=False)
    for c, (degradation, severity, title) in enumerate(cases):
        traces = grid.traces.get((task, degradation, float(severity)), {})
        top, bottom = axes[0, c], axes[1, c]
        for p, policy in enumerate(grid.config.policies):
            ch = traces.get(policy)
            if ch is None:
                continue
            color = f"C{p}"
            top.plot(ch["east_m"], ch["north_m"], color=color, label=policy)
            top.plot(ch["east_m"][0], ch["north_m"][0], "o", color=color, ms=4)
            bottom.plot(ch["time_s"], ch["heading_error_deg"], color=color, label=policy)
        top.set_title(title, fontsize=9)
        top.set_xlabel("east (m)")
        top.set_ylabel("north (m)")
        top.set_aspect("equal", adjustable="datalim")
        bottom.axhline(0.0, color="k", lw=0.6)
        bottom.set_xlabel("t (s)")
        bottom.set_ylabel("heading error (deg)")
        for ax in (top, bottom):
            ax.grid(alpha=0.3)
        if c == 0:
            top.legend(fontsize=8)
    seed = evaluation_seeds(grid.config)[grid.config.representative_episode]
    fig.suptitle(f"{task}: seed {seed}, every policy (dot: start)")
    fig.tight_layout()
    return save_figure(fig, path)


def _summary_csv(summary: list[dict[str, Any]]) -> str:
    from agents.robustness import rows_to_csv

    columns = ["policy", "task", "degradation", "parameter", "severity", "episodes", "failures"]
    for metric in METRICS:
        columns += [f"{metric.column}_mean", f"{metric.column}_ci_low", f"{metric.column}_ci_high"]
    return rows_to_csv(summary, columns)


def write_report(grid: GridResult, out: Path) -> dict[str, Any]:
    """Write ``summary.csv``, the PNG plots and ``report.md`` into ``out`` (each atomically).

    Returns:
        ``{"summary_csv": Path, "report": Path, "figures": [Path, ...], "summary": rows, "paired": rows}``.
    """
    from fin_env.trajectory import atomic_write_text

    config = grid.config
    summary = summarise(grid.rows, config.bootstrap)
    paired = paired_differences(grid.rows, config.policies[0], config.bootstrap) if len(config.policies) > 1 else []
    figures = []
    for i, sweep in enumerate(config.degradations):
        if len(sweep.severities) >= 2:
            figures.append(plot_severity(grid, summary, i, out / f"severity_{sweep.name}.png"))
    for task in config.tasks:
        figures.append(plot_trajectories(grid, task, out / f"trajectories_{_slug(task)}.png"))
    atomic_write_text(out / "summary.csv", _summary_csv(summary))
    atomic_write_text(out / "report.md", _markdown(grid, summary, paired, figures))
    return {
        "summary_csv": out / "summary.csv",
        "report": out / "report.md",
        "figures": figures,
        "summary": summary,
        "paired": paired,
    }
