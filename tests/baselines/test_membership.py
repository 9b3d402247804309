"""The membership controller's logic on synthetic observations, and its PolicyPredictor contract."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines.config import load_gains
from baselines.membership import MembershipController
from fin_env.config import ConfigError, VehicleConfig
from fin_env.envs.spaces import Obs, observation_space


def obs_batch(n: int, n_fins: int = 2, **slots: float) -> np.ndarray:
    obs = np.zeros((n, observation_space(n_fins).shape[0]), dtype=np.float32)
    obs[:, Obs.COS_HEADING_ERROR] = 1.0
    for name, value in slots.items():
        obs[:, Obs[name.upper()]] = value
    return obs


def heading(error_rad: float) -> dict[str, float]:
    return {"sin_heading_error": math.sin(error_rad), "cos_heading_error": math.cos(error_rad)}


def test_full_speed_straight_gives_full_thrust_on_both_fins(two_fin: VehicleConfig) -> None:
    ctl = MembershipController(two_fin)
    action, state = ctl.predict(obs_batch(1, speed_error=0.7))
    assert state is None and action.shape == (1, 6) and action.dtype == np.float32
    assert action[0, 0] == pytest.approx(1.0) and action[0, 3] == pytest.approx(1.0)  # thrust left, right
    assert np.allclose(action[0, [2, 5]], 0.0)  # no bias


def test_yaw_has_priority_over_speed(two_fin: VehicleConfig) -> None:
    """At full speed demand a heading error lowers the other fin instead of losing the yaw differential."""
    ctl = MembershipController(two_fin)
    action, _ = ctl.predict(obs_batch(1, speed_error=0.7, **heading(math.radians(4.0))))
    left, right = action[0, 0], action[0, 3]
    gains = load_gains().cruise.heading
    delta = gains.kp * math.radians(4.0) + gains.ki * math.radians(4.0) * 0.4
    assert left == pytest.approx(1.0)  # clipped at 1 ...
    assert right == pytest.approx(1.0 - 2 * delta, abs=1e-6)  # ... so the right fin gives up 2Δμ


def test_turn_in_place_uses_reverse_on_the_inner_fin(two_fin: VehicleConfig) -> None:
    ctl = MembershipController(two_fin)
    action, _ = ctl.predict(obs_batch(1, speed_error=-0.0, **heading(math.radians(170.0))))
    c = load_gains().cruise
    assert action[0, 0] == pytest.approx(c.heading.high)  # outer (left) fin, saturated Δμ
    assert action[0, 3] == pytest.approx(-c.reverse_scale * c.heading.high)  # inner fin: reverse at c_rev·|μ|


def test_roll_correction_lifts_the_low_side(two_fin: VehicleConfig) -> None:
    ctl = MembershipController(two_fin)
    action, _ = ctl.predict(obs_batch(1, roll=math.radians(5.0)))  # starboard (right) side down
    assert action[0, 4] > action[0, 1]  # right fin gets more lift than the left


def test_climb_feedforward_nearly_saturates_lift(two_fin: VehicleConfig) -> None:
    ctl = MembershipController(two_fin)
    action, _ = ctl.predict(obs_batch(1, pitch_command=math.radians(20.0), pitch=math.radians(20.0)))
    # at the commanded angle the lift is the gravity feed-forward BG·B·sin θ / (2 L̄ x_f) ≈ 0.905
    expected = 0.002 * two_fin.buoyancy_n * math.sin(math.radians(20.0)) / (2 * 0.074 * 0.05)
    assert action[0, 1] == pytest.approx(expected, rel=1e-6)
    assert action[0, 4] == pytest.approx(expected, rel=1e-6)


def test_batched_predict_resets_integrators_on_episode_start(two_fin: VehicleConfig) -> None:
    ctl = MembershipController(two_fin)
    obs = obs_batch(3, **heading(math.radians(3.0)))
    for _ in range(5):
        ctl.predict(obs, episode_start=np.zeros(3, bool))
    wound = ctl.predict(obs, episode_start=np.zeros(3, bool))[0]
    fresh = ctl.predict(obs, episode_start=np.array([False, True, False]))[0]
    assert np.allclose(fresh[[0, 2]], fresh[0]) and not np.allclose(fresh[1], fresh[0])
    first = MembershipController(two_fin).predict(obs[:1])[0][0]
    assert np.allclose(fresh[1], first)  # the reset environment acts like a new controller
    # the integrators of the other environments kept winding: a larger yaw differential than the fresh one
    assert wound[0, 0] - wound[0, 3] > fresh[1, 0] - fresh[1, 3] + 1e-3


def test_single_observation_and_environments_are_independent(two_fin: VehicleConfig) -> None:
    ctl = MembershipController(two_fin)
    single, _ = ctl.predict(obs_batch(1, speed_error=0.2)[0])
    assert single.shape == (6,)
    mixed = np.concatenate([obs_batch(1, speed_error=0.2), obs_batch(1, **heading(0.5))])
    batched, _ = MembershipController(two_fin).predict(mixed)
    alone, _ = MembershipController(two_fin).predict(mixed[1:])
    assert np.allclose(batched[1], alone[0])


def test_four_fin_hover_mode_uses_fore_aft_lift_for_pitch(four_fin: VehicleConfig) -> None:
    ctl = MembershipController(four_fin)
    assert ctl.mode == "hover"
    action, _ = ctl.predict(obs_batch(1, n_fins=4, pitch=math.radians(-5.0)))
    lifts = action[0, 1::3]  # front_left, front_right, rear_left, rear_right
    assert lifts[0] > 0 and lifts[1] > 0 and lifts[2] < 0 and lifts[3] < 0  # nose-up couple


def test_bad_gains_file_names_the_field(tmp_path) -> None:
    path = tmp_path / "gains.yaml"
    path.write_text((load_gains.__globals__["GAINS_FILE"]).read_text().replace("kp: 5.0", "kp: -5.0", 1))
    with pytest.raises(ConfigError, match=r"cruise\.speed\.kp"):
        load_gains(path)
