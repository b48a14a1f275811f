"""Videos: H.264 mp4s with the index up front, written atomically, that a browser plays."""

import html
import json
import os
import re
import shutil
import subprocess
import threading
from fractions import Fraction
from functools import partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import av
import numpy as np
import pytest

from sim.video import VideoWriter

PAGE = """<!doctype html><html><body><video id="v" src="clip.mp4" muted preload="auto"></video>
<pre id="out">pending</pre><script>
const v = document.getElementById("v"), out = document.getElementById("out");
v.addEventListener("loadeddata", () => { out.textContent = JSON.stringify(
  {readyState: v.readyState, duration: v.duration, width: v.videoWidth, height: v.videoHeight}); });
v.addEventListener("error", () => { out.textContent = JSON.stringify({error: v.error.code}); });
</script></body></html>"""


def _write_clip(path: Path, frames: int, height: int, width: int, fps: float) -> int:
    """Write ``frames`` flat grey frames, frame k of value 8 k; returns the writer's count."""
    with VideoWriter(path, fps=fps) as video:
        for k in range(frames):
            video.write(np.full((height, width, 3), 8 * k, dtype=np.uint8))
    return video.frames


def _top_level_boxes(path: Path) -> list[str]:
    """The types of an mp4's top-level boxes, in file order."""
    data, boxes, at = path.read_bytes(), [], 0
    while at < len(data):
        size = int.from_bytes(data[at:at + 4], "big")
        boxes.append(data[at + 4:at + 8].decode("ascii"))
        if size == 1:  # a 64-bit size follows the type
            size = int.from_bytes(data[at + 8:at + 16], "big")
        at = len(data) if size == 0 else at + size
    return boxes


def test_video_is_h264_yuv420p_with_moov_before_mdat(tmp_path):
    path = tmp_path / "clip.mp4"
    assert _write_clip(path, 12, 64, 80, fps=12.5) == 12
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        assert (stream.codec_context.name, stream.codec_context.pix_fmt) == ("h264", "yuv420p")
        assert (stream.width, stream.height, stream.average_rate) == (80, 64, Fraction(25, 2))
        means = [frame.to_ndarray(format="rgb24").mean() for frame in container.decode(stream)]
    np.testing.assert_allclose(means, 8 * np.arange(12), atol=2)  # every frame, in order
    boxes = _top_level_boxes(path)
    assert boxes.index("moov") < boxes.index("mdat")  # faststart


def test_odd_sized_frames_are_padded_to_even_sides(tmp_path):
    path = tmp_path / "odd.mp4"
    _write_clip(path, 3, 33, 47, fps=10)
    with av.open(str(path)) as container:
        frames = [frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)]
    assert len(frames) == 3 and frames[0].shape == (34, 48, 3)
    assert abs(float(frames[2][-1, -1].mean()) - 16) <= 2  # the repeated edge, not black


def test_video_writer_leaves_nothing_when_interrupted(tmp_path):
    path = tmp_path / "broken.mp4"
    with pytest.raises(RuntimeError), VideoWriter(path, fps=10) as video:
        video.write(np.zeros((32, 32, 3), dtype=np.uint8))
        raise RuntimeError("crash mid-recording")
    assert list(tmp_path.iterdir()) == []


def _browser_report(chromium: str, folder: Path) -> dict:
    """What a headless Chromium's <video> says of ``folder/clip.mp4`` once it loaded a frame,
    served over http like any page."""
    (folder / "index.html").write_text(PAGE)
    handler = partial(SimpleHTTPRequestHandler, directory=str(folder))
    with ThreadingHTTPServer(("127.0.0.1", 0), handler) as server:
        threading.Thread(target=server.serve_forever, daemon=True).start()
        try:
            dom = subprocess.run(
                [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--dump-dom",
                 f"--user-data-dir={folder / 'profile'}",
                 f"http://127.0.0.1:{server.server_address[1]}/index.html"],
                capture_output=True, text=True, timeout=120, check=True).stdout
        finally:
            server.shutdown()
    match = re.search(r'<pre id="out">(.*?)</pre>', dom, re.S)
    assert match, f"no report in the page:\n{dom[:2000]}"
    return json.loads(html.unescape(match.group(1)))


def test_a_written_video_plays_in_headless_chromium(tmp_path):
    chromium = shutil.which("chromium")
    if chromium is None:
        if os.environ.get("CI"):
            pytest.fail("CI installs chromium (.ci/run) but none is on PATH")
        pytest.skip("no chromium on PATH (Debian: apt-get install chromium; .ci/run does)")
    _write_clip(tmp_path / "clip.mp4", 30, 64, 96, fps=12.5)
    report = _browser_report(chromium, tmp_path)
    assert report.get("readyState", 0) >= 2, report  # HAVE_CURRENT_DATA: a frame decoded
    assert (report["width"], report["height"]) == (96, 64)
    assert report["duration"] == pytest.approx(30 / 12.5, abs=0.1)
