"""Fin force model: set library, fall-off, intra-cycle shape, membership composition, CSV sets."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from fin_env.config import VehicleConfig, load_vehicle
from fin_env.dynamics.fins import KinematicsLibrary, compose_weights

MAX_T, UP, DOWN, REV, IDLE = range(5)


def test_analytic_sets_have_the_paper_cycle_means(two_fin: VehicleConfig) -> None:
    lib = KinematicsLibrary.from_config(two_fin.fin_model)
    assert lib.mean_force("max_thrust", 0.0) == pytest.approx((0.075, 0.0))
    assert lib.mean_force("up_lift", 0.0) == pytest.approx((0.015, -0.074))  # lift is body -z
    assert lib.mean_force("down_lift", 0.0) == pytest.approx((0.015, 0.074))
    assert lib.mean_force("reverse", 0.0) == pytest.approx((-0.075, 0.0))
    assert lib.mean_force("idle", 0.0) == pytest.approx((0.0, 0.0))


def test_thrust_falls_linearly_with_inflow_and_mirrors_for_reverse(two_fin: VehicleConfig) -> None:
    lib = KinematicsLibrary.from_config(two_fin.fin_model)
    speeds = np.array([0.0, 0.15, 0.3, 0.45, 0.6, 0.8])
    expected = 0.075 * np.maximum(0.0, 1.0 - speeds / 0.6)
    assert np.allclose(lib.mean_force("max_thrust", speeds)[0], expected, atol=1e-15)
    assert np.allclose(lib.mean_force("reverse", -speeds)[0], -expected, atol=1e-15)
    # lift does not depend on speed
    assert np.allclose(lib.mean_force("up_lift", speeds)[1], -0.074)


def test_intra_cycle_shape_matches_the_paper(two_fin: VehicleConfig) -> None:
    lib = KinematicsLibrary.from_config(two_fin.fin_model)
    tau = np.linspace(0.0, 1.0, 101)
    x, z = lib.force_history("max_thrust", 0.0, tau)
    assert np.allclose(x, 0.075 * (1.0 - np.cos(4 * np.pi * tau)), atol=1e-12)  # zero at stroke reversal
    phase = two_fin.fin_model.kinematics_sets.max_thrust.lift_ripple_phase_rad
    assert np.allclose(-z, 0.15 * np.sin(2 * np.pi * tau + phase), atol=1e-12)  # activity-scaled lift ripple
    x, z = lib.force_history("up_lift", 0.3, tau)
    assert np.allclose(-z, 0.074 + 0.15 * np.sin(2 * np.pi * tau + phase), atol=1e-12)
    x, z = lib.force_history("idle", 0.0, tau)
    assert np.allclose(x, 0.0) and np.allclose(z, 0.0)


@pytest.mark.parametrize(
    ("thrust", "lift", "composition", "expected"),
    [
        (1.0, 0.0, 0, [1, 0, 0, 0, 0]),
        (-0.5, 0.0, 0, [0, 0, 0, 0.5, 0.5]),
        (1.0, 0.6, 0, [0.4, 0.6, 0, 0, 0]),  # lift priority: thrust gets what lift leaves
        (0.8, -0.6, 1, [0.8 / 1.4, 0, 0.6 / 1.4, 0, 0]),  # normalise: both scaled to sum to 1
        (0.3, 0.2, 0, [0.3, 0.2, 0, 0, 0.5]),
        (0.0, 0.0, 0, [0, 0, 0, 0, 1]),
    ],
)
def test_membership_composition(thrust: float, lift: float, composition: int, expected: list[float]) -> None:
    out = np.zeros(5)
    compose_weights(thrust, lift, composition, out)
    assert np.allclose(out, expected, atol=1e-12)
    assert out.sum() == pytest.approx(1.0)


def write_vehicle_with_csv(tmp_path: Path, csv_text: str, n_harmonics: int = 4) -> Path:
    (tmp_path / "thrust.csv").write_text(csv_text)
    vehicle = {
        "base": "two_fin",
        "name": "csv_fin",
        "fin_model": {"kinematics_sets": {"max_thrust": {"path": "thrust.csv", "n_harmonics": n_harmonics}}},
    }
    path = tmp_path / "csv_fin.yaml"
    path.write_text(yaml.safe_dump(vehicle))
    return path


def test_csv_set_reproduces_the_analytic_set(tmp_path: Path, two_fin: VehicleConfig) -> None:
    """A CSV sampled from the analytic max-thrust set at three speeds gives back the same forces."""
    rows = ["inflow_speed_mps,phase,fx_n,fz_n"]
    phase = two_fin.fin_model.kinematics_sets.max_thrust.lift_ripple_phase_rad
    for speed in (-0.6, 0.0, 0.6):
        for tau in np.arange(64) / 64:
            s = max(0.0, 1.0 - speed / 0.6)
            fx = 0.075 * s * (1 - np.cos(4 * np.pi * tau))
            fz = -0.15 * np.sin(2 * np.pi * tau + phase)
            rows.append(f"{speed},{tau},{fx:.12f},{fz:.12f}")
    custom = load_vehicle(write_vehicle_with_csv(tmp_path, "\n".join(rows) + "\n"))
    lib_csv = KinematicsLibrary.from_config(custom.fin_model)
    lib_ref = KinematicsLibrary.from_config(two_fin.fin_model)
    tau = np.linspace(0, 1, 37)
    for speed in (0.0, 0.2, 0.35, 0.5):
        for a, b in zip(
            lib_csv.force_history("max_thrust", speed, tau), lib_ref.force_history("max_thrust", speed, tau)
        ):
            assert np.allclose(a, b, atol=2e-4)


def test_csv_single_speed_and_interpolation_between_speeds(tmp_path: Path) -> None:
    text = "inflow_speed_mps,phase,fx_n,fz_n\n" + "".join(
        f"{u},{t},{f},0\n" for u, f in ((0.0, 0.1), (0.4, 0.02)) for t in (0.0, 0.25, 0.5, 0.75)
    )
    lib = KinematicsLibrary.from_config(load_vehicle(write_vehicle_with_csv(tmp_path, text)).fin_model)
    assert lib.mean_force("max_thrust", 0.2)[0] == pytest.approx(0.06)
    assert lib.mean_force("max_thrust", 1.0)[0] == pytest.approx(0.02)  # held beyond the table
    # the analytic sets of the base vehicle still hold on the merged grid
    assert lib.mean_force("reverse", 0.3)[0] == pytest.approx(-0.075 * 1.5)
