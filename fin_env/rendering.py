"""Figures, drawn with matplotlib's Agg backend (no display needed). Degrees appear only here and at the CLI."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

if TYPE_CHECKING:
    from fin_env.characterisation import ThrustDragCurve
    from fin_env.trajectory import Trajectory

__all__ = ["plot_thrust_drag", "plot_trajectory", "save_figure"]


def save_figure(fig: plt.Figure, path: Path) -> Path:
    """Save as PNG atomically and close the figure."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)
    tmp.replace(path)
    return path


def plot_thrust_drag(curve: ThrustDragCurve, path: Path, title: str = "Fin thrust vs hull drag") -> Path:
    """The paper's Fig. 8: all-fin max-thrust set against hull drag over speed, with the crossing marked."""
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(curve.speed_mps, curve.thrust_n, label="fin thrust (max-thrust set, all fins)")
    ax.plot(curve.speed_mps, curve.drag_n, label="hull drag")
    u = curve.crossing_speed_mps
    ax.axvline(u, color="0.5", ls="--", lw=1)
    ax.annotate(
        f"thrust = drag at {u:.3f} m/s",
        (u, float(np.interp(u, curve.speed_mps, curve.drag_n))),
        xytext=(10, 20),
        textcoords="offset points",
    )
    ax.set_xlabel("forward speed U (m/s)")
    ax.set_ylabel("force (N)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    return save_figure(fig, path)


def plot_trajectory(traj: Trajectory, path: Path, title: str = "") -> Path:
    """Speed, attitude, path (top and side view) and per-cycle channels (memberships) against time."""
    euler = np.degrees(traj.euler_rad)
    pos = traj.position_ned_m
    has_channels = bool(traj.channels)
    fig, axes = plt.subplots(2, 3 if has_channels else 2, figsize=(13 if has_channels else 9, 6.5))
    ax = axes[0, 0]
    ax.plot(traj.t_s, traj.speed_mps)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("speed (m/s)")
    ax.set_title("speed")
    ax = axes[0, 1]
    for i, name in enumerate(("φ roll", "θ pitch")):
        ax.plot(traj.t_s, euler[:, i], label=name)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("angle (deg)")
    ax.set_title("attitude")
    ax.legend()
    ax = axes[1, 0]
    ax.plot(pos[:, 1], pos[:, 0])
    ax.plot(pos[0, 1], pos[0, 0], "go", label="start")
    ax.set_xlabel("east y (m)")
    ax.set_ylabel("north x (m)")
    ax.set_title("path, top view")
    ax.axis("equal")
    ax.legend()
    ax = axes[1, 1]
    ax.plot(traj.t_s, euler[:, 2], label="ψ heading (deg)")
    ax.plot(traj.t_s, -pos[:, 2] * 100.0, label="height −z (cm)")
    ax.set_xlabel("t (s)")
    ax.set_title("heading and height")
    ax.legend()
    if has_channels:
        gs = axes[0, 2].get_gridspec()
        for a in axes[:, 2]:
            a.remove()
        ax = fig.add_subplot(gs[:, 2])
        for name, values in traj.channels.items():
            ax.step(traj.cycle_t_s, values, where="post", label=name)
        ax.set_xlabel("t (s)")
        ax.set_title("per-cycle commands")
        ax.legend(fontsize=7)
    for a in fig.axes:
        a.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)
