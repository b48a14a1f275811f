"""A local HTTP server that answers like OpenAI's chat-completions API (``POST
/v1/chat/completions``, every other path 404), for testing the real ``openai`` client without
the network: ``FakeGemini``'s server with OpenAI's bodies."""

from __future__ import annotations

import json
from dataclasses import dataclass

from fake_gemini import FakeGemini, Reply


def chat(content: str | None) -> Reply:
    """A successful chat completion whose one choice's message is ``content``."""
    body = {"id": "chatcmpl-fake", "object": "chat.completion", "created": 0, "model": "fake",
            "choices": [{"index": 0, "finish_reason": "stop",
                         "message": {"role": "assistant", "content": content}}],
            "usage": {"prompt_tokens": 10, "completion_tokens": 5, "total_tokens": 15}}
    return Reply(200, json.dumps(body).encode())


def error(status: int, message: str = "fake error") -> Reply:
    body = {"error": {"message": message, "type": "server_error", "param": None, "code": None}}
    return Reply(status, json.dumps(body).encode())


@dataclass
class FakeOpenAI(FakeGemini):
    path: str = "/v1/chat/completions"

    @property
    def url(self) -> str:
        """The base URL a client is given (``.../v1``)."""
        return f"{super().url}/v1"
