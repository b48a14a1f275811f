"""The terrain prompts of the paper's appendix G, filled in from the one environment table
(``sim.terrain.ENV_CLASSES``), so the ranges are never typed twice."""

from __future__ import annotations

import prompts
from sim.terrain import ENV_CLASSES, EnvClass


def _span(lo: float, hi: float) -> str:
    """``'0.6 to 0.9'``, or one value when the range is a point, as the paper writes them."""
    return f"{lo}" if lo == hi else f"{lo} to {hi}"


def class_line(cls: EnvClass) -> str:
    """``'Indoor Floor: friction: 0.6 to 0.9, flatness: 0.0, slope: 0.0'``."""
    return (f"{cls.name}: friction: {_span(*cls.friction)}, "
            f"flatness: {_span(*cls.flatness)}, slope: {_span(*cls.slope_rad)}")


def terrain_prompts() -> tuple[str, str]:
    """(system prompt, user prompt) of appendix G for the current class table."""
    lines = "\n".join(class_line(c) for c in ENV_CLASSES.values())
    return prompts.render("terrain_system", class_lines=lines), prompts.load("terrain_user")
