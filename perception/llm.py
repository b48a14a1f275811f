"""The client layer for multimodal LLMs: Gemini through ``google-genai`` (the supported
successor of ``google-generativeai``, whose support ended on 2025-11-30), shared by perception
and the agent's intent parser.

The client is configured in one place: the model name, the API key (``GEMINI_API_KEY``, else
``GOOGLE_API_KEY``), a base URL override (a proxy, or the local fake server of the tests), a
per-request timeout and retries with exponential backoff on 408/429/5xx and on timeouts (the
SDK's ``HttpRetryOptions``). Every failure comes out as ``ModelUnavailable``.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

import cv2
import numpy as np
from pydantic import BaseModel

from perception.errors import ModelUnavailable

DEFAULT_MODEL = "gemini-2.5-flash"
API_KEY_VARIABLES = ("GEMINI_API_KEY", "GOOGLE_API_KEY")
RETRY_STATUS_CODES = (408, 429, 500, 502, 503, 504)


def api_key_from_env() -> str | None:
    """The first of ``GEMINI_API_KEY``, ``GOOGLE_API_KEY`` that is set and not empty."""
    return next((os.environ[k] for k in API_KEY_VARIABLES if os.environ.get(k)), None)


def encode_image(rgb: np.ndarray, fmt: str = "jpeg", quality: int = 90) -> tuple[bytes, str]:
    """An RGB frame [H, W, 3] uint8 -> (JPEG or PNG bytes, MIME type), encoded with opencv."""
    if fmt not in ("jpeg", "png"):
        raise ValueError(f"image format must be jpeg or png, not {fmt!r}")
    params = [cv2.IMWRITE_JPEG_QUALITY, quality] if fmt == "jpeg" else []
    ok, buf = cv2.imencode(f".{'jpg' if fmt == 'jpeg' else 'png'}",
                           cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR), params)
    if not ok:
        raise ValueError("opencv could not encode the frame")
    return buf.tobytes(), f"image/{fmt}"


@cache
def _request_errors() -> tuple[type[Exception], ...]:
    """What a failed request raises besides ``APIError``: the HTTP library's errors
    (``google-genai`` sends with ``httpx2`` or ``httpx``), OS errors, an unreadable body."""
    found: list[type[Exception]] = [OSError, ValueError]
    for name in ("httpx2", "httpx"):
        try:
            found.append(importlib.import_module(name).HTTPError)
        except ImportError:
            continue
    return tuple(found)


@dataclass(frozen=True)
class GeminiConfig:
    """How to reach Gemini. ``timeout_s`` bounds each attempt; ``attempts`` counts the first."""

    model: str = DEFAULT_MODEL
    api_key: str | None = None  # None: from the environment
    base_url: str | None = None  # None: Google's endpoint
    timeout_s: float = 30.0
    attempts: int = 3
    initial_backoff_s: float = 1.0
    temperature: float = 0.0


class GeminiClient:
    """One ``google.genai.Client`` and the calls this project makes with it."""

    def __init__(self, config: GeminiConfig = GeminiConfig()) -> None:
        from google import genai
        from google.genai import types

        key = config.api_key or api_key_from_env()
        if not key:
            raise ModelUnavailable(f"no Gemini API key: set {' or '.join(API_KEY_VARIABLES)}")
        retry = types.HttpRetryOptions(attempts=config.attempts,
                                       initial_delay=config.initial_backoff_s,
                                       max_delay=8 * config.initial_backoff_s, jitter=0.0,
                                       http_status_codes=list(RETRY_STATUS_CODES))
        http = types.HttpOptions(base_url=config.base_url, timeout=round(config.timeout_s * 1e3),
                                 retry_options=retry)
        self.config = config
        self._types = types
        self._client = genai.Client(api_key=key, http_options=http)

    def generate(self, system: str, text: str, images: Sequence[np.ndarray] = (),
                 schema: type[BaseModel] | None = None) -> str:
        """The model's text answer to ``images`` (RGB frames, sent as JPEG) and ``text``
        under the ``system`` instruction; with ``schema`` the answer is JSON of that model
        (structured output, the model's JSON schema sent as ``response_json_schema``).
        Raises ``ModelUnavailable`` on any failure."""
        from google.genai import errors

        types = self._types
        parts = [types.Part.from_bytes(data=data, mime_type=mime)
                 for data, mime in map(encode_image, images)]
        config = types.GenerateContentConfig(
            system_instruction=system, temperature=self.config.temperature,
            response_mime_type="application/json" if schema else None,
            response_json_schema=schema.model_json_schema() if schema else None)
        try:
            response = self._client.models.generate_content(
                model=self.config.model, contents=[*parts, text], config=config)
            answer = response.text
        except errors.APIError as err:
            raise ModelUnavailable(f"Gemini answered HTTP {err.code}: {err.message}") from err
        except _request_errors() as err:  # connection, timeout, unreadable body
            raise ModelUnavailable(f"Gemini call failed: {type(err).__name__}: {err}") from err
        if not answer:
            raise ModelUnavailable("Gemini returned no text")
        return answer
