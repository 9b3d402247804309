"""Gymnasium environments: a base env owning the fin-cycle loop, one thin module per task, registration here.

``import fin_env`` registers every ID (idempotently); ``gym.make("fin_env:FinUUV-Straight-v0")`` works without the
import.
"""

from __future__ import annotations

import gymnasium as gym

__all__ = ["ENV_IDS", "register_envs"]

# ID → (entry point, max_episode_steps); the step limits mirror each task class's ``max_episode_steps``.
_ENVS = {
    "FinUUV-Straight-v0": ("fin_env.envs.straight:StraightEnv", 75),
    "FinUUV-Turn-v0": ("fin_env.envs.turn:TurnEnv", 50),
    "FinUUV-Climb-v0": ("fin_env.envs.climb:ClimbEnv", 40),
    "FinUUV-Hover-v0": ("fin_env.envs.hover:HoverEnv", 75),
    "FinUUV-Waypoint-v0": ("fin_env.envs.waypoint:WaypointEnv", 200),
}
ENV_IDS = tuple(_ENVS)


def register_envs() -> None:
    """Register every FinUUV ID with Gymnasium; calling it again is a no-op."""
    for env_id, (entry_point, steps) in _ENVS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=steps)
