"""The paper's maneuvers, closed loop with sensors and the EKF, run by any policy on the FinUUV environments.

Each maneuver is an environment with fixed reset options (the paper's initial conditions and commands) and a fixed
duration; the policy (by default the membership controller) acts on the environment's observation exactly as in
training and evaluation. The metrics are computed from the true trajectory recorded at substep resolution.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from fin_env.config import ConfigError, VehicleConfig
from fin_env.envs.base import FinUUVEnv
from fin_env.envs.spaces import Obs
from fin_env.trajectory import Trajectory, TrajectoryRecorder

__all__ = ["MANEUVERS", "ManeuverResult", "ManeuverSpec", "run_maneuver"]

PolicyFactory = Callable[[FinUUVEnv], Any]


@dataclass(frozen=True)
class ManeuverSpec:
    """A paper maneuver: which environment, how it starts, how long it runs."""

    env_id: str
    vehicle: str
    options: dict[str, Any]
    duration_s: float
    degradation: tuple[dict[str, Any], ...] = ()
    description: str = ""


MANEUVERS: dict[str, ManeuverSpec] = {
    "straight": ManeuverSpec(
        "FinUUV-Straight-v0",
        "two_fin",
        {"heading_deg": 0.0, "heading_command_deg": 0.0, "speed_command": 1.0},
        15.0,
        description="full thrust from hover, heading 0 (paper Fig. 6; with --degrade, Fig. 12)",
    ),
    "yaw": ManeuverSpec(
        "FinUUV-Turn-v0",
        "two_fin",
        {"heading_deg": 0.0, "turn_deg": 180.0},
        15.0,
        description="0 → 180° from hover (paper Fig. 9)",
    ),
    "climb": ManeuverSpec(
        "FinUUV-Climb-v0",
        "two_fin",
        {"heading_deg": 0.0, "pitch_command_deg": 20.0, "initial_speed": 0.35},
        10.0,
        description="20° pitch command from 0.35 m/s cruise (paper Fig. 11)",
    ),
    "hover": ManeuverSpec(
        "FinUUV-Hover-v0",
        "four_fin",
        {"heading_deg": 0.0, "heading_offset_deg": 5.0, "initial_speed": 0.03},
        30.0,
        degradation=({"kind": "mass_error", "buoyancy_offset_n": 0.03},),
        description="30 s station keeping, 0.03 N positive buoyancy, 5° heading and 0.03 m/s initial errors (Fig. 13)",
    ),
}


@dataclass
class ManeuverResult:
    """Metrics and the recorded true trajectory (with per-cycle memberships and EKF estimates as channels)."""

    name: str
    vehicle: str
    metrics: dict[str, float]
    trajectory: Trajectory
    fin_names: tuple[str, ...] = field(default=())


def _membership_policy(env: FinUUVEnv) -> Any:
    from baselines.membership import MembershipController

    return MembershipController(env.vehicle, mode="hover" if env.spec and "Hover" in env.spec.id else "cruise")


def run_maneuver(
    name: str,
    vehicle: str | VehicleConfig | None = None,
    degradation: list[dict[str, Any]] | None = None,
    drag_scale: float = 1.0,
    seed: int = 0,
    policy_factory: PolicyFactory | None = None,
    obs_mode: str = "ekf",
    duration_s: float | None = None,
) -> ManeuverResult:
    """Run one paper maneuver closed loop.

    Args:
        name: ``straight``, ``yaw``, ``climb`` or ``hover``.
        vehicle: override the maneuver's vehicle: a name (``two_fin`` for the hover that must fail) or a config.
        degradation: extra degradation items (``fin_env.degradation``), e.g. a fin efficiency.
        drag_scale: hull drag multiplier.
        seed: the environment seed (sensor noise).
        policy_factory: builds the policy from the environment (default: the membership controller).
        obs_mode: what the policy observes (``ekf`` default; ``truth`` only when asked).
        duration_s: override the maneuver duration.

    Returns:
        The metrics and the recorded trajectory.
    """
    if name not in MANEUVERS:
        raise ConfigError(f"unknown maneuver {name!r}: use one of {sorted(MANEUVERS)}")
    spec = MANEUVERS[name]
    items = [*spec.degradation, *(degradation or [])]
    if drag_scale != 1.0:
        items.append({"kind": "drag_scale", "scale": drag_scale})
    env: FinUUVEnv = gym.make(spec.env_id, vehicle=vehicle or spec.vehicle, obs_mode=obs_mode).unwrapped  # type: ignore[assignment]
    policy = (policy_factory or _membership_policy)(env)
    obs, _ = env.reset(seed=seed, options={**spec.options, "degradation": items})
    recorder = TrajectoryRecorder(env.plant)
    n_steps = int(math.ceil((duration_s or spec.duration_s) / env.plant.cycle_s - 1e-9))
    state = None  # a recurrent policy's memory, carried from step to step
    for k in range(n_steps):
        action, state = policy.predict(obs[None], state=state, episode_start=np.array([k == 0]), deterministic=True)
        obs, _, terminated, _, info = env.step(action[0])
        applied = obs[len(Obs) :]  # the observation ends with the applied (clipped) action
        channels = {
            f"{field}_{fin}": float(applied[3 * i + j])
            for i, fin in enumerate(env.fin_names)
            for j, field in enumerate(("thrust_membership", "lift_membership"))
        }
        channels.update(est_roll_deg=info["est_roll_deg"], est_pitch_deg=info["est_pitch_deg"])
        recorder.after_cycle(**channels)
        if terminated and info.get("termination_reason") != "success":
            break
    traj = recorder.finish()
    metrics = METRICS[name](traj, env.fin_names)
    env.close()
    return ManeuverResult(name, env.vehicle.name, metrics, traj, env.fin_names)


# --------------------------------------------------------------------------------------------------------------------
# metrics


def _first_crossing(t: np.ndarray, series: np.ndarray, level: float) -> float:
    """First time ``series`` reaches ``level`` (linear interpolation), NaN if never."""
    above = np.flatnonzero(series >= level)
    if above.size == 0:
        return math.nan
    i = int(above[0])
    if i == 0:
        return float(t[0])
    frac = (level - series[i - 1]) / (series[i] - series[i - 1])
    return float(t[i - 1] + frac * (t[i] - t[i - 1]))


def _after(traj: Trajectory, series: np.ndarray, t0: float) -> np.ndarray:
    return series[traj.t_s >= t0]


def _max_abs_after(traj: Trajectory, series: np.ndarray, t0: float) -> float:
    """Max |series| from t0 on; NaN when the run ended before t0."""
    tail = _after(traj, series, t0)
    return float(np.abs(tail).max()) if tail.size else math.nan


def _steady(traj: Trajectory, name: str, window_s: float = 5.0) -> float:
    values = traj.channels[name]
    return float(values[traj.cycle_t_s >= traj.cycle_t_s[-1] - window_s + 1e-9].mean())


def circle_fit_radius(xy: np.ndarray) -> float:
    """Least-squares (Kåsa) circle fit radius of a planar path."""
    x, y = xy[:, 0], xy[:, 1]
    a = np.column_stack([x, y, np.ones_like(x)])
    b = x**2 + y**2
    (cx2, cy2, c), *_ = np.linalg.lstsq(a, b, rcond=None)
    cx, cy = cx2 / 2, cy2 / 2
    return float(math.sqrt(max(c + cx**2 + cy**2, 0.0)))


def straight_metrics(traj: Trajectory, fins: tuple[str, ...]) -> dict[str, float]:
    """Speed, attitude, heading hold and steady thrust memberships of the straight run."""
    from fin_env.characterisation import straight_speed_metrics

    euler = np.degrees(traj.euler_rad)
    metrics = straight_speed_metrics(traj)
    metrics.update(
        max_abs_roll_deg_after_5s=_max_abs_after(traj, euler[:, 0], 5.0),
        max_abs_pitch_deg_after_5s=_max_abs_after(traj, euler[:, 1], 5.0),
        max_abs_heading_error_deg_after_10s=_max_abs_after(traj, euler[:, 2], 10.0),
    )
    for fin in fins:
        metrics[f"thrust_membership_{fin}_mean"] = _steady(traj, f"thrust_membership_{fin}")
    if {"left", "right"} <= set(fins):
        metrics["thrust_membership_ratio_right_to_left"] = (
            metrics["thrust_membership_right_mean"] / metrics["thrust_membership_left_mean"]
        )
    metrics["steady_speed"] = float(traj.cycle_means(traj.speed_mps)[-5:].mean())
    return metrics


def yaw_metrics(traj: Trajectory, fins: tuple[str, ...]) -> dict[str, float]:
    """Turn timing, radius and attitude of the 180° yaw maneuver."""
    euler = np.degrees(traj.euler_rad)
    turned = np.abs(euler[:, 2] - euler[0, 2])
    t90, t180 = _first_crossing(traj.t_s, turned, 90.0), _first_crossing(traj.t_s, turned, 178.0)
    end = traj.t_s <= (t180 if math.isfinite(t180) else traj.t_s[-1])
    xy = traj.position_ned_m[end, :2]
    return {
        "time_to_90_s": t90,
        "time_to_180_s": t180,
        "mean_turn_radius_m": circle_fit_radius(xy) if len(xy) > 10 else math.nan,
        "max_abs_roll_deg": float(np.abs(euler[:, 0]).max()),
        "max_abs_pitch_deg": float(np.abs(euler[:, 1]).max()),
    }


def climb_metrics(traj: Trajectory, fins: tuple[str, ...]) -> dict[str, float]:
    """Time to 18°, steady pitch and lift membership of the 20° climb."""
    euler = np.degrees(traj.euler_rad)
    lift = np.mean([traj.channels[f"lift_membership_{fin}"] for fin in fins], axis=0)
    tail = traj.cycle_t_s >= traj.cycle_t_s[-1] - 3.0 + 1e-9
    return {
        "time_to_18deg_s": _first_crossing(traj.t_s, euler[:, 1], 18.0),
        "steady_pitch_deg": float(_after(traj, euler[:, 1], traj.t_s[-1] - 3.0).mean()),
        "steady_lift_membership": float(lift[tail].mean()),
        "max_abs_roll_deg": float(np.abs(euler[:, 0]).max()),
    }


def hover_metrics(traj: Trajectory, fins: tuple[str, ...]) -> dict[str, float]:
    """Position drift and attitude (after 2 s) of the station keeping."""
    euler = np.degrees(traj.euler_rad)
    drift = np.linalg.norm(traj.position_ned_m - traj.position_ned_m[0], axis=1)
    return {
        "position_drift_m": float(drift.max()),
        "final_drift_m": float(drift[-1]),
        "max_abs_roll_deg": _max_abs_after(traj, euler[:, 0], 2.0),
        "max_abs_pitch_deg": _max_abs_after(traj, euler[:, 1], 2.0),
        "duration_s": float(traj.t_s[-1]),
    }


METRICS = {"straight": straight_metrics, "yaw": yaw_metrics, "climb": climb_metrics, "hover": hover_metrics}
