"""``fin-env compile``: compile the kernels the common paths use, ahead of time, into the installed package.

numba compiles a function when it is first called with a new signature; from nothing that is about two minutes of
machine time before the first vector step (``fin-env bench --cold --no-prebuilt``). ``prebuild`` pays it once, at
install time (``make install`` runs it): it flies the paths a user meets first, in fresh interpreters with an empty,
private numba cache, and keeps the machine code they wrote as ``fin_env/_prebuilt/<source hash>``. Every later
process of the same tree seeds its own cache from there (``fin_env._cache.seed_from_prebuilt``) and loads instead of
compiling.

The paths (``WORKLOADS``, each run in its own interpreter, two at a time):

- ``envs``: every registered task, single env: ``make``, ``reset``, ``step`` with float32 and float64 actions, and
  one episode of the membership controller through ``fin-env evaluate``'s code (SB3's ``evaluate_policy``);
- ``vector``: the native vector env of every task that has one, with 8 and 256 envs (the serial and the threaded
  kernels), ``reset`` and steps across an episode's end;
- ``paper``: the paper's acceptance table (``agents.paper.paper_table``: maneuvers, the EKF run, thrust and drag);
- ``mpc``: one solve of the model-predictive reference (``mpc`` and ``mpc-oracle``) on every task;
- ``plant``: the batched plant (``BatchPlant.step_cycle``) of both vehicles at 1, 3, 35 and 256 vehicles, and the
  plant's derivative at any time and one RK4 cycle of a raw state (``integrate.state_derivative``,
  ``integrate.integrate_cycle``: what an integrator other than the plant's own calls).

What they do not reach (a degradation kind's rarer branch, a user's own vehicle) still compiles on first use,
into the user's cache, as before.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from fin_env import _cache

__all__ = ["WORKLOADS", "prebuild"]

_ENVS = """
import gymnasium as gym
import numpy as np
import fin_env
from fin_env.envs import ENV_IDS
from agents.evaluation import evaluate
for env_id in ENV_IDS:
    env = gym.make(env_id)
    env.reset(seed=0)
    for dtype in (np.float32, np.float64):
        env.step(np.zeros(env.action_space.shape, dtype=dtype))
    env.close()
    evaluate("membership", env_id, episodes=1)
"""

_VECTOR = """
import gymnasium as gym
import numpy as np
import fin_env
from fin_env.envs import ENV_IDS
for env_id in ENV_IDS:
    if gym.spec(env_id).vector_entry_point is None:
        continue
    for n in (8, 256):
        venv = gym.make_vec(env_id, num_envs=n)
        venv.reset(seed=0)
        for _ in range(80):  # past every task's episode end (75 cycles at most): the autoreset path too
            venv.step(np.zeros(venv.action_space.shape, dtype=np.float32))
        venv.close()
# one env (the fused step's block of one lane) and the truth observation (the fused step with other groups' types;
# its kernels dispatch on the task code at run time: one task compiles them)
for n, kwargs in ((1, {}), (3, {"obs_mode": "truth"})):
    venv = gym.make_vec(ENV_IDS[0], num_envs=n, **kwargs)
    venv.reset(seed=0)
    for _ in range(80):
        venv.step(np.zeros(venv.action_space.shape, dtype=np.float32))
    venv.close()
"""

_MPC = """
import gymnasium as gym
import fin_env
from fin_env.envs import ENV_IDS
from agents.evaluation import load_policy
for env_id in ENV_IDS:
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    for name in ("mpc", "mpc-oracle"):
        action, _ = load_policy(name, env).predict(obs, deterministic=True)
        obs, *_ = env.step(action)
"""

_PLANT = """
import numpy as np
from fin_env.config import load_vehicle
from fin_env.dynamics.batch import BatchPlant
from fin_env.dynamics.integrate import integrate_cycle, state_derivative
from fin_env.dynamics.plant import Plant
for name in ("two_fin", "four_fin"):
    vehicle = load_vehicle(name)
    nf = Plant(vehicle).n_fins
    for n in (1, 3, 35, 256):  # one lane, a narrow lane block, wide and narrow blocks, many blocks
        batch = BatchPlant(vehicle, n)
        batch.reset()
        ones = np.ones((n, nf))
        batch.step_cycle(ones, 0.2 * ones, 0.0 * ones, ones)
    # the derivative at any time and one RK4 cycle of a raw state: for integrators other than the plant's own
    plant = Plant(vehicle)
    x, scratch = plant.state.copy(), np.empty(plant.table.shape[3])
    state_derivative(x, 0.1 * plant.cycle_s, plant.params, plant.table, plant.library.speed_grid, scratch, 0 * x)
    record = np.zeros((2, plant.n_sub, x.shape[0]))
    integrate_cycle(x, plant.params, plant.table, plant.library.speed_grid, plant.n_sub, record[0], record[1])
"""

_PAPER = """
from agents.paper import paper_table
paper_table(seed=0)
"""

WORKLOADS: dict[str, str] = {"envs": _ENVS, "vector": _VECTOR, "paper": _PAPER, "mpc": _MPC, "plant": _PLANT}


def _run(name: str, script: str, cache: Path) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), FIN_ENV_PREBUILT="0")
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"fin-env compile: the {name!r} workload failed ({done.returncode}): {done.stderr[-2000:]}")
    return time.perf_counter() - start


def prebuild(
    jobs: int = 2,
    progress: Callable[[str], None] | None = None,
    workloads: dict[str, str] | None = None,
    root: Path | None = None,
) -> dict[str, Any]:
    """Compile the ``WORKLOADS`` into ``fin_env._cache.prebuilt_dir()``, replacing what was prebuilt before.

    Args:
        jobs: workloads run at once (each in its own interpreter; they share one private cache).
        progress: called with a line as each workload finishes.
        workloads: name → Python script to run instead of ``WORKLOADS``.
        root: where the source-hash folders go instead of ``fin_env._cache.PREBUILT_ROOT`` (what was there is
            replaced: every other folder in it is removed).

    Returns:
        ``prebuilt_dir``, ``source_hash``, ``functions`` (index files written), ``bytes``, ``wall_s`` and
        ``workload_s`` (seconds per workload).

    Raises:
        ValueError: if ``jobs`` < 1. RuntimeError: if a workload fails, or numba is disabled (``FIN_ENV_JIT=0``).
    """
    from fin_env._compile import JIT_ENABLED

    if jobs < 1:
        raise ValueError(f"jobs = {jobs}: must be at least 1")
    if not JIT_ENABLED:
        raise RuntimeError("fin-env compile: the JIT is off (FIN_ENV_JIT=0 or NUMBA_DISABLE_JIT=1): nothing to build")
    say = progress or (lambda _: None)
    target = _cache.prebuilt_dir() if root is None else Path(root) / _cache.prebuilt_dir().name
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="fin-env-compile-") as scratch:
        cache = Path(scratch)
        times: dict[str, float] = {}
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            chosen = WORKLOADS if workloads is None else workloads
            futures = {name: pool.submit(_run, name, script, cache) for name, script in chosen.items()}
            for name, future in futures.items():
                times[name] = future.result()
                say(f"compiled the {name} workload in {times[name]:.1f} s")
        built = cache / target.name
        if not built.is_dir():
            raise RuntimeError(f"fin-env compile: the workloads wrote no cache under {built}")
        staged = target.parent / f".{target.name}.{os.getpid()}.tmp"
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copytree(built, staged)
    for old in target.parent.iterdir():  # other trees' code (older sources) and a previous build of this one
        if old != staged:
            shutil.rmtree(old) if old.is_dir() else old.unlink()
    os.replace(staged, target)
    files = [p for p in target.rglob("*") if p.is_file()]
    return {
        "prebuilt_dir": str(target),
        "source_hash": target.name,
        "functions": sum(p.suffix == ".nbi" for p in files),
        "bytes": sum(p.stat().st_size for p in files),
        "wall_s": time.perf_counter() - start,
        "workload_s": times,
    }
