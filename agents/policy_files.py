"""Where a trained policy's files are: the model ``.zip``, its VecNormalize statistics, its residual file and gate.

One home for the names ``agents.policies`` loads, ``fin-env fit-gate`` writes beside and the robustness checkpoints
key a cached cell on (this module imports nothing of the package but its config reader, so every room may use it).
"""

from __future__ import annotations

from pathlib import Path

from fin_env.config import read_yaml

__all__ = ["checkpoint_vecnormalize_path", "normalizer_file", "policy_files", "residual_file"]


def residual_file(path: Path) -> Path | None:
    """The residual-policy file of a model ``.zip``, if it has one.

    ``<stem>_residual.yml`` beside it, else the run's ``residual.yml`` beside it or, for a checkpoint
    (``<run>/checkpoints/``), the run's.
    """
    candidates = [path.with_name(f"{path.stem}_residual.yml"), path.with_name("residual.yml")]
    if path.parent.name == "checkpoints":
        candidates.append(path.parent.parent / "residual.yml")
    return next((c for c in candidates if c.is_file()), None)


def normalizer_file(path: Path) -> Path | None:
    """The VecNormalize statistics saved beside a model ``.zip``, if any.

    Looked for in order: ``<stem>_vecnormalize.pkl``, a checkpoint's own ``rl_model_vecnormalize_<n>_steps.pkl``
    (SB3's CheckpointCallback, for ``rl_model_<n>_steps.zip``), then the run's ``vecnormalize.pkl``.
    """
    candidates = [path.with_name(f"{path.stem}_vecnormalize.pkl")]
    if path.stem.startswith("rl_model_"):
        candidates.append(checkpoint_vecnormalize_path(path))
    candidates.append(path.with_name("vecnormalize.pkl"))
    return next((c for c in candidates if c.is_file()), None)


def policy_files(path: Path) -> list[Path]:
    """Every file loading the model ``.zip`` reads, as far as they exist.

    The model, its statistics, its residual file and the fault gate that file names: what a cached result of the
    policy must be keyed on.
    """
    residual = residual_file(path)
    files = [path, *(f for f in (normalizer_file(path), residual) if f is not None)]
    meta = read_yaml(residual) if residual is not None else None
    if residual is not None and isinstance(meta, dict) and meta.get("gate") is not None:
        gate = residual.parent / str(meta["gate"])
        files += [gate] if gate.is_file() else []
    return files


def checkpoint_vecnormalize_path(checkpoint: Path) -> Path:
    """SB3 CheckpointCallback's VecNormalize file of `rl_model_<n>_steps.zip`: `rl_model_vecnormalize_<n>_steps.pkl`."""
    return checkpoint.with_name(checkpoint.stem.replace("rl_model_", "rl_model_vecnormalize_", 1) + ".pkl")
