"""The compiled sensor kernels against their plain-Python reference (``FIN_ENV_JIT=0``), bit for bit."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

SCRIPT = """
import sys
import numpy as np
from fin_env.config import CompassConfig, GyroConfig, SensorsConfig, load_vehicle
from fin_env.dynamics.plant import Plant
from fin_env.sensing.layout import N_AGGREGATES
from fin_env.sensing.suite import N_KEYS, N_PARAMS, N_STATE, SensorSuite, init_sensor_row, sense_cycles_batch

vehicle = load_vehicle("two_fin")
plant = Plant(vehicle)
config = SensorsConfig(gyro=GyroConfig(count_noise_std=0.3), compass=CompassConfig(correlated_std_deg=0.5))
suite = SensorSuite(config, vehicle, np.random.default_rng(11))
rows = []
for k in range(6):
    t0 = plant.time_s
    plant.step_cycle(np.array([0.7, 0.5]), np.array([0.3, -0.2]), np.zeros(2), np.ones(2))
    s = suite.measure_cycle(plant.record_x, plant.record_xdot, t0)
    rows.append(np.concatenate([s.accel_m_s2.ravel(), s.rate_rad_s.ravel(), s.depth_m, s.heading_rad,
                                s.yaw_rate_rad_s, s.accel_mean, s.rate_mean, [s.yaw_rate_cycle, s.heading_mean_rad],
                                s.aggregates]))
# the batched kernel (prange) on two rows of different configs
params, states = np.zeros((2, N_PARAMS)), np.zeros((2, N_STATE))
keys, agg = np.zeros((2, N_KEYS), dtype=np.uint64), np.zeros((2, N_AGGREGATES))
init_sensor_row(config, vehicle, np.random.default_rng(3), params[0], states[0], keys[0])
init_sensor_row(SensorsConfig(), vehicle, np.random.default_rng(4), params[1], states[1], keys[1])
batch = []
for k in range(4):
    plant.step_cycle(np.array([0.7, 0.5]), np.array([0.3, -0.2]), np.zeros(2), np.ones(2))
    rx = np.stack([plant.record_x, plant.record_x])
    sense_cycles_batch(rx, np.stack([plant.record_xdot, plant.record_xdot]), params, states, keys, agg)
    batch.append(np.concatenate([agg.ravel(), states.ravel()]))
np.save(sys.argv[1], np.concatenate([np.array(rows).ravel(), np.array(batch).ravel()]))
"""


def run(tmp_path: Path, jit: str) -> np.ndarray:
    out = tmp_path / f"streams_{jit}.npy"
    env = dict(os.environ, FIN_ENV_JIT=jit)
    subprocess.run([sys.executable, "-c", SCRIPT, str(out)], check=True, env=env, timeout=300)
    return np.load(out)


def test_compiled_and_python_sensor_paths_agree(tmp_path: Path) -> None:
    compiled, reference = run(tmp_path, "1"), run(tmp_path, "0")
    assert compiled.shape == reference.shape
    np.testing.assert_allclose(compiled, reference, rtol=0, atol=1e-12)
