"""Cold-start measurements behind ``fin-env bench --cold``: fresh interpreters, an empty numba cache, compile times.

A new user, a CI run or a process-pool worker without numba's on-disk cache pays every compilation before the first
step. ``bench_cold`` measures that as such a user meets it: each figure is the wall time from spawning a fresh
``python`` (``sys.executable``) to the moment the script's work is done, with ``NUMBA_CACHE_DIR`` set to a new empty
temporary directory:

- ``cold_first_step_s``: import, ``gym.make("FinUUV-Straight-v0")``, ``reset(seed=0)``, one ``step``;
- ``cold_first_vector_step_s``: then, in the same process, ``gym.make_vec(..., num_envs=8)`` (the native vector env),
  ``reset`` and one ``step``: the time after the single env's first step (as the issue measured it);
- ``warm_first_step_s``, ``warm_first_vector_step_s``: the same script again, on the cache the cold run filled;
- ``cold_paper_s``: the paper's acceptance table (``agents.paper.paper_table``), from its own empty cache;
- ``pendulum_cold_s``: import Gymnasium, ``gym.make("Pendulum-v1")``, reset and one step: the reference.

The empty cache is seeded, as every new cache is, from the machine code ``fin-env compile`` built into the package at
install time (``fin_env._cache.seed_from_prebuilt``): ``prebuilt`` says whether there was any for this source tree
(``prebuilt_functions``, how many functions), so these figures are what a new process of an installed tree meets.
``prebuilt=False`` (``fin-env bench --cold --no-prebuilt``) sets ``FIN_ENV_PREBUILT=0`` instead: every function is
compiled from nothing, as on a tree without ``fin-env compile`` or after an edit of any source file.

Each is the median over ``runs`` repetitions (each with its own fresh processes and caches). ``compile_s`` lists the
compile time of every compiled function of the first-step-and-vector script (of the last run), largest first:
numba's ``numba:compile`` events, each function's time excluding the functions compiled inside it (a caller
compiles its callees as part of typing itself); ``paper_compile_s`` the same for the paper table;
``compile_signatures`` how many signatures each function compiled. Times are measured, never asserted in tests.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

__all__ = ["CompileRecorder", "bench_cold", "run_script"]

_RECORD = "from fin_env.coldstart import CompileRecorder; _rec = CompileRecorder.install()\n"

STEP_SCRIPT = (
    _RECORD
    + """
import json, sys, time
import gymnasium as gym
import numpy as np
import fin_env
env = gym.make("FinUUV-Straight-v0")
env.reset(seed=0)
env.step(np.zeros(env.action_space.shape, dtype=np.float32))
t_step = time.time()
venv = gym.make_vec("FinUUV-Straight-v0", num_envs=8)
venv.reset(seed=0)
venv.step(np.zeros(venv.action_space.shape, dtype=np.float32))
t_vector = time.time()
print(json.dumps({"t_step": t_step, "t_vector": t_vector, "compile_s": _rec.times(), "signatures": _rec.counts()}))
"""
)

PAPER_SCRIPT = (
    _RECORD
    + """
import json, time
from agents.paper import paper_table
rows, _ = paper_table(seed=0)
print(json.dumps({"t_done": time.time(), "compile_s": _rec.times(), "passed": sum(r.passed for r in rows)}))
"""
)

PENDULUM_SCRIPT = """
import json, time
import gymnasium as gym
import numpy as np
env = gym.make("Pendulum-v1")
env.reset(seed=0)
env.step(np.zeros(env.action_space.shape, dtype=np.float32))
print(json.dumps({"t_done": time.time()}))
"""


class CompileRecorder:
    """Compile time per compiled function, from numba's ``numba:compile`` events, nested compiles subtracted."""

    def __init__(self) -> None:
        self._stack: list[tuple[str, float, float]] = []  # (name, start, time of nested compiles)
        self._times: dict[str, float] = {}
        self._counts: dict[str, int] = {}

    @classmethod
    def install(cls) -> CompileRecorder:
        """A recorder listening to every compile from now on in this process (nothing recorded without numba)."""
        recorder = cls()
        try:
            from numba.core import event
        except ImportError:  # pragma: no cover - numba is a dependency
            return recorder

        class _Listener(event.Listener):
            def on_start(self, ev: Any) -> None:
                recorder._start(_name(ev.data["dispatcher"]))

            def on_end(self, ev: Any) -> None:
                recorder._end()

        event.register("numba:compile", _Listener())
        return recorder

    def _start(self, name: str) -> None:
        self._stack.append((name, time.perf_counter(), 0.0))

    def _end(self) -> None:
        name, start, nested = self._stack.pop()
        total = time.perf_counter() - start
        self._times[name] = self._times.get(name, 0.0) + total - nested
        self._counts[name] = self._counts.get(name, 0) + 1
        if self._stack:
            outer, outer_start, outer_nested = self._stack[-1]
            self._stack[-1] = (outer, outer_start, outer_nested + total)

    def times(self) -> dict[str, float]:
        """Seconds per function (``module.qualname``; summed over its signatures), largest first."""
        return dict(sorted(self._times.items(), key=lambda item: -item[1]))

    def counts(self) -> dict[str, int]:
        """Signatures compiled per function, in the order of ``times`` (more than one: a specialisation per type)."""
        return {name: self._counts[name] for name in self.times()}


def _name(dispatcher: Any) -> str:
    func = getattr(dispatcher, "py_func", None)
    if func is None:
        return repr(dispatcher)
    return f"{func.__module__}.{func.__qualname__}"


def run_script(
    script: str, cache_dir: str, timeout_s: float = 1800.0, prebuilt: bool = True
) -> tuple[float, dict[str, Any]]:
    """Run ``script`` in a fresh ``python -c`` with ``NUMBA_CACHE_DIR=cache_dir``: (spawn time, its last JSON line).

    ``prebuilt=False`` runs it with ``FIN_ENV_PREBUILT=0``: the new cache is not seeded from ``fin-env compile``'s.

    Raises:
        RuntimeError: if the script fails (its standard error is in the message) or runs out of time.
    """
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, FIN_ENV_PREBUILT="1" if prebuilt else "0")
    spawned = time.time()
    try:
        done = subprocess.run(
            [sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=timeout_s, check=False
        )
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"cold-start script did not finish in {timeout_s:g} s") from None
    if done.returncode != 0:
        raise RuntimeError(f"cold-start script failed ({done.returncode}): {done.stderr.strip()[-2000:]}")
    return spawned, json.loads(done.stdout.strip().splitlines()[-1])


def _one_run(paper: bool, prebuilt: bool) -> dict[str, Any]:
    result: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="fin-env-cold-") as cache:
        for phase in ("cold", "warm"):
            spawned, out = run_script(STEP_SCRIPT, cache, prebuilt=prebuilt)
            result[f"{phase}_first_step_s"] = out["t_step"] - spawned
            result[f"{phase}_first_vector_step_s"] = out["t_vector"] - out["t_step"]
            if phase == "cold":
                result["compile_s"] = out["compile_s"]
                result["compile_signatures"] = out["signatures"]
    with tempfile.TemporaryDirectory(prefix="fin-env-cold-") as cache:
        spawned, out = run_script(PENDULUM_SCRIPT, cache)
        result["pendulum_cold_s"] = out["t_done"] - spawned
    if paper:
        with tempfile.TemporaryDirectory(prefix="fin-env-cold-") as cache:
            spawned, out = run_script(PAPER_SCRIPT, cache, prebuilt=prebuilt)
            result["cold_paper_s"] = out["t_done"] - spawned
            result["paper_compile_s"] = out["compile_s"]
            result["paper_rows_passed"] = out["passed"]
    return result


def bench_cold(
    runs: int = 3, paper: bool = True, progress: Callable[[str], None] | None = None, prebuilt: bool = True
) -> dict[str, Any]:
    """The ``fin-env bench --cold`` figures (see the module docstring): medians over ``runs`` runs.

    Args:
        runs: fresh-process repetitions (each with its own empty caches).
        paper: also time the paper table's cold start.
        progress: called with a line before each run.
        prebuilt: seed each new cache from ``fin-env compile``'s machine code, as every process does; False
            compiles everything from nothing (``FIN_ENV_PREBUILT=0``).

    Returns:
        The median of every ``*_s`` figure, ``runs`` (every run's figures, without compile lists), ``n_runs``,
        ``compile_s`` / ``paper_compile_s`` of the last run (seconds per function, largest first),
        ``compile_total_s`` / ``paper_compile_total_s`` (their sums), ``prebuilt`` (whether the runs started from
        prebuilt machine code) and ``prebuilt_functions``.
    """
    from fin_env import _cache

    if runs < 1:
        raise ValueError(f"runs must be at least 1, got {runs}")
    say = progress or (lambda _: None)
    shipped = _cache.prebuilt_dir()
    functions = len(list(shipped.rglob("*.nbi"))) if prebuilt and shipped.is_dir() else 0
    each = []
    for i in range(runs):
        say(f"cold run {i + 1} of {runs}")
        each.append(_one_run(paper, prebuilt))
    last = each[-1]
    figures = [key for key, value in last.items() if key.endswith("_s") and isinstance(value, float)]
    result: dict[str, Any] = {key: statistics.median(run[key] for run in each) for key in figures}
    if "compile_signatures" in last:
        result["compile_signatures"] = last["compile_signatures"]
    for key in ("compile_s", "paper_compile_s"):
        if key in last:
            result[key] = last[key]
            result[key.replace("_s", "_total_s")] = sum(last[key].values())
    if "paper_rows_passed" in last:
        result["paper_rows_passed"] = last["paper_rows_passed"]
    result["n_runs"] = runs
    result["prebuilt"] = functions > 0
    result["prebuilt_functions"] = functions
    result["runs"] = [{k: v for k, v in run.items() if "compile" not in k} for run in each]
    return result
