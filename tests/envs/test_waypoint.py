"""FinUUV-Waypoint-v0's optional speed-tracking term: off in v0's defaults, priced on the guidance's command."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np


def test_speed_term_is_off_by_default_and_prices_the_command_when_weighted() -> None:
    plain = gym.make("FinUUV-Waypoint-v0")
    weighted = gym.make("FinUUV-Waypoint-v0", reward_weights={"speed": 2.0})
    plain.reset(seed=4)
    weighted.reset(seed=4)
    action = np.full(6, 0.3, dtype=np.float32)
    for _ in range(5):
        command = weighted.unwrapped.commands.speed  # the command in force during the step
        _, r_plain, *_, info_plain = plain.step(action)
        _, r_weighted, *_, info = weighted.step(action)
        expected = -2.0 * min(((command - info["speed_mps"]) / 0.05) ** 2, 4.0)
        assert info_plain["reward_speed"] == 0.0
        assert math.isclose(info["reward_speed"], expected, rel_tol=1e-12, abs_tol=1e-15)
        assert math.isclose(r_weighted - r_plain, expected, rel_tol=1e-9, abs_tol=1e-12)
    assert info["reward_speed"] < 0.0  # the vehicle has not reached the commanded speed in 5 cycles
