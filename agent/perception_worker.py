"""Perception off the control loop: frames go to a background thread that runs the terrain
model; the loop keeps using the last answer until a new one arrives."""

from __future__ import annotations

import threading
from collections.abc import Sequence

from perception.errors import PerceptionError
from perception.models import TerrainModel
from rsg.contexts import EnvQuery
from sim.cameras import CameraFrame


class PerceptionWorker:
    """One background thread; ``submit`` never blocks (a frame arriving while the model is
    busy replaces the waiting one), ``latest`` returns the newest answer."""

    def __init__(self, model: TerrainModel, fallback: TerrainModel | None = None) -> None:
        self.model, self.fallback = model, fallback
        self._lock = threading.Condition()
        self._pending: Sequence[CameraFrame] | None = None
        self._latest: EnvQuery | None = None
        self._stop = False
        self.answers = 0
        self.failures: list[str] = []
        self._thread = threading.Thread(target=self._work, daemon=True)
        self._thread.start()

    def submit(self, frames: Sequence[CameraFrame]) -> None:
        with self._lock:
            self._pending = frames
            self._lock.notify()

    def latest(self) -> EnvQuery | None:
        with self._lock:
            return self._latest

    def wait_first(self, timeout_s: float = 60.0) -> EnvQuery | None:
        """Block until the first answer (used once, before the robot moves)."""
        with self._lock:
            self._lock.wait_for(lambda: self._latest is not None or self._stop, timeout_s)
            return self._latest

    def _work(self) -> None:
        while True:
            with self._lock:
                self._lock.wait_for(lambda: self._pending is not None or self._stop)
                if self._stop:
                    return
                frames, self._pending = self._pending, None
            try:
                answer = self.model.perceive(frames)
            except PerceptionError as err:
                self.failures.append(str(err))
                if self.fallback is None:
                    continue
                answer = self.fallback.perceive(frames)
            with self._lock:
                self._latest = answer
                self.answers += 1
                self._lock.notify_all()

    def close(self) -> None:
        with self._lock:
            self._stop = True
            self._lock.notify_all()
        self._thread.join(timeout=10.0)
