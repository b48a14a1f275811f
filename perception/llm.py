"""The client layer for multimodal LLMs: Gemini through ``google-genai`` (the supported
successor of ``google-generativeai``, whose support ended on 2025-11-30), shared by perception
and the agent's intent parser.

The client is configured in one place: the model name, the API key (``GEMINI_API_KEY``, else
``GOOGLE_API_KEY``), a base URL override (a proxy, or the local fake server of the tests), a
per-request timeout and retries with exponential backoff on 408/429/5xx and on timeouts (the
SDK's ``HttpRetryOptions``), all within a total deadline per call (``deadline_s``, default 10 s,
``$RSG_LLM_DEADLINE_S``). An endpoint that missed its deadline is not waited on again for
``SKIP_AFTER_MISS_S``: calls to it fail at once, so a hung endpoint costs the agent one
deadline, not one per frame. Every failure comes out as ``ModelUnavailable``.
"""

from __future__ import annotations

import importlib
import math
import os
import threading
import time
from collections.abc import Sequence
from concurrent.futures import Future
from dataclasses import dataclass, replace
from functools import cache

import cv2
import numpy as np
from pydantic import BaseModel

from perception.errors import ModelUnavailable

DEFAULT_MODEL = "gemini-2.5-flash"
API_KEY_VARIABLES = ("GEMINI_API_KEY", "GOOGLE_API_KEY")
RETRY_STATUS_CODES = (408, 429, 500, 502, 503, 504)
DEADLINE_VARIABLE = "RSG_LLM_DEADLINE_S"
DEFAULT_DEADLINE_S = 10.0
SKIP_AFTER_MISS_S = 60.0
_missed_at: dict[str, float] = {}  # endpoint -> monotonic time of its last missed deadline


def deadline_from_env() -> float:
    """``$RSG_LLM_DEADLINE_S`` (seconds, > 0), else ``DEFAULT_DEADLINE_S``."""
    text = os.environ.get(DEADLINE_VARIABLE, "").strip()
    if not text:
        return DEFAULT_DEADLINE_S
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value > 0 or value == float("inf"):
        raise ValueError(f"{DEADLINE_VARIABLE} is a number of seconds above 0, not {text!r}")
    return value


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
    """How to reach Gemini. ``timeout_s`` bounds each attempt, ``deadline_s`` a whole call
    (its attempts and backoffs); ``attempts`` counts the first."""

    model: str = DEFAULT_MODEL
    api_key: str | None = None  # None: from the environment
    base_url: str | None = None  # None: $GOOGLE_GEMINI_BASE_URL, else Google's endpoint
    timeout_s: float = 30.0
    deadline_s: float | None = None  # None: $RSG_LLM_DEADLINE_S, else 10 s
    attempts: int = 3
    initial_backoff_s: float = 1.0
    temperature: float = 0.0

    @property
    def endpoint(self) -> str:
        return self.base_url or os.environ.get("GOOGLE_GEMINI_BASE_URL") or "google"


class GeminiClient:
    """One ``google.genai.Client`` and the calls this project makes with it."""

    def __init__(self, config: GeminiConfig = GeminiConfig()) -> None:
        from google import genai
        from google.genai import types

        deadline_s = config.deadline_s
        if deadline_s is None:
            deadline_s = deadline_from_env()
            config = replace(config, deadline_s=deadline_s)
        key = config.api_key or api_key_from_env()
        if not key:
            raise ModelUnavailable(f"no Gemini API key: set {' or '.join(API_KEY_VARIABLES)}")
        retry = types.HttpRetryOptions(attempts=config.attempts,
                                       initial_delay=config.initial_backoff_s,
                                       max_delay=8 * config.initial_backoff_s, jitter=0.0,
                                       http_status_codes=list(RETRY_STATUS_CODES))
        attempt_s = min(config.timeout_s, deadline_s)
        http = types.HttpOptions(base_url=config.base_url, timeout=round(attempt_s * 1e3),
                                 retry_options=retry)
        self.config = config
        self._types = types
        self._client = genai.Client(api_key=key, http_options=http)

    def generate(self, system: str, text: str, images: Sequence[np.ndarray] = (),
                 schema: type[BaseModel] | None = None) -> str:
        """The model's text answer to ``images`` (RGB frames, sent as JPEG) and ``text``
        under the ``system`` instruction; with ``schema`` the answer is JSON of that model
        (structured output, the model's JSON schema sent as ``response_json_schema``).
        Raises ``ModelUnavailable`` on any failure, at the latest after ``deadline_s``."""
        endpoint, deadline_s = self.config.endpoint, self.config.deadline_s
        since_miss_s = time.monotonic() - _missed_at.get(endpoint, -math.inf)
        if since_miss_s < SKIP_AFTER_MISS_S:
            raise ModelUnavailable(f"{endpoint} missed its {deadline_s:g} s deadline "
                                   f"{since_miss_s:.0f} s ago; not asked again "
                                   f"for {SKIP_AFTER_MISS_S:g} s")
        answer: Future[str] = Future()

        def call() -> None:
            try:
                answer.set_result(self._generate(system, text, images, schema))
            except BaseException as err:  # handed to the caller by the future
                answer.set_exception(err)

        threading.Thread(target=call, daemon=True).start()
        try:
            return answer.result(timeout=deadline_s)
        except TimeoutError:
            _missed_at[endpoint] = time.monotonic()
            raise ModelUnavailable(f"Gemini gave no answer within the {deadline_s:g} s "
                                   f"deadline (${DEADLINE_VARIABLE})") from None

    def _generate(self, system: str, text: str, images: Sequence[np.ndarray],
                  schema: type[BaseModel] | None) -> str:
        """One call through the SDK (its timeout and retries), failures as
        ``ModelUnavailable``."""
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
