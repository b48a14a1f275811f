"""Commands -> intents with Gemini (the same client layer as perception), JSON constrained by
a schema built from the pydantic models; the offline parser is the fallback on any failure
(no key, network, timeout, an answer that does not validate)."""

from __future__ import annotations

from pydantic import BaseModel, ValidationError

import prompts
from agent.intents import IntentError, ParsedCommand, TaskIntent, parse_command
from perception.errors import PerceptionError
from perception.llm import GeminiClient
from sim.tasks import TASKS
from sim.terrain import ENV_CLASSES


class IntentList(BaseModel):
    """The answer's schema."""

    intents: list[TaskIntent]


def intent_prompt() -> str:
    """The system prompt with the table's tasks (name and command) and the class names."""
    lines = "\n".join(f"- {t.name}: vx {t.command[0]:g} m/s, vy {t.command[1]:g} m/s, "
                      f"yaw rate {t.command[5]:g} rad/s ({t.kind})" for t in TASKS.values())
    return prompts.render("intent_system", task_lines=lines,
                          env_names=", ".join(ENV_CLASSES))


class GeminiIntentModel:
    """``parse(command)`` by asking Gemini; ``fallback`` (the offline parser by default)
    whenever the call fails or the answer does not validate."""

    def __init__(self, client: GeminiClient) -> None:
        self.client = client

    def parse(self, command: str) -> ParsedCommand:
        if not command.strip():
            raise IntentError("nothing to do: the command is empty")
        try:
            text = self.client.generate(intent_prompt(), command, schema=IntentList)
            answer = IntentList.model_validate_json(text)
        except (PerceptionError, ValidationError, ValueError) as err:
            parsed = parse_command(command)
            return parsed.model_copy(update={"source": f"offline (LLM failed: {err})"[:200]})
        if not answer.intents:
            raise IntentError(f"nothing to do in {command!r}: the model found no task in it")
        return ParsedCommand(intents=answer.intents, source="llm")


def parse_intents(command: str, llm: str = "offline") -> ParsedCommand:
    """``llm="gemini"``: Gemini, falling back to the offline parser (also when no key is
    set); ``"offline"``: the offline parser."""
    if llm == "gemini":
        try:
            client = GeminiClient()
        except PerceptionError as err:
            parsed = parse_command(command)
            return parsed.model_copy(update={"source": f"offline ({err})"})
        return GeminiIntentModel(client).parse(command)
    return parse_command(command)
