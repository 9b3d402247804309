"""Normalised scores of the robustness benchmark: per cell, 0 = the floor policy, 100 = the reference.

As D4RL normalises a return against a random and an expert policy, a policy's score in a cell (task × degradation ×
severity) is ``100 · (x − x_floor) / (x_ceiling − x_floor)`` for each of ``NORMALISED_METRICS``, with x the
policy's value and x_floor, x_ceiling the cell means of the ``random`` floor and the ``mpc-oracle`` ceiling. The same
formula serves a metric where lower is better (an error): the floor's error is large, the ceiling's small, and a
policy between them scores between 0 and 100. A cell where floor and ceiling tie (no spread to measure against) has
no score there (NaN) and is left out of the aggregates.

The aggregate over cells is the interquartile mean (IQM, the mean of the middle half; robust to a few extreme cells)
of every episode's normalised score, with a stratified bootstrap interval: each resample draws every cell's
episodes with replacement within that cell (the cells are the strata), as rliable (Agarwal et al., 2021) does, here
with ``scipy.stats.trim_mean`` and a seeded NumPy generator.

A score of 100 means "as good as the ceiling" only where the ceiling is one: ``ceiling_check`` says, per cell,
whether the ceiling's mean return and success rate are at least the reference controller's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.robustness_grid import format_severity

__all__ = [
    "CEILING",
    "FLOOR",
    "NORMALISED_METRICS",
    "aggregate_scores",
    "can_normalise",
    "ceiling_check",
    "ceiling_csv",
    "ceiling_markdown",
    "iqm",
    "normalised_csv",
    "normalised_markdown",
    "normalised_scores",
    "plot_normalised",
]

FLOOR, CEILING = "random", "mpc-oracle"
NORMALISED_METRICS = ("return", "heading_rms_deg", "speed_error_rms_mps")

Key = tuple[str, str, float | str]  # (task, degradation, severity)


def can_normalise(policies: Sequence[str], floor: str = FLOOR, ceiling: str = CEILING) -> bool:
    """True when the grid ran both the floor and the ceiling policy."""
    return floor in policies and ceiling in policies


def iqm(values: Sequence[float] | np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50 % (``scipy.stats.trim_mean`` with 25 % cut at each end)."""
    from scipy import stats

    x = np.asarray(values, dtype=float)
    return float(stats.trim_mean(x, 0.25)) if x.size else math.nan


def _severity(value: Any) -> float | str:
    try:
        return float(value)
    except ValueError:
        return str(value)


def _by_cell(rows: Sequence[dict[str, Any]]) -> dict[tuple[str, Key], list[dict[str, Any]]]:
    out: dict[tuple[str, Key], list[dict[str, Any]]] = {}
    for row in rows:
        key = (row["task"], row["degradation"], _severity(row["severity"]))
        out.setdefault((row["policy"], key), []).append(row)
    return out


def _scale(floor: float, ceiling: float) -> float | None:
    spread = ceiling - floor
    return None if not math.isfinite(spread) or abs(spread) <= 1e-12 * max(1.0, abs(floor), abs(ceiling)) else spread


def normalised_scores(
    rows: Sequence[dict[str, Any]],
    metrics: Sequence[str] = NORMALISED_METRICS,
    floor: str = FLOOR,
    ceiling: str = CEILING,
) -> list[dict[str, Any]]:
    """One row per policy × cell: ``<metric>_score`` (the cell means normalised) and ``<metric>_episodes``.

    Args:
        rows: per-episode rows (``episodes.csv``: policy, task, degradation, severity and the metrics).
        metrics: the columns to normalise.
        floor: the policy that scores 0.
        ceiling: the policy that scores 100.

    Returns:
        Rows of ``policy, task, degradation, severity`` and, per metric, ``<metric>_score`` (NaN where floor and
        ceiling tie) and ``<metric>_episodes`` (the list of the episodes' scores), in first-seen order.

    Raises:
        ValueError: a cell without the floor or the ceiling policy.
    """
    cells = _by_cell(rows)
    out = []
    for (policy, key), group in cells.items():
        low, high = cells.get((floor, key)), cells.get((ceiling, key))
        if low is None or high is None:
            raise ValueError(f"{key[0]} {key[1]} {key[2]}: normalising needs both {floor!r} and {ceiling!r} there")
        row: dict[str, Any] = {"policy": policy, "task": key[0], "degradation": key[1], "severity": key[2]}
        for metric in metrics:
            x_floor = float(np.mean([r[metric] for r in low]))
            x_ceiling = float(np.mean([r[metric] for r in high]))
            spread = _scale(x_floor, x_ceiling)
            values = np.array([float(r[metric]) for r in group])
            episodes = [math.nan] * len(values) if spread is None else (100.0 * (values - x_floor) / spread).tolist()
            row[f"{metric}_score"] = math.nan if spread is None else float(np.mean(episodes))
            row[f"{metric}_episodes"] = episodes
        out.append(row)
    return out


def aggregate_scores(
    scores: Sequence[dict[str, Any]],
    metric: str,
    confidence: float = 0.95,
    resamples: int = 2000,
    seed: int = 0,
) -> dict[str, dict[str, float]]:
    """Per policy: IQM of every episode's normalised ``metric`` score over the cells, with its bootstrap interval.

    Returns:
        ``{policy: {"iqm", "ci_low", "ci_high", "mean", "cells"}}`` (cells with a score), in first-seen order.
    """
    per_policy: dict[str, list[np.ndarray]] = {}
    for row in scores:
        episodes = np.asarray(row[f"{metric}_episodes"], dtype=float)
        if episodes.size and np.all(np.isfinite(episodes)):
            per_policy.setdefault(row["policy"], []).append(episodes)
        else:
            per_policy.setdefault(row["policy"], [])
    out = {}
    for policy, strata in per_policy.items():
        if not strata:
            out[policy] = {"iqm": math.nan, "ci_low": math.nan, "ci_high": math.nan, "mean": math.nan, "cells": 0}
            continue
        from scipy import stats

        pooled = np.concatenate(strata)
        rng = np.random.default_rng(seed)
        # every resample at once: each cell's episodes drawn with replacement within the cell, (resamples, episodes)
        drawn = np.concatenate([s[rng.integers(0, s.size, (resamples, s.size))] for s in strata], axis=1)
        boot = stats.trim_mean(drawn, 0.25, axis=1)
        alpha = (1.0 - confidence) / 2.0
        out[policy] = {
            "iqm": iqm(pooled),
            "ci_low": float(np.quantile(boot, alpha)),
            "ci_high": float(np.quantile(boot, 1.0 - alpha)),
            "mean": float(np.mean(pooled)),
            "cells": len(strata),
        }
    return out


def plot_normalised(
    scores: Sequence[dict[str, Any]], sweeps: Sequence[Any], policies: Sequence[str], metric: str, path: Path
) -> Path:
    """Each policy's normalised ``metric`` score against severity, one panel per numeric sweep (mean over tasks)."""
    from fin_env.rendering import plt, save_figure

    numeric = [s for s in sweeps if s.numeric and len(s.severities) >= 2]
    fig, axes = plt.subplots(1, max(1, len(numeric)), figsize=(3.6 * max(1, len(numeric)), 3.2), squeeze=False)
    for j, sweep in enumerate(numeric):
        ax = axes[0, j]
        x = np.asarray(sweep.severities, dtype=float)
        for policy in policies:
            y = []
            for severity in x:
                cell = [
                    r[f"{metric}_score"]
                    for r in scores
                    if r["policy"] == policy and r["degradation"] == sweep.name and r["severity"] == float(severity)
                ]
                y.append(float(np.nanmean(cell)) if cell and np.any(np.isfinite(cell)) else math.nan)
            ax.plot(x, y, marker="o", ms=4, label=policy)
        if x[0] > x[-1]:
            ax.invert_xaxis()  # severity grows to the right
        ax.axhline(0.0, color="k", lw=0.5)
        ax.axhline(100.0, color="k", lw=0.5, ls="--")
        ax.set_xlabel(sweep.parameter)
        ax.set_ylabel(f"normalised {metric}")
        ax.set_title(sweep.name, fontsize=9)
        ax.grid(alpha=0.3)
        if j == 0:
            ax.legend(fontsize=8)
    fig.suptitle(f"normalised {metric} score (0 = {FLOOR}, 100 = {CEILING}), mean over the sweep's tasks")
    fig.tight_layout()
    return save_figure(fig, path)


def _score(value: float) -> str:
    text = "—" if not math.isfinite(value) else f"{value:.0f}"
    return "0" if text == "-0" else text


def normalised_markdown(
    scores: Sequence[dict[str, Any]],
    aggregates: dict[str, dict[str, dict[str, float]]],
    policies: Sequence[str],
    level: str,
) -> list[str]:
    """The report's section: the aggregate table (IQM [CI] per metric) and every cell's normalised scores."""
    metrics = list(aggregates)
    lines = [
        f"## Normalised scores: 0 = `{FLOOR}`, 100 = `{CEILING}`",
        "",
        f"Per cell, 100 · (x − x_{FLOOR}) / (x_{CEILING} − x_{FLOOR}) of the cell means, for "
        + ", ".join(f"`{m}`" for m in metrics)
        + " (the same formula for errors, where lower is better). Aggregate: interquartile mean (IQM) of every "
        f"episode's score over the cells, {level} stratified-bootstrap interval (episodes resampled within each "
        "cell). A cell where floor and ceiling tie has no score (—). `mpc` plans on the nominal model: "
        f"100 − its score is what knowing the fault is worth there.",
        "",
        "| policy | " + " | ".join(f"IQM {m} [CI]" for m in metrics) + " | cells |",
        "|---|" + "---|" * (len(metrics) + 1),
    ]
    for policy in policies:
        cells = []
        for m in metrics:
            a = aggregates[m].get(policy)
            cells.append("—" if a is None else f"{_score(a['iqm'])} [{_score(a['ci_low'])}, {_score(a['ci_high'])}]")
        n = max((aggregates[m].get(policy, {}).get("cells", 0) for m in metrics), default=0)
        lines.append(f"| `{policy}` | " + " | ".join(cells) + f" | {n} |")
    lines += ["", f"Per cell, normalised `{metrics[0]}` ({', '.join(metrics[1:])} in `normalised.csv`):", ""]
    lines += ["| task | degradation | severity | " + " | ".join(f"`{p}`" for p in policies) + " |"]
    lines += ["|---|---|---|" + "---|" * len(policies)]
    table = {(r["policy"], r["task"], r["degradation"], r["severity"]): r for r in scores}
    seen: list[tuple[str, str, float | str]] = []
    for r in scores:
        if (r["task"], r["degradation"], r["severity"]) not in seen:
            seen.append((r["task"], r["degradation"], r["severity"]))
    for task, degradation, severity in seen:
        values = [table.get((p, task, degradation, severity)) for p in policies]
        text = [("—" if v is None else _score(v[f"{metrics[0]}_score"])) for v in values]
        lines.append(f"| {task} | {degradation} | {format_severity(severity)} | " + " | ".join(text) + " |")
    return [*lines, ""]


def normalised_csv(scores: Sequence[dict[str, Any]], metrics: Sequence[str] = NORMALISED_METRICS) -> str:
    """The per-cell scores as CSV text (``normalised.csv``)."""
    from agents.robustness_cells import rows_to_csv

    columns = ["policy", "task", "degradation", "severity", *(f"{m}_score" for m in metrics)]
    return rows_to_csv(scores, columns)


CEILING_COLUMNS = (
    "task",
    "degradation",
    "severity",
    "reference_return",
    "ceiling_return",
    "return_ok",
    "reference_success",
    "ceiling_success",
    "success_ok",
    "met",
)


def ceiling_check(rows: Sequence[dict[str, Any]], reference: str, ceiling: str = CEILING) -> list[dict[str, Any]]:
    """Per cell where both ran: is the ceiling's mean return and success rate at least the reference's?

    Returns:
        Rows of ``CEILING_COLUMNS`` in first-seen cell order: the two policies' cell means of ``return`` and
        ``success``, ``return_ok`` and ``success_ok`` (ceiling ≥ reference, exactly, on the means) and ``met``
        (both).
    """
    cells = _by_cell(rows)
    out = []
    for (policy, key), group in cells.items():
        other = cells.get((ceiling, key))
        if policy != reference or other is None:
            continue
        ref_return = float(np.mean([float(r["return"]) for r in group]))
        top_return = float(np.mean([float(r["return"]) for r in other]))
        ref_success = float(np.mean([float(r["success"]) for r in group]))
        top_success = float(np.mean([float(r["success"]) for r in other]))
        return_ok, success_ok = top_return >= ref_return, top_success >= ref_success
        out.append(
            {
                "task": key[0],
                "degradation": key[1],
                "severity": key[2],
                "reference_return": ref_return,
                "ceiling_return": top_return,
                "return_ok": return_ok,
                "reference_success": ref_success,
                "ceiling_success": top_success,
                "success_ok": success_ok,
                "met": return_ok and success_ok,
            }
        )
    return out


def ceiling_markdown(checks: Sequence[dict[str, Any]], reference: str, ceiling: str = CEILING) -> list[str]:
    """The report's section: in how many cells the ceiling is one, per task, and every cell where it is not."""
    met = sum(c["met"] for c in checks)
    lines = [
        f"## Is `{ceiling}` the ceiling? Return and success at least `{reference}`'s",
        "",
        f"Met in **{met} of {len(checks)} cells** (cell means; "
        + ", ".join(
            f"{task} {sum(c['met'] for c in checks if c['task'] == task)}/{sum(c['task'] == task for c in checks)}"
            for task in dict.fromkeys(c["task"] for c in checks)
        )
        + ").",
        "",
    ]
    short = [c for c in checks if not c["met"]]
    if short:
        lines += [
            f"| task | degradation | severity | return `{reference}` / `{ceiling}` | success `{reference}` / "
            f"`{ceiling}` |",
            "|---|---|---|---|---|",
        ]
        for c in short:
            lines.append(
                f"| {c['task']} | {c['degradation']} | {format_severity(c['severity'])} | "
                f"{c['reference_return']:.2f} / {c['ceiling_return']:.2f}"
                f" | {c['reference_success']:.2f} / {c['ceiling_success']:.2f} |"
            )
        lines.append("")
    return lines


def ceiling_csv(checks: Sequence[dict[str, Any]]) -> str:
    """The per-cell ceiling check as CSV text (``ceiling.csv``)."""
    from agents.robustness_cells import rows_to_csv

    return rows_to_csv(checks, CEILING_COLUMNS)
