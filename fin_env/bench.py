"""Speed measurements behind ``fin-env bench``: medians of repeated timed runs, never asserted in tests."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np

from fin_env.config import VehicleConfig
from fin_env.dynamics.plant import Plant

__all__ = ["bench_plant", "median_rate"]


def median_rate(run: Callable[[], int], repeats: int = 5) -> float:
    """Median over ``repeats`` of (items processed by ``run()``) / (wall seconds it took)."""
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        n = run()
        rates.append(n / (time.perf_counter() - t0))
    return statistics.median(rates)


def bench_plant(vehicle: VehicleConfig, cycles: int = 2000, repeats: int = 5) -> dict[str, float]:
    """Fin cycles per second of the plant alone (command table + one cycle of RK4 substeps), after warm-up."""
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
    }
