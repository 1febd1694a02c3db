"""The one small protocol every LLM backend speaks.

A backend answers a chat (a list of ``{"role", "content"}`` messages) with text that follows
a JSON schema, under a timeout, and says what the call cost: latency and tokens in and out.
The timeout is one deadline for the whole call (every attempt, read and wait between
attempts within it), and an answer is at most ``hecg.io.safeio.LIMITS["answer"]`` characters;
past either, and for anything the backend cannot read, the call raises an
:class:`~hecg.exceptions.LLMError`, never another exception.
Embeddings are optional. Planners and the Phi scorer only ever talk to this protocol, and
record each call as an :class:`~hecg.core.events.LLMExchange`, so replay needs no backend.

Examples
--------
>>> r = ChatResult('{"steps": []}', "m", 0.5, 10, 3)
>>> x = r.exchange("plan", [{"role": "user", "content": "hi"}])
>>> x.tokens_out, x.source
(3, 'model')
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

from hecg.core.events import LLMExchange

Message = dict[str, str]


@dataclass
class ChatResult:
    """One answer: its raw text and what it cost."""

    text: str
    model: str
    latency_s: float
    tokens_in: int = 0
    tokens_out: int = 0
    done_reason: str = ""
    source: str = "model"       # who answered: "model", or "cache" (hecg.llm.cache)

    def exchange(self, purpose: str, messages: list[Message],
                 context: Any = None) -> LLMExchange:
        """This answer as the log records it (prompt and raw response, nothing lost; who
        answered; ``context``, what the caller keys the answer by, e.g. Phi's decision)."""
        return LLMExchange(purpose, list(messages), self.text, self.model, self.latency_s,
                           self.tokens_in, self.tokens_out, self.source, context)


class LLMBackend(Protocol):
    """What planners and the Phi scorer need of a model."""

    name: str           # e.g. "ollama:qwen2.5:0.5b", "embedded:smollm2"
    timeout_s: float    # seconds one call may take in all

    def chat(self, messages: list[Message], schema: dict[str, Any] | None = None,
             max_tokens: int = 512, temperature: float = 0.0) -> ChatResult:
        """Answer ``messages``; with ``schema`` the answer is JSON following it."""
        ...

    def embed(self, texts: list[str]) -> list[list[float]]:
        """One vector per text (backends without embeddings raise :class:`LLMError`)."""
        ...


__all__ = ["ChatResult", "LLMBackend", "Message"]
