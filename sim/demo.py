"""The simulator demo: a tour of the default parkour course, filmed by the chase camera.

Until the skills land (a later issue makes this the parkour run) the robot holds its default
pose: it is dropped onto each segment in turn (at its most even spot, trunk parallel to the
slope) and stands there for a while under the PD loop, with domain randomisation on, so the
video shows every terrain of the course with the robot on it. Writes ``demo.mp4``,
``terrains.png`` (the first-person view of each of the 12 classes) and ``summary.json``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rich.progress import track

from sim import constants as c
from sim.cameras import gallery, render_ego, save_png
from sim.env import QuadrupedEnv
from sim.files import write_json
from sim.terrain import ENV_CLASSES
from sim.video import VideoWriter, overlay
from sim.world import World, footprint_relief

VIDEO_FPS = 25
STAND_ACTION = np.zeros(c.NUM_JOINTS, dtype=np.float32)


def _standing_spot(world: World, k: int) -> float:
    """The x in the middle half of segment ``k`` where the ground under the footprint is most
    even (a robot holding its pose on a stair edge tips over)."""
    x0, x1 = world.terrain.segment_x_m[k : k + 2]
    candidates = np.arange(x0 + 0.3 * (x1 - x0), x0 + 0.7 * (x1 - x0), world.terrain.res_m)
    candidates = candidates[np.argsort(np.abs(candidates - (x0 + x1) / 2))]  # middle first
    slope = world.instances[k].slope_rad
    return float(min(candidates, key=lambda x: np.ptp(footprint_relief(world.terrain, x, slope))))


def run_demo(out: Path, seconds: float = 12.0, seed: int = 0, gallery_frames: bool = True
             ) -> dict:
    """Run the demo into folder ``out`` (``seconds`` of video in all); returns the summary."""
    env = QuadrupedEnv(render_mode="rgb_array", width=640, height=360)
    env.reset(seed=seed, options={"course": "default"})
    course = env.world.course
    per_segment = max(round(seconds / len(course.segments) / c.POLICY_DT_S), 1)
    frame_every = round(1.0 / (VIDEO_FPS * c.POLICY_DT_S))
    stops = []
    with VideoWriter(Path(out) / "demo.mp4", VIDEO_FPS) as video:
        for k in track(range(len(course.segments)), description="course tour"):
            params = env.world.instances[k]
            x_stand = _standing_spot(env.world, k)
            env.reset(options={"spawn_x_m": x_stand})
            heights, fell = [], False
            for step in range(per_segment):
                _, _, terminated, _, _ = env.step(STAND_ACTION)
                heights.append(float(env.sim.state.base_height[0]))
                fell = fell or terminated
                if step % frame_every == 0:
                    frame = env.render()
                    assert frame is not None  # render_mode="rgb_array"
                    video.write(overlay(frame, [
                        f"segment {k + 1}/{len(course.segments)}: {params.env_class}",
                        f"friction {params.friction:.2f}  flatness {params.flatness:.1f}  "
                        f"slope {params.slope_rad:+.2f} rad",
                        f"trunk height {heights[-1]:.3f} m  (standing, default pose)"]))
            stops.append({**params.model_dump(), "x_m": round(x_stand, 2), "fell": fell,
                          "mean_trunk_height_m": round(float(np.mean(heights)), 4)})
    env.close()
    if gallery_frames:
        frames = {name: render_ego(cls.midpoint(), seed=seed).rgb
                  for name, cls in track(ENV_CLASSES.items(), description="terrain views")}
        save_png(Path(out) / "terrains.png", gallery(frames))
    summary = {
        "course": course.name, "course_length_m": course.length_m, "seconds": seconds,
        "video": str(Path(out) / "demo.mp4"), "video_frames": video.frames,
        "terrains": str(Path(out) / "terrains.png") if gallery_frames else None,
        "falls": sum(s["fell"] for s in stops), "segments": stops,
    }
    write_json(Path(out) / "summary.json", summary)
    return summary
