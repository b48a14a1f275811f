"""The client layer for multimodal LLMs, shared by perception and the agent's intent parser.
Two providers: Gemini through ``google-genai`` (``perception.gemini``) and any server that
speaks OpenAI's chat-completions API, hosted or local, through ``openai``
(``perception.openai_compat``, the optional extra ``rsg-a1[openai]``), one picked by
``perception.providers.make_client``.

What is provider-independent lives here: the configuration (``LLMConfig``: provider, model,
key, base URL, a per-attempt timeout, attempts, a total deadline per call ``deadline_s``,
default 10 s, ``$RSG_LLM_DEADLINE_S``), the frames' encoding, and the call policy of
``LLMClient.generate``: each attempt bounded by the timeout, retried by the provider's SDK on
408/429/5xx and timeouts, the whole call by the deadline. An endpoint whose call failed (no
answer within the deadline, unreachable, an HTTP error after the retries) is not asked again
for ``SKIP_AFTER_MISS_S``: calls to it fail at once, so a dead or hung server costs the agent
one deadline and one warning (logged, the ``rsg`` command's stderr), not one per frame. Every
failure comes out as ``ModelUnavailable``; what the model answers is only ever parsed.
"""

from __future__ import annotations

import logging
import math
import os
import threading
import time
from collections.abc import Sequence
from concurrent.futures import Future
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from pydantic import BaseModel

from perception.errors import ModelUnavailable

Provider = Literal["gemini", "openai"]
DEFAULT_MODELS: dict[str, str] = {"gemini": "gemini-2.5-flash", "openai": "gpt-4o-mini"}
DEADLINE_VARIABLE = "RSG_LLM_DEADLINE_S"
DEFAULT_DEADLINE_S = 10.0
SKIP_AFTER_MISS_S = 60.0
_failed_at: dict[str, tuple[float, str]] = {}  # endpoint -> (monotonic time, why) of a failure
log = logging.getLogger(__name__)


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


def encode_image(rgb: np.ndarray, fmt: str = "jpeg", quality: int = 90) -> tuple[bytes, str]:
    """An RGB frame [H, W, 3] uint8 -> (JPEG or PNG bytes, MIME type), encoded with opencv."""
    import cv2

    if fmt not in ("jpeg", "png"):
        raise ValueError(f"image format must be jpeg or png, not {fmt!r}")
    params = [cv2.IMWRITE_JPEG_QUALITY, quality] if fmt == "jpeg" else []
    ok, buf = cv2.imencode(f".{'jpg' if fmt == 'jpeg' else 'png'}",
                           cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR), params)
    if not ok:
        raise ValueError("opencv could not encode the frame")
    return buf.tobytes(), f"image/{fmt}"


@dataclass(frozen=True)
class LLMConfig:
    """How to reach a model. ``timeout_s`` bounds each attempt, ``deadline_s`` a whole call
    (its attempts and backoffs); ``attempts`` counts the first. ``model``, ``api_key`` and
    ``base_url`` left None come from the provider's defaults and environment variables."""

    provider: Provider = "gemini"
    model: str | None = None  # None: DEFAULT_MODELS[provider]
    api_key: str | None = None
    base_url: str | None = None
    timeout_s: float = 30.0
    deadline_s: float | None = None  # None: $RSG_LLM_DEADLINE_S, else 10 s
    attempts: int = 3
    initial_backoff_s: float = 1.0  # Gemini's; the openai SDK's backoff is its own (0.5 s)
    temperature: float = 0.0

    @property
    def model_name(self) -> str:
        return self.model or DEFAULT_MODELS[self.provider]

    @property
    def attempt_s(self) -> float:
        """What one attempt may take: the timeout, within the deadline when one is set."""
        return min(self.timeout_s, self.deadline_s or self.timeout_s)


class LLMClient:
    """The call policy around one provider's request (``_generate``, in a subclass):
    the deadline, and the skip of an endpoint that failed (see the module docstring)."""

    name = "the model"  # how messages name the provider

    def __init__(self, config: LLMConfig) -> None:
        if config.deadline_s is None:
            config = replace(config, deadline_s=deadline_from_env())
        self.config = config

    @property
    def endpoint(self) -> str:
        """Where requests go: the key of the skip after a failure."""
        raise NotImplementedError

    def generate(self, system: str, text: str, images: Sequence[np.ndarray] = (),
                 schema: type[BaseModel] | None = None) -> str:
        """The model's text answer to ``images`` (RGB frames) and ``text`` under the
        ``system`` instruction; with ``schema`` the answer is asked as JSON of that model
        (structured output). Raises ``ModelUnavailable`` on any failure, at the latest after
        ``deadline_s``."""
        endpoint, deadline_s = self.endpoint, self.config.deadline_s
        at, why = _failed_at.get(endpoint, (-math.inf, ""))
        since_s = time.monotonic() - at
        if since_s < SKIP_AFTER_MISS_S:
            raise ModelUnavailable(f"not asked again for {SKIP_AFTER_MISS_S:g} s: {why} "
                                   f"({since_s:.0f} s ago)")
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
            err = ModelUnavailable(f"{self.name} gave no answer within the {deadline_s:g} s "
                                   f"deadline (${DEADLINE_VARIABLE})")
        except ModelUnavailable as failed:
            err = failed
        _failed_at[endpoint] = (time.monotonic(), str(err))
        log.warning("%s; the offline fallback answers, and it is not asked again for %g s",
                    err, SKIP_AFTER_MISS_S)
        raise err

    def _generate(self, system: str, text: str, images: Sequence[np.ndarray],
                  schema: type[BaseModel] | None) -> str:
        """One call through the provider's SDK (its timeout and retries), every failure as
        ``ModelUnavailable``."""
        raise NotImplementedError

