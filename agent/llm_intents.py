"""Commands -> intents with an LLM (Gemini or an OpenAI-compatible server, the same client
layer as perception), JSON constrained by a schema built from the pydantic models and
validated by them; the offline parser is the fallback on any failure (no key, network,
timeout, an answer that does not validate). Nothing in an answer is executed: it only ever
becomes ``TaskIntent`` values."""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import Literal

from pydantic import BaseModel, ValidationError

import prompts
from agent.intents import IntentError, ParsedCommand, TaskIntent, parse_command
from perception.errors import PerceptionError
from perception.llm import LLMClient, LLMConfig, Provider
from perception.providers import make_client
from rsg.errors import one_line
from sim.tasks import TASKS
from sim.terrain import ENV_CLASSES

log = logging.getLogger(__name__)


class IntentList(BaseModel):
    """The answer's schema."""

    intents: list[TaskIntent]


def intent_prompt() -> str:
    """The system prompt with the table's tasks (name and command) and the class names."""
    lines = "\n".join(f"- {t.name}: vx {t.command[0]:g} m/s, vy {t.command[1]:g} m/s, "
                      f"yaw rate {t.command[5]:g} rad/s ({t.kind})" for t in TASKS.values())
    return prompts.render("intent_system", task_lines=lines,
                          env_names=", ".join(ENV_CLASSES))


class LLMIntentModel:
    """``parse(command)`` by asking ``client``; the offline parser whenever the call fails or
    the answer does not validate."""

    def __init__(self, client: LLMClient) -> None:
        self.client = client

    def parse(self, command: str) -> ParsedCommand:
        if not command.strip():
            raise IntentError("nothing to do: the command is empty")
        try:
            text = self.client.generate(intent_prompt(), command, schema=IntentList)
            answer = IntentList.model_validate_json(text)
        except (PerceptionError, ValidationError, ValueError) as err:
            if not isinstance(err, PerceptionError):  # the client logged its own failures
                log.warning("the model's intents were not valid (%s); the offline parser's "
                            "are used", one_line(err)[:200])
            parsed = parse_command(command)
            return parsed.model_copy(
                update={"source": f"offline (LLM failed: {one_line(err)})"[:200]})
        if not answer.intents:
            raise IntentError(f"nothing to do in {command!r}: the model found no task in it")
        return ParsedCommand(intents=answer.intents, source="llm")


def parse_intents(command: str, llm: Provider | Literal["offline"] = "offline",
                  config: LLMConfig | None = None) -> ParsedCommand:
    """``llm="gemini"`` or ``"openai"``: that provider (``config``'s model, key and base URL),
    falling back to the offline parser (also when it cannot be asked: no key, no package);
    ``"offline"``: the offline parser."""
    if llm == "offline":
        return parse_command(command)
    try:
        client = make_client(replace(config or LLMConfig(), provider=llm))
    except PerceptionError as err:
        parsed = parse_command(command)
        return parsed.model_copy(update={"source": f"offline ({err})"})
    return LLMIntentModel(client).parse(command)
