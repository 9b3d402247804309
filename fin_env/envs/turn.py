"""FinUUV-Turn-v0: turn in place from hover to a random heading."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from fin_env.envs.base import Commands, FinUUVEnv, wrap_angle
from fin_env.envs.docs import task_docstring
from fin_env.envs.task_kernels import TASK_TURN, turn_reward
from fin_env.seeding import uniform

__all__ = ["TurnEnv"]


class TurnEnv(FinUUVEnv):
    """FinUUV-Turn-v0; the Gymnasium documentation sections are assembled by ``task_docstring`` below."""

    max_episode_steps: ClassVar[int] = 50
    settle_cycles: ClassVar[int] = 3
    success_window: ClassVar[int] = settle_cycles

    @classmethod
    def default_reward_weights(cls) -> dict[str, float]:
        """Heading error, attitude, drift, effort."""
        return {"heading": 1.0, "attitude": 0.5, "drift": 0.5, "effort": 0.05}

    def _sample_task(self, rng: np.random.Generator, options: dict[str, Any]) -> dict[str, Any]:
        psi0 = math.radians(options.pop("heading_deg")) if "heading_deg" in options else uniform(rng, -math.pi, math.pi)
        if "turn_deg" in options:
            turn = math.radians(options.pop("turn_deg"))
        else:
            turn = rng.choice([-1.0, 1.0]) * uniform(rng, math.radians(45.0), math.radians(180.0))
        self.commands = Commands(speed=0.0, heading=wrap_angle(psi0 + turn) if abs(turn) < math.pi else psi0 + turn)
        self._streak = 0
        return {"position_ned_m": (0.0, 0.0, 2.0), "euler_rad": (0.0, 0.0, psi0)}

    reward_kernel = staticmethod(turn_reward)
    task_code: ClassVar[int | None] = TASK_TURN
    terminate_on_success: ClassVar[bool] = True


TurnEnv.__doc__ = task_docstring(
    description=(
        "The two-fin vehicle turns from hover to a new heading without banking: the paper's yaw maneuver (§4.2, "
        "Fig. 9, 0 → 180° in about 10 s at a 0.3 m radius). Pectoral fins vector their force, so the turn needs "
        "differential thrust, reverse thrust on the inner fin, and level attitude."
    ),
    rewards=(
        "`heading` = −w·min((e_ψ/30°)², 4), `attitude` = −w·min((φ² + θ²)/(5°)², 4), `drift` = "
        "−w·min((u/0.1 m/s)², 4), `effort` = −w·mean(action²)."
    ),
    starting_state=(
        "Hover at 2 m depth, level, heading ψ₀ ~ U(−π, π); turn ±U(45°, 180°) with u_d = 0. `reset(options=...)` "
        "may set `heading_deg` and `turn_deg` (180 gives the paper's maneuver; ±180 keeps the error unwrapped)."
    ),
    termination="success: within 5° of the target heading and below 5°/s of yaw rate for 3 cycles.",
    success="the settle condition above was met.",
    max_episode_steps=TurnEnv.max_episode_steps,
    vehicle="two_fin",
    weights=TurnEnv.default_reward_weights(),
)
