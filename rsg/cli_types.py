"""Argument types for the command line: a count below 1 or a seed below 0 is refused by
argparse itself (a one-line message and exit status 2), before anything runs or is written."""

from __future__ import annotations

import argparse


def _int(text: str, low: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"{what}, not {value}")
    return value


def count(text: str) -> int:
    """A count (steps, episodes, seeds, workers, k): a whole number of at least 1."""
    return _int(text, 1, "a count is at least 1")


def seed(text: str) -> int:
    """A random seed: a whole number of at least 0 (numpy refuses negative seeds)."""
    return _int(text, 0, "a seed is at least 0")
