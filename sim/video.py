"""Frames to files: an mp4 writer (opencv) that writes atomically, and a text overlay."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from types import TracebackType

import cv2
import numpy as np

from sim.files import publish

_CODEC = "mp4v"  # MPEG-4 part 2: what opencv's pip wheels can always write


class VideoWriter:
    """Write RGB frames [H, W, 3] uint8 to an mp4; the file appears only when closed cleanly
    (frames go to a temporary file beside it, renamed into place at the end).

        with VideoWriter("run.mp4", fps=25) as video:
            video.write(frame)
    """

    def __init__(self, path: str | Path, fps: float):
        self.path, self.fps = Path(path), fps
        self.frames = 0
        self._writer: cv2.VideoWriter | None = None
        self._tmp: Path | None = None

    def write(self, rgb: np.ndarray) -> None:
        writer = self._writer
        if writer is None:
            writer = self._open(rgb.shape[1], rgb.shape[0])
        writer.write(cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))
        self.frames += 1

    def _open(self, width: int, height: int) -> cv2.VideoWriter:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(suffix=".mp4", dir=self.path.parent)
        os.close(fd)
        self._tmp = Path(tmp)
        writer = cv2.VideoWriter(str(self._tmp), cv2.VideoWriter.fourcc(*_CODEC), self.fps,
                                 (width, height))
        if not writer.isOpened():
            raise RuntimeError(f"opencv cannot write {_CODEC} video to {self._tmp}")
        self._writer = writer
        return writer

    def close(self, keep: bool = True) -> None:
        """Finish the file and move it into place (``keep=False`` discards it)."""
        if self._writer is None:
            return
        self._writer.release()
        self._writer = None
        assert self._tmp is not None  # _open sets it before the writer
        if keep and self.frames:
            publish(self._tmp, self.path)
        else:
            self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type: type | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close(keep=exc_type is None)


def overlay(rgb: np.ndarray, lines: list[str]) -> np.ndarray:
    """A copy of ``rgb`` with ``lines`` of text in its top-left corner on a dark band."""
    out = rgb.copy()
    height = 22 * len(lines) + 10
    out[:height, :] = (out[:height, :] * 0.45).astype(np.uint8)
    for k, line in enumerate(lines):
        cv2.putText(out, line, (10, 24 + 22 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                    (255, 255, 255), 1, cv2.LINE_AA)
    return out
