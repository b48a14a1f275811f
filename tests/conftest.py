import os

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering, before mujoco is imported
