"""Any server that speaks OpenAI's chat-completions API (OpenAI itself, or a local vLLM,
llama.cpp, Ollama, LM Studio...) through the ``openai`` client, the optional extra
``rsg-a1[openai]``.

The base URL from the config (``--llm-base-url``), else ``$OPENAI_BASE_URL``, else OpenAI's;
the key from the config, else ``$OPENAI_API_KEY``; a server named by its base URL may need no
key (a placeholder is sent). Frames go as JPEG data URLs (``image_url`` parts), a schema as
``response_format={"type": "json_schema", ...}`` (not ``strict``: OpenAI's strict mode refuses
optional fields; the answer is validated here anyway); retries are the SDK's
(``max_retries``: 408/409/429/5xx, connection errors and timeouts, backoff from 0.5 s). The call
policy is ``perception.llm.LLMClient``'s."""

from __future__ import annotations

import base64
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from pydantic import BaseModel

from perception.errors import ModelUnavailable
from perception.llm import LLMClient, LLMConfig, encode_image

if TYPE_CHECKING:
    from openai.types.chat import ChatCompletionContentPartParam, ChatCompletionMessageParam
    from openai.types.shared_params import ResponseFormatJSONSchema

KEY_VARIABLE, BASE_URL_VARIABLE = "OPENAI_API_KEY", "OPENAI_BASE_URL"
OPENAI_URL = "https://api.openai.com/v1"
NO_KEY = "unused"  # what a keyless local server is sent as the bearer token
EXTRA = "pip install 'rsg-a1[openai]'"


def image_part(rgb: np.ndarray) -> ChatCompletionContentPartParam:
    """An RGB frame as a chat ``image_url`` part: a base64 JPEG data URL."""
    data, mime = encode_image(rgb)
    url = f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"
    return {"type": "image_url", "image_url": {"url": url}}


def json_schema_format(schema: type[BaseModel]) -> ResponseFormatJSONSchema:
    """``response_format`` asking for JSON of ``schema`` (its pydantic JSON schema)."""
    return {"type": "json_schema", "json_schema": {
        "name": schema.__name__, "schema": schema.model_json_schema(), "strict": False}}


class OpenAIClient(LLMClient):
    """One ``openai.OpenAI`` client and the calls this project makes with it."""

    def __init__(self, config: LLMConfig = LLMConfig(provider="openai")) -> None:
        super().__init__(config)
        try:
            import openai
        except ImportError as err:
            raise ModelUnavailable(f"the openai provider needs the openai package: {EXTRA}"
                                   ) from err
        config = self.config
        named_url = config.base_url or os.environ.get(BASE_URL_VARIABLE)
        key = config.api_key or os.environ.get(KEY_VARIABLE) or (NO_KEY if named_url else None)
        if not key:
            raise ModelUnavailable(f"no OpenAI API key: set {KEY_VARIABLE}, or name a server "
                                   f"that needs none (--llm-base-url, ${BASE_URL_VARIABLE})")
        self._base_url = named_url or OPENAI_URL
        self.name = f"the OpenAI-compatible server at {self._base_url}"
        self._openai = openai
        self._client = openai.OpenAI(api_key=key, base_url=self._base_url,
                                     timeout=config.attempt_s,
                                     max_retries=config.attempts - 1)

    @property
    def endpoint(self) -> str:
        return self._base_url

    def _generate(self, system: str, text: str, images: Sequence[np.ndarray],
                  schema: type[BaseModel] | None) -> str:
        """A system message, then one user message: the frames, then the text."""
        openai = self._openai
        user: list[ChatCompletionContentPartParam] = [*map(image_part, images),
                                                      {"type": "text", "text": text}]
        messages: list[ChatCompletionMessageParam] = [
            {"role": "system", "content": system}, {"role": "user", "content": user}]
        try:
            response = self._client.chat.completions.create(
                model=self.config.model_name, messages=messages,
                temperature=self.config.temperature,
                response_format=json_schema_format(schema) if schema else openai.NOT_GIVEN)
            choices = response.choices or []
            answer = choices[0].message.content if choices else None
        except openai.APIStatusError as err:
            raise ModelUnavailable(f"{self.name} answered HTTP {err.status_code}: "
                                   f"{err.message}") from err
        except (openai.APIError, OSError, ValueError, AttributeError, TypeError) as err:
            # connection, timeout, a body that is not a chat completion
            raise ModelUnavailable(f"{self.name} failed: {type(err).__name__}: {err}") from err
        if not answer:
            raise ModelUnavailable(f"{self.name} returned no text")
        return answer
