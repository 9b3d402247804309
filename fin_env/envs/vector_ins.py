"""The per-vehicle INS of the native vector env, for INS configurations the batched kernels do not support.

``LoopINS`` holds N ``InertialNavigation`` objects and steps each on ``RowPlant``, the view of one row of a
``BatchPlant`` that ``InertialNavigation`` reads.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fin_env.dynamics.batch import BatchPlant
from fin_env.envs.base import FinUUVEnv

__all__ = ["LoopINS", "RowPlant"]


class RowPlant:
    """The view of row ``v`` of a ``BatchPlant`` that ``InertialNavigation`` reads (state, record, time)."""

    def __init__(self, plant: BatchPlant) -> None:
        self._plant = plant
        self.n_sub = plant.n_sub
        self.cycle_s = plant.cycle_s
        self.row = 0

    @property
    def state(self) -> np.ndarray:
        """The row's state (13)."""
        return self._plant.states[self.row]

    @property
    def record_x(self) -> np.ndarray:
        """The row's substep record of the state."""
        return self._plant.record_x[self.row]

    @property
    def record_xdot(self) -> np.ndarray:
        """The row's substep record of the state derivative."""
        return self._plant.record_xdot[self.row]

    @property
    def time_s(self) -> float:
        """The row's time (s)."""
        return float(self._plant.time_s[self.row])

    @property
    def position_ned_m(self) -> np.ndarray:
        """A copy of the row's NED position (m)."""
        return self._plant.states[self.row, 0:3].copy()


class LoopINS:
    """The onboard INS of every vehicle as N ``InertialNavigation`` objects (the path for any INS configuration)."""

    def __init__(self, template: FinUUVEnv, plant: BatchPlant) -> None:
        from fin_env.sensing.ins import InertialNavigation

        self._view = RowPlant(plant)
        raw = template.obs_mode == "raw_sensors"
        self._ins = [
            InertialNavigation(template.vehicle, template._ins.config, raw_attitude=raw)
            for _ in range(plant.n_vehicles)
        ]

    def reset_rows(
        self, rows: np.ndarray, sensor_rngs: Any, fix_rngs: Any, noise_scales: Any, states: np.ndarray, est: np.ndarray
    ) -> None:
        """Start a new episode of the vehicles ``rows``, each from its generators and noise scale, into ``est``."""
        for v, sensor_rng, fix_rng, scale in zip(rows.tolist(), sensor_rngs, fix_rngs, noise_scales, strict=True):
            self._view.row = v
            self._ins[v].reset_row(self._view, sensor_rng, fix_rng, scale, est[v])

    def update(
        self,
        active: np.ndarray,
        record_x: np.ndarray,
        record_xdot: np.ndarray,
        thrust: np.ndarray,
        lift: np.ndarray,
        issued_bias_rad: np.ndarray,
        t_end_s: np.ndarray,
        states: np.ndarray,
        est: np.ndarray,
    ) -> None:
        """One fin cycle of the INS of each ``active`` vehicle, from the plant's row, into its estimate row."""
        for v in np.flatnonzero(active):
            self._view.row = int(v)
            self._ins[v].update_row(self._view, thrust[v], lift[v], issued_bias_rad[v], est[v])  # type: ignore[arg-type]
