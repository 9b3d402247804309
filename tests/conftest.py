"""Shared fixtures."""

from __future__ import annotations

import numpy as np
import pytest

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
