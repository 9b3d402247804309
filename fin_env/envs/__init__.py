"""Gymnasium environments: a base env owning the fin-cycle loop, one thin module per task, registration here.

``import fin_env`` registers every ID (idempotently); ``gym.make("fin_env:FinUUV-Straight-v0")`` works without the
import.
"""

from __future__ import annotations

import multiprocessing

import gymnasium as gym

__all__ = ["ENV_IDS", "default_vehicle", "register_envs"]

# ID → (entry point, max_episode_steps, native vector entry point); the step limits mirror each task class's
# ``max_episode_steps``. Tasks with compiled kernels have a native vector env (``fin_env.envs.vector``).
_ENVS = {
    "FinUUV-Straight-v0": ("fin_env.envs.straight:StraightEnv", 75, "fin_env.envs.vector:make_straight"),
    "FinUUV-Turn-v0": ("fin_env.envs.turn:TurnEnv", 50, "fin_env.envs.vector:make_turn"),
    "FinUUV-Climb-v0": ("fin_env.envs.climb:ClimbEnv", 40, "fin_env.envs.vector:make_climb"),
    "FinUUV-Hover-v0": ("fin_env.envs.hover:HoverEnv", 75, None),
    "FinUUV-Waypoint-v0": ("fin_env.envs.waypoint:WaypointEnv", 200, None),
}
ENV_IDS = tuple(_ENVS)


def register_envs() -> None:
    """Register every FinUUV ID with Gymnasium; calling it again is a no-op.

    Also asks the multiprocessing forkserver (the default start method of SB3's ``SubprocVecEnv`` on Linux) to
    import ``fin_env`` in its workers, so ``make_vec_env("FinUUV-Straight-v0", vec_env_cls=SubprocVecEnv)`` finds
    the IDs there too, as it does in the parent process.
    """
    for env_id, (entry_point, steps, vector_entry_point) in _ENVS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id, entry_point=entry_point, max_episode_steps=steps, vector_entry_point=vector_entry_point
            )
    if "forkserver" in multiprocessing.get_all_start_methods():
        from multiprocessing import forkserver

        preload = list(getattr(forkserver._forkserver, "_preload_modules", ["__main__"]))
        if "fin_env" not in preload:
            multiprocessing.set_forkserver_preload([*preload, "fin_env"])


def default_vehicle(env_id: str) -> str:
    """The vehicle a registered FinUUV environment flies unless told otherwise (``two_fin`` for foreign IDs)."""
    from fin_env.envs.base import FinUUVEnv

    entry_point = gym.spec(env_id).entry_point
    cls = gym.envs.registration.load_env_creator(entry_point) if isinstance(entry_point, str) else entry_point
    return str(cls.default_vehicle) if isinstance(cls, type) and issubclass(cls, FinUUVEnv) else "two_fin"
