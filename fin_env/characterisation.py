"""Open-loop characterisation of a vehicle: thrust against hull drag (the paper's Fig. 8) and the open-loop run.

These are the plant checks of docs/model.md §8 rows 1, 3 and 4 that need no sensors or controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from fin_env.config import VehicleConfig
from fin_env.dynamics.packing import PlantModifiers
from fin_env.dynamics.plant import Plant
from fin_env.trajectory import Trajectory, TrajectoryRecorder

__all__ = [
    "ThrustDragCurve",
    "open_loop_run",
    "straight_speed_metrics",
    "thrust_drag_curve",
]


@dataclass(frozen=True)
class ThrustDragCurve:
    """All-fin max-thrust cycle-mean thrust and hull surge drag over speed.

    Attributes:
        speed_mps: forward speeds (m/s).
        thrust_n: total cycle-mean thrust of every fin in the max-thrust set at zero bias (N).
        drag_n: hull surge drag −(X_u·U + X_|u|u·U|U|)·drag_scale (N).
        crossing_speed_mps: the speed where thrust = drag (m/s).
    """

    speed_mps: np.ndarray
    thrust_n: np.ndarray
    drag_n: np.ndarray
    crossing_speed_mps: float


def thrust_drag_curve(vehicle: VehicleConfig, drag_scale: float = 1.0, max_speed_mps: float = 0.6) -> ThrustDragCurve:
    """Thrust and drag over [0, max_speed] and their crossing (docs/model.md §8 row 4)."""
    plant = Plant(vehicle)
    n_fins = plant.n_fins
    x_u, x_uu = vehicle.damping.X_u * drag_scale, vehicle.damping.X_uu * drag_scale

    def thrust(u: float | np.ndarray) -> np.ndarray:
        return n_fins * plant.library.mean_force("max_thrust", u)[0]

    def drag(u: float | np.ndarray) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        return -(x_u * u + x_uu * u * np.abs(u))

    speed = np.linspace(0.0, max_speed_mps, 121)
    excess = thrust(speed) - drag(speed)
    if excess[0] <= 0 or excess[-1] >= 0:
        raise ValueError(f"thrust and drag do not cross between 0 and {max_speed_mps} m/s")
    crossing = brentq(lambda u: float(thrust(u) - drag(u)), 0.0, max_speed_mps, xtol=1e-10)
    return ThrustDragCurve(speed, thrust(speed), drag(speed), float(crossing))


def open_loop_run(
    vehicle: VehicleConfig,
    thrust_membership: dict[str, float],
    duration_s: float = 15.0,
    drag_scale: float = 1.0,
    lift_membership: dict[str, float] | None = None,
) -> Trajectory:
    """Run from hover with fixed per-fin memberships (no sensors, no controller).

    Args:
        vehicle: the vehicle.
        thrust_membership: per-fin signed thrust membership, keyed by fin name; fins not named idle.
        duration_s: simulated time (s); rounded up to whole fin cycles.
        drag_scale: multiplies every hull damping derivative.
        lift_membership: per-fin signed lift membership (default 0).

    Returns:
        The recorded trajectory, with per-cycle channels ``thrust_membership_<fin>``.
    """
    plant = Plant(vehicle, PlantModifiers(drag_scale=drag_scale))
    names = plant.fin_names
    for label, mapping in (("thrust", thrust_membership), ("lift", lift_membership or {})):
        unknown = sorted(set(mapping) - set(names))
        if unknown:
            raise ValueError(
                f"unknown fin(s) {unknown} in {label} memberships: vehicle {vehicle.name} has {list(names)}"
            )
        for fin, value in mapping.items():
            if not -1.0 <= value <= 1.0:
                raise ValueError(f"{label} membership of fin {fin!r} = {value!r} must be in [-1, 1]")
    thrust = np.array([thrust_membership.get(n, 0.0) for n in names])
    lift = np.array([(lift_membership or {}).get(n, 0.0) for n in names])
    zeros, ones = np.zeros(plant.n_fins), np.ones(plant.n_fins)
    recorder = TrajectoryRecorder(plant)
    n_cycles = int(np.ceil(duration_s / plant.cycle_s - 1e-9))
    for _ in range(n_cycles):
        plant.step_cycle(thrust, lift, zeros, ones)
        recorder.after_cycle(**{f"thrust_membership_{n}": thrust[i] for i, n in enumerate(names)})
    return recorder.finish()


def straight_speed_metrics(traj: Trajectory) -> dict[str, float]:
    """The straight-line speed metrics of docs/model.md §8 rows 1 and 3 (m/s).

    ``speed_at_5s`` is the speed at t = 5 s; ``top_speed`` the largest fin-cycle mean speed (the intra-cycle ripple
    averaged out); ``mean_speed_10s`` and ``mean_speed_15s`` time averages from t = 0. A metric whose window the run
    does not cover is NaN.
    """
    speed, end = traj.speed_mps, float(traj.t_s[-1]) + 1e-9
    return {
        "speed_at_5s": traj.value_at(speed, 5.0) if end >= 5.0 else math.nan,
        "top_speed": float(traj.cycle_means(speed).max()),
        "mean_speed_10s": traj.mean_over(speed, 0.0, 10.0) if end >= 10.0 else math.nan,
        "mean_speed_15s": traj.mean_over(speed, 0.0, 15.0) if end >= 15.0 else math.nan,
    }
