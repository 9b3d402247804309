"""Speed of the model-predictive reference (``fin-env bench --mpc``): wall time per solve and rollouts per second.

Each task's planner flies ``solves`` steps of a seeded episode, ``repeats`` times (the first solve, which compiles
and warms the caches, is not timed); ``mpc_solve_s`` is the median over the runs of each run's median solve time
(one ``predict``: the snapshot, ``iterations`` batched rollouts of K sequences over H cycles, the update), and
``mpc_rollouts_per_s`` the median rate of K-sequence rollouts (K × iterations per solve) over the timed solves. The
real-time budget is one fin cycle per solve (``cycle_s``). Timing lives here, never in tests.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from baselines.mpc import MPCConfig, make_mpc_policy

__all__ = ["MPC_BENCH_TASKS", "bench_mpc", "bench_mpc_task"]

MPC_BENCH_TASKS = (
    "FinUUV-Straight-v0",
    "FinUUV-Turn-v0",
    "FinUUV-Climb-v0",
    "FinUUV-Hover-v0",
    "FinUUV-Waypoint-v0",
)


def bench_mpc_task(
    env_id: str, variant: str = "mpc-oracle", solves: int = 8, repeats: int = 3, **settings: Any
) -> dict[str, float]:
    """One task's ``mpc_solve_s``, ``mpc_rollouts_per_s``, ``mpc_fin_cycles_per_s`` (medians) and ``cycle_s``.

    Also the planner's ``samples``, ``horizon`` and ``iterations`` (the task's budget, ``MPCConfig.for_env``).
    """
    import fin_env  # noqa: F401  (registers the IDs)

    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    policy = make_mpc_policy(variant, env, **settings)
    config = policy.config
    policy.predict(obs[None], episode_start=np.array([True]))  # compile, warm caches and threads
    medians, rates = [], []
    for _ in range(repeats):
        times = []
        for _ in range(solves):
            t0 = time.perf_counter()
            action, _ = policy.predict(obs[None])
            times.append(time.perf_counter() - t0)
            obs, _, terminated, truncated, _ = env.step(action[0])
            if terminated or truncated:
                obs, _ = env.reset()
        medians.append(statistics.median(times))
        rates.append(solves * config.samples * config.iterations / sum(times))
    env.close()
    rollouts = statistics.median(rates)
    return {
        "mpc_solve_s": statistics.median(medians),
        "mpc_rollouts_per_s": rollouts,
        "mpc_fin_cycles_per_s": rollouts * config.horizon,
        "cycle_s": float(policy.model.cycle_s),
        "samples": config.samples,
        "horizon": config.horizon,
        "iterations": config.iterations,
    }


def bench_mpc(
    env_id: str = "FinUUV-Straight-v0",
    tasks: Sequence[str] = MPC_BENCH_TASKS,
    variant: str = "mpc-oracle",
    solves: int = 8,
    repeats: int = 3,
    progress: Callable[[str], None] | None = None,
    **settings: Any,
) -> dict[str, Any]:
    """The ``fin-env bench --mpc --json`` figures: ``env_id``'s at the top level, every task's under ``by_task``.

    Returns:
        ``mpc_solve_s`` (median wall seconds per solve), ``mpc_rollouts_per_s``, ``mpc_fin_cycles_per_s``,
        ``cycle_s``, ``within_cycle`` (the solve fits in one fin cycle), ``samples``, ``horizon``, ``iterations``,
        ``variant``, ``solves``, ``repeats`` and ``by_task`` (the four figures of every task).
    """
    say = progress or (lambda _: None)
    MPCConfig.from_kwargs("bench --mpc", **settings)  # refuse bad settings before any task runs
    names = list(dict.fromkeys([env_id, *tasks]))
    by_task = {}
    for name in names:
        say(f"{variant} on {name}")
        by_task[name] = bench_mpc_task(name, variant, solves, repeats, **settings)
    head = by_task[env_id]
    return {
        "env_id": env_id,
        **head,
        "within_cycle": head["mpc_solve_s"] <= head["cycle_s"],
        "samples": head["samples"],
        "horizon": head["horizon"],
        "iterations": head["iterations"],
        "variant": variant,
        "solves": solves,
        "repeats": repeats,
        "by_task": by_task,
    }
