"""Speed measurements behind ``fin-env bench``: medians of repeated timed runs, never asserted in tests.

``bench_envs`` is what ``fin-env bench --json`` reports, all in one process and one run, so every figure can be read
against the reference measured beside it: Gymnasium's Pendulum-v1 (``gym.make``, default wrappers), the single
FinUUV env through ``gym.make`` (default wrappers, filterpy EKF in the loop), the native vector env at several sizes,
and SB3 PPO training on Pendulum-v1 (``make_vec_env``, ``DummyVecEnv``) and on the FinUUV env (the native vector env
through its SB3 adapter) with the same ``n_envs`` and PPO settings. Actions are drawn once, up front, from a seeded
generator, so drawing them is not timed.

``bench_runs`` repeats that in separate processes (``fin-env bench --runs N``) and reports each run and the median
of every figure over the runs, with the issue's speed targets (``TARGETS``) judged on those medians.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from fin_env.config import VehicleConfig
from fin_env.dynamics.batch import BatchPlant
from fin_env.dynamics.plant import Plant

__all__ = [
    "BATCH_SIZES",
    "PPO_N_ENVS",
    "PPO_STEPS",
    "TARGETS",
    "bench_runs",
    "bench_batch_plant",
    "bench_envs",
    "bench_plant",
    "bench_ppo",
    "bench_single_env",
    "bench_vector_env",
    "bench_vector_paired",
    "median_of_runs",
    "median_rate",
]

BATCH_SIZES = (1, 64, 1024)
PPO_STEPS = 8192
PPO_N_ENVS = 8
# the speed targets, judged on the medians of several runs: key (``vector_steps_per_s`` at 1 024 as
# ``vector_steps_per_s.1024``) → least value
TARGETS = {
    "single_steps_per_s": 10_000.0,
    "sim_seconds_per_wall_second": 4_000.0,
    "vector_steps_per_s.1024": 200_000.0,
    "ppo_fin_over_pendulum": 0.9,
}


def median_rate(run: Callable[[], int], repeats: int = 5) -> float:
    """Median over ``repeats`` of (items processed by ``run()``) / (wall seconds it took)."""
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        n = run()
        rates.append(n / (time.perf_counter() - t0))
    return statistics.median(rates)


def bench_batch_plant(vehicle: VehicleConfig, n_vehicles: int, cycles: int = 2000, repeats: int = 5) -> float:
    """Vehicle fin cycles per second of a ``BatchPlant`` of ``n_vehicles`` (N × batch steps / s), after warm-up.

    Each timed run takes about ``cycles`` vehicle cycles (at least three batch steps).
    """
    plant = BatchPlant(vehicle, n_vehicles)
    shape = (n_vehicles, plant.n_fins)
    thrust, lift, bias, eta = np.ones(shape), np.full(shape, 0.2), np.zeros(shape), np.ones(shape)
    plant.step_cycle(thrust, lift, bias, eta)  # compile / warm caches and threads
    steps = max(3, -(-cycles // n_vehicles))

    def run() -> int:
        plant.reset()
        for _ in range(steps):
            plant.step_cycle(thrust, lift, bias, eta)
        return steps * n_vehicles

    return median_rate(run, repeats)


def bench_plant(vehicle: VehicleConfig, cycles: int = 2000, repeats: int = 5) -> dict[str, float | dict[str, float]]:
    """Fin cycles per second of the plant alone (command table + one cycle of RK4 substeps), after warm-up.

    Returns:
        ``fin_cycles_per_s`` of one ``Plant``, ``substeps_per_cycle``, ``sim_seconds_per_wall_second``, and
        ``batch_fin_cycles_per_s``: vehicle cycles per second of a ``BatchPlant``, keyed by N (``BATCH_SIZES``).
    """
    plant = Plant(vehicle)
    thrust = np.ones(plant.n_fins)
    lift = np.full(plant.n_fins, 0.2)
    bias = np.zeros(plant.n_fins)
    eta = np.ones(plant.n_fins)
    plant.step_cycle(thrust, lift, bias, eta)  # compile / warm caches

    def run() -> int:
        plant.reset()
        for _ in range(cycles):
            plant.step_cycle(thrust, lift, bias, eta)
        return cycles

    rate = median_rate(run, repeats)
    return {
        "fin_cycles_per_s": rate,
        "substeps_per_cycle": float(plant.n_sub),
        "sim_seconds_per_wall_second": rate * plant.cycle_s,
        "batch_fin_cycles_per_s": {str(n): bench_batch_plant(vehicle, n, cycles, repeats) for n in BATCH_SIZES},
    }


def _actions(space: Any, n: int, seed: int = 0) -> np.ndarray:
    """``n`` uniformly random actions of a Box space (float32), drawn before timing."""
    rng = np.random.default_rng(seed)
    return rng.uniform(space.low, space.high, size=(n, *space.shape)).astype(np.float32)


def _single_env_run(env_id: str, steps: int, **kwargs: Any) -> tuple[Callable[[], int], Callable[[], None]]:
    """A timed run of ``steps`` steps of ``gym.make(env_id)`` under random actions, and the env's ``close``.

    The seeded first reset and a few warm-up steps happen here, before any timing; a run resets at episode ends
    (timed, as in training).
    """
    import gymnasium as gym

    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    actions = _actions(env.action_space, steps)
    for a in actions[:50]:  # compile / warm caches
        env.step(a)
    env.reset(seed=1)

    def run() -> int:
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        return steps

    return run, env.close


def _vector_env_run(env_id: str, num_envs: int, env_steps: int) -> tuple[Callable[[], int], Callable[[], None]]:
    """A timed run of ``gym.make_vec(env_id, num_envs)``, and the env's ``close``.

    A run takes about ``env_steps`` env-steps and at least two episodes (so autoresets are timed, as in training);
    the seeded first reset happens here.
    """
    import gymnasium as gym

    venv = gym.make_vec(env_id, num_envs=num_envs)
    venv.reset(seed=0)
    episode = int(getattr(venv.unwrapped, "max_episode_steps", 0) or gym.spec(env_id).max_episode_steps or 100)
    n_steps = max(2 * episode + 10, -(-env_steps // num_envs))
    actions = _actions(venv.action_space, n_steps)
    for a in actions[:3]:
        venv.step(a)
    venv.reset(seed=1)

    def run() -> int:
        for a in actions:
            venv.step(a)
        return n_steps * num_envs

    return run, venv.close


def bench_single_env(env_id: str, steps: int = 3000, repeats: int = 3, **kwargs: Any) -> float:
    """Steps per second of ``gym.make(env_id)`` (default wrappers) under random actions (median of ``repeats``)."""
    run, close = _single_env_run(env_id, steps, **kwargs)
    rate = median_rate(run, repeats)
    close()
    return rate


def bench_vector_env(env_id: str, num_envs: int, env_steps: int = 20_000, repeats: int = 3) -> float:
    """Env-steps per second (num_envs × vector steps / s) of ``gym.make_vec(env_id, num_envs)`` (median of runs)."""
    run, close = _vector_env_run(env_id, num_envs, env_steps)
    rate = median_rate(run, repeats)
    close()
    return rate


def bench_vector_paired(
    env_id: str, num_envs: int, rounds: int = 7, env_steps: int = 20_000, pendulum_steps: int = 5000
) -> list[dict[str, float]]:
    """Rounds of one Pendulum-v1 run then one vector-env run, both envs built once: each round's two rates.

    A round's two runs are a fraction of a second apart, so a slow spell of the machine moves both alike and the
    round's ratio (vector over Pendulum) varies less than the ratio of two figures timed minutes apart.
    """
    pendulum, close_pendulum = _single_env_run("Pendulum-v1", pendulum_steps)
    vector, close_vector = _vector_env_run(env_id, num_envs, env_steps)
    out = []
    for _ in range(rounds):
        p, v = median_rate(pendulum, 1), median_rate(vector, 1)
        out.append({"pendulum": p, "vector": v})
    close_pendulum()
    close_vector()
    return out


def bench_ppo(
    make_envs: dict[str, Callable[[], Any]], steps: int = PPO_STEPS, repeats: int = 3
) -> dict[str, float | list[float]]:
    """Environment steps per second of SB3 PPO ``learn(steps)`` on each env of ``make_envs``, median of ``repeats``.

    Also ``<name>_runs``: every timed run's rate, in run order (run i of each env belongs to round i).

    Rollouts of 1024 steps (``n_steps`` × n_envs), batch 256, CPU, one torch thread. Each env gets a warm-up run,
    then the timed runs alternate between the envs (A, B, A, B, ...), each on a fresh model, so a slow spell of the
    machine hits every env alike.
    """
    import torch
    from stable_baselines3 import PPO

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    envs = {name: make() for name, make in make_envs.items()}
    rates: dict[str, list[float]] = {name: [] for name in envs}
    try:

        def model(env: Any) -> Any:
            return PPO("MlpPolicy", env, n_steps=max(1, 1024 // env.num_envs), batch_size=256, seed=0, device="cpu")

        for env in envs.values():
            model(env).learn(1024)
        for _ in range(repeats):
            for name, env in envs.items():
                t0 = time.perf_counter()
                model(env).learn(steps)
                rates[name].append(steps / (time.perf_counter() - t0))
    finally:
        torch.set_num_threads(threads)
        for env in envs.values():
            env.close()
    result: dict[str, float | list[float]] = {name: statistics.median(values) for name, values in rates.items()}
    result.update({f"{name}_runs": values for name, values in rates.items()})
    return result


def bench_envs(
    env_id: str = "FinUUV-Straight-v0",
    vector_sizes: tuple[int, ...] = BATCH_SIZES,
    ppo_n_envs: int = PPO_N_ENVS,
    repeats: int = 3,
    progress: Callable[[str], None] | None = None,
    ppo_steps: int = PPO_STEPS,
    single_steps: int = 3000,
    vector_env_steps: int = 20_000,
) -> dict[str, Any]:
    """The ``fin-env bench --json`` figures (see the module docstring), measured in this order in one process.

    Returns:
        ``pendulum_steps_per_s``, ``single_steps_per_s``, ``vector_steps_per_s`` (keyed by num_envs),
        ``ppo_pendulum_steps_per_s``, ``ppo_fin_steps_per_s``, ``ppo_fin_over_pendulum`` (ratio of the medians),
        ``ppo_fin_over_pendulum_paired`` (median over rounds of the ratio of a round's two runs, which a slow
        spell of the machine shifts less), ``ppo_rounds`` (every round's two rates), ``vector_over_pendulum_paired``
        (keyed by the largest num_envs: the median over ``vector_rounds`` of a Pendulum run and a vector-env run
        alternated, ``bench_vector_paired``), ``single_over_pendulum``,
        ``sim_seconds_per_wall_second`` (single env), ``vector_sim_seconds_per_wall_second``, ``cycle_s``,
        ``ppo_n_envs``, ``ppo_steps``, ``repeats``.
    """
    from stable_baselines3.common.env_util import make_vec_env

    import fin_env  # noqa: F401  (registers the IDs)
    from fin_env.envs.sb3 import make_sb3_vec_env

    say = progress or (lambda _: None)
    result: dict[str, Any] = {"env_id": env_id, "repeats": repeats}
    say("Pendulum-v1, gym.make")
    result["pendulum_steps_per_s"] = bench_single_env("Pendulum-v1", steps=max(single_steps, 5000), repeats=repeats)
    say(f"{env_id}, gym.make (filterpy EKF)")
    result["single_steps_per_s"] = bench_single_env(env_id, steps=single_steps, repeats=repeats)
    vector: dict[str, float] = {}
    for n in vector_sizes:
        say(f"{env_id}, native vector env, num_envs = {n}")
        vector[str(n)] = bench_vector_env(env_id, n, env_steps=vector_env_steps, repeats=repeats)
    result["vector_steps_per_s"] = vector
    if vector_sizes:
        largest = max(vector_sizes)
        say(f"Pendulum-v1 and the native vector env at {largest}, alternating")
        pairs = bench_vector_paired(env_id, largest, max(3, 2 * repeats + 1), vector_env_steps, max(single_steps, 5000))
        result["vector_rounds"] = pairs
        result["vector_over_pendulum_paired"] = {
            str(largest): statistics.median(r["vector"] / r["pendulum"] for r in pairs)
        }
    say(f"PPO on Pendulum-v1 and on {env_id} (native vector env), n_envs = {ppo_n_envs}, alternating")
    ppo = bench_ppo(
        {
            "pendulum": lambda: make_vec_env("Pendulum-v1", n_envs=ppo_n_envs, seed=0),
            "fin": lambda: make_sb3_vec_env(env_id, ppo_n_envs, seed=0),
        },
        steps=ppo_steps,
        repeats=repeats,
    )
    result["ppo_pendulum_steps_per_s"], result["ppo_fin_steps_per_s"] = ppo["pendulum"], ppo["fin"]
    rounds = list(zip(ppo["pendulum_runs"], ppo["fin_runs"], strict=True))  # type: ignore[arg-type]
    result["ppo_rounds"] = [{"pendulum": p, "fin": f} for p, f in rounds]
    result["ppo_fin_over_pendulum_paired"] = statistics.median(f / p for p, f in rounds)
    cycle_s = _cycle_s(env_id)
    result["cycle_s"] = cycle_s
    result["sim_seconds_per_wall_second"] = result["single_steps_per_s"] * cycle_s
    result["vector_sim_seconds_per_wall_second"] = {n: r * cycle_s for n, r in vector.items()}
    result["single_over_pendulum"] = result["single_steps_per_s"] / result["pendulum_steps_per_s"]
    result["ppo_fin_over_pendulum"] = result["ppo_fin_steps_per_s"] / result["ppo_pendulum_steps_per_s"]
    result["ppo_n_envs"], result["ppo_steps"] = ppo_n_envs, ppo_steps
    return result


def _cycle_s(env_id: str) -> float:
    import gymnasium as gym

    env = gym.make(env_id)
    cycle = float(env.unwrapped.plant.cycle_s)  # type: ignore[attr-defined]
    env.close()
    return cycle


def median_of_runs(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """One result with every numeric figure of ``runs`` (``bench_envs`` results) replaced by its median.

    ``vector_steps_per_s`` and ``vector_sim_seconds_per_wall_second`` are medians per size; a ratio is the median of
    the runs' ratios (not the ratio of medians); non-numeric and per-round entries (``ppo_rounds``, ``vector_rounds``)
    are dropped.
    Adds ``runs`` (every run, in order), ``n_runs`` and ``targets``: for each ``TARGETS`` key, the median, the target
    and whether the median meets it (keys missing from the runs, e.g. a vector size not timed, are left out).
    """
    if not runs:
        raise ValueError("median_of_runs needs at least one run")
    result: dict[str, Any] = {}
    for key, first in runs[0].items():
        if isinstance(first, bool) or key == "ppo_rounds":
            continue
        if isinstance(first, int | float):
            result[key] = statistics.median(float(r[key]) for r in runs)
        elif isinstance(first, dict) and all(isinstance(v, int | float) for v in first.values()):
            result[key] = {k: statistics.median(float(r[key][k]) for r in runs) for k in first}
        elif isinstance(first, str):
            result[key] = first
    for key in ("repeats", "ppo_n_envs", "ppo_steps"):
        if key in result:
            result[key] = int(result[key])
    targets: dict[str, Any] = {}
    for key, least in TARGETS.items():
        name, _, size = key.partition(".")
        value = result.get(name)
        if size and isinstance(value, dict):
            value = value.get(size)
        if isinstance(value, float):
            targets[key] = {"median": value, "target": least, "met": value >= least}
    result.update({"n_runs": len(runs), "targets": targets, "runs": runs})
    return result


def bench_runs(n_runs: int, bench_args: list[str], progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """``n_runs`` runs of ``fin-env bench --json <bench_args>``, each in a fresh process, and their medians.

    Separate processes, as the targets' "medians of 3 runs" mean: no run inherits another's warm caches, loaded
    kernels or heap. Returns ``median_of_runs`` of their results.

    Raises:
        RuntimeError: if a run fails (its standard error is in the message).
    """
    say = progress or (lambda _: None)
    command = [sys.executable, "-c", "from fin_env.cli import main; raise SystemExit(main())", "bench", "--json"]
    runs = []
    for i in range(n_runs):
        say(f"run {i + 1} of {n_runs}")
        done = subprocess.run([*command, *bench_args], capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise RuntimeError(f"bench run {i + 1} of {n_runs} failed ({done.returncode}): {done.stderr.strip()}")
        runs.append(json.loads(done.stdout))
    return median_of_runs(runs)
