"""Recorded episodes replay bit for bit; a tampered recording is reported at its first differing step."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import fin_env
from fin_env.cli import main
from fin_env.envs.record import RecordEpisode, Recording, read_recording
from fin_env.envs.replay import replay_recording

NOISY = [{"kind": "sensor_noise", "scale": {"uniform": [1.0, 2.0]}}, {"kind": "actuator_delay", "cycles": 1}]
FIXES = {"dead_reckoning": {"fix_interval_s": 2.0}}


def _fly(env: gym.Env, seeds: list[int | None], steps: int | None = None) -> None:
    rng = np.random.default_rng(1)
    for seed in seeds:
        env.reset(seed=seed)
        for _ in range(steps or 10_000):
            action = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break


@pytest.mark.parametrize("env_id", ["FinUUV-Straight-v0", "FinUUV-Waypoint-v0"])
def test_recorded_episodes_replay_bit_for_bit_seeded_or_not(env_id: str, tmp_path: Path) -> None:
    env = RecordEpisode(gym.make(env_id, degradation=NOISY, sensors=FIXES, max_episode_steps=30), tmp_path)
    _fly(env, [7, None])  # the second reset has no seed: the recording keeps the generator state it started from
    assert [p.name for p in env.paths] == [f"{env_id}-0000.npz", f"{env_id}-0001.npz"]
    for path in env.paths:
        result = replay_recording(path)
        assert result.match and result.steps == 30, result.difference


def test_a_recording_is_self_describing_and_pickle_free(tmp_path: Path) -> None:
    env = RecordEpisode(gym.make("FinUUV-Turn-v0", degradation=NOISY, max_episode_steps=5), tmp_path)
    _fly(env, [3])
    with np.load(env.paths[0], allow_pickle=False) as data:
        header = json.loads(str(data["header"]))
        assert data["actions"].shape == (5, 6) and data["truth"].shape == (6, 15) and data["observations"].shape[0] == 6
    assert header["fin_env_version"] == fin_env.__version__ and header["env_id"] == "FinUUV-Turn-v0"
    assert header["seed"] == 3 and header["max_episode_steps"] == 5
    kwargs = header["env_kwargs"]
    assert kwargs["vehicle"]["name"] == "two_fin" and kwargs["degradation"][1]["cycles"] == 1
    assert header["degradation"]["delay_cycles"] == 1  # the episode's resolved degradation, as info reports it
    assert len(read_recording(env.paths[0]).infos) == 6


def _tampered(path: Path, out: Path, array: str, index: tuple[int, ...], delta: float) -> Path:
    rec = read_recording(path)
    rec.arrays[array] = rec.arrays[array].copy()
    rec.arrays[array][index] += delta
    return Recording(rec.header, rec.arrays, rec.infos).save(out)


@pytest.fixture
def recording(tmp_path: Path) -> Path:
    env = RecordEpisode(gym.make("FinUUV-Straight-v0", max_episode_steps=20), tmp_path / "rec")
    _fly(env, [11])
    return env.paths[0]


def test_a_tampered_action_is_reported_at_the_step_it_changes(recording: Path, tmp_path: Path) -> None:
    tampered = _tampered(recording, tmp_path / "action.npz", "actions", (8, 0), -0.5)  # the 9th action
    result = replay_recording(tampered)
    assert not result.match and result.difference is not None
    assert result.difference.step == 9  # step 9 flies action 8: its outcome is the first to differ
    assert result.difference.quantity == "reward"


def test_a_tampered_estimate_is_named_by_step_and_column(recording: Path, tmp_path: Path) -> None:
    tampered = _tampered(recording, tmp_path / "estimate.npz", "estimate", (4, 1), 1e-12)
    difference = replay_recording(tampered).difference
    assert difference is not None and (difference.step, difference.quantity) == (4, "estimate.pitch_rad")
    assert difference.recorded != difference.replayed and abs(difference.recorded - difference.replayed) < 1e-11


def test_a_tampered_info_is_named(recording: Path, tmp_path: Path) -> None:
    rec = read_recording(recording)
    rec.infos[6]["true_pitch_deg"] += 1.0
    difference = replay_recording(Recording(rec.header, rec.arrays, rec.infos).save(tmp_path / "info.npz")).difference
    assert difference is not None and (difference.step, difference.quantity) == (6, "info['true_pitch_deg']")


def test_replay_command_confirms_or_names_the_difference(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["replay", str(recording)]) == 0
    assert capsys.readouterr().out.strip() == f"{recording}: 20 steps replayed bit for bit"
    tampered = _tampered(recording, tmp_path / "reward.npz", "rewards", (12,), 0.25)
    assert main(["replay", str(tampered), "--json"]) == 1
    result = json.loads(capsys.readouterr().out)
    assert result["match"] is False and result["steps"] == 13
    assert result["first_difference"]["step"] == 13 and result["first_difference"]["quantity"] == "reward"
    assert result["first_difference"]["recorded"] == result["first_difference"]["replayed"] + 0.25


def test_evaluate_records_the_episodes_it_flies(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["evaluate", "--policy", "membership", "--env", "FinUUV-Turn-v0", "--episodes", "2", "--json"]
    assert main([*argv, "--record", str(tmp_path / "rec")]) == 0
    result = json.loads(capsys.readouterr().out)
    assert len(result["recordings"]) == 2
    replays = [replay_recording(path) for path in result["recordings"]]
    assert all(r.match for r in replays)
    assert sum(r.steps for r in replays) == 2 * result["mean_episode_length"]
    assert read_recording(result["recordings"][0]).header["seed"] == 0  # evaluate's first seed
