"""Checkpoints of a robustness run: every finished cell on disk, so a stopped run resumes where it stopped.

A grid of 95 cells with a planner among the policies runs for hours; without checkpoints a crash, a time limit or a
Ctrl-C loses all of it. ``run_grid`` writes each finished job (a cell, or a batch of its episodes) to
``DIR/<key>.pkl`` as it arrives, atomically, and a resumed run loads the jobs whose checkpoint is there instead of
flying them again.

The key is a SHA-256 over everything that decides a job's rows: the cell (task, degradation, parameter, severity,
degradation items), the policies with the bytes of every policy file they name (a bundled ``ppo-{task}`` resolves to
its ``agents/trained/*.zip``; a path to its file or the files of its directory; a model ``.zip`` with the files that
load with it: ``agents.policy_files.policy_files``), the seeds, the representative and
first episode, and the source of ``fin_env``, ``baselines`` and ``agents``. A checkpoint of another code version,
model or grid is never read: it has another key. The pickles are this package's own output; load only checkpoints
you wrote (pickle runs code on load).
"""

from __future__ import annotations

import functools
import hashlib
import json
import pickle
from pathlib import Path

from agents.robustness_cells import CellResult, _CellJob
from agents.robustness_grid import BUILTIN_POLICIES, resolve_policy_name

__all__ = ["job_key", "load_checkpoint", "save_checkpoint"]

_AGENTS = Path(__file__).resolve().parent


def _file_digest(path: Path) -> str:
    """SHA-256 of a file, or of the relative names and bytes of every file under a directory."""
    digest = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for f in files:
        digest.update(str(f.relative_to(path) if path.is_dir() else f.name).encode() + b"\0")
        digest.update(f.read_bytes() + b"\0")
    return digest.hexdigest()


def _policy_identity(label: str, task: str) -> str:
    """The policy's name for ``task`` and, where it names a file, that file's digest."""
    name = resolve_policy_name(label, task)
    if name in BUILTIN_POLICIES:
        return name
    from agents.policies import TRAINED_DIR
    from agents.policy_files import policy_files

    bundled = TRAINED_DIR / f"{name}.zip"
    path = bundled if bundled.is_file() else Path(name)
    if not path.exists():
        return name
    if path.is_file() and path.suffix == ".zip":  # the model and what loads with it (statistics, residual, gate)
        return f"{name}:" + ":".join(_file_digest(f) for f in policy_files(path))
    return f"{name}:{_file_digest(path)}"


@functools.cache
def _code_digest() -> str:
    """The source hash of ``fin_env``, ``baselines`` and ``agents``, read once per process (not once per cell)."""
    from fin_env._cache import SOURCE_ROOTS, source_hash

    return source_hash((*SOURCE_ROOTS, _AGENTS))


def job_key(job: _CellJob) -> str:
    """The checkpoint key of a job (hex, 32 digits): equal exactly when the job would fly the same episodes."""
    cell = job.cell
    payload = {
        "cell": [cell.task, cell.degradation, cell.parameter, repr(cell.severity), list(cell.items)],
        "policies": [_policy_identity(label, cell.task) for label in job.policies],
        "seeds": list(job.seeds),
        "representative_episode": job.representative_episode,
        "first_episode": job.first_episode,
        "code": _code_digest(),
    }
    text = json.dumps(payload, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def save_checkpoint(folder: Path, key: str, result: CellResult) -> None:
    """Write ``result`` to ``folder/<key>.pkl`` atomically (a reader never sees half a file)."""
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / f".{key}.pkl.tmp"
    tmp.write_bytes(pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))
    tmp.replace(folder / f"{key}.pkl")


def load_checkpoint(folder: Path, key: str) -> CellResult | None:
    """The result checkpointed under ``key``, or ``None`` when there is none (or it cannot be read)."""
    path = folder / f"{key}.pkl"
    if not path.is_file():
        return None
    try:
        result = pickle.loads(path.read_bytes())
    except (pickle.UnpicklingError, EOFError, AttributeError, ImportError):
        return None
    return result if isinstance(result, CellResult) else None
