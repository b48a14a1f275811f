"""Prompt templates as plain text files, read with ``importlib.resources``.

Templates use ``string.Template`` placeholders (``$name``), so the JSON and brackets that
prompts quote need no escaping.
"""

from __future__ import annotations

from importlib import resources
from string import Template


def load(name: str) -> str:
    """The raw text of ``prompts/<name>.txt``, trailing whitespace stripped."""
    path = resources.files(__name__) / f"{name}.txt"
    if not path.is_file():
        raise FileNotFoundError(f"no prompt template named {name!r}")
    return path.read_text(encoding="utf-8").rstrip()


def render(name: str, **fields: str) -> str:
    """The template ``name`` with its ``$placeholders`` filled; a missing field is an error."""
    return Template(load(name)).substitute(fields)
