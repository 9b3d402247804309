"""FinUUV-Climb-v0: pitch up to a commanded angle from cruise and hold it."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from fin_env.envs.base import Commands, FinUUVEnv
from fin_env.envs.docs import task_docstring
from fin_env.envs.task_kernels import TASK_CLIMB, climb_reward
from fin_env.seeding import uniform

__all__ = ["ClimbEnv"]


class ClimbEnv(FinUUVEnv):
    """FinUUV-Climb-v0; the Gymnasium documentation sections are assembled by ``task_docstring`` below."""

    max_episode_steps: ClassVar[int] = 40
    success_window: ClassVar[int] = 5

    @classmethod
    def default_reward_weights(cls) -> dict[str, float]:
        """Pitch tracking, roll, heading, effort."""
        return {"pitch": 1.0, "roll": 0.5, "heading": 0.5, "effort": 0.05}

    def _sample_task(self, rng: np.random.Generator, options: dict[str, Any]) -> dict[str, Any]:
        if "pitch_command_deg" in options:
            theta_d = math.radians(options.pop("pitch_command_deg"))
        else:
            theta_d = uniform(rng, math.radians(10.0), math.radians(20.0))
        psi0 = math.radians(options.pop("heading_deg")) if "heading_deg" in options else uniform(rng, -math.pi, math.pi)
        u0 = float(options.pop("initial_speed", 0.35))
        speed = float(options.pop("speed_command", 1.0))
        self.commands = Commands(speed=speed, heading=psi0, pitch=theta_d)
        self._streak = 0
        return {"position_ned_m": (0.0, 0.0, 3.0), "euler_rad": (0.0, 0.0, psi0), "nu": (u0, 0, 0, 0, 0, 0)}

    reward_kernel = staticmethod(climb_reward)
    task_code: ClassVar[int | None] = TASK_CLIMB


ClimbEnv.__doc__ = task_docstring(
    description=(
        "The two-fin vehicle cruises at 0.35 m/s and must pitch up to a commanded angle and hold it: the paper's "
        "climb (§4.3, Fig. 11: 20° in 3 s, near the two-fin lift limit). Holding 20° needs close to the maximum "
        "lift membership, so the policy trades thrust for lift."
    ),
    rewards=(
        "`pitch` = −w·min((e_θ/3°)², 4), `roll` = −w·min((φ/5°)², 4), `heading` = −w·min((e_ψ/10°)², 4), "
        "`effort` = −w·mean(action²)."
    ),
    starting_state=(
        "Level cruise, u = 0.35 m/s at 3 m depth, heading ψ₀ ~ U(−π, π) held; θ_d ~ U(10°, 20°), u_d = 1 m/s "
        "(full thrust). `reset(options=...)` may set `pitch_command_deg`, `heading_deg`, `initial_speed`, "
        "`speed_command`."
    ),
    termination="physical failure only (the angle must be held to the end).",
    success="the last 5 cycles (2 s) within 2° of the pitch command and 2° of roll.",
    max_episode_steps=ClimbEnv.max_episode_steps,
    vehicle="two_fin",
    weights=ClimbEnv.default_reward_weights(),
)
