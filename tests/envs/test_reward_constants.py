"""Every task's reward weights and scales, pinned by hand-computed cases (a change of either is a new env version).

Each case puts a known true state and command into the env's rows and checks the task's reward terms against the
formula its documentation states, computed here by hand: e.g. Straight's heading term is −w·min((e_ψ/10°)², 4), so
a 5° heading error pays −0.25. Changing a weight, a scale or the cap fails here; if that is meant, bump the env's
version (``FinUUV-<Task>-v0`` → ``-v1`` in ``fin_env/envs/__init__.py``, CHANGELOG) and update the pin.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import fin_env  # noqa: F401  (registers the IDs)
from fin_env.envs.rewards import SHARED_REWARD_WEIGHTS
from fin_env.envs.rows import CMD_HEADING, CMD_PITCH, CMD_SPEED, NAV_HEADING, NAV_PITCH, NAV_POS, NAV_ROLL, NAV_SPEED

DEG = math.pi / 180.0
BUMP = "a change of the reward is a new env version: bump FinUUV-{task}-v0 to -v1 and update this pin"

WEIGHTS = {
    "Straight": {"heading": 1.0, "speed": 1.0, "attitude": 0.5, "effort": 0.05},
    "Turn": {"heading": 1.0, "attitude": 0.5, "drift": 0.5, "effort": 0.05},
    "Climb": {"pitch": 1.0, "roll": 0.5, "heading": 0.5, "effort": 0.05},
    "Hover": {"position": 1.0, "attitude": 0.5, "heading": 0.5, "effort": 0.05},
    "Waypoint": {"progress": 10.0, "reach": 5.0, "attitude": 0.2, "effort": 0.05, "speed": 0.0},
}


def _env(task: str):
    env = gym.make(f"FinUUV-{task}-v0").unwrapped
    env.reset(seed=0)
    return env


def _terms(env, truth: dict[int, float], cmd: dict[int, float], action: np.ndarray) -> dict[str, float]:
    env._truth_row[:] = 0.0
    for column, value in truth.items():
        env._truth_row[column] = value
    for column, value in cmd.items():
        env._cmd_row[column] = value
    return env._reward_terms(action)


@pytest.mark.parametrize("task", list(WEIGHTS))
def test_default_reward_weights_are_pinned(task: str) -> None:
    env = _env(task)
    assert type(env).default_reward_weights() == WEIGHTS[task], BUMP.format(task=task)
    assert env.reward_weights == {**WEIGHTS[task], **SHARED_REWARD_WEIGHTS}, BUMP.format(task=task)
    assert SHARED_REWARD_WEIGHTS == {"action_rate": 0.0}


def test_straight_reward_scales() -> None:
    env = _env("Straight")
    action = np.full(6, 0.5)
    # 5° of heading error, 0.025 m/s of speed error, 2° roll: half of each scale (10°, 0.05 m/s, 5°)
    truth = {NAV_HEADING: 0.3 - 5 * DEG, NAV_SPEED: 0.175, NAV_ROLL: 2 * DEG}
    terms = _terms(env, truth, {CMD_HEADING: 0.3, CMD_SPEED: 0.2}, action)
    expected = {"heading": -0.25, "speed": -0.25, "attitude": -0.5 * 0.16, "effort": -0.05 * 0.25}
    assert terms == pytest.approx(expected, rel=1e-12), BUMP.format(task="Straight")
    # far from the target every term is capped at 4·w
    far = _terms(env, {NAV_HEADING: 0.3 - 90 * DEG, NAV_SPEED: 1.0, NAV_PITCH: 30 * DEG}, {}, np.ones(6))
    assert far == pytest.approx({"heading": -4.0, "speed": -4.0, "attitude": -2.0, "effort": -0.05}, rel=1e-12)


def test_turn_reward_scales() -> None:
    env = _env("Turn")
    truth = {NAV_HEADING: 1.0 - 15 * DEG, NAV_PITCH: 2.5 * DEG, NAV_SPEED: 0.05}  # half of 30°, 5°, 0.1 m/s
    terms = _terms(env, truth, {CMD_HEADING: 1.0}, np.zeros(6))
    expected = {"heading": -0.25, "attitude": -0.5 * 0.25, "drift": -0.5 * 0.25, "effort": 0.0}
    assert terms == pytest.approx(expected, rel=1e-12, abs=1e-15), BUMP.format(task="Turn")


def test_climb_reward_scales() -> None:
    env = _env("Climb")
    truth = {NAV_PITCH: 0.2 - 1.5 * DEG, NAV_ROLL: -2.5 * DEG, NAV_HEADING: -0.1 + 5 * DEG}  # half of 3°, 5°, 10°
    terms = _terms(env, truth, {CMD_PITCH: 0.2, CMD_HEADING: -0.1}, np.full(6, -1.0))
    expected = {"pitch": -0.25, "roll": -0.5 * 0.25, "heading": -0.5 * 0.25, "effort": -0.05}
    assert terms == pytest.approx(expected, rel=1e-12), BUMP.format(task="Climb")


def test_hover_reward_scales() -> None:
    env = _env("Hover")
    home = env.home
    truth = {NAV_POS: home[0] + 0.015, NAV_POS + 1: home[1] + 0.02, NAV_POS + 2: home[2]}  # 0.025 m: half of 0.05
    truth |= {NAV_ROLL: 1 * DEG, NAV_HEADING: env.commands.heading + 2.5 * DEG}  # half of 2° and of 5°
    terms = _terms(env, truth, {}, np.zeros(12))
    expected = {"position": -0.25, "attitude": -0.5 * 0.25, "heading": -0.5 * 0.25, "effort": 0.0}
    assert terms == pytest.approx(expected, rel=1e-9, abs=1e-15), BUMP.format(task="Hover")


def test_waypoint_reward_scales() -> None:
    env = _env("Waypoint")
    target = env.commands.target_ned
    env._distance = 1.3
    near = {NAV_POS + i: target[i] - (0.3 if i == 0 else 0.0) for i in range(3)} | {NAV_PITCH: 5 * DEG}
    terms = _terms(env, near, {}, np.full(6, 0.5))  # 1.0 m of progress, within the 0.4 m reach radius
    expected = {"progress": 10.0 * 1.0, "reach": 5.0, "attitude": -0.2 * 0.25, "effort": -0.05 * 0.25, "speed": 0.0}
    assert terms == pytest.approx(expected, rel=1e-9), BUMP.format(task="Waypoint")
    away = {NAV_POS + i: target[i] - (0.5 if i == 0 else 0.0) for i in range(3)}
    terms = _terms(env, away, {}, np.zeros(6))  # 0.2 m back, outside the radius
    assert terms == pytest.approx(
        {"progress": -2.0, "reach": 0.0, "attitude": 0.0, "effort": 0.0, "speed": 0.0}, abs=1e-9
    )
