"""Ray as a backend: robustness cells as Ray tasks, and the Ray session the tuner shares.

Ray is an optional extra (``pip install "fin-env[ray]"``); it is imported inside the functions here, and without it
they raise one ``ConfigError`` naming the extra.

``RayBackend`` is a ``agents.robustness.CellMapper``: ``run_grid(config, backend=RayBackend(...))`` (or
``backend="ray"``) submits ``_run_cell`` over the grid's jobs as Ray tasks (one per cell, or per batch of
``episodes_per_task`` episodes of a cell) and yields each result once, as it finishes. The grid logic (cells, seeds,
row order, traces) stays in ``agents.robustness``, so the CSV is byte-identical to the local backend's.

Fault tolerance: a task whose worker process dies (killed, out of memory, node lost) is resubmitted by Ray up to
``max_retries`` times; a task's result is taken once, from the attempt that finished, so no row is lost or
duplicated. A Python exception inside a task is not retried (it would recur: the episodes are deterministic).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from types import ModuleType
from typing import Any

from agents.robustness_cells import CellResult, _CellJob, _run_cell, split_cell_job
from fin_env.config import ConfigError

__all__ = ["RAY_EXTRA", "RayBackend", "ray_session", "require_ray"]

RAY_EXTRA = 'pip install "fin-env[ray]"'


def require_ray(what: str = "--backend ray") -> ModuleType:
    """The ``ray`` module, or one ``ConfigError`` naming the extra that installs it."""
    try:
        import ray
    except ImportError:
        raise ConfigError(f"{what} needs Ray, an optional extra: {RAY_EXTRA}") from None
    return ray


@contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None) -> Iterator[ModuleType]:
    """Ray, initialised for the duration of the block.

    An already initialised Ray (a script's own ``ray.init``) is used as it is and left running. Otherwise
    ``address`` joins an existing cluster (``auto``, ``HOST:6379``, ``ray://HOST:10001``) and ``None`` starts a new
    local instance with ``num_cpus`` CPUs (``None``: every core); either is shut down (disconnected) on exit.

    Raises:
        ConfigError: Ray is not installed, or ``num_cpus`` < 1.
    """
    ray = require_ray()
    if ray.is_initialized():
        yield ray
        return
    if num_cpus is not None and num_cpus < 1:
        raise ConfigError(f"num_cpus = {num_cpus}: must be ≥ 1 (or None for every core)")
    if address:
        ray.init(address=address, logging_level=logging.WARNING, log_to_driver=False)
    else:
        ray.init(
            address="local",
            num_cpus=num_cpus,
            include_dashboard=False,
            logging_level=logging.WARNING,
            log_to_driver=False,
        )
    try:
        yield ray
    finally:
        ray.shutdown()


@dataclass
class RayBackend:
    """Robustness cells as Ray tasks (a ``CellMapper`` for ``run_grid``/``run_robustness``).

    Attributes:
        address: the cluster to join; ``None`` starts a local Ray instance (see ``ray_session``).
        num_cpus: CPUs of that local instance (``None``: every core); ignored with ``address``.
        cpus_per_task: CPUs each task reserves (> 0; one episode loop is single-threaded: 1).
        max_retries: resubmissions of a task whose worker died, in [0, 100].
        episodes_per_task: split each cell into tasks of this many episodes (≥ 1); ``None``: one task per cell.
        cell_fn: what a task runs on a job (``agents.robustness_cells._run_cell``; tests wrap it to inject failures).
    """

    address: str | None = None
    num_cpus: int | None = None
    cpus_per_task: float = 1.0
    max_retries: int = 3
    episodes_per_task: int | None = None
    cell_fn: Callable[[_CellJob], CellResult] = _run_cell

    def __post_init__(self) -> None:
        require_ray()
        if not self.cpus_per_task > 0:
            raise ConfigError(f"cpus_per_task = {self.cpus_per_task}: must be > 0")
        if not 0 <= self.max_retries <= 100:
            raise ConfigError(f"max_retries = {self.max_retries}: must lie in [0, 100]")
        if self.episodes_per_task is not None and self.episodes_per_task < 1:
            raise ConfigError(f"episodes_per_task = {self.episodes_per_task}: must be ≥ 1 (or None: whole cells)")
        if self.num_cpus is not None and self.num_cpus < 1:
            raise ConfigError(f"num_cpus = {self.num_cpus}: must be ≥ 1 (or None for every core)")

    def tasks(self, job_list: Sequence[_CellJob]) -> list[_CellJob]:
        """The jobs one Ray task each runs: the cells, or their batches of ``episodes_per_task`` episodes."""
        if self.episodes_per_task is None:
            return list(job_list)
        return [part for job in job_list for part in split_cell_job(job, self.episodes_per_task)]

    def __call__(self, job_list: Sequence[_CellJob]) -> Iterator[CellResult]:
        """Submit every task, then yield each result once, in completion order."""
        with ray_session(self.address, self.num_cpus) as ray:
            remote: Any = ray.remote(num_cpus=self.cpus_per_task, max_retries=self.max_retries, retry_exceptions=False)(
                self.cell_fn
            )
            pending = [remote.remote(job) for job in self.tasks(job_list)]
            try:
                while pending:
                    done, pending = ray.wait(pending, num_returns=1)
                    for ref in done:
                        yield ray.get(ref)
            finally:
                for ref in pending:  # an error or an abandoned iteration: stop what is still queued or running
                    ray.cancel(ref, force=True)
