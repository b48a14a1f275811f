"""The provider's client for a configuration (``perception.llm.LLMConfig``), and whether one is
configured at all: the one place that knows the providers' modules."""

from __future__ import annotations

import os

from perception.llm import LLMClient, LLMConfig


def make_client(config: LLMConfig) -> LLMClient:
    """The client of ``config.provider``; ``ModelUnavailable`` when it cannot be made (no
    key, the provider's package missing)."""
    if config.provider == "gemini":
        from perception.gemini import GeminiClient

        return GeminiClient(config)
    if config.provider == "openai":
        from perception.openai_compat import OpenAIClient

        return OpenAIClient(config)
    raise ValueError(f"unknown LLM provider {config.provider!r}; use gemini or openai")


def is_configured(config: LLMConfig) -> bool:
    """Whether ``config`` names a way in: a key (given or in the provider's variables) or,
    for an OpenAI-compatible server, a base URL (a local server needs no key)."""
    if config.api_key:
        return True
    if config.provider == "gemini":
        from perception.gemini import api_key_from_env

        return api_key_from_env() is not None
    from perception.openai_compat import BASE_URL_VARIABLE, KEY_VARIABLE

    return bool(config.base_url or os.environ.get(KEY_VARIABLE)
                or os.environ.get(BASE_URL_VARIABLE))
