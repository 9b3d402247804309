"""Speed measurements behind ``fin-env bench``: medians of repeated timed runs, never asserted in tests."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np

from fin_env.config import VehicleConfig
from fin_env.dynamics.batch import BatchPlant
from fin_env.dynamics.plant import Plant

__all__ = ["BATCH_SIZES", "bench_batch_plant", "bench_plant", "median_rate"]

BATCH_SIZES = (1, 64, 1024)


def median_rate(run: Callable[[], int], repeats: int = 5) -> float:
    """Median over ``repeats`` of (items processed by ``run()``) / (wall seconds it took)."""
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        n = run()
        rates.append(n / (time.perf_counter() - t0))
    return statistics.median(rates)


def bench_batch_plant(vehicle: VehicleConfig, n_vehicles: int, cycles: int = 2000, repeats: int = 5) -> float:
    """Vehicle fin cycles per second of a ``BatchPlant`` of ``n_vehicles`` (N × batch steps / s), after warm-up.

    Each timed run takes about ``cycles`` vehicle cycles (at least three batch steps).
    """
    plant = BatchPlant(vehicle, n_vehicles)
    shape = (n_vehicles, plant.n_fins)
    thrust, lift, bias, eta = np.ones(shape), np.full(shape, 0.2), np.zeros(shape), np.ones(shape)
    plant.step_cycle(thrust, lift, bias, eta)  # compile / warm caches and threads
    steps = max(3, -(-cycles // n_vehicles))

    def run() -> int:
        plant.reset()
        for _ in range(steps):
            plant.step_cycle(thrust, lift, bias, eta)
        return steps * n_vehicles

    return median_rate(run, repeats)


def bench_plant(vehicle: VehicleConfig, cycles: int = 2000, repeats: int = 5) -> dict[str, float | dict[str, float]]:
    """Fin cycles per second of the plant alone (command table + one cycle of RK4 substeps), after warm-up.

    Returns:
        ``fin_cycles_per_s`` of one ``Plant``, ``substeps_per_cycle``, ``sim_seconds_per_wall_second``, and
        ``batch_fin_cycles_per_s``: vehicle cycles per second of a ``BatchPlant``, keyed by N (``BATCH_SIZES``).
    """
    plant = Plant(vehicle)
    thrust = np.ones(plant.n_fins)
    lift = np.full(plant.n_fins, 0.2)
    bias = np.zeros(plant.n_fins)
    eta = np.ones(plant.n_fins)
    plant.step_cycle(thrust, lift, bias, eta)  # compile / warm caches

    def run() -> int:
        plant.reset()
        for _ in range(cycles):
            plant.step_cycle(thrust, lift, bias, eta)
        return cycles

    rate = median_rate(run, repeats)
    return {
        "fin_cycles_per_s": rate,
        "substeps_per_cycle": float(plant.n_sub),
        "sim_seconds_per_wall_second": rate * plant.cycle_s,
        "batch_fin_cycles_per_s": {str(n): bench_batch_plant(vehicle, n, cycles, repeats) for n in BATCH_SIZES},
    }
