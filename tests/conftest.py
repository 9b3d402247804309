"""Shared fixtures."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from fin_env.config import VehicleConfig, load_vehicle


@pytest.fixture(scope="session")
def two_fin() -> VehicleConfig:
    return load_vehicle("two_fin")


@pytest.fixture(scope="session")
def four_fin() -> VehicleConfig:
    return load_vehicle("four_fin")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture
def residual_conf(tmp_path: Path) -> Callable[..., Path]:
    """Write a tiny residual-recipe entry for FinUUV-Turn-v0 to ``tmp_path/ppo.yml``: ``write(wrapper_kwargs, **keys)``.

    Two envs, 256 steps of 64-step rollouts, VecNormalize, one critic warm-up rollout; ``keys`` add to the entry or
    replace its keys (``env_kwargs``: half the episodes with a one-cycle delay).
    """

    def write(wrapper: dict[str, Any], **entry: Any) -> Path:
        body = {
            "n_envs": 2,
            "n_timesteps": 256,
            "normalize": True,
            "n_steps": 64,
            "batch_size": 64,
            "vec_env_wrapper": [{"agents.residual.ResidualVecEnv": wrapper}],
            "callback": [{"agents.callbacks.CriticWarmup": {"rollouts": 1}}],
            "env_kwargs": {"degradation": [{"kind": "actuator_delay", "cycles": 1, "probability": 0.5}]},
            **entry,
        }
        conf = tmp_path / "ppo.yml"
        conf.write_text(yaml.safe_dump({"FinUUV-Turn-v0": body}))
        return conf

    return write
