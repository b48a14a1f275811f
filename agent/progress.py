"""What ``rsg run`` and ``rsg parkour`` show a person: a status line on stderr while the
agent runs (``StatusLine``, fed a ``RunStatus`` every control step), and the plan and the
summary as a few readable lines (``--json`` prints the summary itself)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TextIO


@dataclass(frozen=True)
class RunStatus:
    """One control step of a run, as the status line shows it."""

    t_s: float
    x_m: float
    course_length_m: float
    segment: int  # from 0
    segments: int
    env_class: str  # the segment's own class (not the perceived one)
    mode: str
    skill: str
    falls: int

    def line(self) -> str:
        return (f"t {self.t_s:5.1f} s  x {self.x_m:5.1f}/{self.course_length_m:.1f} m  "
                f"segment {self.segment + 1}/{self.segments} {self.env_class}  "
                f"{self.mode} {self.skill}  falls {self.falls}")


StatusSink = Callable[[RunStatus], None]  # what a run tells of each control step


class StatusLine:
    """``RunStatus`` to a stream: on a terminal one line rewritten in place (at most every
    ``every_s`` of wall time); elsewhere (a file, a pipe) a line whenever the segment, the
    mode, the skill or the falls change."""

    def __init__(self, stream: TextIO | None = None, every_s: float = 0.2) -> None:
        self.stream = stream or sys.stderr
        self.live = self.stream.isatty()
        self.every_s = every_s
        self._last_write = -float("inf")
        self._last_key: tuple | None = None
        self._open = False  # a live line is on the terminal, not yet ended

    def __call__(self, status: RunStatus) -> None:
        if self.live:
            now = time.monotonic()
            if now - self._last_write >= self.every_s:
                self.stream.write(f"\r\x1b[K{status.line()}")
                self.stream.flush()
                self._last_write, self._open = now, True
            return
        key = (status.segment, status.mode, status.skill, status.falls)
        if key != self._last_key:
            self.stream.write(status.line() + "\n")
            self.stream.flush()
            self._last_key = key

    def close(self) -> None:
        """End a live line, so that what follows starts on a line of its own."""
        if self._open:
            self.stream.write("\n")
            self.stream.flush()
            self._open = False


def plan_text(plan: dict) -> str:
    """A parsed command (``agent.cli.plan``), one line per intent."""
    lines = [f"plan ({plan['source']}):"]
    for n, intent in enumerate(plan["intents"], 1):
        what = "hold the pose" if intent["hold"] else intent["task"] or "free motion"
        if intent["distance_m"] is not None:
            extent = f"for {intent['distance_m']:g} m (about {intent['seconds']:.1f} s)"
        elif intent["until_env"] is not None:
            extent = f"until {intent['until_env']}"
        else:
            extent = f"for {intent['seconds']:.1f} s"
        c = intent["command"]
        lines.append(f"  {n}. {what} {extent}: vx {c['vx_mps']:.2f} m/s, vy "
                     f"{c['vy_mps']:.2f} m/s, yaw rate {c['yaw_rate_radps']:.2f} rad/s"
                     f"{', jumping' if intent['jump'] else ''}  ({intent['text']!r})")
    return "\n".join(lines + _words(plan))


def summary_text(summary: dict, files: list[str]) -> str:
    """A run's summary (``Agent.run``, with what ``rsg run`` adds) in a few lines, and the
    ``files`` it wrote."""
    s = summary
    per_class = ", ".join(f"{c} {n}" for c, n in sorted(s["falls_per_class"].items()))
    skills = list(dict.fromkeys(s["skills_used"]))
    lines = [
        f"distance: {s['distance_m']:.2f} m of a {s['course_length_m']:.1f} m course, its end "
        f"{'reached' if s['completed'] else 'not reached'}; {s['sim_s']:.1f} simulated s in "
        f"{s['wall_s']:.1f} wall s ({s['sim_s'] / max(s['wall_s'], 1e-9):.2f}x real time)",
        f"falls: {s['falls']}{f' ({per_class})' if per_class else ''}; recoveries "
        f"{s['recoveries']}, given up {s['recovery_failed']}; stalls {s['stalls']}",
        f"skills ({', '.join(s['modes_used'])}; {len(s['skills_used'])} switches): "
        f"{', '.join(skills)}",
        f"composed: {len(s['composed'])} composites in {s['compose_wall_s']:.1f} s; "
        f"perception: {s['perception_answers']} answers, {s['perception_failures']} failed",
    ]
    if "intents_source" in s:
        lines.append(f"intents: {s['intents_source']} (startup {s['startup_wall_s']:.2f} s)")
        lines += _words(s)
    if "learned" in s:
        grown = f": {', '.join(s['grown'])}" if s["grown"] else ""
        lines.append(f"learned: {len(s['learned'])} composites kept, {len(s['grown'])} new "
                     f"in the library{grown}")
    lines.append(f"wrote {', '.join(files)}")
    return "\n".join(lines)


def _words(parsed: dict) -> list[str]:
    """The words a command's parser did not understand or skipped, when there are any."""
    return [f"{name}: {', '.join(parsed[key])}" for key, name in
            (("unknown_words", "unknown words"), ("ignored_words", "ignored words"))
            if parsed.get(key)]
