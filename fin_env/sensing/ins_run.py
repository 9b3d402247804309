"""The record of one scripted INS run (``fin-env ekf``): what ``experiment`` produces and ``figures`` plots."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fin_env.trajectory import write_csv_columns

__all__ = ["InsRun"]


@dataclass
class InsRun:
    """One INS run: per-cycle-end series, the true attitude at substep resolution, metrics.

    Attributes:
        cycle_t_s: cycle end times (s), shape (C,).
        true_euler_rad: true (φ, θ, ψ) at the cycle ends, shape (C, 3).
        ekf_rad: EKF (φ̂, θ̂), shape (C, 2); ``ekf_cov_rad2`` its covariance (C, 2, 2), ``ekf_std_rad`` its 1σ.
        gyro_rad: gyro-only integrated (φ, θ), shape (C, 2).
        true_position_m, dr_position_m, dr_fix_position_m: NED positions: truth, dead reckoning without and with
            position fixes (m), shape (C, 3).
        true_speed_mps, est_speed_mps: true surge speed at the cycle end and the dead reckoner's estimate (m/s).
        nees: per-cycle normalised estimation error squared of the EKF output (``filterpy.stats.NEES``).
        substep_t_s, substep_euler_rad: the true attitude at every substep, for plots.
        metrics: the summary numbers (see ``run_ins_experiment``).
        samples: raw sensor samples (``t_s``, ``accel_m_s2``, ``rate_rad_s``, ``depth_m``, ``heading_rad``,
            ``truth``), only when requested.
    """

    cycle_t_s: np.ndarray
    true_euler_rad: np.ndarray
    ekf_rad: np.ndarray
    ekf_cov_rad2: np.ndarray
    ekf_std_rad: np.ndarray
    gyro_rad: np.ndarray
    true_position_m: np.ndarray
    dr_position_m: np.ndarray
    dr_fix_position_m: np.ndarray
    true_speed_mps: np.ndarray
    est_speed_mps: np.ndarray
    nees: np.ndarray
    substep_t_s: np.ndarray
    substep_euler_rad: np.ndarray
    metrics: dict[str, float]
    samples: dict[str, np.ndarray] = field(default_factory=dict)

    def columns(self) -> dict[str, np.ndarray]:
        """Per-cycle CSV columns; angles in degrees (the file is a report boundary)."""
        cols: dict[str, np.ndarray] = {"t_s": self.cycle_t_s}
        for i, name in enumerate(("phi", "theta", "psi")):
            cols[f"true_{name}_deg"] = np.degrees(self.true_euler_rad[:, i])
        for i, name in enumerate(("phi", "theta")):
            cols[f"ekf_{name}_deg"] = np.degrees(self.ekf_rad[:, i])
            cols[f"ekf_{name}_std_deg"] = np.degrees(self.ekf_std_rad[:, i])
            cols[f"gyro_{name}_deg"] = np.degrees(self.gyro_rad[:, i])
        for prefix, pos in (
            ("true", self.true_position_m),
            ("dr", self.dr_position_m),
            ("drfix", self.dr_fix_position_m),
        ):
            for i, axis in enumerate(("north", "east", "down")):
                cols[f"{prefix}_{axis}_m"] = pos[:, i]
        cols["true_speed_mps"] = self.true_speed_mps
        cols["est_speed_mps"] = self.est_speed_mps
        cols["ekf_nees"] = self.nees
        return cols

    def to_csv(self, path: Path) -> Path:
        """Write the per-cycle series as CSV (atomically); returns the path."""
        return write_csv_columns(Path(path), self.columns())
