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
