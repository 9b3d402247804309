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
    commands = {k: v for k, v in traj.channels.items() if not k.startswith("est_")}
    has_channels = bool(commands)
    fig, axes = plt.subplots(2, 3 if has_channels else 2, figsize=(13 if has_channels else 9, 6.5))
    ax = axes[0, 0]
    ax.plot(traj.t_s, traj.speed_mps)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("speed (m/s)")
    ax.set_title("speed")
    ax = axes[0, 1]
    for i, name in enumerate(("φ roll", "θ pitch")):
        ax.plot(traj.t_s, euler[:, i], label=name)
    for i, key in enumerate(("est_roll_deg", "est_pitch_deg")):
        if key in traj.channels:
            ax.step(
                traj.cycle_t_s + 0.4, traj.channels[key], where="pre", ls="--", color=f"C{i}", label=f"{key[4:8]} EKF"
            )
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
    ax.set_xlabel("t (s)")
    ax.set_ylabel("heading (deg)")
    ax.set_title("heading and depth change")
    twin = ax.twinx()
    twin.plot(traj.t_s, (pos[:, 2] - pos[0, 2]) * 100.0, color="C1", label="depth change (cm)")
    twin.set_ylabel("depth change (cm, down +)")
    ax.legend(loc="upper left")
    twin.legend(loc="lower right")
    if has_channels:
        gs = axes[0, 2].get_gridspec()
        for a in axes[:, 2]:
            a.remove()
        ax = fig.add_subplot(gs[:, 2])
        for name, values in commands.items():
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


class EpisodeRenderer:
    """Frames of a running episode: top view, side view, attitude (true and estimated) and fin commands."""

    def __init__(self, fin_names: tuple[str, ...], human: bool = False) -> None:
        self.fin_names = fin_names
        self.human = human
        if human:
            matplotlib.use(matplotlib.get_backend())  # keep whatever interactive backend the user configured
        self.fig, axes = plt.subplots(2, 2, figsize=(8, 6), dpi=80)
        self.axes = axes.ravel()

    def draw(self, history: dict[str, list], commands: object) -> np.ndarray:
        """Redraw from the episode history and return the RGB frame (H, W, 3) uint8."""
        t = np.asarray(history["t"])
        pos = np.array([p if p is not None else (np.nan,) * 3 for p in history["position"]])
        euler = np.degrees(np.asarray(history["euler"]))
        euler_est = np.degrees(np.asarray(history["euler_est"]))
        action = np.asarray(history["action"])
        top, side, att, fins = self.axes
        for ax in self.axes:
            ax.clear()
            ax.grid(alpha=0.3)
        top.plot(pos[:, 1], pos[:, 0], "b-")
        top.plot(pos[-1, 1], pos[-1, 0], "bo")
        target = getattr(commands, "target_ned", None)
        if target is not None:
            top.plot(target[1], target[0], "r*", ms=12)
        top.set_title("top view (north up)")
        top.set_xlabel("east (m)")
        top.set_ylabel("north (m)")
        top.axis("equal")
        side.plot(pos[:, 0], pos[:, 2], "b-")
        side.invert_yaxis()
        side.set_title("side view")
        side.set_xlabel("north (m)")
        side.set_ylabel("depth (m)")
        att.plot(t, euler[:, 0], "C0-", label="φ true")
        att.plot(t, euler[:, 1], "C1-", label="θ true")
        att.plot(t, euler_est[:, 0], "C0--", label="φ̂ EKF")
        att.plot(t, euler_est[:, 1], "C1--", label="θ̂ EKF")
        att.set_title("attitude (deg)")
        att.set_xlabel("t (s)")
        att.legend(fontsize=7, loc="upper left")
        for i, name in enumerate(self.fin_names):
            fins.step(t, action[:, 3 * i], where="pre", label=f"thrust {name}")
            fins.step(t, action[:, 3 * i + 1], where="pre", ls="--", label=f"lift {name}")
        fins.set_ylim(-1.05, 1.05)
        fins.set_title("fin memberships")
        fins.set_xlabel("t (s)")
        fins.legend(fontsize=6, loc="lower left", ncol=2)
        self.fig.tight_layout()
        self.fig.canvas.draw()
        frame = np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()  # type: ignore[attr-defined]
        if self.human:
            plt.pause(0.001)
        return frame

    def close(self) -> None:
        """Close the figure."""
        plt.close(self.fig)
