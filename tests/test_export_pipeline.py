"""The C on-board pipeline and membership controller (agents.export.pipeline_c) against the Python env and controller.

Built with the system ``cc -std=c99 -Wall -Wextra -Werror -O2``; every test skips, saying why, where there is none.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from agents.export.pipeline_c import CPipeline, build_host_library, config_headers, find_compiler, write_sources
from agents.export.pipeline_check import agreement, closed_loop_episode, compare_episode
from fin_env.config import ConfigError, load_vehicle

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler (cc, gcc or clang) on PATH")

WEAK_LEFT = [{"kind": "fin_efficiency", "fin": "left", "efficiency": 0.4}]


@pytest.fixture(scope="module")
def two_fin(tmp_path_factory: pytest.TempPathFactory) -> CPipeline:
    return CPipeline.build(load_vehicle("two_fin"), build_dir=tmp_path_factory.mktemp("two_fin"))


def _patched(tmp_path: Path, source: str, old: str, new: str) -> CPipeline:
    """The two-fin library built from sources with one expression replaced (the replacement must apply once)."""
    vehicle = load_vehicle("two_fin")
    write_sources(tmp_path, config_headers(vehicle))
    path = tmp_path / source
    text = path.read_text()
    assert text.count(old) == 1, f"{old!r} must occur once in {source}"
    path.write_text(text.replace(old, new))
    return CPipeline(build_host_library(tmp_path), vehicle)


@pytest.mark.parametrize("degradation", [None, WEAK_LEFT], ids=["nominal", "left_fin_0.4"])
def test_c_pipeline_and_controller_match_python_on_straight(two_fin: CPipeline, degradation: object) -> None:
    result = compare_episode("FinUUV-Straight-v0", 3, two_fin, degradation=degradation, max_steps=30)
    assert result["steps"] == 30 and len(result["obs_diff"]) == 31  # the pre-launch observation and 30 steps
    assert result["max_obs_diff"] <= 1e-5
    assert result["max_action_diff"] <= 1e-5


def test_c_controller_flies_the_plant_like_the_python_controller(two_fin: CPipeline) -> None:
    python = compare_episode("FinUUV-Straight-v0", 5, two_fin, degradation=WEAK_LEFT)["metrics"]
    c = closed_loop_episode("FinUUV-Straight-v0", 5, two_fin, degradation=WEAK_LEFT)
    assert c["length"] == python["length"] == 75
    assert c["success"] == python["success"]
    for key in ("mean_heading_error_deg", "mean_speed_error_mps", "max_attitude_deg", "return"):
        assert round(c[key], 3) == round(python[key], 3), key


def test_actuator_faults_match_with_the_command_the_fins_ran(two_fin: CPipeline) -> None:
    # stuck fin, delay and a bias error: the Python speed model integrates what the fins ran (fin_commands.actuated)
    faults = [
        {"kind": "stuck_fin", "fin": "left", "thrust": 0.3, "lift": -0.2, "bias": 0.4},
        {"kind": "actuator_delay", "cycles": 2},
        {"kind": "bias_offset", "fin": "right", "offset_deg": 10.0},
    ]
    result = compare_episode("FinUUV-Straight-v0", 7, two_fin, degradation=faults, max_steps=25)
    assert result["max_obs_diff"] <= 1e-5


def test_sensor_noise_needs_the_build_of_the_episode_noise_scale(two_fin: CPipeline, tmp_path: Path) -> None:
    noisy = [{"kind": "sensor_noise", "scale": 3.0}]
    with pytest.raises(ValueError, match="sensor-noise scale is 3.0"):
        compare_episode("FinUUV-Straight-v0", 7, two_fin, degradation=noisy, max_steps=2)
    cp = CPipeline.build(load_vehicle("two_fin"), noise_scale=3.0, build_dir=tmp_path)
    assert compare_episode("FinUUV-Straight-v0", 7, cp, degradation=noisy, max_steps=25)["max_obs_diff"] <= 1e-5


@pytest.mark.parametrize(
    ("sensors", "vehicle_overrides"),
    [
        ({"ekf": {"policy": "honest"}}, {}),
        ({"ekf": {"alignment": "cycle_end"}, "dead_reckoning": {"fix_interval_s": 2.0}}, {}),
        ({"sensors": {"sample_rate_hz": 25.0, "compass": {"update_rate_hz": 5.0}}}, {}),
        ({}, {"fin_model": {"composition": "normalize"}}),
    ],
    ids=["honest", "cycle_end_fixes_2s", "25hz_5hz", "normalize"],
)
def test_each_configuration_branch_builds_and_matches(tmp_path: Path, sensors: dict, vehicle_overrides: dict) -> None:
    # the generated headers switch #if branches of the C code; each must build with -Werror and still match
    cp = CPipeline.build(load_vehicle("two_fin", **vehicle_overrides), sensors=sensors, build_dir=tmp_path)
    result = compare_episode("FinUUV-Waypoint-v0", 4, cp, max_steps=30)
    assert result["max_obs_diff"] <= 1e-5 and result["max_action_diff"] <= 1e-5


def test_agreement_row_counts_steps_and_equal_closed_loops(two_fin: CPipeline) -> None:
    row = agreement("FinUUV-Turn-v0", two_fin, [0, 1], degradation=WEAK_LEFT)
    assert row["episodes"] == 2 and row["steps"] > 2
    assert row["max_obs_diff"] <= 1e-5 and row["max_action_diff"] <= 1e-5 and row["closed_loop_equal"] == 2


def test_waypoint_target_rotation_and_depth_hold_match(two_fin: CPipeline) -> None:
    # Waypoint holds a target position (the body-frame rotation of the position error) and switches commands
    result = compare_episode("FinUUV-Waypoint-v0", 1, two_fin, max_steps=40)
    assert result["max_obs_diff"] <= 1e-5 and result["max_action_diff"] <= 1e-5


def test_hover_law_of_the_four_fin_vehicle_matches(tmp_path: Path) -> None:
    cp = CPipeline.build(load_vehicle("four_fin"), build_dir=tmp_path)
    result = compare_episode("FinUUV-Hover-v0", 2, cp, max_steps=25)
    assert result["max_obs_diff"] <= 1e-5 and result["max_action_diff"] <= 1e-5


def test_float_arithmetic_build_stays_close(tmp_path: Path) -> None:
    # the AVR build's arithmetic (fin_real = float) on the host: close, but not bit for bit
    cp = CPipeline.build(load_vehicle("two_fin"), build_dir=tmp_path, real="float")
    result = compare_episode("FinUUV-Straight-v0", 3, cp, max_steps=30)
    assert 0.0 < result["max_obs_diff"] <= 1e-4


def test_a_sign_flip_in_the_ekf_residual_is_caught(tmp_path: Path) -> None:
    cp = _patched(tmp_path, "fin_pipeline.c", "y[0] = z[0] - g * st;", "y[0] = z[0] + g * st;")
    assert compare_episode("FinUUV-Straight-v0", 3, cp, max_steps=10)["max_obs_diff"] > 1e-3


def test_a_sign_flip_in_the_heading_differential_is_caught(tmp_path: Path) -> None:
    cp = _patched(tmp_path, "fin_membership.c", "mu_t0 + side[f] * delta", "mu_t0 - side[f] * delta")
    assert compare_episode("FinUUV-Straight-v0", 3, cp, max_steps=10)["max_action_diff"] > 1e-3


def test_observation_layout_slots(two_fin: CPipeline) -> None:
    # an oracle independent of the C code: the previous-action slots are the action the env applied, and the
    # speed-error slot is commanded speed minus the speed slot
    actions = np.tile(np.array([0.7, -0.2, 0.5, 0.3, 0.1, -0.5], dtype=np.float32), (5, 1))
    result = compare_episode("FinUUV-Straight-v0", 0, two_fin, max_steps=5, actions=actions)
    assert result["max_obs_diff"] <= 1e-5
    obs = result["last_c_obs"]
    np.testing.assert_array_equal(obs[20:], actions[-1])
    assert obs[9] == pytest.approx(result["speed_command"] - obs[10], abs=1e-6)


@pytest.mark.parametrize(
    ("sensors", "field"),
    [
        ({"sensors": {"gyro": {"ideal": True}}}, "sensors.gyro.ideal"),
        ({"sensors": {"compass": {"gaussian_only": True}}}, "sensors.compass.gaussian_only"),
        ({"ekf": {"mode": "sensor_rate"}}, "ekf.mode"),
    ],
)
def test_configurations_the_c_pipeline_does_not_mirror_are_refused(sensors: dict, field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        config_headers(load_vehicle("two_fin"), sensors)
