"""Prompt templates as plain text files, read with ``importlib.resources``."""
