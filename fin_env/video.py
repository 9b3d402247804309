"""Episode videos: ``rgb_array`` frames written as they come, in simulated time, to ``.mp4`` or ``.gif``.

``.mp4`` is encoded by FFmpeg (H.264, yuv420p) through imageio-ffmpeg, which ships its own ``ffmpeg`` binary;
``.gif`` by Pillow through imageio. One frame is one fin cycle, so the frame rate is 1 / cycle (2.5 fps for the
paper's vehicle) and the video plays in simulated time. Both are the optional extra ``fin-env[video]``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from fin_env.config import ConfigError

__all__ = ["VIDEO_SUFFIXES", "VideoWriter", "side_by_side"]

VIDEO_SUFFIXES = (".mp4", ".gif")


def _require(module: str) -> Any:
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise ConfigError(
            f"writing videos needs {module.replace('_', '-')}: pip install 'fin-env[video]' (imageio, imageio-ffmpeg)"
        ) from None


class VideoWriter:
    """Write RGB frames (h, w, 3) uint8, one per call of ``add``, to ``path`` at ``fps``; a context manager.

    Args:
        path: the video file, ``.mp4`` or ``.gif``.
        fps: frames per second (``1 / cycle_s`` plays in simulated time).
        total: the number of frames expected, for the progress bar (``None``: unknown).
        progress: show a progress bar on stderr.

    Raises:
        ConfigError: for another suffix, or when imageio / imageio-ffmpeg is not installed.
    """

    def __init__(self, path: str | Path, fps: float, total: int | None = None, progress: bool = False) -> None:
        self.path = Path(path)
        if self.path.suffix.lower() not in VIDEO_SUFFIXES:
            raise ConfigError(f"video {str(self.path)!r}: the file must end in one of {list(VIDEO_SUFFIXES)}")
        if not fps > 0:
            raise ConfigError(f"video fps = {fps!r}: must be > 0")
        self.fps = float(fps)
        self.frames = 0
        self._gif = self.path.suffix.lower() == ".gif"
        self._encoder: Any = None
        self._backend = _require("imageio.v3" if self._gif else "imageio_ffmpeg")
        from tqdm import tqdm

        name = f"video {self.path.name}"
        self._bar = tqdm(total=total, desc=name, unit="frame", disable=not progress, file=sys.stderr)
        self.path.parent.mkdir(parents=True, exist_ok=True)

    def add(self, frame: np.ndarray) -> None:
        """Append one frame (h, w, 3) uint8; every frame must have the first one's size."""
        frame = np.ascontiguousarray(frame[..., :3], dtype=np.uint8)
        if self._encoder is None:
            self._size = frame.shape[:2]
            if self._gif:
                self._encoder = self._backend.imopen(self.path, "w", plugin="pillow", extension=".gif")
            else:
                h, w = self._size
                self._encoder = self._backend.write_frames(
                    str(self.path), (w, h), fps=self.fps, codec="libx264", pix_fmt_out="yuv420p", macro_block_size=2
                )
                self._encoder.send(None)  # start the generator
        if frame.shape[:2] != self._size:
            raise ValueError(f"video frame {self.frames}: size {frame.shape[:2]}, the first frame's is {self._size}")
        if self._gif:
            self._encoder.write(frame, duration=1000.0 / self.fps, loop=0)
        else:
            self._encoder.send(frame)
        self.frames += 1
        self._bar.update(1)

    def close(self) -> Path:
        """Finish the file; returns its path."""
        if self._encoder is not None:
            self._encoder.close()
            self._encoder = None
        self._bar.close()
        return self.path

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None, tb: TracebackType | None) -> None:
        self.close()


def side_by_side(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Two frames next to each other (the shorter padded with white at the bottom)."""
    h = max(left.shape[0], right.shape[0])
    pad = [np.pad(f[..., :3], ((0, h - f.shape[0]), (0, 0), (0, 0)), constant_values=255) for f in (left, right)]
    return np.concatenate(pad, axis=1)
