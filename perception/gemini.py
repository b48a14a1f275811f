"""Gemini through ``google-genai`` (the supported successor of ``google-generativeai``, whose
support ended on 2025-11-30): the key from ``GEMINI_API_KEY``, else ``GOOGLE_API_KEY``, the
base URL from the config, else ``$GOOGLE_GEMINI_BASE_URL`` (a proxy, or the tests' local fake
server), else Google's; retries with exponential backoff on 408/429/5xx and timeouts (the
SDK's ``HttpRetryOptions``). The call policy is ``perception.llm.LLMClient``'s."""

from __future__ import annotations

import importlib
import os
from collections.abc import Sequence
from functools import cache

import numpy as np
from pydantic import BaseModel

from perception.errors import ModelUnavailable
from perception.llm import LLMClient, LLMConfig, encode_image

API_KEY_VARIABLES = ("GEMINI_API_KEY", "GOOGLE_API_KEY")
RETRY_STATUS_CODES = (408, 429, 500, 502, 503, 504)


def api_key_from_env() -> str | None:
    """The first of ``GEMINI_API_KEY``, ``GOOGLE_API_KEY`` that is set and not empty."""
    return next((os.environ[k] for k in API_KEY_VARIABLES if os.environ.get(k)), None)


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


class GeminiClient(LLMClient):
    """One ``google.genai.Client`` and the calls this project makes with it."""

    name = "Gemini"

    def __init__(self, config: LLMConfig = LLMConfig()) -> None:
        super().__init__(config)
        from google import genai
        from google.genai import types

        config = self.config
        key = config.api_key or api_key_from_env()
        if not key:
            raise ModelUnavailable(f"no Gemini API key: set {' or '.join(API_KEY_VARIABLES)}")
        retry = types.HttpRetryOptions(attempts=config.attempts,
                                       initial_delay=config.initial_backoff_s,
                                       max_delay=8 * config.initial_backoff_s, jitter=0.0,
                                       http_status_codes=list(RETRY_STATUS_CODES))
        http = types.HttpOptions(base_url=config.base_url, timeout=round(config.attempt_s * 1e3),
                                 retry_options=retry)
        self._types = types
        self._client = genai.Client(api_key=key, http_options=http)

    @property
    def endpoint(self) -> str:
        return self.config.base_url or os.environ.get("GOOGLE_GEMINI_BASE_URL") or "google"

    def _generate(self, system: str, text: str, images: Sequence[np.ndarray],
                  schema: type[BaseModel] | None) -> str:
        """The frames as JPEG parts; with ``schema`` its JSON schema as
        ``response_json_schema``."""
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
                model=self.config.model_name, contents=[*parts, text], config=config)
            answer = response.text
        except errors.APIError as err:
            raise ModelUnavailable(f"Gemini answered HTTP {err.code}: {err.message}") from err
        except _request_errors() as err:  # connection, timeout, unreadable body
            raise ModelUnavailable(f"Gemini call failed: {type(err).__name__}: {err}") from err
        if not answer:
            raise ModelUnavailable("Gemini returned no text")
        return answer
