"""Frames to files: an H.264 mp4 writer (PyAV) that writes atomically, and a text overlay."""

from __future__ import annotations

import os
import tempfile
from fractions import Fraction
from pathlib import Path
from types import TracebackType
from typing import Final

import av
import cv2
import numpy as np
from av.container import OutputContainer
from av.video.stream import VideoStream

from sim.files import publish, remove_stale_temps

CODEC: Final = "libx264"  # H.264 in yuv420p with the index up front: what browsers play
PIX_FMT: Final = "yuv420p"
PRESET = "veryfast"  # 3x medium's speed at about its size (crf 23, x264's default quality)


class VideoWriter:
    """Write RGB frames [H, W, 3] uint8 to an H.264 mp4 with ``moov`` before ``mdat``
    (faststart: plays in a browser while it loads); the file appears only when closed cleanly
    (frames go to a temporary file beside it, renamed into place at the end). yuv420p needs
    even sides: an odd width or height gets its last column or row repeated.

        with VideoWriter("run.mp4", fps=25) as video:
            video.write(frame)
    """

    def __init__(self, path: str | Path, fps: float):
        self.path, self.fps = Path(path), fps
        self.frames = 0
        self._container: OutputContainer | None = None
        self._stream: VideoStream | None = None
        self._tmp: Path | None = None

    def write(self, rgb: np.ndarray) -> None:
        stream = self._stream
        if stream is None:
            stream = self._open(rgb.shape[1], rgb.shape[0])
        pad = ((0, rgb.shape[0] % 2), (0, rgb.shape[1] % 2), (0, 0))
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(np.pad(rgb, pad, mode="edge")),
                                           format="rgb24")
        frame.pts = self.frames
        self._mux(stream.encode(frame))
        self.frames += 1

    def _open(self, width: int, height: int) -> VideoStream:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temps(self.path)
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".mp4",
                                   dir=self.path.parent)
        os.close(fd)
        self._tmp = Path(tmp)
        container = av.open(str(self._tmp), mode="w", format="mp4",
                            container_options={"movflags": "+faststart"})
        rate = Fraction(self.fps).limit_denominator(1000)
        stream = container.add_stream(CODEC, rate=rate, options={"preset": PRESET})
        stream.width, stream.height = width + width % 2, height + height % 2
        stream.pix_fmt = PIX_FMT
        stream.codec_context.time_base = 1 / rate
        self._container, self._stream = container, stream
        return stream

    def _mux(self, packets: list[av.Packet]) -> None:
        assert self._container is not None  # _open sets it with the stream
        self._container.mux(packets)

    def close(self, keep: bool = True) -> None:
        """Finish the file and move it into place (``keep=False`` discards it)."""
        if self._stream is None:
            return
        assert self._container is not None and self._tmp is not None  # _open sets all three
        try:
            if keep:
                self._mux(self._stream.encode(None))  # flush the encoder's delayed frames
        finally:
            self._container.close()
            self._container = self._stream = None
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
