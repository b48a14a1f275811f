"""The one parser for whatever a terrain model answers.

Accepted: appendix G's text format ``[Grassland, 0.55, 3, 0]`` (with any spacing, quotes, code
fences or words around it), the JSON object of structured output (``{"env_class": ...,
"friction": ..., "flatness": ..., "slope_rad": ...}``), or a sentence that names a class and
gives the numbers after it. Numbers may carry ``%`` (divided by 100) and the slope ``deg`` or
``°`` (converted to radians).

Then the answer is made valid, never trusted: the class is matched to a known one (exact,
then the paper's alias "Steps", then the nearest spelling), every value is clamped into the
class's range (a missing or non-finite value becomes the range's midpoint), and each
correction is recorded in the query. What cannot be read raises ``TerrainParseError``; nothing
in an answer is ever executed or evaluated.
"""

from __future__ import annotations

import difflib
import json
import math
import re
from collections.abc import Sequence
from typing import Any

from perception.errors import TerrainParseError
from rsg.contexts import EnvQuery, QuerySource
from sim.terrain import ENV_CLASSES, EnvClass

MAX_ANSWER_CHARS = 4000  # an answer is a line; longer text is cut before it is read
CLASS_MATCH_CUTOFF = 0.8  # difflib ratio needed to read a misspelt class name
ALIASES = {"steps": "Uneven Terrains"}  # the appendix table's name for Uneven Terrains
FIELDS = ("friction", "flatness", "slope_rad")
QUOTES = "'\"` \u201c\u201d\u2018\u2019"  # ASCII and typographic quotes around a class name

_NUMBER = re.compile(
    r"(?<![\w.])(?P<num>[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?|[-+]?(?:nan|inf(?:inity)?))"
    r"\s*(?P<unit>%|°|deg(?:rees?)?\b|rad(?:ians?)?\b)?", re.IGNORECASE)
_FLAT_OBJECT = re.compile(r"\{[^{}]*\}")
_BRACKETS = re.compile(r"\[([^\[\]]*)\]")
_CLASS_KEYS = ("env_class", "class", "terrain", "category", "type", "name")
_SLOPE_KEYS = ("slope_rad", "slope")


def _key(name: str) -> str:
    return "".join(ch for ch in name.lower() if ch.isalpha())


_KNOWN = {_key(name): name for name in ENV_CLASSES} | {_key(k): v for k, v in ALIASES.items()}
_NAME_PATTERNS = [(re.compile(r"\s*".join(map(re.escape, name.split())), re.IGNORECASE), name)
                  for name in ENV_CLASSES]


def match_class(raw: str) -> tuple[EnvClass, str | None]:
    """The class a name means and the correction made (None when it was exact)."""
    key = _key(raw)
    if key in _KNOWN:  # the name up to case and spacing, or an alias
        name = _KNOWN[key]
        alias = key != _key(name)
        return ENV_CLASSES[name], f"class {raw.strip()!r} read as {name!r}" if alias else None
    close = difflib.get_close_matches(key, list(_KNOWN), n=1, cutoff=CLASS_MATCH_CUTOFF)
    if not close:
        raise TerrainParseError(f"unknown terrain class {raw.strip()[:60]!r}", raw)
    name = _KNOWN[close[0]]
    return ENV_CLASSES[name], f"class {raw.strip()[:60]!r} read as {name!r}"


def _numbers(text: str) -> list[tuple[float, str]]:
    """Every number in ``text`` with its unit ('' when none), in order."""
    return [(float(m["num"]), (m["unit"] or "").lower()) for m in _NUMBER.finditer(text)]


def _from_json(text: str) -> tuple[str, list[tuple[float, str] | None]] | None:
    for block in _FLAT_OBJECT.findall(text):
        try:
            obj: Any = json.loads(block)
        except ValueError:
            continue
        if not isinstance(obj, dict):
            continue
        lowered = {str(k).lower(): v for k, v in obj.items()}
        name = next((lowered[k] for k in _CLASS_KEYS if isinstance(lowered.get(k), str)), None)
        if name is None:
            continue
        values: list[tuple[float, str] | None] = []
        for keys in (("friction",), ("flatness",), _SLOPE_KEYS):
            raw = next((lowered[k] for k in keys if k in lowered), None)
            found = _numbers(str(raw)) if isinstance(raw, (int, float, str)) else []
            values.append(found[0] if found else None)
        return name, values
    return None


def _from_brackets(text: str) -> tuple[str, list[tuple[float, str] | None]] | None:
    for inside in _BRACKETS.findall(text):
        items = inside.split(",")
        name = items[0].strip().strip(QUOTES)
        if not any(ch.isalpha() for ch in name):
            continue
        values = [(found[0] if found else None) for found in map(_numbers, items[1:4])]
        return name, values
    return None


def _from_prose(text: str) -> tuple[str, list[tuple[float, str] | None]] | None:
    hits = [(m.start(), -len(m.group()), m.end(), name)
            for pattern, name in _NAME_PATTERNS for m in [pattern.search(text)] if m]
    if not hits:
        return None
    _, _, end, name = min(hits)
    return name, list(_numbers(text[end:])[:3])


def _fit(field: str, reading: tuple[float, str] | None, lo: float, hi: float,
         corrections: list[str]) -> float:
    """A value of ``field`` brought into [lo, hi], the correction noted."""
    mid = (lo + hi) / 2
    if reading is None:
        corrections.append(f"{field} missing: {mid:g} (the middle of the class's range)")
        return mid
    value, unit = reading
    if unit == "%":
        value /= 100.0
    elif unit.startswith("deg") or unit == "°":
        if field == "slope_rad":
            corrections.append(f"slope {value:g} deg converted to radians")
            value = math.radians(value)
        else:
            corrections.append(f"{field}: unit {unit!r} ignored")
    if not math.isfinite(value):
        corrections.append(f"{field} {value} replaced by {mid:g} (the middle of the range)")
        return mid
    if not lo <= value <= hi:
        clamped = min(max(value, lo), hi)
        corrections.append(f"{field} {value:.4g} clamped to {clamped:g} (range {lo:g} to {hi:g})")
        return clamped
    return value


def parse_terrain_answer(answer: object, source: QuerySource = "llm") -> EnvQuery:
    """A model's answer -> a valid ``EnvQuery`` inside its class's ranges, or
    ``TerrainParseError`` when no known class can be read from it."""
    if not isinstance(answer, str):
        raise TerrainParseError(f"the answer is a {type(answer).__name__}, not text")
    text = answer[:MAX_ANSWER_CHARS].replace("```json", " ").replace("```", " ")
    reading = _from_json(text) or _from_brackets(text) or _from_prose(text)
    if reading is None:
        raise TerrainParseError("no terrain class in the answer", answer)
    name, values = reading
    cls, renamed = match_class(name)
    corrections = [renamed] if renamed else []
    fitted = _fit_readings(cls, (values + [None] * 3)[:3], corrections)
    return EnvQuery(env_class=cls.name, **dict(zip(FIELDS, fitted, strict=True)), source=source,
                    corrections=tuple(corrections))


def _fit_readings(cls: EnvClass, readings: Sequence[tuple[float, str] | None],
                  corrections: list[str]) -> tuple[float, float, float]:
    spans = (cls.friction, cls.flatness, cls.slope_rad)
    friction, flatness, slope = (_fit(field, reading, *span, corrections)
                                 for field, reading, span in zip(FIELDS, readings, spans,
                                                                 strict=True))
    return friction, flatness, slope


def fit_to_class(cls: EnvClass, values: Sequence[float | None],
                 corrections: list[str]) -> tuple[float, float, float]:
    """(friction, flatness, slope) brought into ``cls``'s ranges, the same way a model's
    answer is (``corrections`` gets a line per change)."""
    return _fit_readings(cls, [None if v is None else (float(v), "") for v in values],
                         corrections)
