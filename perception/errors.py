"""The typed errors of perception: callers catch ``PerceptionError`` and fall back."""

from rsg.errors import UserError


class PerceptionError(RuntimeError, UserError):
    """A terrain model gave no usable answer (the caller falls back to the offline estimator)."""


class TerrainParseError(PerceptionError, ValueError):
    """A model's answer could not be read as a terrain query; ``answer`` holds (the start of)
    the text."""

    def __init__(self, message: str, answer: str = "") -> None:
        super().__init__(message)
        self.answer = answer[:200]


class ModelUnavailable(PerceptionError):
    """The model could not be asked or did not answer: no key, network error, timeout, HTTP
    error after the retries."""
