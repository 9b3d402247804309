"""The INS figure: the paper's Fig. 5 analogue (true, EKF and gyro-integrated pitch; roll too) and dead reckoning.

Degrees appear only here, at the plot boundary. Drawn with matplotlib's Agg backend via ``fin_env.rendering``.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import numpy as np

from fin_env.rendering import save_figure  # also selects the Agg backend

if TYPE_CHECKING:
    from fin_env.sensing.ins_run import InsRun

__all__ = ["plot_ins_run"]


def plot_ins_run(run: InsRun, path: Path, title: str = "") -> Path:
    """Pitch and roll (true at substep resolution, EKF every cycle with ±2σ, gyro-only), EKF errors, DR path."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 7.5))
    t, t_sub = run.cycle_t_s, run.substep_t_s
    for ax, i, name in ((axes[0, 0], 1, "pitch θ"), (axes[0, 1], 0, "roll φ")):
        ekf, std = np.degrees(run.ekf_rad[:, i]), np.degrees(run.ekf_std_rad[:, i])
        ax.plot(t_sub, np.degrees(run.substep_euler_rad[:, i]), color="k", lw=1.2, label="true (6-DOF)")
        ax.step(t, ekf, where="post", color="C0", lw=1.2, label="EKF (every fin cycle)")
        ax.fill_between(t, ekf - 2 * std, ekf + 2 * std, step="post", color="C0", alpha=0.2, label="EKF ±2σ")
        ax.plot(t, np.degrees(run.gyro_rad[:, i]), color="C3", ls="--", label="gyro integrated")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"{name} (deg)")
        ax.set_title(f"{name}: EKF vs gyro integration")
        ax.legend(fontsize=8)
    ax = axes[1, 0]
    err = np.degrees(run.ekf_rad - run.true_euler_rad[:, :2])
    ax.plot(t, err[:, 1], label=f"pitch, RMS {run.metrics['ekf_pitch_rms_deg']:.2f}°")
    ax.plot(t, err[:, 0], label=f"roll, RMS {run.metrics['ekf_roll_rms_deg']:.2f}°")
    ax.fill_between(
        t,
        -2 * np.degrees(run.ekf_std_rad[:, 1]),
        2 * np.degrees(run.ekf_std_rad[:, 1]),
        color="C0",
        alpha=0.15,
        label="±2σ pitch",
    )
    ax.set_xlabel("t (s)")
    ax.set_ylabel("EKF error (deg)")
    limit = max(2.0, 1.3 * float(np.abs(err[1:]).max(initial=0.0)))  # the first cycle carries P₀ = (5°)²
    ax.set_ylim(-limit, limit)
    ax.set_title("EKF error at the cycle ends")
    ax.legend(fontsize=8)
    ax = axes[1, 1]
    for pos, label, style in (
        (run.true_position_m, "true", "k-"),
        (run.dr_position_m, f"dead reckoning ({run.metrics['dead_reckoning_error_final_m']:.2f} m at end)", "C1-"),
        (
            run.dr_fix_position_m,
            f"with fixes ({run.metrics['dead_reckoning_error_final_with_fixes_m']:.2f} m at end)",
            "C2--",
        ),
    ):
        ax.plot(pos[:, 1], pos[:, 0], style, label=label)
    ax.set_xlabel("east y (m)")
    ax.set_ylabel("north x (m)")
    ax.set_title("path, top view")
    ax.axis("equal")
    ax.legend(fontsize=8)
    for a in axes.ravel():
        a.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)
