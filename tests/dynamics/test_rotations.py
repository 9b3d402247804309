"""Attitude maths against scipy.spatial.transform.Rotation (the oracle)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fin_env.dynamics.rigid_body import (
    euler_from_quaternion,
    gravity_direction_body,
    quaternion_from_euler,
    quaternion_rate,
    rotate_body_to_ned,
    rotate_ned_to_body,
)


def random_euler(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.column_stack(
        [
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3, n),
            rng.uniform(-np.pi, np.pi, n),
        ]
    )


def test_quaternion_from_euler_matches_scipy_zyx(rng: np.random.Generator) -> None:
    for phi, theta, psi in random_euler(rng, 50):
        q = np.array(quaternion_from_euler(phi, theta, psi))
        ref = Rotation.from_euler("ZYX", [psi, theta, phi]).as_quat(scalar_first=True)
        assert np.allclose(q, ref * np.sign(ref[0] * q[0]), atol=1e-12)


def test_euler_round_trip_matches_scipy(rng: np.random.Generator) -> None:
    for phi, theta, psi in random_euler(rng, 50):
        q = Rotation.from_euler("ZYX", [psi, theta, phi]).as_quat(scalar_first=True)
        assert np.allclose(euler_from_quaternion(*q), (phi, theta, psi), atol=1e-9)


def test_rotation_matrix_matches_scipy(rng: np.random.Generator) -> None:
    for _ in range(50):
        rot = Rotation.random(random_state=int(rng.integers(1 << 31)))
        q = rot.as_quat(scalar_first=True)
        v = rng.normal(size=3)
        assert np.allclose(rotate_body_to_ned(*q, *v), rot.apply(v), atol=1e-12)
        assert np.allclose(rotate_ned_to_body(*q, *v), rot.inv().apply(v), atol=1e-12)
        assert np.allclose(gravity_direction_body(*q), rot.inv().apply([0.0, 0.0, 1.0]), atol=1e-12)


def test_gravity_direction_is_the_textbook_form_at_euler_angles() -> None:
    phi, theta = np.radians(12.0), np.radians(-25.0)
    q = quaternion_from_euler(phi, theta, 0.7)
    expected = (-np.sin(theta), np.cos(theta) * np.sin(phi), np.cos(theta) * np.cos(phi))
    assert np.allclose(gravity_direction_body(*q), expected, atol=1e-12)


def test_quaternion_rate_matches_body_rate_composition(rng: np.random.Generator) -> None:
    """q̇ = ½ q ⊗ ω: a small step equals composing with the body-axes rotation exp(ω h)."""
    h = 1e-6
    for _ in range(20):
        rot = Rotation.random(random_state=int(rng.integers(1 << 31)))
        omega = rng.normal(size=3)
        q = rot.as_quat(scalar_first=True)
        q_next = (rot * Rotation.from_rotvec(omega * h)).as_quat(scalar_first=True)
        q_next *= np.sign(q_next @ q)
        numeric = (q_next - q) / h
        assert np.allclose(quaternion_rate(*q, *omega), numeric, atol=1e-5)


@pytest.mark.parametrize("theta_deg", [90.0, -90.0])
def test_pitch_pole_is_regular(theta_deg: float) -> None:
    q = quaternion_from_euler(0.3, np.radians(theta_deg), 0.2)
    phi, theta, psi = euler_from_quaternion(*q)
    assert np.isfinite([phi, theta, psi]).all()
    assert theta == pytest.approx(np.radians(theta_deg), abs=1e-6)
    ref = Rotation.from_euler("ZYX", [0.2, np.radians(theta_deg), 0.3])
    assert np.allclose(rotate_body_to_ned(*q, 1.0, 2.0, 3.0), ref.apply([1.0, 2.0, 3.0]), atol=1e-12)
