"""FinUUV-Hover-v0: four-fin station keeping."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from fin_env.envs.base import Commands, FinUUVEnv, wrap_angle
from fin_env.envs.docs import task_docstring
from fin_env.envs.rewards import bounded_square, effort
from fin_env.seeding import uniform

__all__ = ["HoverEnv"]


class HoverEnv(FinUUVEnv):
    """FinUUV-Hover-v0; the Gymnasium documentation sections are assembled by ``task_docstring`` below."""

    default_vehicle: ClassVar[str] = "four_fin"
    max_episode_steps: ClassVar[int] = 75
    drift_limit_m: ClassVar[float] = 0.1
    settle_s: ClassVar[float] = 2.0

    progress_fields: ClassVar[tuple[str, ...]] = ("home", "max_drift_m", "max_attitude_after_settle")

    @classmethod
    def default_reward_weights(cls) -> dict[str, float]:
        """Position, attitude, heading, effort."""
        return {"position": 1.0, "attitude": 0.5, "heading": 0.5, "effort": 0.05}

    def _sample_task(self, rng: np.random.Generator, options: dict[str, Any]) -> dict[str, Any]:
        if "heading_deg" in options:
            psi_d = math.radians(options.pop("heading_deg"))
        else:
            psi_d = uniform(rng, -math.pi, math.pi)
        psi0 = psi_d + math.radians(float(options.pop("heading_offset_deg", uniform(rng, -5.0, 5.0))))
        u0 = float(options.pop("initial_speed", uniform(rng, -0.03, 0.03)))
        self.home = np.array([0.0, 0.0, 2.0])
        self.commands = Commands(speed=0.0, heading=psi_d, depth=2.0, target_ned=self.home.copy())
        self.max_drift_m, self.max_attitude_after_settle = 0.0, 0.0
        return {"position_ned_m": tuple(self.home), "euler_rad": (0.0, 0.0, psi0), "nu": (u0, 0, 0, 0, 0, 0)}

    def _reward_terms(self, action: np.ndarray) -> dict[str, float]:
        t, w = self.true_estimate, self.reward_weights
        assert t.position_ned is not None
        return {
            "position": -w["position"] * bounded_square(float(np.linalg.norm(t.position_ned - self.home)), 0.05),
            "attitude": -w["attitude"] * bounded_square(math.hypot(t.roll, t.pitch), math.radians(2.0)),
            "heading": -w["heading"] * bounded_square(wrap_angle(self.commands.heading - t.heading), math.radians(5.0)),
            "effort": -w["effort"] * effort(action),
        }

    def _score_task(self, action: np.ndarray, failed: bool) -> tuple[bool, bool]:
        """The position, attitude, heading and effort terms; success so far (drift and attitude bounds), no stop."""
        if failed:
            return False, False
        self._store_terms(self._reward_terms(action))
        t = self.true_estimate
        assert t.position_ned is not None
        self.max_drift_m = max(self.max_drift_m, float(np.linalg.norm(t.position_ned - self.home)))
        if self._steps * self.plant.cycle_s > self.settle_s:
            self.max_attitude_after_settle = max(self.max_attitude_after_settle, abs(t.roll), abs(t.pitch))
        ok = self.max_drift_m < self.drift_limit_m and self.max_attitude_after_settle < math.radians(2.0)
        return ok, False


HoverEnv.__doc__ = task_docstring(
    description=(
        "The four-fin vehicle (fore and aft fin pairs) holds its position, depth and heading: the paper's hover "
        '(Fig. 13), which the two-fin vehicle cannot do stably (`vehicle="two_fin"` shows it). Station keeping '
        "needs alternating forward and reverse sets and fore/aft differential lift for pitch."
    ),
    rewards=(
        "`position` = −w·min((|p − p₀|/0.05 m)², 4), `attitude` = −w·min((φ² + θ²)/(2°)², 4), `heading` = "
        "−w·min((e_ψ/5°)², 4), `effort` = −w·mean(action²)."
    ),
    starting_state=(
        "At the hold point, 2 m depth, level, heading within ±5° of ψ_d ~ U(−π, π), u₀ ~ U(−0.03, 0.03) m/s. "
        "`reset(options=...)` may set `heading_deg`, `heading_offset_deg`, `initial_speed`."
    ),
    termination="physical failure only.",
    success="so far the true drift stayed below 0.1 m and, after the first 2 s, |φ|, |θ| below 2°.",
    max_episode_steps=HoverEnv.max_episode_steps,
    vehicle="four_fin",
    weights=HoverEnv.default_reward_weights(),
)
