"""Perception off the control loop: frames go to a background thread that runs the terrain
model; the loop keeps using the last answer until a new one arrives.

Two ways to hand answers over:

* free-running (``latency_steps=None``): an answer is used as soon as the thread has it, so
  which control step first sees it depends on wall time (for slow models, e.g. Gemini);
* scheduled (``latency_steps=L``): the answer to a frame taken at step k is used from step
  k + L on, the loop waiting for the thread only if it is not ready by then. Runs with the
  same seed are then the same run, whatever the machine's load.

Every answer, the model's or the fallback's, goes through the consistency rule
(``perception.consistency.consistent``) here, where it becomes the query the agent uses.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Sequence

from perception.consistency import consistent
from perception.errors import PerceptionError
from perception.models import TerrainModel
from rsg.contexts import EnvQuery
from sim.cameras import CameraFrame

ANSWER_TIMEOUT_S = 60.0  # scheduled: the longest the loop waits for a due answer


class PerceptionWorker:
    """One background thread; ``submit`` never blocks, ``latest`` returns the newest answer
    due (see the module docstring). Free-running, a frame arriving while the model is busy
    replaces the waiting one; scheduled, every frame is answered in order."""

    def __init__(self, model: TerrainModel, fallback: TerrainModel | None = None,
                 latency_steps: int | None = None) -> None:
        if latency_steps is not None and latency_steps < 0:
            raise ValueError(f"latency_steps must be >= 0, got {latency_steps}")
        self.model, self.fallback = model, fallback
        self.latency_steps = latency_steps
        self._lock = threading.Condition()
        self._pending: deque[tuple[int, Sequence[CameraFrame]]] = deque()
        self._done: dict[int, EnvQuery | None] = {}  # scheduled: answers by ticket
        self._due: deque[tuple[int, int]] = deque()  # scheduled: (due step, ticket)
        self._tickets = 0
        self._latest: EnvQuery | None = None
        self._stop = False
        self.answers = 0
        self.failures: list[str] = []
        self._thread = threading.Thread(target=self._work, daemon=True)
        self._thread.start()

    def submit(self, frames: Sequence[CameraFrame], step: int = 0) -> None:
        """Queue frames taken at control step ``step``."""
        with self._lock:
            ticket, self._tickets = self._tickets, self._tickets + 1
            if self.latency_steps is None:
                self._pending.clear()
            else:
                self._due.append((step + self.latency_steps, ticket))
            self._pending.append((ticket, frames))
            self._lock.notify_all()

    def latest(self, step: int = 0) -> EnvQuery | None:
        """The newest answer usable at control step ``step``."""
        with self._lock:
            while self._due and self._due[0][0] <= step:
                _, ticket = self._due.popleft()

                def answered(t: int = ticket) -> bool:
                    return t in self._done or self._stop

                if not self._lock.wait_for(answered, ANSWER_TIMEOUT_S):
                    raise RuntimeError(f"perception gave no answer in {ANSWER_TIMEOUT_S} s")
                answer = self._done.pop(ticket, None)
                if answer is not None:
                    self._latest = answer
                    self.answers += 1
            return self._latest

    def wait_first(self, timeout_s: float = 60.0) -> EnvQuery | None:
        """Block until the answer to the first frame (used once, before the robot moves)."""
        with self._lock:  # a reentrant lock: ``latest`` may take it again
            if self.latency_steps is not None and self._due:
                return self.latest(self._due[0][0])  # scheduled: the first one is due now
            self._lock.wait_for(lambda: self._latest is not None or self._stop, timeout_s)
            return self._latest

    def _work(self) -> None:
        while True:
            with self._lock:
                self._lock.wait_for(lambda: self._pending or self._stop)
                if self._stop:
                    return
                ticket, frames = self._pending.popleft()
            answer = self._perceive(frames)
            with self._lock:
                if self.latency_steps is None:
                    if answer is not None:
                        self._latest = answer
                        self.answers += 1
                else:
                    self._done[ticket] = answer
                self._lock.notify_all()

    def _perceive(self, frames: Sequence[CameraFrame]) -> EnvQuery | None:
        """The model's answer, the fallback's when it fails (None without a fallback), made
        consistent."""
        try:
            answer = self.model.perceive(frames)
        except PerceptionError as err:
            self.failures.append(str(err))
            if self.fallback is None:
                return None
            answer = self.fallback.perceive(frames)
        return consistent(answer)

    def close(self) -> None:
        with self._lock:
            self._stop = True
            self._lock.notify_all()
        self._thread.join(timeout=10.0)
