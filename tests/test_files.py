"""Atomic writes: the target is replaced whole or not at all, and a killed write's temporary
file is removed by the next write of the same target."""

import os
import time

import pytest

from sim.files import STALE_TEMP_S, atomic_path, write_json


def test_a_failed_write_leaves_the_target_and_no_temporary(tmp_path):
    target = tmp_path / "graph.json"
    write_json(target, {"a": 1})
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("killed")
    assert target.read_text() == '{\n  "a": 1\n}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["graph.json"]


def test_the_next_write_removes_a_killed_writes_temporary(tmp_path):
    target = tmp_path / "weights.npz"
    stale = tmp_path / ".weights.npz.abc123.npz"  # what mkstemp names a temporary
    fresh = tmp_path / ".weights.npz.def456.npz"  # a write in progress elsewhere
    other = tmp_path / ".other.npz.ghi789.npz"  # another target's
    for path in (stale, fresh, other):
        path.write_bytes(b"x" * 470)
    old = time.time() - 2 * STALE_TEMP_S
    os.utime(stale, (old, old))
    os.utime(other, (old, old))
    with atomic_path(target) as tmp:
        tmp.write_bytes(b"new")
    assert target.read_bytes() == b"new"
    assert not stale.exists() and fresh.exists() and other.exists()
    assert oct(target.stat().st_mode & 0o777) == "0o644"


def test_images_that_are_not_images_or_claim_too_many_pixels_are_refused_by_name(tmp_path):
    import re
    import struct
    import zlib

    import cv2
    import numpy as np

    from sim.files import read_rgb

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    huge = tmp_path / "huge.png"  # a 100 000 x 100 000 header over 100 bytes of data
    huge.write_bytes(b"\x89PNG\r\n\x1a\n"
                     + chunk(b"IHDR", struct.pack(">IIBBBBB", 100_000, 100_000, 8, 2, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(b"\x00" * 100)) + chunk(b"IEND", b""))
    text = tmp_path / "text.png"
    text.write_text("not an image")
    for path in (huge, text):
        with pytest.raises(ValueError, match=re.escape(f"{path}: not a readable image")):
            read_rgb(path)
    good = tmp_path / "good.png"
    cv2.imwrite(str(good), np.full((4, 6, 3), (10, 20, 30), np.uint8))  # BGR on disk
    np.testing.assert_array_equal(read_rgb(good)[0, 0], [30, 20, 10])
