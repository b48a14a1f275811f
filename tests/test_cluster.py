"""A quick library build on a Ray cluster (a head on 127.0.0.1 with 2 worker CPUs) writes the
same skills, checksum for checksum, as the local build; so does one whose worker is killed
mid-build (Ray runs the task again). The local pools share the cores out."""

import json
import os
import secrets
import signal
import socket
import subprocess
import sys
import tempfile
import time
from importlib.util import find_spec
from pathlib import Path

import pytest

from rsg.cli import main
from rsg.cluster import worker_pool
from rsg.errors import UserError

needs_ray = pytest.mark.skipif(find_spec("ray") is None, reason="Ray is not installed")
ROOT = Path(__file__).resolve().parents[1]
TOKEN = secrets.token_hex(32)  # Ray's token authentication: the head's, every driver's


def checksums(library: Path) -> dict[str, str]:
    manifest = json.loads((library / "manifest.json").read_text())
    return {r["meta"]["id"]: r["sha256"] for r in manifest["skills"]}


def environment() -> dict[str, str]:
    """The head's, its workers' and the driver's: this checkout first on the path, one
    authentication token."""
    path = os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])
    return {**os.environ, "PYTHONPATH": path, "RAY_AUTH_TOKEN": TOKEN,
            "RAY_USAGE_STATS_ENABLED": "0"}


@pytest.fixture(scope="module")
def head():
    """A Ray head on 127.0.0.1 with 2 CPUs, stopped with its process group."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    temp = tempfile.mkdtemp(prefix="ray", dir="/tmp")  # short: Ray's socket paths are limited
    ray_cli = Path(sys.executable).with_name("ray")
    proc = subprocess.Popen(
        [str(ray_cli), "start", "--head", "--block", "--node-ip-address", "127.0.0.1",
         "--port", str(port), "--num-cpus", "2", "--include-dashboard", "false",
         "--temp-dir", temp, "--disable-usage-stats"],
        env=environment(), start_new_session=True, stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL)
    address = f"127.0.0.1:{port}"
    try:
        for _ in range(120):  # the head listens within seconds, a minute on a busy machine
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(1)
        else:
            pytest.fail("the Ray head did not start")
        yield address
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)


@pytest.fixture(scope="module")
def local_build(tmp_path_factory) -> dict[str, str]:
    path = tmp_path_factory.mktemp("local")
    assert main(["library", "build", "--quick", "--path", str(path)]) == 0
    return checksums(path)


def ray_build(address: str, path: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "rsg.cli", "library", "build", "--quick", "--ray", address,
         "--path", str(path)], env=environment(), cwd=ROOT, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)


def running_tasks() -> list[int]:
    """Ids of the Ray worker processes running one of our tasks now."""
    pids = []
    for proc in Path("/proc").iterdir():
        try:
            title = (proc / "cmdline").read_bytes().split(b"\0")[0].decode()
        except (OSError, UnicodeDecodeError):
            continue
        if title.startswith("ray::_run_task"):
            pids.append(int(proc.name))
    return pids


@needs_ray
def test_a_ray_build_writes_the_local_builds_skills(head, local_build, tmp_path):
    build = ray_build(head, tmp_path)
    out, _ = build.communicate(timeout=600)
    assert build.returncode == 0, out
    assert checksums(tmp_path) == local_build and len(local_build) == 3


@needs_ray
def test_a_ray_build_survives_a_killed_worker(head, local_build, tmp_path):
    build = ray_build(head, tmp_path)
    killed = None
    while killed is None and build.poll() is None:
        busy = running_tasks()
        if busy:
            killed = busy[0]
            os.kill(killed, signal.SIGKILL)
        time.sleep(0.2)
    out, _ = build.communicate(timeout=600)
    assert killed is not None, "no task was seen running"
    assert build.returncode == 0, out
    assert checksums(tmp_path) == local_build


def test_without_ray_the_message_names_the_extra(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    with pytest.raises(UserError, match=r"pip install 'rsg-a1\[ray\]'"):
        worker_pool(2, "")
    assert main(["library", "build", "--quick", "--ray", "--path", str(tmp_path)]) == 2
    assert "pip install 'rsg-a1[ray]'" in capsys.readouterr().err


def _threads(_: int) -> str:
    return os.environ["RSG_SIM_THREADS"]


def test_local_workers_share_the_cores(monkeypatch):
    from sim import threads

    monkeypatch.setattr(threads.os, "sched_getaffinity", lambda pid: {0, 1, 2, 3})
    with worker_pool(2) as pool:  # forked: 4 cores, 2 threads each
        assert set(pool.map(_threads, range(4))) == {"2"}
