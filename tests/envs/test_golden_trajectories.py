"""Every task's observations and rewards over a short seeded run with a reset, pinned (``golden/*.npz``).

A registered ID promises the same dynamics, observations and rewards (Gymnasium's rule: a change that alters what
an agent sees or is paid is a new version). These runs were recorded from the tree at the time of writing; a
change that moves any value by more than 1e-9 relative fails here. If the change is meant, bump the env's version
(``FinUUV-Straight-v0`` → ``-v1`` in ``fin_env/envs/__init__.py``, with a CHANGELOG line) and re-record with
``python tests/envs/test_golden_trajectories.py --write``. A refactoring must leave them untouched.

Each record: the single env (``gym.make``, default wrappers, the estimated observation with the INS in the loop):
``reset(seed=7)``, 40 seeded random actions with ``reset(seed=8)`` after step 20 (and after any episode end); for
the three tasks with a native vector env also 3 vehicles of ``gym.make_vec`` for 30 steps (autoresets included);
and the paper's membership controller flying one whole episode from ``reset(seed=7)``: its rewards and its
``is_success`` flags, so that the success conditions (streaks, windows, tolerances) are pinned too.
"""

from __future__ import annotations

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import fin_env  # noqa: F401  (registers the IDs)
from baselines.membership import MembershipController

GOLDEN = Path(__file__).parent / "golden"
TASKS = ("Straight", "Turn", "Climb", "Hover", "Waypoint")
NATIVE_VECTOR = ("Straight", "Turn", "Climb")
STEPS, RESET_AT, VECTOR_STEPS, VECTOR_N = 40, 20, 30, 3
RTOL, ATOL = 1e-9, 1e-12


def single_run(env_id: str) -> dict[str, np.ndarray]:
    """Observations (reset and every step, in order) and rewards of the seeded single-env run."""
    env = gym.make(env_id)
    obs, _ = env.reset(seed=7)
    actions = np.random.default_rng(2026).uniform(-1.0, 1.0, (STEPS, *env.action_space.shape)).astype(np.float32)
    observations, rewards = [obs], []
    for k, action in enumerate(actions):
        obs, reward, terminated, truncated, _ = env.step(action)
        observations.append(obs)
        rewards.append(reward)
        if terminated or truncated or k == RESET_AT:
            obs, _ = env.reset(seed=8 if k == RESET_AT else None)
            observations.append(obs)
    env.close()
    return {"obs": np.array(observations), "rewards": np.array(rewards)}


def vector_run(env_id: str) -> dict[str, np.ndarray]:
    """Observations and rewards of the seeded native vector env run (autoresets included)."""
    venv = gym.make_vec(env_id, num_envs=VECTOR_N)
    obs, _ = venv.reset(seed=7)
    shape = (VECTOR_STEPS, *venv.action_space.shape)
    actions = np.random.default_rng(2027).uniform(-1.0, 1.0, shape).astype(np.float32)
    observations, rewards = [obs], []
    for action in actions:
        obs, reward, _, _, _ = venv.step(action)
        observations.append(obs)
        rewards.append(reward)
    venv.close()
    return {"vector_obs": np.array(observations), "vector_rewards": np.array(rewards)}


def controller_run(env_id: str) -> dict[str, np.ndarray]:
    """Rewards and ``is_success`` of every step of the controller's episode (deterministic, seeded reset)."""
    env = gym.make(env_id)
    obs, _ = env.reset(seed=7)
    controller = MembershipController(env.unwrapped.vehicle, mode="hover" if "Hover" in env_id else "cruise")  # type: ignore[attr-defined]
    controller.reset(1)
    rewards, success = [], []
    done = False
    while not done:
        action, _ = controller.predict(obs[None], deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action[0])
        rewards.append(reward)
        success.append(bool(info["is_success"]))
        done = terminated or truncated
    env.close()
    return {"controller_rewards": np.array(rewards), "controller_success": np.array(success)}


def record(task: str) -> dict[str, np.ndarray]:
    """Every array pinned for one task."""
    env_id = f"FinUUV-{task}-v0"
    arrays = single_run(env_id) | controller_run(env_id)
    if task in NATIVE_VECTOR:
        arrays.update(vector_run(env_id))
    return arrays


@pytest.mark.parametrize("task", TASKS)
def test_observations_and_rewards_match_the_pinned_run(task: str) -> None:
    pinned = np.load(GOLDEN / f"{task.lower()}.npz")
    now = record(task)
    assert set(now) == set(pinned.files)
    for name in pinned.files:
        assert now[name].shape == pinned[name].shape, f"{task} {name}: shape {now[name].shape}"
        message = (
            f"FinUUV-{task}-v0 {name} differ from the pinned run: a change of what the env observes or pays "
            f"is a new env version — bump FinUUV-{task}-v0 to -v1 (fin_env/envs/__init__.py, CHANGELOG) and "
            "re-record with `python tests/envs/test_golden_trajectories.py --write`; a refactoring must not "
            "change them"
        )
        if pinned[name].dtype == np.bool_:
            np.testing.assert_array_equal(now[name], pinned[name], err_msg=message)
        else:
            np.testing.assert_allclose(now[name], pinned[name], rtol=RTOL, atol=ATOL, err_msg=message)


def test_the_pinned_runs_exercise_rewards_and_a_reset() -> None:
    """The pins are not degenerate: rewards vary, the runs include a reset (a fresh start state)."""
    for task in TASKS:
        pinned = np.load(GOLDEN / f"{task.lower()}.npz")
        assert pinned["rewards"].shape == (STEPS,) and np.ptp(pinned["rewards"]) > 0, task
        assert pinned["obs"].shape[0] >= STEPS + 2, task  # reset + steps + at least the reset after step 20
    # the controller's episodes reach their success condition in every task that ends on it within the episode
    flags = {task: np.load(GOLDEN / f"{task.lower()}.npz")["controller_success"] for task in TASKS}
    for task in ("Straight", "Turn", "Climb"):
        assert flags[task].any() and not flags[task][0], task  # success reached, not held from the start


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        raise SystemExit("usage: python tests/envs/test_golden_trajectories.py --write  (re-records every pin)")
    GOLDEN.mkdir(exist_ok=True)
    for name in TASKS:
        np.savez_compressed(GOLDEN / f"{name.lower()}.npz", **record(name))
        print(f"wrote {GOLDEN / f'{name.lower()}.npz'}")
