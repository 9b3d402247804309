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
from fin_env.sensing.suite import SensorSuite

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
                                s.yaw_rate_rad_s, s.accel_mean, s.rate_mean, [s.yaw_rate_cycle, s.heading_mean_rad]]))
np.save(sys.argv[1], np.array(rows))
"""


def run(tmp_path: Path, jit: str) -> np.ndarray:
    out = tmp_path / f"streams_{jit}.npy"
    env = dict(os.environ, FIN_ENV_JIT=jit)
    subprocess.run([sys.executable, "-c", SCRIPT, str(out)], check=True, env=env, timeout=300)
    return np.load(out)


def test_compiled_and_python_sensor_paths_agree(tmp_path: Path) -> None:
    compiled, reference = run(tmp_path, "1"), run(tmp_path, "0")
    assert compiled.shape == reference.shape and compiled.shape[0] == 6
    np.testing.assert_allclose(compiled, reference, rtol=0, atol=1e-12)
