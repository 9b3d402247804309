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

import multiprocessing
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from agents.robustness_cells import (
    CellResult,
    GridResult,
    _Actor,
    _CellJob,
    _run_cell,
    rows_to_csv,
    run_episode,
    split_cell_job,
)
from agents.robustness_checkpoint import job_key, load_checkpoint, save_checkpoint
from agents.robustness_grid import (
    BACKENDS,
    CSV_COLUMNS,
    DEFAULT_CONFIG,
    TRAINING_SEED_LIMIT,
    BootstrapConfig,
    Cell,
    RobustnessConfig,
    Severity,
    Sweep,
    build_cells,
    check_policies,
    evaluation_seeds,
    format_severity,
    load_robustness_config,
    resolve_policy_name,
)
from fin_env.config import ConfigError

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
    "map_local",
    "resolve_policy_name",
    "rows_to_csv",
    "run_episode",
    "run_grid",
    "run_robustness",
    "split_cell_job",
    "traces_to_csv",
]

_REEXPORTED = (_Actor, Severity)  # kept importable from here (tests, baselines)


def _pool_context() -> Any:
    """Forkserver where available (workers start clean, with fin_env preloaded), else spawn; never fork."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


CellMapper = Callable[[Sequence[_CellJob]], Iterator[CellResult]]
"""A backend: runs ``_run_cell`` over the jobs (in any order, any batching) and yields each result once."""


def map_local(job_list: Sequence[Any], jobs: int, run: Callable[[Any], Any] = _run_cell) -> Iterator[Any]:
    """The local backend: ``run`` of each job in this process (``jobs = 1``) or in a pool of worker processes.

    If the caller stops early (an exception, Ctrl-C, ``SIGTERM`` through the CLI, or closing this generator), the
    pool's pending cells are cancelled and its workers terminated rather than left to finish cells nobody reads.
    """
    if jobs == 1:
        for job in job_list:
            yield run(job)
        return
    pool = ProcessPoolExecutor(max_workers=min(jobs, len(job_list)), mp_context=_pool_context())
    finished = False
    try:
        futures = [pool.submit(run, job) for job in job_list]
        for future in as_completed(futures):
            yield future.result()
        finished = True
    finally:
        if finished:
            pool.shutdown(wait=True)
        else:
            _stop_pool(pool)


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and terminate the workers (their cells' results would be thrown away)."""
    workers = list((getattr(pool, "_processes", None) or {}).values())  # the executor's own table of its processes
    pool.shutdown(wait=False, cancel_futures=True)
    for worker in workers:
        if worker.is_alive():
            worker.terminate()
    for worker in workers:
        worker.join(timeout=5.0)


def _cell_mapper(backend: str | CellMapper, jobs: int, address: str | None) -> CellMapper:
    """The mapper of a backend name (``local`` or ``ray``), or ``backend`` itself when it is already one."""
    if callable(backend):
        return backend
    if backend == "local":
        if address is not None:
            raise ConfigError(f"--address {address!r}: only used with --backend ray")
        return lambda job_list: map_local(job_list, jobs)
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
    checkpoint_dir: str | Path | None = None,
    resume: bool = False,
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
        checkpoint_dir: write every finished cell there as it arrives (``agents.robustness_checkpoint``).
        resume: load the cells already checkpointed in ``checkpoint_dir`` for exactly this job (same grid cell,
            policies and their files, seeds, code) instead of flying them again. The result is the same as a run
            from scratch.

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
    if resume and checkpoint_dir is None:
        raise ConfigError("resume: needs a checkpoint folder (checkpoint_dir)")
    start = time.perf_counter()
    results: list[CellResult] = []
    per_cell = len(config.policies) * len(seeds)
    bar = tqdm(
        total=len(job_list) * per_cell,
        desc="robustness episodes",
        unit="episode",
        disable=not progress,
        file=sys.stderr,
    )
    folder = None if checkpoint_dir is None else Path(checkpoint_dir)
    keys = {} if folder is None else {job.cell.order: job_key(job) for job in job_list}
    todo = list(job_list)
    if folder is not None and resume:
        todo = []
        for job in job_list:
            done = load_checkpoint(folder, keys[job.cell.order])
            if done is None or len(done.rows) != per_cell:
                todo.append(job)
            else:
                results.append(_placed(done, job))
                bar.update(per_cell)
    partial: dict[tuple[int, int, int], CellResult] = {}  # a cell's batches until all its episodes are in
    try:
        for result in mapper(todo) if todo else iter(()):
            results.append(result)
            bar.update(len(result.rows))  # a cell, or a batch of its episodes
            if folder is not None:
                cell = partial.setdefault(result.cell.order, CellResult(result.cell, []))
                cell.rows.extend(result.rows)
                cell.traces.update(result.traces)
                if len(cell.rows) == per_cell:
                    save_checkpoint(folder, keys[result.cell.order], partial.pop(result.cell.order))
    finally:
        bar.close()
    rows = sorted((row for r in results for row in r.rows), key=lambda row: row["_order"])
    for row in rows:
        del row["_order"]
    traces: dict[tuple[str, str, Severity], dict[str, dict[str, np.ndarray]]] = {}
    for r in results:  # a cell split into batches: only the batch with the representative episode has traces
        traces.setdefault((r.cell.task, r.cell.degradation, r.cell.severity), {}).update(r.traces)
    return GridResult(config, rows, traces, time.perf_counter() - start, len(job_list) - len(todo))


def _placed(done: CellResult, job: _CellJob) -> CellResult:
    """A checkpointed cell, put in its place in the grid that runs now.

    A cell keeps its key in a grid of other tasks or sweeps (a run over some tasks resumed into the whole grid), but
    its rows sort by the cell's place in this grid.
    """
    for row in done.rows:
        row["_order"] = (row["_order"][0], *job.cell.order, row["_order"][-1])  # (policy, cell, episode)
    return CellResult(job.cell, done.rows, done.traces)


# --------------------------------------------------------------------------------------------------------------------
# files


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
    resume: bool = False,
) -> dict[str, Any]:
    """Run the grid and write every output into ``out``; returns what was written and a few counts.

    ``backend``, ``address`` and ``record_dir`` are ``run_grid``'s: the files in ``out`` do not depend on them.
    Every finished cell is checkpointed in ``out/cells`` as it arrives; ``resume`` loads the cells a stopped run of
    the same grid, policies and code left there (``run_grid``'s ``resume``).

    Returns:
        ``rows, cells, policies, tasks, episodes_per_cell, seeds, jobs, backend, wall_time_s``, the paths
        ``csv, summary_csv, trajectories_csv, report, config, figures`` and ``verdicts`` (per policy after the
        first, ``agents.acceptance.grid_verdict``: cells passed, strictly better, failing cells, pass); with
        ``mpc-oracle`` after the first policy ``ceiling_cells_met``, ``ceiling_cells`` and ``ceiling_short`` (the
        cells where its return or success is below the first policy's).
    """
    from agents.robustness_report import write_report
    from fin_env.trajectory import atomic_write_text

    out = Path(out)
    grid = run_grid(
        config,
        jobs=jobs,
        progress=progress,
        backend=backend,
        address=address,
        record_dir=record_dir,
        checkpoint_dir=out / "cells",
        resume=resume,
    )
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
        "resumed_cells": grid.resumed_cells,
        "csv": str(out / "episodes.csv"),
        "summary_csv": str(written["summary_csv"]),
        "trajectories_csv": str(out / "trajectories.csv"),
        "config": str(out / "config.yaml"),
        "report": str(written["report"]),
        "figures": [str(p) for p in written["figures"]],
        "verdicts": grid_verdict(written["verdicts"]),
        **(_ceiling_summary(written["ceiling"]) if written["ceiling"] else {}),
        **({"recordings": str(record_dir)} if record_dir is not None else {}),
    }


def _ceiling_summary(checks: list[dict[str, Any]]) -> dict[str, Any]:
    """The JSON keys of the ceiling check: cells met, cells checked, the cells short of it."""
    short = [f"{c['task']} {c['degradation']} {format_severity(c['severity'])}" for c in checks if not c["met"]]
    return {"ceiling_cells_met": sum(c["met"] for c in checks), "ceiling_cells": len(checks), "ceiling_short": short}
