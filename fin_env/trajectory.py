"""Recorded runs: the true state at every substep, plus named per-cycle channels (commands, estimates).

A ``Trajectory`` is what experiments, plots and CSV files share. It is filled cycle by cycle from the plant's substep
record, so recording costs one array copy per fin cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fin_env.dynamics.packing import I_NU, I_POS, I_QUAT
from fin_env.dynamics.plant import Plant
from fin_env.dynamics.rigid_body import euler_from_quaternion

__all__ = ["Trajectory", "TrajectoryRecorder", "atomic_write_text", "write_csv_columns"]


@dataclass
class Trajectory:
    """A run at substep resolution.

    Attributes:
        t_s: sample times (s), shape (N,).
        state: plant state at those times, shape (N, 13).
        cycle_t_s: start time of each fin cycle (s), shape (C,).
        channels: named per-cycle series (e.g. ``thrust_membership_left``), each shape (C,).
    """

    t_s: np.ndarray
    state: np.ndarray
    cycle_t_s: np.ndarray
    channels: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def position_ned_m(self) -> np.ndarray:
        """(N, 3) NED position of the CG (m)."""
        return self.state[:, I_POS : I_POS + 3]

    @property
    def nu(self) -> np.ndarray:
        """(N, 6) body velocity ν."""
        return self.state[:, I_NU : I_NU + 6]

    @property
    def speed_mps(self) -> np.ndarray:
        """(N,) speed through the water frame origin, |v| (m/s)."""
        return np.linalg.norm(self.state[:, I_NU : I_NU + 3], axis=1)

    @property
    def euler_rad(self) -> np.ndarray:
        """(N, 3) ZYX Euler angles (φ, θ, ψ) (rad), ψ unwrapped."""
        euler = np.array([euler_from_quaternion(*q) for q in self.state[:, I_QUAT : I_QUAT + 4]])
        if len(euler):
            euler[:, 2] = np.unwrap(euler[:, 2])
        return euler

    def value_at(self, series: np.ndarray, t_s: float) -> float:
        """Linear interpolation of a substep series at time ``t_s``."""
        return float(np.interp(t_s, self.t_s, series))

    def mean_over(self, series: np.ndarray, t0_s: float, t1_s: float) -> float:
        """Time average of a substep series over [t0, t1] (trapezoidal)."""
        mask = (self.t_s >= t0_s - 1e-12) & (self.t_s <= t1_s + 1e-12)
        t, y = self.t_s[mask], series[mask]
        if len(t) < 2:
            raise ValueError(f"no samples in [{t0_s}, {t1_s}] s: the run lasted {self.t_s[-1]:.2f} s")
        return float(np.trapezoid(y, t) / (t[-1] - t[0]))

    def cycle_means(self, series: np.ndarray) -> np.ndarray:
        """Mean of a substep series over each complete fin cycle."""
        idx = np.searchsorted(self.t_s, self.cycle_t_s - 1e-12)
        bounds = [*idx, len(self.t_s) - 1]
        return np.array([series[a:b].mean() for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a])

    def columns(self) -> dict[str, np.ndarray]:
        """Substep columns for CSV: time, position, attitude (deg), ν, speed, and per-cycle channels held."""
        euler_deg = np.degrees(self.euler_rad)
        cols: dict[str, np.ndarray] = {"t_s": self.t_s}
        for i, name in enumerate(("x_m", "y_m", "z_m")):
            cols[name] = self.position_ned_m[:, i]
        for i, name in enumerate(("phi_deg", "theta_deg", "psi_deg")):
            cols[name] = euler_deg[:, i]
        for i, name in enumerate(("u_mps", "v_mps", "w_mps", "p_radps", "q_radps", "r_radps")):
            cols[name] = self.nu[:, i]
        cols["speed_mps"] = self.speed_mps
        which = np.clip(np.searchsorted(self.cycle_t_s, self.t_s + 1e-12) - 1, 0, max(len(self.cycle_t_s) - 1, 0))
        for name, values in self.channels.items():
            cols[name] = values[which] if len(values) else np.full(len(self.t_s), math.nan)
        return cols

    def to_csv(self, path: Path) -> Path:
        """Write the substep columns as CSV (atomically); returns the path."""
        return write_csv_columns(path, self.columns())


class TrajectoryRecorder:
    """Collects a ``Plant``'s substep record after every cycle, plus per-cycle channels."""

    def __init__(self, plant: Plant) -> None:
        self.plant = plant
        self._states: list[np.ndarray] = []
        self._cycle_t: list[float] = []
        self._channels: dict[str, list[float]] = {}

    def after_cycle(self, **channels: float) -> None:
        """Call after ``plant.step_cycle``: store its substeps and this cycle's channel values."""
        self._states.append(self.plant.record_x.copy())
        self._cycle_t.append(self.plant.time_s - self.plant.cycle_s)
        for name, value in channels.items():
            self._channels.setdefault(name, []).append(float(value))

    def finish(self) -> Trajectory:
        """The trajectory, closed with the final state."""
        states = np.concatenate([*self._states, self.plant.state[None, :].copy()])
        t = np.arange(len(states)) * self.plant.dt_s
        channels = {k: np.asarray(v) for k, v in self._channels.items()}
        return Trajectory(t, states, np.asarray(self._cycle_t), channels)


def write_csv_columns(path: Path, columns: dict[str, np.ndarray]) -> Path:
    """Write equal-length named columns as a CSV with a header row (atomically); returns the path."""
    names = list(columns)
    rows = np.column_stack([columns[n] for n in names])
    lines = [",".join(names)] + [",".join(f"{v:.9g}" for v in row) for row in rows]
    atomic_write_text(Path(path), "\n".join(lines) + "\n")
    return Path(path)


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temporary file and rename, so readers never see a half-written file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    tmp.replace(path)
