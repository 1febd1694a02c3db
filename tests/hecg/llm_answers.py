"""Recorded answers for the test Ollama server: what a model says to our prompts."""

from __future__ import annotations

import json
from typing import Any

from hecg.envs.virtualhome import gold_program


def plan_json(actions, alternatives: dict[int, list[str]] | None = None) -> str:
    """A plan answer in our schema for ``actions``."""
    alternatives = alternatives or {}
    return json.dumps({"steps": [
        {"action": a.name, "objects": [c for c, _ in a.args], "expected": "",
         "alternatives": alternatives.get(k, [])} for k, a in enumerate(actions)]})


class Recorded:
    """Answers plan prompts with the gold program of ``task_id`` (or ``plans`` in turn),
    and Phi prompts with fixed ratings; keeps every prompt it saw."""

    def __init__(self, task_id: str = "27_2", plans: list[str] | None = None,
                 replans: list[str] | None = None, rating: int = 6):
        self.plan = plan_json(gold_program(task_id))
        self.plans = list(plans or [])
        self.replans = list(replans or [])
        self.rating = rating
        self.seen: list[tuple[str, list[dict[str, Any]]]] = []

    def __call__(self, messages: list[dict[str, Any]], fmt: Any) -> str:
        text = messages[-1]["content"] if messages else ""
        if isinstance(fmt, dict) and "option1" in fmt.get("properties", {}):
            self.seen.append(("phi", messages))
            return json.dumps({k: self.rating for k in fmt["properties"]})
        if "Failures:" in str(messages[1]["content"] if len(messages) > 1 else text):
            self.seen.append(("replan", messages))
            return self.replans.pop(0) if self.replans else self.plan
        self.seen.append(("plan", messages))
        return self.plans.pop(0) if self.plans else self.plan
