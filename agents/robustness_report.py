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

from agents.robustness_grid import format_severity

if TYPE_CHECKING:
    from agents.robustness_cells import GridResult
    from agents.robustness_grid import BootstrapConfig

__all__ = ["METRICS", "Metric", "bootstrap_ci", "format_severity", "paired_differences", "summarise", "write_report"]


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
    Metric("heading_mean_abs_deg", "mean abs heading error", "deg", ".2f"),
    Metric("speed_error_mean_abs_mps", "mean abs speed error", "m/s", ".4f"),
    Metric("max_attitude_deg", "max attitude", "deg", ".2f"),
    Metric("energy_per_cycle", "energy per cycle", "", ".3f"),
    Metric("duration_s", "episode length", "s", ".1f"),
)
PAIRED_METRICS = (
    "heading_rms_deg",
    "speed_error_rms_mps",
    "heading_mean_abs_deg",
    "speed_error_mean_abs_mps",
    "max_attitude_deg",
    "energy_per_cycle",
    "success",
)
PAIRED_TABLE = tuple(m for m in METRICS if m.column in PAIRED_METRICS[:4])  # the report's paired-difference columns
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


def _severity(value: Any) -> float | str:
    """A row's severity as a key: a number as float (a CSV's text too), a fin name as it is."""
    try:
        return float(value)
    except ValueError:
        return str(value)


def _cell_key(row: dict[str, Any]) -> tuple[str, str, str, float | str]:
    return row["policy"], row["task"], row["degradation"], _severity(row["severity"])


def _groups(rows: Sequence[dict[str, Any]]) -> dict[tuple[str, str, str, float | str], list[dict[str, Any]]]:
    """Rows grouped by policy × task × degradation × severity, in first-seen (config) order."""
    groups: dict[tuple[str, str, str, float | str], list[dict[str, Any]]] = {}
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
            raise ValueError(
                f"{task} {degradation} {format_severity(severity)}: {policy} and {reference} ran different seeds"
            )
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
    from agents.robustness_grid import _task_short_name

    return _task_short_name(task)


def _markdown(
    grid: GridResult,
    summary: list[dict[str, Any]],
    paired: list[dict[str, Any]],
    figures: list[Path],
    cell_verdicts: list[dict[str, Any]],
    normalised: Sequence[str] = (),
    ceiling: Sequence[str] = (),
) -> str:
    from agents.robustness_grid import build_cells, evaluation_seeds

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
        severities = ", ".join(format_severity(s) for s in sweep.severities)
        tasks = "" if sweep.tasks is None else f" (on {', '.join(_slug(t) for t in sweep.tasks)})"
        lines.append(f"| `{sweep.name}` | {item} | `{sweep.parameter}` | {severities} | {sweep.description}{tasks} |")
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
            cells = [f"`{row['policy']}`", row["degradation"], format_severity(row["severity"])]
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
                "| policy | degradation | severity | "
                + " | ".join(f"Δ {m.label} ({m.unit})" for m in PAIRED_TABLE)
                + " |",
                "|---|---|---|" + "---|" * len(PAIRED_TABLE),
            ]
            for row in (r for r in paired if r["task"] == task):
                cells = [f"`{row['policy']}`", row["degradation"], format_severity(row["severity"])]
                for column, fmt in ((m.column, m.fmt) for m in PAIRED_TABLE):
                    low, high = row[f"{column}_ci_low"], row[f"{column}_ci_high"]
                    text = f"{row[column]:+{fmt}} [{low:+{fmt}}, {high:+{fmt}}]"
                    cells.append(f"**{text}**" if low > 0 or high < 0 else text)
                lines.append("| " + " | ".join(cells) + " |")
            lines.append("")
    if cell_verdicts:
        lines += _verdict_markdown(grid, cell_verdicts)
    lines += [*normalised, *ceiling, "## Figures", ""]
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
        *(["- `verdicts.csv`: every cell's non-inferiority verdict, criterion by criterion."] if cell_verdicts else []),
        *(["- `normalised.csv`: every policy's normalised scores per cell."] if normalised else []),
        *(
            ["- `ceiling.csv`: per cell, `mpc-oracle`'s return and success against the first policy's."]
            if ceiling
            else []
        ),
        "",
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------------------------------
# plots


def _lookup(summary: list[dict[str, Any]]) -> dict[tuple[str, str, str, float | str], dict[str, Any]]:
    return {_cell_key(r): r for r in summary}


def plot_severity(grid: GridResult, summary: list[dict[str, Any]], sweep_index: int, path: Path) -> Path:
    """Metric against severity per policy (mean with CI error bars), one row per task."""
    from fin_env.rendering import plt, save_figure

    config = grid.config
    sweep = config.degradations[sweep_index]
    table = _lookup(summary)
    metrics = [m for m in METRICS if m.column in PLOT_METRICS]
    tasks = [t for t in config.tasks if sweep.runs_on(t)]
    fig, axes = plt.subplots(len(tasks), len(metrics), figsize=(3.6 * len(metrics), 3.0 * len(tasks)), squeeze=False)
    x = np.asarray(sweep.severities, dtype=float)
    span = float(np.ptp(x)) or 1.0
    for t, task in enumerate(tasks):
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


def _trajectory_cases(grid: GridResult, task: str) -> list[tuple[str, float | str, str]]:
    """(degradation, severity, title) columns of a task.

    Nominal (the task's first sweep's first severity), the first sweep's worst, every other sweep's worst.
    """
    sweeps = [s for s in grid.config.degradations if s.runs_on(task)]
    first = sweeps[0]

    def case(sweep: Any, severity: float | str) -> tuple[str, float | str, str]:
        return sweep.name, severity, f"{sweep.name} {sweep.parameter}={format_severity(severity)}"

    cases = [case(first, first.severities[0])]
    for sweep in sweeps:
        if sweep is first and len(sweep.severities) < 2:
            continue
        cases.append(case(sweep, sweep.severities[-1]))
    return cases


def plot_trajectories(grid: GridResult, task: str, path: Path) -> Path:
    """Top-view paths and heading error against time of the representative seed, every policy, per case."""
    from agents.robustness_grid import evaluation_seeds
    from fin_env.rendering import plt, save_figure

    cases = _trajectory_cases(grid, task)
    fig, axes = plt.subplots(2, len(cases), figsize=(3.4 * len(cases), 6.4), squeeze=False)
    for c, (degradation, severity, title) in enumerate(cases):
        traces = grid.traces.get((task, degradation, severity), {})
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
    from agents.robustness_cells import rows_to_csv

    columns = ["policy", "task", "degradation", "parameter", "severity", "episodes", "failures"]
    for metric in METRICS:
        columns += [f"{metric.column}_mean", f"{metric.column}_ci_low", f"{metric.column}_ci_high"]
    return rows_to_csv(summary, columns)


def verdicts(grid: GridResult, summary: list[dict[str, Any]], paired: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """``agents.acceptance.cell_verdicts`` of every other policy against the first, on this grid's cells."""
    from agents.acceptance import cell_verdicts, is_weak_fin_cell
    from agents.robustness_grid import _task_fin_names, build_cells

    fins = {task: _task_fin_names(task) for task in grid.config.tasks}
    weak = {
        (cell.task, cell.degradation, cell.severity)
        for cell in build_cells(grid.config)
        if is_weak_fin_cell(cell.items, fins[cell.task])
    }
    return cell_verdicts(summary, paired, grid.config.policies[0], weak)


def _verdict_markdown(grid: GridResult, rows: list[dict[str, Any]]) -> list[str]:
    from agents.acceptance import grid_verdict

    reference = grid.config.policies[0]
    lines = [
        f"## Against `{reference}`: non-inferiority in every cell",
        "",
        "Per cell (see `agents.acceptance`): heading and speed, RMS and mean absolute, non-inferior (the paired "
        "difference's upper CI end ≤ +5 % of the reference's mean); success ≥ the reference's − 0.05; max attitude ≤ "
        "max(1.2 × the reference's, 1.5°); energy per cycle ≤ 1.25 × the reference's; strictly better (some heading or "
        "speed interval below 0) required where a fin is at efficiency ≤ 0.5, and in at least half of the cells.",
        "",
        "| policy | cells passed | strictly better (needed) | grid passes | failing cells |",
        "|---|---|---|---|---|",
    ]
    for policy, v in grid_verdict(rows).items():
        failing = "; ".join(v["failing"][:12]) + (" …" if len(v["failing"]) > 12 else "")
        lines.append(
            f"| `{policy}` | {v['cells_passed']}/{v['cells']} | {v['strictly_better']} ({v['strictly_better_needed']}) "
            f"| {'yes' if v['passed'] else 'no'} | {failing or '—'} |"
        )
    return [*lines, ""]


VERDICT_COLUMNS = (
    "policy",
    "task",
    "degradation",
    "severity",
    "passed",
    "tracking_non_inferior",
    "strictly_better",
    "weak_fin",
    *(f"{c}_{k}" for c in PAIRED_METRICS[:4] for k in ("diff_ci_high", "limit")),
    "success",
    "success_limit",
    "success_ok",
    "max_attitude_deg",
    "max_attitude_limit",
    "attitude_ok",
    "energy_per_cycle",
    "energy_limit",
    "energy_ok",
)


def write_report(grid: GridResult, out: Path) -> dict[str, Any]:
    """Write ``summary.csv``, the PNG plots and ``report.md`` into ``out`` (each atomically).

    With two or more policies also ``verdicts.csv``: every other policy's non-inferiority verdict against the first,
    per cell (``agents.acceptance``).

    With ``random`` and ``mpc-oracle`` among the policies also ``normalised.csv``, ``normalised.png`` and the
    report's normalised-score section (``agents.normalised``); with ``mpc-oracle`` after the first policy also
    ``ceiling.csv`` and a section on whether its return and success are at least the first policy's in every cell.

    Returns:
        ``{"summary_csv": Path, "report": Path, "figures": [Path, ...], "summary": rows, "paired": rows,
        "verdicts": rows, "normalised": rows, "normalised_aggregates": {metric: {policy: IQM, CI, ...}},
        "ceiling": rows}``.
    """
    from agents.robustness_cells import rows_to_csv
    from fin_env.trajectory import atomic_write_text

    config = grid.config
    summary = summarise(grid.rows, config.bootstrap)
    paired = paired_differences(grid.rows, config.policies[0], config.bootstrap) if len(config.policies) > 1 else []
    cell_verdicts = verdicts(grid, summary, paired) if paired else []
    if cell_verdicts:
        atomic_write_text(out / "verdicts.csv", rows_to_csv(cell_verdicts, VERDICT_COLUMNS))
    figures = []
    for i, sweep in enumerate(config.degradations):
        if len(sweep.severities) >= 2 and sweep.numeric:
            figures.append(plot_severity(grid, summary, i, out / f"severity_{sweep.name}.png"))
    for task in config.tasks:
        figures.append(plot_trajectories(grid, task, out / f"trajectories_{_slug(task)}.png"))
    normalised, scores, aggregates = _normalised(grid, out, figures)
    ceiling, ceiling_lines = _ceiling(grid, out)
    atomic_write_text(out / "summary.csv", _summary_csv(summary))
    report = _markdown(grid, summary, paired, figures, cell_verdicts, normalised, ceiling_lines)
    atomic_write_text(out / "report.md", report)
    return {
        "summary_csv": out / "summary.csv",
        "report": out / "report.md",
        "figures": figures,
        "summary": summary,
        "paired": paired,
        "verdicts": cell_verdicts,
        "normalised": scores,
        "normalised_aggregates": aggregates,
        "ceiling": ceiling,
    }


def _normalised(
    grid: GridResult, out: Path, figures: list[Path]
) -> tuple[list[str], list[dict[str, Any]], dict[str, Any]]:
    """With ``random`` and ``mpc-oracle`` in the grid: ``normalised.csv``, the plot, the report's section."""
    from agents.normalised import (
        NORMALISED_METRICS,
        aggregate_scores,
        can_normalise,
        normalised_csv,
        normalised_markdown,
        normalised_scores,
        plot_normalised,
    )
    from fin_env.trajectory import atomic_write_text

    config = grid.config
    if not can_normalise(config.policies):
        return [], [], {}
    scores = normalised_scores(grid.rows)
    b = config.bootstrap
    aggregates = {m: aggregate_scores(scores, m, b.confidence, b.resamples, b.seed) for m in NORMALISED_METRICS}
    atomic_write_text(out / "normalised.csv", normalised_csv(scores))
    figures.append(plot_normalised(scores, config.degradations, config.policies, "return", out / "normalised.png"))
    lines = normalised_markdown(scores, aggregates, config.policies, f"{b.confidence:.0%}")
    return lines, scores, aggregates


def _ceiling(grid: GridResult, out: Path) -> tuple[list[dict[str, Any]], list[str]]:
    """With ``mpc-oracle`` among the policies after the first: ``ceiling.csv`` and the report's section."""
    from agents.normalised import CEILING, ceiling_check, ceiling_csv, ceiling_markdown
    from fin_env.trajectory import atomic_write_text

    reference = grid.config.policies[0]
    if CEILING not in grid.config.policies or reference == CEILING:
        return [], []
    checks = ceiling_check(grid.rows, reference)
    atomic_write_text(out / "ceiling.csv", ceiling_csv(checks))
    return checks, ceiling_markdown(checks, reference)
