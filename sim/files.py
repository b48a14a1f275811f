"""Atomic file writes: write to a temporary file beside the target, fsync it, then rename, so
a crash never leaves a half-written file where a good one is expected; the temporary files a
killed write left behind are removed by the next write of the same target."""

from __future__ import annotations

import glob
import json
import os
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

FILE_MODE = 0o644  # mkstemp makes files private; a published result is readable
STALE_TEMP_S = 60.0  # a temporary file this old belongs to a write that was killed


def publish(tmp: Path, path: Path) -> None:
    """Move a finished temporary file into place, on disk before the rename (fsync) and
    readable like any file the user writes."""
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    os.chmod(tmp, FILE_MODE)
    os.replace(tmp, path)


def remove_stale_temps(path: Path, older_than_s: float = STALE_TEMP_S) -> list[Path]:
    """Remove the temporary files of earlier writes of ``path`` that were killed (older than
    ``older_than_s``, so a write in progress elsewhere keeps its own); returns them."""
    now, removed = time.time(), []
    for tmp in path.parent.glob(f".{glob.escape(path.name)}.*{glob.escape(path.suffix)}"):
        try:
            if now - tmp.stat().st_mtime > older_than_s:
                tmp.unlink()
                removed.append(tmp)
        except FileNotFoundError:  # removed meanwhile by another write
            continue
    return removed


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``, on error it
    is removed and ``path`` is untouched."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        publish(Path(tmp), path)
    finally:
        Path(tmp).unlink(missing_ok=True)


def write_json(path: str | Path, data: Any) -> None:
    """Write ``data`` as indented JSON, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2) + "\n")


MAX_IMAGE_PIXELS = 4096 * 4096  # a camera frame or a sketch; far beyond either


def read_rgb(path: str | Path) -> np.ndarray:
    """An image file as RGB [H, W, 3] uint8; a file that is not a readable image, or one of
    more than ``MAX_IMAGE_PIXELS`` pixels, is a ``ValueError`` naming it (opencv refuses a
    header claiming over 2^30 pixels before it allocates)."""
    import cv2

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no image file {path}")
    try:
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    except cv2.error as err:
        raise ValueError(f"{path}: not a readable image ({' '.join(str(err).split())})") from None
    if bgr is None:
        raise ValueError(f"{path}: not a readable image")
    if bgr.shape[0] * bgr.shape[1] > MAX_IMAGE_PIXELS:
        raise ValueError(f"{path}: {bgr.shape[1]} x {bgr.shape[0]} pixels; an image is at most "
                         f"{MAX_IMAGE_PIXELS} pixels")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
