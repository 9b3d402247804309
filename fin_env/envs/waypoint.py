"""FinUUV-Waypoint-v0: visit a sequence of 3-D waypoints, navigating on the dead-reckoned position."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from fin_env.envs.base import Commands, FinUUVEnv
from fin_env.envs.docs import task_docstring
from fin_env.envs.rewards import bounded_square, effort

__all__ = ["WaypointEnv"]


class WaypointEnv(FinUUVEnv):
    """FinUUV-Waypoint-v0; the Gymnasium documentation sections are assembled by ``task_docstring`` below."""

    max_episode_steps: ClassVar[int] = 200
    reach_radius_m: ClassVar[float] = 0.4
    cruise_speed_mps: ClassVar[float] = 0.25

    progress_fields: ClassVar[tuple[str, ...]] = ("waypoints", "index", "_distance", "_reached_now")

    @classmethod
    def default_reward_weights(cls) -> dict[str, float]:
        """Progress towards the waypoint, reaching it, attitude, effort; speed tracking is off by default (weight 0)."""
        return {"progress": 10.0, "reach": 5.0, "attitude": 0.2, "effort": 0.05, "speed": 0.0}

    def _sample_task(self, rng: np.random.Generator, options: dict[str, Any]) -> dict[str, Any]:
        if "waypoints" in options:
            waypoints = np.asarray(options.pop("waypoints"), dtype=float).reshape(-1, 3)
        else:
            n = int(options.pop("n_waypoints", 3))
            steps = np.column_stack([rng.uniform(1.0, 2.5, n), rng.uniform(-1.5, 1.5, n), rng.uniform(-0.5, 0.5, n)])
            waypoints = np.cumsum(steps, axis=0) + np.array([0.0, 0.0, 2.0])
        if np.any(waypoints[:, 2] <= 0.2) or np.any(waypoints[:, 2] > self.max_depth_m - 1):
            raise ValueError(f"waypoint depths must lie in (0.2, {self.max_depth_m - 1}] m, got {waypoints[:, 2]}")
        self.waypoints, self.index = waypoints, 0
        self.commands = Commands(speed=self.cruise_speed_mps, target_ned=waypoints[0].copy(), depth=waypoints[0, 2])
        self._distance = float(np.linalg.norm(waypoints[0] - np.array([0.0, 0.0, 2.0])))
        self._reached_now = False
        return {"position_ned_m": (0.0, 0.0, 2.0), "euler_rad": (0.0, 0.0, 0.0)}

    def _guidance(self) -> None:
        """Heading and speed commands from the dead-reckoned position (what the vehicle knows)."""
        e, c = self.estimate, self.commands
        if e.position_ned is None or c.target_ned is None:
            return
        delta = c.target_ned - e.position_ned
        c.heading = math.atan2(delta[1], delta[0])
        c.speed = min(self.cruise_speed_mps, 0.5 * float(np.hypot(delta[0], delta[1])) + 0.05)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """As the base reset, with the first heading command pointing at the first waypoint."""
        super().reset(seed=seed, options=options)
        self._guidance()
        self._sync_commands()
        return self._observation(), self._info({}, False)

    def _reward_terms(self, action: np.ndarray) -> dict[str, float]:
        t, w = self.true_estimate, self.reward_weights
        assert t.position_ned is not None and self.commands.target_ned is not None
        distance = float(np.linalg.norm(self.commands.target_ned - t.position_ned))
        progress, self._distance = self._distance - distance, distance
        self._reached_now = distance < self.reach_radius_m
        return {
            "progress": w["progress"] * progress,
            "reach": w["reach"] * float(self._reached_now),
            "attitude": -w["attitude"] * bounded_square(math.hypot(t.roll, t.pitch), math.radians(10.0)),
            "effort": -w["effort"] * effort(action),
            "speed": -w["speed"] * bounded_square(self.commands.speed - t.speed, 0.05),
        }

    def _score_task(self, action: np.ndarray, failed: bool) -> tuple[bool, bool]:
        """Progress, reach, attitude, effort, speed terms; success (stop) at the last waypoint; the next waypoint."""
        done = False
        if not failed:
            self._store_terms(self._reward_terms(action))
            done = self._reached_now and self.index == len(self.waypoints) - 1
        self._next_waypoint()
        self._sync_commands()
        return (done, True) if not failed else (False, False)

    def _next_waypoint(self) -> None:
        """Switch to the next waypoint once this one is reached; the guidance commands from the new estimate."""
        if self._reached_now and self.index < len(self.waypoints) - 1:
            self.index += 1
            target = self.waypoints[self.index]
            self.commands.target_ned, self.commands.depth = target.copy(), float(target[2])
            t = self.true_estimate
            assert t.position_ned is not None
            self._distance = float(np.linalg.norm(target - t.position_ned))
        self._guidance()

    def _info(self, terms: dict[str, float], success: bool) -> dict[str, Any]:
        info = super()._info(terms, success)
        info["waypoint_index"] = getattr(self, "index", 0)
        return info


WaypointEnv.__doc__ = task_docstring(
    description=(
        "The two-fin vehicle visits a sequence of 3-D waypoints. It navigates on what it knows: the heading command "
        "points from the dead-reckoned position to the waypoint and the position error in the observation is "
        "dead-reckoned too, so the error of the paper's designed-but-never-built dead reckoning shows in the result."
    ),
    rewards=(
        "`progress` = w·(decrease of the true distance to the waypoint, m), `reach` = w on reaching it (within "
        "0.4 m), `attitude` = −w·min((φ² + θ²)/(10°)², 4), `effort` = −w·mean(action²), `speed` = "
        "−w·min((e_u/0.05 m/s)², 4) on the guidance's speed command (weight 0 by default: v0's reward is "
        "progress-driven)."
    ),
    starting_state=(
        "Hover at 2 m depth heading north; three waypoints each 1–2.5 m further north, ±1.5 m east, ±0.5 m in depth. "
        "`reset(options=...)` may set `waypoints` (an (n, 3) NED array) or `n_waypoints`."
    ),
    termination="success: the last waypoint is reached (true distance below 0.4 m).",
    success="every waypoint was reached.",
    max_episode_steps=WaypointEnv.max_episode_steps,
    vehicle="two_fin",
    weights=WaypointEnv.default_reward_weights(),
)
