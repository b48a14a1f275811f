"""The sketch pad's runs: the agent walks a sketch on a course of its terrain in a worker
thread, one run at a time, each in its own folder (``run.mp4``, ``decisions.jsonl``,
``summary.json``), known by an id the server made; the page polls its progress."""

from __future__ import annotations

import json
import logging
import threading
import uuid
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

from agent.loop import Agent, AgentConfig
from agent.profiles import sketch_intent
from agent.progress import RunStatus
from agent.ui.api import RunRequest
from perception.offline import OfflineTerrainModel
from rsg.errors import one_line
from rsg.graph.trained import TrainedGraph
from rsg.skills.library import SkillLibrary
from sim.course import Course, single_env_course
from sim.terrain import EnvParams

log = logging.getLogger(__name__)
MAX_WAITING = 3  # runs queued behind the one running; more are refused
BEHIND_M, AHEAD_MARGIN_M, MAX_AHEAD_M, WIDTH_M = 2.0, 3.0, 150.0, 8.0
RunPhase = Literal["queued", "running", "done", "failed", "cancelled"]


def sketch_course(env: EnvParams, seconds: float, speed_mps: float) -> Course:
    """A course of one terrain instance, as long as the run needs (a margin past where its
    time at its speed takes the robot, at most ``MAX_AHEAD_M``)."""
    ahead_m = min(speed_mps * seconds + AHEAD_MARGIN_M, MAX_AHEAD_M)
    return single_env_course(env, back_m=BEHIND_M, ahead_m=ahead_m, width_m=WIDTH_M)


class RunCancelled(Exception):
    """Raised into a run from its progress callback when the server closes."""


class Busy(Exception):
    """Too many runs are waiting."""


@dataclass
class Run:
    """One run of a sketch: where it stands and what it wrote."""

    id: str
    out: Path
    seconds: float
    phase: RunPhase = "queued"
    status: RunStatus | None = None  # the last control step's
    summary: dict | None = None
    decisions: list[dict] = field(default_factory=list)
    error: str | None = None

    def view(self) -> dict:
        """What ``GET /api/run/ID`` answers."""
        video = self.phase == "done" and (self.out / "run.mp4").is_file()
        return {"id": self.id, "state": self.phase, "seconds": self.seconds,
                "progress": None if self.status is None else asdict(self.status),
                "summary": self.summary, "decisions": self.decisions, "error": self.error,
                "video": f"/api/run/{self.id}/video" if video else None}


class RunWorker:
    """Runs sketches with the agent in one background thread, on the server's graph and
    library (loaded once), offline perception."""

    def __init__(self, graph: TrainedGraph, library: SkillLibrary, out: Path) -> None:
        self.graph, self.library, self.out = graph, library, Path(out)
        self.terrain = OfflineTerrainModel()
        self._runs: dict[str, Run] = {}
        self._lock = threading.Lock()
        self._closing = threading.Event()
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="rsg-ui-run")

    def submit(self, request: RunRequest) -> Run:
        """Queue a run; ``Busy`` when ``MAX_WAITING`` are waiting already."""
        with self._lock:
            if sum(r.phase == "queued" for r in self._runs.values()) >= MAX_WAITING:
                raise Busy(f"{MAX_WAITING} runs are waiting already")
            run_id = uuid.uuid4().hex
            run = Run(run_id, self.out / run_id, request.run_s())
            self._runs[run_id] = run
        self._pool.submit(self._execute, run, request)
        return run

    def get(self, run_id: str) -> Run | None:
        with self._lock:
            return self._runs.get(run_id)

    def close(self) -> None:
        """Cancel the waiting runs and stop the one running at its next control step."""
        self._closing.set()
        self._pool.shutdown(wait=True, cancel_futures=True)

    def _progress(self, run: Run, status: RunStatus) -> None:
        if self._closing.is_set():
            raise RunCancelled("the server is closing")
        run.status = status

    def _execute(self, run: Run, request: RunRequest) -> None:
        """Walk the sketch on a course of the request's terrain; the outcome into ``run``."""
        run.phase = "running"
        try:
            intent = sketch_intent(request.path(), request.speed_mps, run.seconds)
            agent = Agent(self.graph, self.library, self.terrain,
                          AgentConfig(pushes=request.pushes), fallback=self.terrain)
            course = sketch_course(request.env, run.seconds, request.speed_mps)
            run.summary = agent.run([intent], course, request.seed, run.out,
                                    progress=lambda s: self._progress(run, s))
            run.decisions = [json.loads(line) for line in
                             (run.out / "decisions.jsonl").read_text().splitlines()]
            run.phase = "done"
        except RunCancelled:
            run.phase = "cancelled"
        except Exception as err:  # the run's failure is the page's to show
            log.exception("run %s failed", run.id)
            run.phase, run.error = "failed", one_line(err)
