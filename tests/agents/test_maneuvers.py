"""The paper maneuvers closed loop (sensors and EKF in the loop) and the acceptance table."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.maneuvers import circle_fit_radius, run_maneuver
from agents.paper import paper_table
from baselines.membership import MembershipController
from fin_env.cli import main


def test_straight_short_run_metrics() -> None:
    m = run_maneuver("straight", duration_s=6.0).metrics
    assert 0.29 <= m["speed_at_5s"] <= 0.34
    assert m["max_abs_roll_deg_after_5s"] < 2.0 and m["max_abs_pitch_deg_after_5s"] < 2.0
    assert m["thrust_membership_left_mean"] > 0.9 and m["thrust_membership_right_mean"] > 0.9


def test_yaw_short_run_reaches_90_degrees_in_about_5_s() -> None:
    m = run_maneuver("yaw", duration_s=7.0).metrics
    assert 4.0 <= m["time_to_90_s"] <= 6.0
    assert np.isnan(m["time_to_180_s"])  # not there yet after 7 s
    assert m["max_abs_roll_deg"] < 2.0


def test_climb_short_run_reaches_18_degrees_within_3_s() -> None:
    m = run_maneuver("climb", duration_s=4.0).metrics
    assert m["time_to_18deg_s"] <= 3.0
    assert m["steady_lift_membership"] > 0.7


def test_hover_short_run_holds_position() -> None:
    m = run_maneuver("hover", duration_s=6.0).metrics
    assert m["position_drift_m"] < 0.05 and m["max_abs_pitch_deg"] < 2.0


def test_circle_fit_radius_oracle() -> None:
    angle = np.linspace(0.2, 2.5, 40)
    xy = np.column_stack([1.0 + 0.3 * np.cos(angle), -2.0 + 0.3 * np.sin(angle)])
    assert circle_fit_radius(xy) == pytest.approx(0.3, rel=1e-9)


def test_controller_acts_on_the_observation_only() -> None:
    """Replaying the observations of an EKF-mode run to a fresh controller gives the same actions, and those
    observations are not the true state: the controller never reads the plant."""
    import gymnasium as gym

    env = gym.make("FinUUV-Straight-v0").unwrapped
    truth = gym.make("FinUUV-Straight-v0", obs_mode="truth").unwrapped
    controller = MembershipController(env.vehicle)
    obs, _ = env.reset(seed=4, options={"speed_command": 0.2})
    truth.reset(seed=4, options={"speed_command": 0.2})
    observations, actions, gaps = [], [], []
    for k in range(15):
        action, _ = controller.predict(obs[None], episode_start=np.array([k == 0]))
        observations.append(obs)
        actions.append(action[0])
        obs, *_ = env.step(action[0])
        truth_obs, *_ = truth.step(action[0])
        gaps.append(np.abs(obs[:2] - truth_obs[:2]).max())
    replay = MembershipController(env.vehicle)
    replayed = [replay.predict(o[None], episode_start=np.array([k == 0]))[0][0] for k, o in enumerate(observations)]
    assert np.array_equal(np.array(replayed), np.array(actions))
    assert max(gaps) > 1e-4  # the EKF attitude differs from the true attitude


# Target 11 (four-fin hover drift < 0.1 m over 30 s) has the thinnest margin: the INS holds position on dead
# reckoning with a position fix (σ = 5 cm per axis) every 10 s, and lateral drift is unobservable. With the hover
# surge gains of membership_gains.yaml, seeds 0-59 all stayed below 0.1 m (largest 0.092 m, median about 0.05 m).


def test_paper_table_passes_every_target() -> None:
    rows, _ = paper_table(seed=0)
    assert len(rows) == 11
    assert [(r.id, r.name, r.value, r.band) for r in rows if not r.passed] == []


def test_hover_drift_target_holds_over_seeded_runs() -> None:
    drifts = np.array([run_maneuver("hover", seed=seed).metrics["position_drift_m"] for seed in range(10)])
    assert (drifts < 0.1).all(), drifts
    assert np.median(drifts) < 0.075, drifts


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(1, 10))
def test_paper_table_passes_for_other_seeds(seed: int) -> None:
    rows, _ = paper_table(seed=seed)
    assert [(r.id, r.value) for r in rows if not r.passed] == []


def test_maneuver_cli_json_files_and_errors(capsys: pytest.CaptureFixture[str], tmp_path) -> None:
    assert (
        main(["maneuver", "straight", "--json", "--duration", "6", "--degrade", "left=0.667", "--out", str(tmp_path)])
        == 0
    )
    result = json.loads(capsys.readouterr().out)
    for key in (
        "speed_at_5s",
        "max_abs_roll_deg_after_5s",
        "thrust_membership_left_mean",
        "thrust_membership_right_mean",
    ):
        assert key in result
    assert (tmp_path / "straight.csv").is_file() and (tmp_path / "straight.png").stat().st_size > 10_000
    assert main(["maneuver", "straight", "--degrade", "middle=0.5"]) == 2
    assert "unknown fin 'middle'" in capsys.readouterr().err
    assert main(["maneuver", "hover", "--degrade", "front_left=1.2"]) == 2
    assert "[0.0, 1.0]" in capsys.readouterr().err


def test_paper_cli_json_contract(capsys: pytest.CaptureFixture[str], tmp_path) -> None:
    assert main(["paper", "--json", "--out", str(tmp_path)]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["total"] == 11
    assert result["passed"] == sum(t["pass"] for t in result["targets"]) == 11
    assert all({"id", "name", "value", "band", "pass"} <= set(t) for t in result["targets"])
    report = (tmp_path / "paper_report.md").read_text()
    assert f"{result['passed']} of 11 targets pass" in report
    assert (tmp_path / "yaw.png").is_file() and (tmp_path / "ekf.png").is_file()


def test_evaluate_cli(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["evaluate", "--policy", "membership", "--env", "FinUUV-Turn-v0", "--episodes", "3", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    for key in ("mean_reward", "std_reward", "success_rate", "mean_heading_error_deg"):
        assert key in result
    assert result["success_rate"] == 1.0
    assert main(["evaluate", "--policy", "nonesuch", "--episodes", "1"]) == 2
    assert "unknown policy 'nonesuch'" in capsys.readouterr().err


def test_a_recurrent_policy_gets_back_the_state_it_returned() -> None:
    """The maneuver loop carries a policy's state (a RecurrentPPO's LSTM state) from each step to the next."""
    from typing import Any

    class Counting:
        def __init__(self, env: Any) -> None:
            self.controller, self.seen = MembershipController(env.vehicle), []

        def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True):
            self.seen.append(state)
            action, _ = self.controller.predict(obs, episode_start=episode_start)
            return action, (0 if state is None else state + 1)

    made: list[Counting] = []
    run_maneuver("straight", duration_s=1.0, policy_factory=lambda env: made.append(Counting(env)) or made[-1])
    seen = made[0].seen
    assert len(seen) >= 3 and seen == [None, *range(len(seen) - 1)]
