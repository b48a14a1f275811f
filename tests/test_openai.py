"""The real openai client against a local server that answers like OpenAI's chat-completions
API: the request, retries, the timeout, malformed answers, the offline fallbacks."""

import base64
import json
import logging
import socket
import sys
import time

import cv2
import numpy as np
import pytest
from fake_gemini import Reply
from fake_openai import FakeOpenAI, chat, error

from perception.errors import ModelUnavailable
from perception.llm import LLMConfig
from perception.llm_terrain import LLMTerrainModel
from perception.models import FallbackTerrainModel, make_terrain_model
from perception.offline import OfflineTerrainModel
from perception.openai_compat import OpenAIClient
from perception.providers import is_configured
from sim.cameras import CameraFrame

pytest.importorskip("openai")

FRAME = CameraFrame(rgb=np.full((48, 64, 3), (70, 140, 50), np.uint8), depth_m=None,
                    fovy_deg=70.0, world_from_camera=np.eye(3))
GRASS = '{"env_class": "Grassland", "friction": 0.6, "flatness": 3, "slope_rad": 0}'


def config(url: str, **kw) -> LLMConfig:
    return LLMConfig(**{"provider": "openai", "model": "vision-test", "api_key": "test-key",
                        "base_url": url, "timeout_s": 2.0, "attempts": 3, **kw})


def model(fake: FakeOpenAI, **kw) -> LLMTerrainModel:
    structured = kw.pop("structured", True)
    return LLMTerrainModel(OpenAIClient(config(fake.url, **kw)), structured)


def closed_port_url() -> str:
    """The base URL of a localhost port nothing listens on."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return f"http://127.0.0.1:{port}/v1"


def test_a_structured_request_carries_model_prompt_image_and_json_schema():
    with FakeOpenAI([chat(GRASS)]) as fake:
        q = model(fake).perceive([FRAME])
    assert (q.env_class, q.friction, q.flatness, q.slope_rad, q.source) == (
        "Grassland", 0.6, 3.0, 0.0, "llm")
    path, headers, body = fake.requests[0]
    assert path == "/v1/chat/completions" and headers["authorization"] == "Bearer test-key"
    assert body["model"] == "vision-test" and body["temperature"] == 0.0
    system, user = body["messages"]
    assert system["role"] == "system"
    assert "Indoor Floor: friction: 0.6 to 0.9, flatness: 0.0, slope: 0.0" in system["content"]
    image, text = user["content"]
    assert user["role"] == "user" and image["type"] == "image_url"
    prefix, data = image["image_url"]["url"].split(",", 1)
    assert prefix == "data:image/jpeg;base64"
    decoded = cv2.imdecode(np.frombuffer(base64.b64decode(data), np.uint8), cv2.IMREAD_COLOR)
    assert decoded.shape == (48, 64, 3)
    assert np.abs(decoded[..., ::-1].astype(int) - (70, 140, 50)).max() < 8  # RGB, not BGR
    assert text["type"] == "text" and "concrete value" in text["text"]
    fmt = body["response_format"]
    assert fmt["type"] == "json_schema" and fmt["json_schema"]["name"] == "TerrainAnswer"
    assert len(fmt["json_schema"]["schema"]["properties"]["env_class"]["enum"]) == 12


def test_5xx_is_retried_then_succeeds_and_unstructured_sends_no_schema():
    with FakeOpenAI([error(503), chat("[Ice Surface, 0.05, 0, 0]")]) as fake:
        q = model(fake, structured=False).perceive([FRAME])
    assert q.env_class == "Ice Surface" and len(fake.requests) == 2
    assert "response_format" not in fake.requests[1][2]


def test_the_timeout_bounds_each_attempt_and_the_attempts_are_counted():
    with FakeOpenAI([chat(GRASS)]) as fake:
        fake.replies[0].delay_s = 3.0
        start = time.monotonic()
        with pytest.raises(ModelUnavailable, match="APITimeoutError"):
            model(fake, timeout_s=0.3, attempts=2).perceive([FRAME])
        elapsed = time.monotonic() - start
    assert 0.6 <= elapsed < 2.5 and len(fake.requests) == 2  # 2 x 0.3 s and one backoff


@pytest.mark.parametrize("reply, why", [
    (Reply(200, b"<html>not json"), "failed"), (Reply(200, b'{"choices": []}'), "no text"),
    (chat(None), "no text"), (error(500), "HTTP 500"), (error(401, "bad key"), "HTTP 401")])
def test_malformed_bodies_and_http_errors_give_the_typed_error(reply, why):
    with FakeOpenAI([reply]) as fake, pytest.raises(ModelUnavailable, match=why):
        model(fake, attempts=2).perceive([FRAME])
    assert len(fake.requests) == (2 if why == "HTTP 500" else 1)  # only 5xx is retried


@pytest.mark.parametrize("answer", ["I cannot tell from this picture.",
                                    '{"env_class": "Lava", "friction": 2}'])
def test_an_unreadable_answer_falls_back_to_offline_with_the_reason(answer):
    with FakeOpenAI([chat(answer)]) as fake:
        q = FallbackTerrainModel(model(fake), OfflineTerrainModel()).perceive([FRAME])
    assert q.source == "offline" and len(fake.requests) == 1
    assert q.corrections[0].startswith("LLMTerrainModel failed (")
    assert ("no terrain class" in q.corrections[0]) or ("'Lava'" in q.corrections[0])


def test_intents_from_the_server_and_the_offline_fallback(caplog):
    from agent.llm_intents import LLMIntentModel

    answer = '{"intents": [{"task": "Forward Walking Slow", "text": "walk slowly"}]}'
    with FakeOpenAI([chat(answer)]) as fake:
        parsed = LLMIntentModel(OpenAIClient(config(fake.url))).parse("walk slowly")
    assert parsed.source == "llm" and [i.task for i in parsed.intents] == ["Forward Walking Slow"]
    body = fake.requests[0][2]
    assert body["response_format"]["json_schema"]["name"] == "IntentList"
    assert [m["role"] for m in body["messages"]] == ["system", "user"]
    assert body["messages"][1]["content"] == [{"type": "text", "text": "walk slowly"}]
    for bad in ('{"intents": [{"task": "Moonwalk"}]}', "jump!"):  # schema-violating, not JSON
        with FakeOpenAI([chat(bad)]) as fake, caplog.at_level(logging.WARNING):
            parsed = LLMIntentModel(OpenAIClient(config(fake.url))).parse("jump forward")
        assert parsed.source.startswith("offline (LLM failed: ")
        assert parsed.intents[0].task == "Jump Forward" and len(fake.requests) == 1
        assert "intents were not valid" in caplog.records[-1].getMessage()


def test_keys_and_base_urls_from_the_environment(monkeypatch):
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    monkeypatch.delenv("OPENAI_BASE_URL", raising=False)
    with pytest.raises(ModelUnavailable, match="no OpenAI API key: set OPENAI_API_KEY"):
        OpenAIClient(LLMConfig(provider="openai"))
    assert not is_configured(LLMConfig(provider="openai"))
    assert isinstance(make_terrain_model("auto", LLMConfig(provider="openai")),
                      OfflineTerrainModel)
    with FakeOpenAI([chat("[Ice Surface, 0.05, 0, 0]")]) as fake:
        monkeypatch.setenv("OPENAI_BASE_URL", fake.url)  # a local server: no key needed
        assert is_configured(LLMConfig(provider="openai"))
        q = LLMTerrainModel(OpenAIClient(LLMConfig(provider="openai"))).perceive([FRAME])
        monkeypatch.setenv("OPENAI_API_KEY", "env-key")
        LLMTerrainModel(OpenAIClient(LLMConfig(provider="openai"))).perceive([FRAME])
    assert q.env_class == "Ice Surface"
    assert [r[1]["authorization"] for r in fake.requests] == ["Bearer unused", "Bearer env-key"]
    assert fake.requests[0][2]["model"] == "gpt-4o-mini"


def test_a_missing_openai_package_is_named(monkeypatch):
    monkeypatch.setitem(sys.modules, "openai", None)  # import openai raises ImportError
    with pytest.raises(ModelUnavailable, match=r"pip install 'rsg-a1\[openai\]'"):
        OpenAIClient(config("http://127.0.0.1:9/v1"))


def test_a_dead_server_costs_one_call_then_is_skipped():
    url = closed_port_url()
    fallback = FallbackTerrainModel(LLMTerrainModel(OpenAIClient(config(url, attempts=2))),
                                    OfflineTerrainModel())
    start = time.monotonic()
    first = fallback.perceive([FRAME])
    assert time.monotonic() - start < 5.0 and first.source == "offline"
    assert "APIConnectionError" in first.corrections[0]
    start = time.monotonic()
    second = fallback.perceive([FRAME])
    assert time.monotonic() - start < 0.5 and "not asked again for 60 s" in second.corrections[0]


def test_the_cli_falls_back_to_offline_with_one_line_on_stderr(capsys, tmp_path):
    from rsg.cli import main

    url = closed_port_url()  # how quickly: test_a_dead_server_costs_one_call_then_is_skipped
    assert main(["perceive", "--render", "Grassland", "--model", "openai",
                 "--llm-base-url", url, "--llm-model", "m", "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["source"] == "offline"
    assert err.splitlines() == [err.strip()] and err.startswith(
        f"rsg perceive: the OpenAI-compatible server at {url} failed: APIConnectionError")
    assert "the offline fallback answers" in err
    assert main(["run", "jump forward", "--llm", "openai", "--llm-base-url",
                 closed_port_url(), "--plan-only", "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["source"].startswith("offline (LLM failed: the OpenAI-compatible")
    assert len(err.splitlines()) == 1 and err.startswith("rsg run: the OpenAI-compatible")
