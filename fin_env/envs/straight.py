"""FinUUV-Straight-v0: hold a commanded speed and heading with level attitude."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from fin_env.envs.base import Commands, FinUUVEnv, wrap_angle
from fin_env.envs.docs import task_docstring
from fin_env.envs.task_kernels import TASK_STRAIGHT, straight_reward
from fin_env.seeding import uniform

__all__ = ["StraightEnv"]


class StraightEnv(FinUUVEnv):
    """FinUUV-Straight-v0; the Gymnasium documentation sections are assembled by ``task_docstring`` below."""

    max_episode_steps: ClassVar[int] = 75
    success_window: ClassVar[int] = 10

    @classmethod
    def default_reward_weights(cls) -> dict[str, float]:
        """Heading and speed tracking, level attitude, a little effort."""
        return {"heading": 1.0, "speed": 1.0, "attitude": 0.5, "effort": 0.05}

    def _sample_task(self, rng: np.random.Generator, options: dict[str, Any]) -> dict[str, Any]:
        psi0 = math.radians(options.pop("heading_deg")) if "heading_deg" in options else uniform(rng, -math.pi, math.pi)
        offset = uniform(rng, -math.radians(20.0), math.radians(20.0))
        psi_d = math.radians(options.pop("heading_command_deg")) if "heading_command_deg" in options else psi0 + offset
        speed = float(options.pop("speed_command")) if "speed_command" in options else uniform(rng, 0.15, 0.25)
        self.commands = Commands(speed=speed, heading=wrap_angle(psi_d))
        self._streak = 0
        return {"position_ned_m": (0.0, 0.0, 2.0), "euler_rad": (0.0, 0.0, psi0)}

    reward_kernel = staticmethod(straight_reward)
    task_code: ClassVar[int | None] = TASK_STRAIGHT


StraightEnv.__doc__ = task_docstring(
    description=(
        "The two-fin vehicle starts from hover at 2 m depth and must reach and hold a commanded forward speed and "
        "heading with level attitude: the paper's straight-line maneuver (§4.1, Fig. 6) and, with a weak fin, its "
        "robustness test (§4.4, Fig. 12). One step is one fin cycle (0.4 s): the policy chooses every fin's "
        "kinematics-set memberships and bias for the next cycle."
    ),
    rewards=(
        "`heading` = −w·min((e_ψ/10°)², 4), `speed` = −w·min((e_u/0.05 m/s)², 4), `attitude` = "
        "−w·min((φ² + θ²)/(5°)², 4), `effort` = −w·mean(action²)."
    ),
    starting_state=(
        "Hover (ν = 0) at 2 m depth, level, heading ψ₀ ~ U(−π, π); command ψ_d = ψ₀ + U(−20°, 20°) and "
        "u_d ~ U(0.15, 0.25) m/s. `reset(options=...)` may set `heading_deg`, `heading_command_deg` and "
        "`speed_command` (1.0 asks for full thrust, the paper's run)."
    ),
    termination="physical failure only (a tracking task does not end on success).",
    success="the last 10 cycles (4 s) all within 5° of heading, 0.05 m/s of speed and 2° of attitude.",
    max_episode_steps=StraightEnv.max_episode_steps,
    vehicle="two_fin",
    weights=StraightEnv.default_reward_weights(),
)
