"""Videos of episodes: they decode (imageio) with the expected frame count, size and rate."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import fin_env  # noqa: F401
from fin_env.config import ConfigError
from fin_env.envs.record import RecordEpisode
from fin_env.envs.replay import replay_recording
from fin_env.video import VideoWriter

iio = pytest.importorskip("imageio.v3")
pytest.importorskip("imageio_ffmpeg")


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    env = RecordEpisode(gym.make("FinUUV-Turn-v0", max_episode_steps=4), tmp_path_factory.mktemp("rec"))
    env.reset(seed=2)
    env.action_space.seed(0)
    for _ in range(4):
        env.step(env.action_space.sample())
    return env.paths[0]


def _decoded(path: Path) -> np.ndarray:
    return iio.imread(path, index=None, plugin="FFMPEG" if path.suffix == ".mp4" else None)


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_replay_video_has_a_frame_per_cycle_in_sim_time(recording: Path, tmp_path: Path, suffix: str) -> None:
    video = tmp_path / f"turn{suffix}"
    result = replay_recording(recording, video=video)
    assert result.match  # rendering changes no number
    frames = _decoded(video)
    assert frames.shape[:3] == (5, 480, 640)  # the reset and 4 steps, at the renderer's size
    assert frames[0].std() > 10 and not np.array_equal(frames[0], frames[-1])  # drawn, and the episode moves
    if suffix == ".mp4":
        import imageio.v2

        assert imageio.v2.get_reader(video).get_meta_data()["fps"] == pytest.approx(2.5)  # one frame per 0.4 s cycle
    else:
        assert iio.immeta(video)["duration"] == 400  # ms per frame


def test_video_writer_refuses_other_formats_and_mixed_sizes(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"must end in one of \['.mp4', '.gif'\]"):
        VideoWriter(tmp_path / "x.avi", fps=2.5)
    with VideoWriter(tmp_path / "x.gif", fps=2.5) as writer:
        writer.add(np.zeros((8, 8, 3), np.uint8))
        with pytest.raises(ValueError, match="size"):
            writer.add(np.zeros((8, 10, 3), np.uint8))


def test_side_by_side_video_of_two_policies_is_linked_from_the_report(tmp_path: Path) -> None:
    from agents.side_by_side import link_video, side_by_side_video

    weak = {"degradation": [{"kind": "fin_efficiency", "fin": "left", "efficiency": 0.3}], "max_episode_steps": 3}
    video = side_by_side_video(tmp_path / "vs.mp4", "FinUUV-Straight-v0", ["membership", "ppo-straight"], weak)
    frames = _decoded(video)
    assert frames.shape[:3] == (4, 480 + 24, 2 * 640)  # the two renders next to each other, under their labels
    left, right = frames[-1][:, :640], frames[-1][:, 640:]
    assert not np.array_equal(left, right)  # two different policies flew
    report = tmp_path / "report.md"
    report.write_text("# report\n")
    link_video(report, video, "Video", "caption")
    assert report.read_text().endswith("## Video\n\ncaption\n\n[vs.mp4](vs.mp4)\n")
