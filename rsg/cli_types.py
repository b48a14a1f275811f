"""Argument types for the command line: a count outside its bounds or a seed below 0 is
refused by argparse itself (a one-line message naming the limit, exit status 2), before
anything runs or is written."""

from __future__ import annotations

import argparse
from collections.abc import Callable

MAX_WORKERS = 64
MAX_EPISODES = 10_000  # episodes, seeds, frames per class, courses, BO evaluations, k
MAX_STEPS = 1_000_000_000  # optimiser and PPO steps


def _int(text: str, low: int, high: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if not low <= value <= high:
        raise argparse.ArgumentTypeError(f"{what} is from {low} to {high}, not {value}")
    return value


def count_upto(high: int, what: str = "a count") -> Callable[[str], int]:
    """A count of at least 1 and at most ``high``."""
    def parse(text: str) -> int:
        return _int(text, 1, high, what)

    parse.__name__ = what  # argparse names the type in its messages
    return parse


workers = count_upto(MAX_WORKERS, "workers")
episodes = count_upto(MAX_EPISODES, "a number of episodes, seeds, frames or candidates")
steps = count_upto(MAX_STEPS, "a number of steps")


def positive_upto(high: float, what: str) -> Callable[[str], float]:
    """A number above 0 and at most ``high``."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not 0.0 < value <= high:  # NaN fails both
            raise argparse.ArgumentTypeError(f"{what} is above 0 and at most {high:g}, "
                                             f"not {text}")
        return value

    parse.__name__ = what
    return parse


def seed(text: str) -> int:
    """A random seed: a whole number from 0 to 2^32 - 1 (numpy's range)."""
    return _int(text, 0, 2**32 - 1, "a seed")


def port(text: str) -> int:
    """A TCP port: 0 (a free one) to 65535."""
    return _int(text, 0, 65535, "a port")


LIBRARY_HELP = ("the library (default: the user's, $RSG_HOME/library, when there is one, "
                "else the shipped one; commands that change it copy the shipped one there)")


def add_llm_arguments(parser: argparse.ArgumentParser) -> None:
    """The model and server of the LLM provider (``perception.llm.LLMConfig``), the same on
    every command that asks one; keys only from the environment."""
    parser.add_argument("--llm-model", "--gemini-model", metavar="NAME",
                        help="the provider's model (default: gemini-2.5-flash, gpt-4o-mini); "
                             "--gemini-model is its old name")
    parser.add_argument("--llm-base-url", metavar="URL",
                        help="the provider's server (default: $GOOGLE_GEMINI_BASE_URL or "
                             "$OPENAI_BASE_URL, else the provider's own; e.g. "
                             "http://localhost:8000/v1 for a local OpenAI-compatible one)")


def add_ray_argument(parser: argparse.ArgumentParser, what: str) -> None:
    """``--ray [ADDRESS]``: ``what`` runs its units of work on a Ray cluster instead of local
    worker processes (``rsg.cluster``)."""
    parser.add_argument("--ray", nargs="?", const="", metavar="ADDRESS",
                        help=f"{what}: run on the Ray cluster at ADDRESS (host:port of its "
                             "head), or with no ADDRESS on $RAY_ADDRESS's or a local one; "
                             "needs pip install 'rsg-a1[ray]'")


LEARN_HELP = ("save the composites that moved the robot without a fall as skills of the "
              "user's library, grown into its graph (the next such query executes them)")
