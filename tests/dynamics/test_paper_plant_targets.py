"""Paper-model §8 rows 1, 3, 4 (open-loop parts) and integration convergence."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from fin_env.characterisation import open_loop_run, straight_speed_metrics, thrust_drag_curve
from fin_env.config import VehicleConfig, load_vehicle

FULL = {"left": 1.0, "right": 1.0}


def test_thrust_equals_drag_at_035(two_fin: VehicleConfig) -> None:
    curve = thrust_drag_curve(two_fin)
    assert curve.crossing_speed_mps == pytest.approx(0.35, abs=0.01)
    # the drag curve is quadratic, the thrust line linear (the seed's Fig. 8 description)
    assert np.allclose(np.diff(curve.thrust_n, 2), 0.0, atol=1e-15)
    assert np.all(np.diff(curve.drag_n, 2) > 0)


def test_open_loop_straight_meets_the_paper_bands(two_fin: VehicleConfig) -> None:
    m = straight_speed_metrics(open_loop_run(two_fin, FULL, 15.0))
    assert m["speed_at_5s"] >= 0.31
    assert m["top_speed"] == pytest.approx(0.35, abs=0.02)
    assert m["mean_speed_10s"] == pytest.approx(0.28, abs=0.015)
    assert m["mean_speed_15s"] == pytest.approx(0.30, abs=0.02)


def test_extra_drag_reproduces_the_experiment(two_fin: VehicleConfig) -> None:
    m = straight_speed_metrics(open_loop_run(two_fin, FULL, 15.0, drag_scale=1.85))
    assert m["mean_speed_10s"] == pytest.approx(0.24, abs=0.015)


def test_halving_dt_moves_the_metrics_less_than_half_a_percent(two_fin: VehicleConfig) -> None:
    coarse = straight_speed_metrics(open_loop_run(two_fin, FULL, 15.0))
    fine_vehicle = load_vehicle(two_fin, integration={"dt_s": 0.005})
    fine = straight_speed_metrics(open_loop_run(fine_vehicle, FULL, 15.0))
    for key in coarse:
        assert abs(fine[key] - coarse[key]) / coarse[key] < 0.005, key


def test_asymmetric_thrust_turns_towards_the_weak_fin(two_fin: VehicleConfig) -> None:
    traj = open_loop_run(two_fin, {"left": 1.0, "right": 0.5}, 5.0)
    # the stronger left fin pushes the nose to starboard: heading increases (NED, ψ clockwise from north)
    assert traj.euler_rad[-1, 2] > np.radians(10.0)


def test_compiled_plant_matches_the_python_reference(two_fin: VehicleConfig) -> None:
    """The numba-compiled hot loop and the plain-Python reference agree to 1e-9 over a 15 s run."""
    script = (
        "import json; from fin_env.characterisation import open_loop_run; from fin_env.config import load_vehicle;"
        "t = open_loop_run(load_vehicle('two_fin'), {'left': 1.0, 'right': 0.6}, 15.0, lift_membership={'left': 0.3});"
        "print(json.dumps(t.state[-1].tolist()))"
    )
    env = {**os.environ, "FIN_ENV_JIT": "0"}
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True)
    reference = np.array(json.loads(out.stdout))
    compiled = open_loop_run(two_fin, {"left": 1.0, "right": 0.6}, 15.0, lift_membership={"left": 0.3}).state[-1]
    assert np.max(np.abs(compiled - reference)) <= 1e-9
    assert np.linalg.norm(compiled[:3]) > 1.0
