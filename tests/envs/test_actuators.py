"""The actuator path (``fin_env.envs.actuators``) against plain-Python statements of what each effect does."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest

from fin_env.degradation import ActiveDegradation, parse_degradation, sample_degradation
from fin_env.envs.actuators import ACTUATOR_COLUMNS, MAX_DELAY_CYCLES, actuate, actuator_table, queue_in_order

FINS = ("left", "right")
LIMIT = math.radians(80.0)  # wider than the vehicle's, so that the offset bias reaches the ±90° clip


def _degradation(delay: int) -> ActiveDegradation:
    spec = parse_degradation(
        [
            {"kind": "stuck_fin", "fin": "right", "thrust": 0.4, "lift": -0.1, "bias": 0.9},
            {"kind": "bias_offset", "fin": "left", "offset_deg": 30.0},
            *([{"kind": "actuator_delay", "cycles": delay}] if delay else []),
        ],
        FINS,
    )
    return sample_degradation(spec, FINS, np.random.default_rng(0))


@pytest.mark.parametrize("delay", [0, 1, 3, MAX_DELAY_CYCLES])
def test_stuck_fins_hold_then_the_delay_passes_commands_through_a_fifo_then_the_bias_is_offset_and_clipped(delay):
    deg = _degradation(delay)
    table, queue, head = actuator_table(deg), np.zeros((MAX_DELAY_CYCLES, 6)), 0
    fifo = deque(np.zeros(6) for _ in range(delay))
    rng = np.random.default_rng(delay)
    command, thrust, lift, bias = np.zeros(6), np.zeros(2), np.zeros(2), np.zeros(2)
    for _ in range(2 * delay + 5):
        applied = rng.uniform(-1.0, 1.0, 6)
        held = applied.copy()
        held[3:6] = (0.4, -0.1, 0.9)  # the right fin is stuck
        fifo.append(held)
        acting = fifo.popleft()
        head = actuate(applied, table, queue, delay, head, LIMIT, command, thrust, lift, bias)
        np.testing.assert_array_equal(command, acting)
        np.testing.assert_array_equal(thrust, acting[0::3])
        np.testing.assert_array_equal(lift, acting[1::3])
        expected_bias = [
            min(math.pi / 2, max(-math.pi / 2, acting[2] * LIMIT + math.radians(30.0))),
            min(math.pi / 2, max(-math.pi / 2, acting[5] * LIMIT)),
        ]
        np.testing.assert_allclose(bias, expected_bias, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(queue_in_order(queue, delay, head), np.array(fifo).reshape(delay, 6))


def test_the_nominal_table_leaves_the_action_as_it_is():
    table = actuator_table(ActiveDegradation.nominal(FINS))
    assert table.shape == (2, ACTUATOR_COLUMNS) and not table.any()
    applied = np.array([0.5, -0.2, 0.3, 1.0, 0.0, -1.0])
    command, thrust, lift, bias = np.zeros(6), np.zeros(2), np.zeros(2), np.zeros(2)
    assert actuate(applied, table, np.zeros((1, 6)), 0, 0, LIMIT, command, thrust, lift, bias) == 0
    np.testing.assert_array_equal(command, applied)
    np.testing.assert_allclose(bias, applied[2::3] * LIMIT, rtol=0, atol=0)
