"""``fin-env bench --against TREE``: this tree's envs and another source tree's, timed in tight alternation.

A speed change is judged against the tree before it, on a machine whose speed drifts by tens of percent within
minutes. ``bench_against`` starts one worker interpreter per tree (``PYTHONPATH`` = the tree, so each imports its own
``fin_env``), each builds the same envs once (the native vector env, the single env through ``gym.make``,
Gymnasium's Pendulum-v1, and SB3 PPO on Pendulum-v1 and on the env, as ``fin-env bench`` trains them), and then times
them in blocks of about a second or less, the two trees alternating and their order swapped at every pair. A slow
spell of the machine then falls on both trees' blocks of a pair alike, and the median over the pairs of each pair's
ratio (this tree's rate over the other's) is the figure. Each tree's rate is also reported over its own Pendulum
blocks, as ``fin-env bench`` reports it.

The workers use public APIs only (``gymnasium.make``, ``gymnasium.make_vec``, the registered IDs,
``fin_env.envs.sb3.make_sb3_vec_env``), so any earlier tree of fin-env can be the other side; they keep each tree's
own numba cache (``fin_env/__pycache__/numba`` of the tree, or ``$NUMBA_CACHE_DIR``) and warm up before the first
timed block.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np

__all__ = ["bench_against", "check_tree", "median_ci95", "session_pairs"]

_WORKER = """
import sys, time
import numpy as np, gymnasium as gym
import fin_env  # noqa: F401  (registers the IDs)
env_id, num_envs = sys.argv[1], int(sys.argv[2])
rng = np.random.default_rng(0)
venv = gym.make_vec(env_id, num_envs=num_envs)
venv.reset(seed=0)
vector_actions = rng.uniform(-1, 1, (400, *venv.action_space.shape)).astype(np.float32)
single = gym.make(env_id)
single.reset(seed=0)
single_actions = rng.uniform(-1, 1, (4000, *single.action_space.shape)).astype(np.float32)
pendulum = gym.make("Pendulum-v1")
pendulum.reset(seed=0)
pendulum_actions = rng.uniform(-2, 2, (4000, 1)).astype(np.float32)
at = {"vector": 0, "single": 0, "pendulum": 0}

def vector(k):
    for _ in range(k):
        venv.step(vector_actions[at["vector"] % 400])
        at["vector"] += 1

def one_env(env, actions, name):
    def run(k):
        for _ in range(k):
            _, _, terminated, truncated, _ = env.step(actions[at[name] % 4000])
            at[name] += 1
            if terminated or truncated:
                env.reset()
    return run

runs = {"vector": vector, "single": one_env(single, single_actions, "single"),
        "pendulum": one_env(pendulum, pendulum_actions, "pendulum")}
warm_up = [("vector", 60), ("single", 300), ("pendulum", 2000)]  # compiles, caches, autoresets
ppo_n_envs = int(sys.argv[3])
if ppo_n_envs:  # PPO on each env as fin-env bench times it, one model each, learning on from block to block
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from fin_env.envs.sb3 import make_sb3_vec_env
    torch.set_num_threads(1)

    rollout = min(1024, int(sys.argv[4]))  # fin-env bench's 1 024 (a test's tiny block: its own size)

    def learner(env):
        n_steps = max(1, rollout // env.num_envs)
        model = PPO("MlpPolicy", env, n_steps=n_steps, batch_size=min(256, n_steps * env.num_envs), seed=0,
                    device="cpu")
        return lambda k: model.learn(k, reset_num_timesteps=False)

    runs["ppo_pendulum"] = learner(make_vec_env("Pendulum-v1", n_envs=ppo_n_envs, seed=0))
    runs["ppo_fin"] = learner(make_sb3_vec_env(env_id, ppo_n_envs, seed=0))
    warm_up += [("ppo_pendulum", rollout), ("ppo_fin", rollout)]
for name, k in warm_up:
    runs[name](k)
print("ready", fin_env.__file__, flush=True)
for line in sys.stdin:
    name, k = line.split()
    t0 = time.perf_counter()
    runs[name](int(k))
    print(time.perf_counter() - t0, flush=True)
"""


def session_pairs(pairs: int, sessions: int) -> list[int]:
    """How many of ``pairs`` each of ``sessions`` runs: as even as they divide, the first sessions one more."""
    return [pairs // sessions + (session < pairs % sessions) for session in range(sessions)]


def median_ci95(values: list[float], resamples: int = 2000, seed: int = 0) -> list[float]:
    """Percentile bootstrap 95 % interval of the median of ``values`` (the pairs resampled, seeded: reproducible)."""
    data = np.asarray(values, dtype=float)
    rng = np.random.default_rng(seed)
    medians = np.median(data[rng.integers(0, data.size, (resamples, data.size))], axis=1)
    low, high = np.percentile(medians, [2.5, 97.5])
    return [float(low), float(high)]


def check_tree(tree: str | os.PathLike[str]) -> Path:
    """The source tree ``tree`` resolved; ``ValueError`` naming it unless it holds a ``fin_env`` package."""
    path = Path(tree).expanduser().resolve()
    if not (path / "fin_env" / "__init__.py").is_file():
        raise ValueError(f"--against: {str(tree)!r} is not a fin-env source tree (no fin_env/__init__.py in it)")
    return path


class _Worker:
    """One tree's worker interpreter: ``time(name, k)`` runs k steps of env ``name`` there and returns seconds."""

    def __init__(self, tree: Path, env_id: str, num_envs: int, ppo_n_envs: int, ppo_steps: int) -> None:
        path = os.pathsep.join(p for p in (str(tree), os.environ.get("PYTHONPATH")) if p)
        self.tree = tree
        self._stderr = tempfile.TemporaryFile(mode="w+")  # a file, not a pipe: a pipe nobody reads can fill and block
        self._proc = subprocess.Popen(
            [sys.executable, "-c", _WORKER, env_id, str(num_envs), str(ppo_n_envs), str(ppo_steps)],
            cwd=tree,
            env=dict(os.environ, PYTHONPATH=path),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            text=True,
        )

    def _pipes(self) -> tuple[IO[str], IO[str]]:
        assert self._proc.stdin is not None and self._proc.stdout is not None
        return self._proc.stdin, self._proc.stdout

    def _line(self) -> str:
        line = self._pipes()[1].readline()
        if not line:  # end of file: the worker exited (or closed its output), its errors are all written
            self._proc.kill()
            self._proc.wait()
            self._stderr.seek(0)
            stderr = self._stderr.read()
            raise RuntimeError(f"the bench worker of {self.tree} stopped: {stderr.strip()[-2000:]}")
        return line.strip()

    def ready(self) -> None:
        """Wait for the worker's warm-up; ``RuntimeError`` if it imported another tree's ``fin_env``."""
        word, _, imported = self._line().partition(" ")
        if word != "ready":
            raise RuntimeError(f"the bench worker of {self.tree} said {word!r} instead of 'ready'")
        if not Path(imported).resolve().is_relative_to(self.tree):
            raise RuntimeError(f"the bench worker of {self.tree} imported fin_env from {imported}, not from that tree")

    def time(self, name: str, k: int) -> float:
        stdin = self._pipes()[0]
        stdin.write(f"{name} {k}\n")
        stdin.flush()
        return float(self._line())

    def close(self) -> None:
        if self._proc.stdin:
            self._proc.stdin.close()
        try:
            self._proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        self._stderr.close()


def bench_against(
    tree: str | os.PathLike[str],
    env_id: str = "FinUUV-Straight-v0",
    num_envs: int = 1024,
    pairs: int = 60,
    sessions: int = 4,
    vector_steps: int = 50,
    single_steps: int = 1000,
    pendulum_steps: int = 4000,
    ppo_steps: int = 1024,
    ppo_n_envs: int = 8,
    this_tree: str | os.PathLike[str] | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Time this tree's envs against ``tree``'s in ``pairs`` alternated pairs of blocks (see the module docstring).

    A block is ``vector_steps`` steps of the ``num_envs``-env vector env, ``single_steps`` of the single env,
    ``pendulum_steps`` of Pendulum-v1, or ``ppo_steps`` of SB3 PPO learning on Pendulum-v1 (``make_vec_env``) and on
    the env (``make_sb3_vec_env``), ``ppo_n_envs`` envs each, as ``fin-env bench`` trains (rollouts of
    min(1 024, ``ppo_steps``) steps, batch 256 or the rollout, one torch thread, one model per env learning on from
    block to block; ``ppo_n_envs=0`` leaves PPO out). A pair is one block of each in each tree, the trees' order
    swapped at every pair. The pairs are split over ``sessions`` successive pairs of fresh worker interpreters, so
    that no one process's speed for its whole life (its memory layout, its cores) decides: one session of 30 pairs of
    the same tree against itself gave 1.078 (pair ratios 0.77–1.82 on the 2-core VM), hence the interval.

    Returns:
        ``against`` and ``tree`` (the two source trees), ``env_id``, ``num_envs``, ``pairs``, ``sessions``,
        ``blocks``; ``vector_ratio``, ``single_ratio`` and ``ppo_ratio`` (PPO on the env): the median over the pairs
        of this tree's rate over the other's (above 1: this tree is faster), with ``*_ratio_ci95``
        (``median_ci95``); ``vector_over_pendulum``, ``single_over_pendulum`` and ``ppo_over_pendulum`` (PPO on the
        env over PPO on Pendulum-v1): ``{"tree": …, "against": …}``, each tree's median over the pairs of the ratio
        of its two blocks' rates (env-steps per second; the vector env's counts every sub-env);
        ``vector_ms_per_step`` and ``single_us_per_step`` of each tree (medians); ``vector_ratios``,
        ``single_ratios`` (and ``ppo_ratios``): every pair's ratio, in order.

    Raises:
        ValueError: ``tree`` is not a fin-env source tree, or a count is below 1 (``ppo_n_envs``: below 0).
        RuntimeError: a worker failed (its standard error is in the message).
    """
    counts = {"pairs": pairs, "sessions": sessions, "num_envs": num_envs, "vector_steps": vector_steps,
              "single_steps": single_steps, "pendulum_steps": pendulum_steps, "ppo_steps": ppo_steps}  # fmt: skip
    for name, value in counts.items():
        if value < 1:
            raise ValueError(f"{name} must be at least 1, got {value}")
    if sessions > pairs:
        raise ValueError(f"sessions must be at most pairs ({pairs}), got {sessions}")
    if ppo_n_envs < 0:
        raise ValueError(f"ppo_n_envs must be at least 0 (0: no PPO blocks), got {ppo_n_envs}")
    against = check_tree(tree)
    here = check_tree(this_tree if this_tree is not None else Path(__file__).resolve().parent.parent)
    say = progress or (lambda _: None)
    blocks = {"vector": vector_steps, "single": single_steps, "pendulum": pendulum_steps}
    if ppo_n_envs:
        blocks.update(ppo_pendulum=ppo_steps, ppo_fin=ppo_steps)
    sides = {"tree": here, "against": against}
    seconds: dict[str, dict[str, list[float]]] = {side: {env: [] for env in blocks} for side in sides}
    pair = 0
    for session, n_pairs in enumerate(session_pairs(pairs, sessions)):  # fresh workers: no one process decides
        say(f"session {session + 1} of {sessions}: a worker in {here} and one in {against} ({n_pairs} pairs)")
        workers = {side: _Worker(path, env_id, num_envs, ppo_n_envs, ppo_steps) for side, path in sides.items()}
        try:
            for worker in workers.values():
                worker.ready()
            for _ in range(n_pairs):
                order = ("tree", "against") if pair % 2 == 0 else ("against", "tree")
                for side in order:
                    for env, k in blocks.items():
                        seconds[side][env].append(workers[side].time(env, k))
                pair += 1
        finally:
            for worker in workers.values():
                worker.close()
    steps = dict(blocks, vector=vector_steps * num_envs)

    def ratios(env: str) -> list[float]:  # this tree's rate over the other's, pair by pair
        return [a / t for t, a in zip(seconds["tree"][env], seconds["against"][env], strict=True)]

    def over(side: str, env: str, reference: str) -> float:  # median over the pairs of env's rate over reference's
        own = seconds[side]
        rates = zip(own[env], own[reference], strict=True)
        return statistics.median((steps[env] / t) / (steps[reference] / r) for t, r in rates)

    def per_step(side: str, env: str) -> float:  # the median block's seconds per (vector) step
        return statistics.median(seconds[side][env]) / blocks[env]

    result: dict[str, Any] = {
        "tree": str(here),
        "against": str(against),
        "env_id": env_id,
        "num_envs": num_envs,
        "pairs": pairs,
        "sessions": sessions,
        "blocks": blocks,
    }
    compared = {"vector": "pendulum", "single": "pendulum"}
    if ppo_n_envs:
        compared["ppo"] = "ppo_pendulum"
        result["ppo_n_envs"] = ppo_n_envs
    for env, reference in compared.items():
        timed = "ppo_fin" if env == "ppo" else env
        pair_ratios = ratios(timed)
        result[f"{env}_ratio"] = statistics.median(pair_ratios)
        result[f"{env}_ratio_ci95"] = median_ci95(pair_ratios)
        result[f"{env}_over_pendulum"] = {side: over(side, timed, reference) for side in sides}
        result[f"{env}_ratios"] = pair_ratios
    result["vector_ms_per_step"] = {side: 1e3 * per_step(side, "vector") for side in sides}
    result["single_us_per_step"] = {side: 1e6 * per_step(side, "single") for side in sides}
    return result
