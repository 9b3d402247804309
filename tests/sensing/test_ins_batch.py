"""``BatchInertialNavigation`` (the vector env's INS on its own) against one ``InertialNavigation`` per vehicle."""

from __future__ import annotations

import numpy as np

from fin_env.config import load_vehicle
from fin_env.dynamics.batch import BatchPlant
from fin_env.dynamics.plant import Plant
from fin_env.envs.rows import N_NAV, row_from_estimate
from fin_env.sensing.ins import InertialNavigation
from fin_env.sensing.ins_batch import BatchInertialNavigation, supports


def test_batched_ins_rows_equal_per_vehicle_inertial_navigation() -> None:
    vehicle = load_vehicle("two_fin")
    ins_reference = [InertialNavigation(vehicle) for _ in range(3)]
    config = ins_reference[0].config
    assert supports(config) and config.dead_reckoning.fix_interval_s is not None  # fixes are exercised
    batch = BatchInertialNavigation(vehicle, config, 3, max_cycles=40)
    plant = BatchPlant(vehicle, 3)
    singles = [Plant(vehicle) for _ in range(3)]
    start = np.array([[0.0, 0.0, 2.0], [1.0, 0.0, 3.0], [0.0, -1.0, 2.5]])
    headings = np.array([[0.0, 0.0, 0.3], [0.0, 0.05, -1.0], [0.02, 0.0, 2.0]])
    plant.reset(start, headings)
    for k, single in enumerate(singles):
        single.reset(tuple(start[k]), tuple(headings[k]))
    scales = [1.0, 2.0, 0.5]
    rngs = [np.random.default_rng(seed) for seed in (1, 2, 3)]
    rngs_copy = [np.random.default_rng(seed) for seed in (1, 2, 3)]
    rows, expected = np.zeros((3, N_NAV)), np.zeros((3, N_NAV))
    batch.reset_rows(np.arange(3), rngs, rngs, scales, plant.states, rows)
    for k in range(3):
        row_from_estimate(ins_reference[k].reset(singles[k], rngs_copy[k], rngs_copy[k], scales[k]), expected[k])
    np.testing.assert_allclose(rows, expected, rtol=0, atol=1e-9)
    thrust = np.array([[1.0, 0.8], [0.6, 1.0], [0.9, 0.9]])
    lift = np.array([[0.1, -0.1], [0.0, 0.2], [0.3, 0.3]])
    bias = np.array([[0.0, 0.05], [-0.05, 0.0], [0.0, 0.0]])
    for _ in range(30):  # 12 s: one position fix at 10 s
        plant.step_cycle(thrust, lift, bias, np.ones((3, 2)))
        batch.update(
            np.ones(3, bool), plant.record_x, plant.record_xdot, thrust, lift, bias, plant.time_s, plant.states, rows
        )
        for k, single in enumerate(singles):
            single.step_cycle(thrust[k], lift[k], bias[k], np.ones(2))
            row_from_estimate(ins_reference[k].update(single, thrust[k], lift[k], bias[k]), expected[k])
        np.testing.assert_allclose(rows, expected, rtol=0, atol=1e-8)
    assert batch.fix_count.tolist() == [1, 1, 1]
    assert ins_reference[0].navigation is not None and ins_reference[0].navigation.fixes == 1
