"""Natural-language commands -> an ordered list of ``TaskIntent``.

Two readers produce the same pydantic model: an offline parser (the default without an API
key, and the fallback on any LLM error) and Gemini with the intent prompt and a response
schema (``agent.llm_intents``). The offline grammar, clause by clause (clauses split at
"then", ";", "," and "and", except in a compound direction: "forward and to the right" is one
diagonal direction):

* verbs: walk/go/move/step, run, trot, pace, crawl, gallop, sidestep/strafe, turn/spin/rotate,
  jump/hop/leap, roll, stand up/get up, back up; stand (still)/stop/wait/stay/hold/pause hold
  the standing pose (``TaskIntent.hold``);
* directions: forward/ahead/straight, backward/back, left, right, clockwise,
  counter-clockwise/anticlockwise, in place, diagonally;
* speeds: slowly/slow, fast/quickly, "at 0.5 m/s"; amounts: "for 3 s", "2 m", "90 degrees",
  in digits or words ("for three meters", "ninety degrees", "a second", "half a meter");
  "turn around" is a half turn;
* repetition: "twice", "three times", "N times" (1 to ``MAX_REPEATS``); "until the stairs"
  (an env class to reach).

Commands over ``MAX_COMMAND_CHARS`` are refused, and every pattern runs in linear time, so no
command string can stall the parser.

A clause maps to one of the 31 table tasks when its verb, direction and speed name one, and
to a free CoM description otherwise (e.g. "walk forward at 0.45 m/s", "walk diagonally
left"). Words outside the grammar are reported by name (``unknown_words``), and so are the
grammar's words that carry nothing (``ignored_words``: "please", "the"); a command that
yields no intent raises ``IntentError`` naming what was not understood, so nothing runs on it.
"""

from __future__ import annotations

import math
import re

from pydantic import BaseModel, ConfigDict, Field, model_validator

from sim.tasks import TASKS, Task, TaskKind, get_task
from sim.terrain import ENV_CLASSES

DEFAULT_TURN_RAD = math.pi / 2  # "turn left": a quarter turn
DEFAULT_DURATION_S = 4.0
SLOW_MPS, NORMAL_MPS, FAST_MPS = 0.3, 0.6, 1.0

_ONES = ("one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten",
         "eleven", "twelve", "thirteen", "fourteen", "fifteen", "sixteen", "seventeen",
         "eighteen", "nineteen", "twenty")
_TENS = ("thirty", "forty", "fifty", "sixty", "seventy", "eighty", "ninety")
NUMBER_WORDS = {"once": 1, "twice": 2, "thrice": 3, **{w: n for n, w in enumerate(_ONES, 1)},
                **{w: 10 * n for n, w in enumerate(_TENS, 3)}}
MAX_COMMAND_CHARS = 1000  # longer commands are refused (a robot command is a sentence or two)
MAX_REPEATS = 20  # "jump 1000000000000 times" is refused, not unrolled
STOPWORDS = frozenset({
    "a", "an", "the", "please", "robot", "it", "then", "and", "to", "of", "with", "while",
    "by", "now", "again", "keep", "me", "you", "can", "could", "would", "should", "let", "us",
    "go", "do", "make", "some", "bit", "little", "more", "times", "time", "steps", "step",
    "at", "for", "until", "till", "reach", "reaching", "get", "there", "up"})
VERBS = {
    "walk": "walk", "go": "walk", "move": "walk", "head": "walk", "proceed": "walk",
    "take": "walk",  # "take small steps"
    "run": "run", "trot": "trot", "pace": "pace", "crawl": "crawl", "gallop": "gallop",
    "sidestep": "sidestep", "strafe": "sidestep", "shuffle": "sidestep",
    "turn": "turn", "spin": "spin", "rotate": "turn", "jump": "jump", "hop": "jump",
    "leap": "jump", "roll": "roll", "standup": "standup", "back": "back", "walking": "walk",
    "stand": "hold", "stop": "hold", "wait": "hold", "stay": "hold", "hold": "hold",
    "pause": "hold", "freeze": "hold",
    "jumping": "jump", "turning": "turn", "spinning": "spin",
}
DIRECTIONS = {
    "forward": "forward", "forwards": "forward", "ahead": "forward", "straight": "forward",
    "backward": "backward", "backwards": "backward", "back": "backward", "left": "left",
    "right": "right",
    "clockwise": "clockwise", "counterclockwise": "counterclockwise",
    "anticlockwise": "counterclockwise", "place": "place", "diagonally": "diagonal",
    "diagonal": "diagonal", "around": "around", "sideways": "sideways",
}
SPEEDS = {"slowly": "slow", "slow": "slow", "gently": "slow", "carefully": "slow",
          "fast": "fast", "quickly": "fast", "quick": "fast", "rapidly": "fast"}
SMALL = {"small", "tiny", "short"}
UNITS = {"m", "meter", "meters", "metre", "metres", "s", "sec", "secs", "second", "seconds",
         "deg", "degree", "degrees", "rad", "mps", "m/s"}


class IntentError(ValueError):
    """A command that yields nothing to run; the message names what was not understood."""


class TaskIntent(BaseModel):
    """One thing to do: a table task, or a free CoM description (body-frame velocity and
    yaw rate, a jump), for a duration or a distance or until a class of terrain is reached."""

    model_config = ConfigDict(extra="forbid")

    task: str | None = Field(None, description="one of the 31 task names")
    vx_mps: float = Field(0.0, ge=-2.5, le=2.5)
    vy_mps: float = Field(0.0, ge=-2.5, le=2.5)
    yaw_rate_radps: float = Field(0.0, ge=-5.0, le=5.0)
    jump: bool = False
    hold: bool = Field(False, description="hold the standing pose (stand still, stop, wait)")
    duration_s: float | None = Field(None, gt=0.0, le=600.0)
    distance_m: float | None = Field(None, gt=0.0, le=1000.0)
    until_env: str | None = Field(None, description="an environment class to reach")
    text: str = ""

    @model_validator(mode="after")
    def _known_names(self) -> TaskIntent:
        if self.task is not None:
            self.task = get_task(self.task).name
        if self.until_env is not None and self.until_env not in ENV_CLASSES:
            raise ValueError(f"unknown environment class {self.until_env!r}")
        return self

    @property
    def table_task(self) -> Task | None:
        """The table task the intent names, if any."""
        return None if self.task is None else TASKS[self.task]

    @property
    def command(self) -> tuple[float, float, float]:
        """(vx, vy, yaw rate): the task's command, or the free description's."""
        if self.task is not None:
            vx, vy, _, _, _, wz = TASKS[self.task].command
            return vx, vy, wz
        return self.vx_mps, self.vy_mps, self.yaw_rate_radps

    @property
    def kind(self) -> TaskKind:
        """The kind of motion asked for: the task's, else a jump or locomotion."""
        if self.task is not None:
            return TASKS[self.task].kind
        return "jump" if self.jump else "locomotion"

    def seconds(self) -> float:
        """How long it runs (a distance at its speed, or the default duration)."""
        if self.duration_s is not None:
            return self.duration_s
        speed = math.hypot(*self.command[:2])
        if self.distance_m is not None and speed > 1e-6:
            return self.distance_m / speed
        return DEFAULT_DURATION_S


class ParsedCommand(BaseModel):
    intents: list[TaskIntent]
    unknown_words: list[str] = []  # words outside the grammar
    ignored_words: list[str] = []  # words of the grammar that carry nothing ("please", "the")
    source: str = "offline"


# a number starts only where no digit precedes it, so a long digit run is tried once (linear)
_UNIT = r"(?:m/s|mps|m|meters?|metres?|s|secs?|seconds?|deg|degrees?|rad|times)\b"
_AMOUNT = re.compile(r"(?<![\d.])(?P<num>\d+(?:\.\d+)?)\s*(?P<unit>" + _UNIT + ")")
_SPLIT = re.compile(r"\bthen\b|;|,|\band\b")
_UNTIL = re.compile(r"\b(?:until|till)\s+(?:you\s+)?(?:reach\s+|get\s+to\s+)?(?:the\s+)?"
                    r"(?P<what>[a-z ]*)$")  # a clause has no "then", "," or ";" left in it
_UNIT_WORDS = r"(?:meters?|metres?|seconds?|secs?|degrees?)\b"
_HALF_A = re.compile(r"\bhalf\s+an?\s+(?=" + _UNIT_WORDS + ")")  # "half a meter": 0.5
_A = re.compile(r"\ban?\s+(?=" + _UNIT_WORDS + ")")  # "for a second": 1
_NUMBER_WORD_AMOUNT = re.compile(r"\b(?P<word>" + "|".join(NUMBER_WORDS) + r")\s+(?=" + _UNIT
                                 + ")")
# "forward and to the right": one diagonal direction, not two clauses
_COMPOUND_DIRECTION = re.compile(r"\b(forwards?|ahead|backwards?|back)\s+and\s+(?:to\s+the\s+)?"
                                 r"(left|right)\b")
UNTIL_WORDS = {"stairs": "UpStairs", "staircase": "UpStairs", "steps": "UpStairs",
               "ice": "Ice Surface", "grass": "Grassland", "slope": "Marble Slope Uphill",
               "hill": "Grassland Slope Uphill", "sand": "Grass and Sand",
               "rocks": "Uneven Terrains", "pebbles": "Grass and Pebble"}


def _until_env(phrase: str) -> str | None:
    words = phrase.split()
    for name in ENV_CLASSES:  # a class named in full
        if name.lower() in phrase:
            return name
    return next((UNTIL_WORDS[w] for w in words if w in UNTIL_WORDS), None)


def parse_command(command: str) -> ParsedCommand:
    """The offline parser (module docstring)."""
    if len(command) > MAX_COMMAND_CHARS:
        raise IntentError(f"a command is at most {MAX_COMMAND_CHARS} characters, this one "
                          f"has {len(command)}")
    text = command.lower().replace("counter-clockwise", "counterclockwise").replace(
        "anti-clockwise", "anticlockwise").replace("stand up", "standup").replace(
        "get up", "standup").replace("back up", "back backward").replace("in place", "place")
    text = _COMPOUND_DIRECTION.sub(r"\1 \2", text)
    text = _NUMBER_WORD_AMOUNT.sub(lambda m: f"{NUMBER_WORDS[m['word']]} ", text)
    text = _A.sub("1 ", _HALF_A.sub("0.5 ", text))
    intents, unknown, ignored = [], [], []
    for clause in filter(None, (c.strip() for c in _SPLIT.split(text))):
        parsed, words = _parse_clause(clause)
        unknown += words
        ignored += [w for w in re.findall(r"[a-z]+", clause) if w in STOPWORDS]
        intents += parsed
    if not intents:
        what = ", ".join(repr(w) for w in unknown) or repr(command)
        raise IntentError(f"nothing to do in {command!r}: did not understand {what}")
    return ParsedCommand(intents=intents, unknown_words=unknown, ignored_words=ignored)


def _parse_clause(clause: str) -> tuple[list[TaskIntent], list[str]]:
    until = None
    m = _UNTIL.search(clause)
    if m:
        until = _until_env(m["what"])
        clause = clause[: m.start()] + clause[m.end():]
    amounts: dict[str, float | None] = {"m": None, "s": None, "deg": None, "rad": None,
                                        "mps": None, "times": None}
    for a in _AMOUNT.finditer(clause):
        unit = a["unit"]
        key = ("mps" if unit in ("m/s", "mps") else "times" if unit == "times"
               else "deg" if unit.startswith("deg") else "rad" if unit == "rad"
               else "s" if unit.startswith("s") else "m")
        amounts[key] = float(a["num"])
    words = re.findall(r"[a-z/]+", _AMOUNT.sub(" ", clause))
    verb = next((VERBS[w] for w in words if w in VERBS), None)
    directions = [DIRECTIONS[w] for w in words if w in DIRECTIONS]
    speed = next((SPEEDS[w] for w in words if w in SPEEDS), None)
    repeat = amounts["times"] if amounts["times"] is not None else next(
        (NUMBER_WORDS[w] for w in words if w in NUMBER_WORDS), 1)
    if not 1 <= repeat <= MAX_REPEATS or repeat != int(repeat):
        raise IntentError(f"{clause!r}: a repeat count is a whole number from 1 to "
                          f"{MAX_REPEATS}, not {repeat:g}")
    repeat = int(repeat)
    small = any(w in SMALL for w in words)
    known = set(VERBS) | set(DIRECTIONS) | set(SPEEDS) | set(NUMBER_WORDS) | STOPWORDS | \
        SMALL | UNITS | {"place", "stairs", "degrees", "in", "on", "circle", "still", "over"}
    unknown = [w for w in words if w not in known]
    if verb is None and directions:
        verb = "walk"  # "forward 2 m", "left"
    if verb is None:
        return [], unknown
    intent = _intent(verb, directions, speed, small, amounts, until, clause.strip())
    return [intent] * repeat if intent else [], unknown


def _intent(verb: str, directions: list[str], speed: str | None, small: bool,
            amounts: dict, until: str | None, text: str) -> TaskIntent | None:
    d = set(directions)
    extra = {"duration_s": amounts["s"], "distance_m": amounts["m"], "until_env": until,
             "text": text}
    if verb == "jump":
        name = ("Jump Forward" if "forward" in d else "Jump Backward" if "backward" in d
                else "Jump Left" if "left" in d else "Jump Right" if "right" in d
                else "Jump in Place")
        return TaskIntent(task=name, jump=True, **{**extra, "duration_s": extra["duration_s"]
                                                    or 1.0})
    if verb == "roll":
        return TaskIntent(task="Roll", **extra)
    if verb == "standup":
        return TaskIntent(task="Standup", **extra)
    if verb == "hold":
        return TaskIntent(hold=True, **extra)
    if verb in ("turn", "spin"):
        ccw = bool(d & {"left", "counterclockwise"}) or not d & {"right", "clockwise"}
        fast = (verb == "spin" and speed != "slow") or speed == "fast"
        name = ("Spin Counter-clockwise" if ccw else "Spin Clockwise") + ("" if fast else " Slow")
        if "forward" in d or "backward" in d:  # "walk forward turning left"
            name = ("Forward" if "forward" in d else "Backward") + (" Left" if ccw else " Right")
        rate = abs(TASKS[name].command[5]) or 1.0
        angle = math.radians(amounts["deg"]) if amounts["deg"] else amounts["rad"]
        if angle is None and verb == "turn" and extra["duration_s"] is None:
            angle = math.pi if "around" in d else DEFAULT_TURN_RAD  # "turn around": a half
        if angle is not None:
            extra["duration_s"] = angle / rate
        return TaskIntent(task=name, **extra)
    if verb == "back":
        d.add("backward")
    if verb == "sidestep" and not d & {"left", "right"}:
        d.add("left")
    if amounts["mps"] is not None or "diagonal" in d:
        return _free(d, amounts["mps"] or (SLOW_MPS if speed == "slow" else NORMAL_MPS), extra)
    if verb in ("crawl", "trot", "pace", "gallop"):
        return TaskIntent(task=verb.capitalize(), **extra)
    if verb == "run" or (speed == "fast" and "forward" in d | {"forward"} and
                         not d & {"backward", "left", "right"}):
        return TaskIntent(task="Gallop" if verb == "run" and speed == "fast"
                          else "Forward Walking Fast", **extra)
    if small:
        return TaskIntent(task="Small Steps", **extra)
    slow = " Slow" if speed == "slow" else ""
    if "backward" in d:
        if d & {"left", "right"}:
            return TaskIntent(task="Backward Left" if "left" in d else "Backward Right", **extra)
        return TaskIntent(task="Backward Walking" + slow, **extra)
    if d & {"left", "right"} and (verb == "sidestep" or "sideways" in d or "forward" not in d):
        side = "Left" if "left" in d else "Right"
        return TaskIntent(task=f"Sidestep {side}{slow}", **extra)
    if d & {"left", "right"}:
        return TaskIntent(task="Forward Left" if "left" in d else "Forward Right", **extra)
    return TaskIntent(task="Forward Walking" + slow, **extra)


def _free(d: set[str], speed: float, extra: dict) -> TaskIntent:
    """A free description: the directions named, at ``speed`` (diagonals at 45 degrees)."""
    vx = 1.0 if "forward" in d else -1.0 if "backward" in d else 0.0
    vy = 1.0 if "left" in d else -1.0 if "right" in d else 0.0
    if vx == 0.0 and (vy == 0.0 or "diagonal" in d):  # no heading named: ahead
        vx = 1.0
    norm = math.hypot(vx, vy)
    return TaskIntent(vx_mps=speed * vx / norm, vy_mps=speed * vy / norm, **extra)


def parkour_intents() -> list[TaskIntent]:
    """What ``rsg parkour`` asks: walk forward until the course's end."""
    return [TaskIntent(task="Forward Walking", text="cross the course")]
