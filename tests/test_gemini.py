"""The real google-genai client against a local server that answers like the Gemini REST API."""

import base64
import time

import cv2
import numpy as np
import pytest
from fake_gemini import FakeGemini, Reply

from perception.errors import ModelUnavailable
from perception.gemini import GeminiClient
from perception.llm import LLMConfig
from perception.llm_terrain import LLMTerrainModel
from perception.models import FallbackTerrainModel
from sim.cameras import CameraFrame

FRAME = CameraFrame(rgb=np.full((48, 64, 3), (70, 140, 50), np.uint8), depth_m=None,
                    fovy_deg=70.0, world_from_camera=np.eye(3))


def model(fake: FakeGemini, **kw) -> LLMTerrainModel:
    config = LLMConfig(model="gemini-test", api_key="test-key", base_url=fake.url,
                       timeout_s=kw.pop("timeout_s", 2.0), attempts=kw.pop("attempts", 3),
                       initial_backoff_s=0.05)
    return LLMTerrainModel(GeminiClient(config), **kw)


def test_a_structured_request_carries_prompt_image_and_schema():
    answer = '{"env_class": "Grassland", "friction": 0.6, "flatness": 3, "slope_rad": 0}'
    with FakeGemini([Reply.text(answer)]) as fake:
        q = model(fake).perceive([FRAME])
    assert (q.env_class, q.friction, q.flatness, q.slope_rad, q.source) == (
        "Grassland", 0.6, 3.0, 0.0, "llm")
    path, headers, body = fake.requests[0]
    assert path.endswith("/models/gemini-test:generateContent")
    assert headers["x-goog-api-key"] == "test-key"
    system = body["systemInstruction"]["parts"][0]["text"]
    assert "Indoor Floor: friction: 0.6 to 0.9, flatness: 0.0, slope: 0.0" in system
    image, text = body["contents"][0]["parts"]
    assert image["inlineData"]["mime_type"] == "image/jpeg"
    jpeg = base64.urlsafe_b64decode(image["inlineData"]["data"] + "==")
    decoded = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert decoded.shape == (48, 64, 3)
    assert np.abs(decoded[..., ::-1].astype(int) - (70, 140, 50)).max() < 8  # RGB, not BGR
    assert "concrete value" in text["text"]
    schema = body["generationConfig"]["responseJsonSchema"]
    assert len(schema["properties"]["env_class"]["enum"]) == 12
    assert body["generationConfig"]["responseMimeType"] == "application/json"


def test_429_is_retried_then_succeeds():
    with FakeGemini([Reply.error(429, "quota"), Reply.text("[Ice Surface, 0.05, 0, 0]")]) as fake:
        q = model(fake, structured=False).perceive([FRAME])
    assert q.env_class == "Ice Surface" and len(fake.requests) == 2
    assert "responseJsonSchema" not in fake.requests[1][2].get("generationConfig", {})


def test_a_timeout_gives_the_typed_error_quickly():
    with FakeGemini([Reply.text("[Ice Surface, 0.05, 0, 0]")]) as fake:
        fake.replies[0].delay_s = 3.0
        start = time.monotonic()
        with pytest.raises(ModelUnavailable, match="Timeout"):
            model(fake, timeout_s=0.3, attempts=2).perceive([FRAME])
    assert time.monotonic() - start < 2.5 and len(fake.requests) == 2  # retried once


@pytest.mark.parametrize("reply", [Reply(200, b"<html>not json"), Reply(200, b'{"candidates": []}'),
                                   Reply.error(500), Reply.error(403, "bad key")])
def test_malformed_bodies_and_http_errors_give_the_typed_error(reply):
    with FakeGemini([reply]) as fake, pytest.raises(ModelUnavailable):
        model(fake, attempts=2).perceive([FRAME])


def test_an_out_of_range_answer_is_clamped_and_the_corrections_recorded():
    with FakeGemini([Reply.text("[Ice Surface, 0.5, 3, 0.2]")]) as fake:
        q = model(fake, structured=False).perceive([FRAME])
    assert (q.friction, q.flatness, q.slope_rad) == (0.1, 0.0, 0.0)
    assert len(q.corrections) == 3


def test_a_failing_llm_falls_back_to_the_other_model():
    class Fixed:
        def perceive(self, frames):
            from rsg.contexts import EnvQuery
            return EnvQuery(env_class="Grassland", friction=0.6, flatness=1.0, slope_rad=0.0,
                            source="offline")

    with FakeGemini([Reply.error(503)]) as fake:
        q = FallbackTerrainModel(model(fake, attempts=2), Fixed()).perceive([FRAME])
    assert q.source == "offline" and "HTTP 503" in q.corrections[0]


def test_no_key_is_a_clear_error(monkeypatch):
    monkeypatch.delenv("GEMINI_API_KEY", raising=False)
    monkeypatch.delenv("GOOGLE_API_KEY", raising=False)
    with pytest.raises(ModelUnavailable, match="GEMINI_API_KEY or GOOGLE_API_KEY"):
        GeminiClient(LLMConfig())


def test_intents_from_gemini_and_the_offline_fallback():
    from agent.intents import IntentError
    from agent.llm_intents import LLMIntentModel

    answer = ('{"intents": [{"task": "Forward Walking Slow", "text": "walk slowly"}, '
              '{"vx_mps": 0.2, "vy_mps": 0.2, "yaw_rate_radps": 0, "jump": false, '
              '"duration_s": 2, "text": "diagonal"}]}')
    with FakeGemini([Reply.text(answer)]) as fake:
        client = GeminiClient(LLMConfig(api_key="k", base_url=fake.url, attempts=1))
        parsed = LLMIntentModel(client).parse("walk slowly then diagonally for 2 s")
    assert parsed.source == "llm"
    assert [i.task for i in parsed.intents] == ["Forward Walking Slow", None]
    system = fake.requests[0][2]["systemInstruction"]["parts"][0]["text"]
    assert "Spin Counter-clockwise Slow: vx 0 m/s, vy 0 m/s, yaw rate 0.8 rad/s" in system
    bad = [Reply.text('{"intents": [{"task": "Moonwalk"}]}'), Reply.error(500)]
    for reply in bad:  # an invalid task name, a server error: the offline parser answers
        with FakeGemini([reply]) as fake:
            client = GeminiClient(LLMConfig(api_key="k", base_url=fake.url, attempts=1))
            parsed = LLMIntentModel(client).parse("jump forward")
        assert parsed.source.startswith("offline") and parsed.intents[0].task == "Jump Forward"
    with FakeGemini([Reply.text('{"intents": []}')]) as fake:
        client = GeminiClient(LLMConfig(api_key="k", base_url=fake.url, attempts=1))
        with pytest.raises(IntentError):
            LLMIntentModel(client).parse("sing a song")


def test_a_hung_endpoint_costs_one_deadline_then_is_not_asked_again(monkeypatch):
    """An endpoint that accepts and never answers: the call ends at the deadline (not after
    attempts x timeout), and the next call to it fails at once, so the fallback answers."""
    from perception.offline import OfflineTerrainModel

    with FakeGemini([Reply.text("[Ice Surface, 0.05, 0, 0]")]) as fake:
        fake.replies[0].delay_s = 30.0
        config = LLMConfig(model="gemini-test", api_key="k", base_url=fake.url,
                           timeout_s=30.0, deadline_s=0.8, attempts=3)
        start = time.monotonic()
        with pytest.raises(ModelUnavailable, match=r"no answer within the 0\.8 s deadline"):
            LLMTerrainModel(GeminiClient(config)).perceive([FRAME])
        assert time.monotonic() - start < 2.0
        fallback = FallbackTerrainModel(LLMTerrainModel(GeminiClient(config)),
                                        OfflineTerrainModel())
        start = time.monotonic()
        query = fallback.perceive([FRAME])
        assert time.monotonic() - start < 0.5 and query.source == "offline"
        assert "not asked again for 60 s" in query.corrections[0]
        assert len(fake.requests) == 1


def test_the_deadline_comes_from_the_environment(monkeypatch):
    from perception.llm import DEFAULT_DEADLINE_S, deadline_from_env

    monkeypatch.delenv("RSG_LLM_DEADLINE_S", raising=False)
    assert deadline_from_env() == DEFAULT_DEADLINE_S == 10.0
    monkeypatch.setenv("RSG_LLM_DEADLINE_S", "2.5")
    assert deadline_from_env() == 2.5
    for bad in ("0", "-1", "soon", "inf", "nan"):
        monkeypatch.setenv("RSG_LLM_DEADLINE_S", bad)
        with pytest.raises(ValueError, match="RSG_LLM_DEADLINE_S is a number of seconds"):
            deadline_from_env()
