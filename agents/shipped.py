"""Where the shipped defaults live, in a checkout and in an installed wheel.

The zoo hyperparameter files (``ppo.yml``, ``sac.yml``, ``ppo_lstm.yml``) and the robustness grid
(``robustness.yaml``) are the top-level ``configs/`` folder of the repository, the copy users read and edit. The
wheel ships that same folder as the package data of ``agents.configs`` (``pyproject.toml`` maps it), so an installed
``fin-env`` finds it beside this module; a checkout (or an editable install) reads it at the repository root.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["CONFIG_DIR", "config_dir"]


def config_dir() -> Path:
    """The folder of the shipped configs: ``agents/configs`` in a wheel, else the checkout's ``configs/``."""
    here = Path(__file__).resolve().parent
    packaged = here / "configs"
    return packaged if packaged.is_dir() else here.parent / "configs"


CONFIG_DIR = config_dir()
