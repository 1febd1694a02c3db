"""Plans from a language model (paper section 3.1) and L3 replanning with the failure history
(section 3.4).

The model gets the task, the task's relevant scene objects (the environment's dataset lists
them per task, with their properties), the goals, and what experience retrieval knows, and
answers a plan in a JSON schema: per step the action, its objects, the expected outcome and
alternative objects. The plan becomes a :class:`~hecg.core.graph.PlanGraph` (main edges along the
plan, opt edges to the model's alternatives; corr and fb edges from the framework).

An answer that cannot be used is an error-matrix event, not a crash
(:mod:`hecg.planners.answers`): an unparseable one (ScriptParsingError) is asked again with
the parse error; unknown names (ActionNameMismatch) are repaired first and asked again only
when repair leaves steps that cannot run. Both are bounded (``max_reasks``); what is still
unusable after that reaches the executor, which classifies it when it runs.

At L3 the prompt marks the failed actions and the rejected ones; the new plan is checked not
to repeat them (:func:`repeats`), asked once more when it does, and cleaned of them if still.
Every prompt and raw answer is returned as an :class:`~hecg.core.events.LLMExchange`.
"""

from __future__ import annotations

import importlib.util
from functools import lru_cache
from pathlib import Path
from typing import Any

from hecg.core.build import add_fallbacks, from_actions, make_node
from hecg.core.environment import Action, DescribesTask, Environment
from hecg.core.events import LLMExchange
from hecg.core.graph import CORR, MAIN, OPT, PlanGraph
from hecg.llm.base import LLMBackend, Message
from hecg.planners.answers import AnswerReading, read_answer
from hecg.planners.eai_format import PromptInfo, load_prompts
from hecg.planners.grounder import Grounder
from hecg.planners.recorded import PLANNING_SOURCES
from hecg.vocab import Handler

MAX_STEPS = 10
MAX_TOKENS = 320
REPLAN_TOKENS = 200   # the rest of a plan: shorter than a whole one
SYSTEM = ("You are the planner of a household robot. You answer only with JSON. A plan is a "
          "list of steps; each step is one action with its objects (0, 1 or 2 names from the "
          "object list, exactly as written) and, where useful, the outcome you expect and "
          "other objects that could stand in for the first one. Walk to an object before "
          "using it. Actions take one object, except PUTBACK, PUTIN and POUR (two: the "
          "object, then where it goes) and STANDUP, SLEEP, WAKEUP (none).")
EXAMPLE = ('Example, for "Task: Drink water" with objects kitchen, cup, faucet: {"steps": ['
           '{"action": "WALK", "objects": ["kitchen"]}, {"action": "WALK", "objects": ["cup"]}, '
           '{"action": "GRAB", "objects": ["cup"], "expected": "holding the cup", '
           '"alternatives": ["mug"]}, {"action": "DRINK", "objects": ["cup"]}]}')


# The task as the model sees it
###############################################################################


@lru_cache(maxsize=1)
def _packaged_prompts_path() -> Path | None:
    spec = importlib.util.find_spec("virtualhome_eval")
    if spec is None or not spec.submodule_search_locations:
        return None
    for root in spec.submodule_search_locations:
        p = Path(root) / "evaluation" / "action_sequencing" / "prompts" / "helm_prompts.json"
        if p.is_file():
            return p
    return None


@lru_cache(maxsize=4)
def _prompts(path: str) -> dict[str, PromptInfo]:
    return load_prompts(path)


def task_prompt(task_id: str, path: str | Path | None = None) -> PromptInfo | None:
    """The dataset's prompt of a task (its relevant objects and goals); ``path`` overrides the
    copy that ``eai-eval`` ships."""
    p = Path(path) if path else _packaged_prompts_path()
    if p is None:
        return None
    return _prompts(str(p.resolve())).get(str(task_id))


def _section(text: str, head: str, stop_blank: bool = False) -> list[str]:
    i = text.find(head)
    if i < 0:
        return []
    out = []
    for line in text[i + len(head):].splitlines():
        if line.startswith("---") or (stop_blank and out and not line.strip()):
            break
        if line.strip() and line.strip() not in ("Edges:", "Nodes:"):
            out.append(line.strip())
    return out


def object_names(prompt: PromptInfo | None, env: Environment) -> list[str]:
    """The names the model may use: the prompt's objects (the character left out)."""
    if prompt is not None and prompt.objects:
        names = [n for n, _, _ in prompt.objects if n != "character"]
    else:
        names = [o.class_name for o in env.objects()[:30] if o.class_name != "character"]
    return list(dict.fromkeys(names))


def describe_task(task: str, env: Environment, prompt: PromptInfo | None) -> str:
    """The task, objects, initial state and goals, compactly (small models have small windows)."""
    lines = [f"Task: {task}"]
    desc = env.task_description if isinstance(env, DescribesTask) else ""
    if desc:
        lines.append(f"Description: {desc}")
    if prompt is not None and prompt.objects:
        lines.append("Objects (name: properties):")
        for name, _, props in prompt.objects:
            if name != "character":
                lines.append(f"- {name}: {', '.join(props) or '-'}")
        for head, title in (("Nodes:\n", "State"), ("Node goals are:", "Goal states"),
                            ("Edge goals are:", "Goal relations"),
                            ("Action goals are:", "Required actions")):
            body = _section(prompt.text, head, stop_blank=head.startswith("Action"))
            body = [x for x in body if not x.startswith("There is no action")]
            if body:
                lines.append(f"{title}:")
                lines += [f"- {b}" for b in body[:12]]
    else:
        lines.append("Objects: " + ", ".join(object_names(prompt, env)))
    return "\n".join(lines)


def plan_schema(actions: list[str], names: list[str], max_steps: int = MAX_STEPS) -> dict:
    """The JSON schema of a plan answer (``minItems`` 1, names from the lists given)."""
    name = {"type": "string", "enum": names} if names else {"type": "string"}
    return {
        "type": "object",
        "properties": {"steps": {
            "type": "array", "minItems": 1, "maxItems": max_steps,
            "items": {
                "type": "object",
                "properties": {
                    "action": {"type": "string", "enum": actions},
                    "objects": {"type": "array", "items": name, "maxItems": 2},
                    "expected": {"type": "string", "maxLength": 32},
                    "alternatives": {"type": "array", "items": name, "maxItems": 1},
                },
                # the outcome and alternatives are optional: small models answer faster
                "required": ["action", "objects"],
            }}},
        "required": ["steps"],
    }


def _retrieved_lines(retrieved: list[dict[str, Any]]) -> list[str]:
    out = []
    for r in retrieved[:3]:
        rec = r.get("recovery") or {}
        if rec:
            out.append(f"- after {', '.join(r.get('failure_modes', {}).get('matched', [])[:2]) or 'a failure'}: "
                       f"{rec.get('handler') or rec.get('kind')} worked in "
                       f"{rec.get('success_rate', 0):.0%} of {rec.get('n', 0)} cases")
        for c in (r.get("candidate_actions") or [])[:2]:
            if isinstance(c, dict) and c.get("action"):
                out.append(f"- then {c['action']}")
    return out


# What a replan must not repeat
###############################################################################


def marked_failures(history: list[dict[str, Any]]) -> set[str]:
    """Actions that failed for the plan's own reasons (they are marked in the prompt)."""
    return {h["action"] for h in history if h.get("action") and (
        h.get("source") in PLANNING_SOURCES or h.get("type") in (
            "ActionNameMismatch", "ActionExecutionError.unrecoverable", "ScriptParsingError"))}


def repeats(plan: list[str], history: list[dict[str, Any]], rejected: list[str]) -> list[str]:
    """The marked actions a new plan repeats.

    A rejected action may not appear at all; an action marked failed may not come again as
    the new plan's first step (in the very state it failed in) -- after another step it
    may, since that step is what the failure showed missing.

    >>> h = [{"action": "[GRAB] <cup> (7)", "source": "missing_precondition"}]
    >>> repeats(["[GRAB] <cup> (7)"], h, [])
    ['[GRAB] <cup> (7)']
    >>> repeats(["[OPEN] <cabinet> (3)", "[GRAB] <cup> (7)"], h, [])
    []
    >>> repeats(["[WALK] <sink> (9)", "[CUT] <bread> (2)"], [], ["[CUT] <bread> (2)"])
    ['[CUT] <bread> (2)']
    """
    rej = set(rejected)
    out = [a for a in plan if a in rej]
    if plan and plan[0] in marked_failures(history) and plan[0] not in out:
        out.insert(0, plan[0])
    return out


# The planner
###############################################################################


class LLMPlanner:
    """Plans a task with a language model and replans it at L3.

    Parameters
    ----------
    backend : the model (:mod:`hecg.llm`).
    env : the task's environment.
    task : the task text (``"27_2 Wash clothes"``).
    prompt : the dataset's prompt of the task (relevant objects, goals); ``None``: the scene.
    retriever : experience retrieval, asked once for the initial plan.
    max_reasks : how often one unusable answer is asked again.
    """

    def __init__(self, backend: LLMBackend, env: Environment, task: str,
                 prompt: PromptInfo | None = None, retriever=None, max_reasks: int = 2):
        self.backend = backend
        self.env = env
        self.task = task
        self.prompt = prompt
        self.retriever = retriever
        self.max_reasks = max_reasks
        self.name = backend.name
        self.names = object_names(prompt, env)
        self.schema = plan_schema(list(env.action_vocabulary()), self.names)
        self.initial_calls: list[LLMExchange] = []
        self.reading: AnswerReading | None = None
        self.program: list[Action] = []
        self.readings: list[dict[str, Any]] = []   # classification of every answer, in order

    # -- asking -----------------------------------------------------------------------------
    def _ask(self, purpose: str, messages: list[Message],
             max_tokens: int = MAX_TOKENS) -> tuple[AnswerReading, list[LLMExchange]]:
        calls: list[LLMExchange] = []
        reading = AnswerReading()
        for attempt in range(self.max_reasks + 1):
            res = self.backend.chat(messages, self.schema, max_tokens=max_tokens)
            calls.append(res.exchange(purpose if attempt == 0 else f"{purpose}:reask", messages))
            reading = read_answer(res.text, self.env, self.prompt)
            self.readings.append({"purpose": purpose, "attempt": attempt,
                                  "error_type": reading.error_type, "usable": reading.usable,
                                  "problems": reading.problems[:6]})
            if reading.usable:
                break
            messages = [*messages, {"role": "assistant", "content": res.text},
                        {"role": "user", "content": reading.feedback() + "\nAnswer again with "
                         "the whole plan, using only the listed actions and object names."}]
        return reading, calls

    def _task_messages(self, extra: list[str]) -> list[Message]:
        # the example first: the shared prefix of every prompt (backends reuse its cache);
        # the action names are in the schema, whose grammar allows no others
        text = "\n".join([EXAMPLE, describe_task(self.task, self.env, self.prompt), *extra])
        return [{"role": "system", "content": SYSTEM}, {"role": "user", "content": text}]

    # -- the initial plan --------------------------------------------------------------------
    def generate(self) -> AnswerReading:
        """Ask for the plan; the exchanges go to :attr:`initial_calls`."""
        extra = []
        if self.retriever is not None:
            try:
                found = self.retriever.retrieve({"task": self.task, "objects": self.names,
                                                 "action": None, "error": None}, 3)
            except (KeyError, TypeError, ValueError, AttributeError):
                found = []
            lines = _retrieved_lines(found)
            if lines:
                extra += ["Experience from similar tasks:", *lines]
        extra.append("Give the plan that reaches the goals, step by step.")
        reading, calls = self._ask("plan", self._task_messages(extra))
        self.initial_calls = calls
        self.reading = reading
        self.program = list(reading.actions)
        return reading

    def plan(self) -> list[Action]:
        if self.reading is None:
            self.generate()
        return list(self.program)

    def graph(self) -> PlanGraph:
        """The plan graph of the generated plan (main + opt edges; corr/fb by the framework)."""
        reading = self.reading if self.reading is not None else self.generate()
        g = from_actions(reading.actions, self.env, task=self.task)
        add_alternatives(g, self.env, reading, self.prompt)
        return g

    # -- L3 ---------------------------------------------------------------------------------
    def replan(self, request) -> tuple[list[Action], list[LLMExchange]]:
        """A new plan from the failed node on, with the failure history marked."""
        marked = marked_failures(request.history)
        lines = ["Done so far: " + ("; ".join(request.executed[-8:]) or "nothing")]
        lines.append("Failures:")
        for h in request.history[-6:]:
            tag = "FAILED, do not repeat as is" if h.get("action") in marked else \
                "FAILED (the world; may be retried)"
            lines.append(f"- {tag}: {h.get('action')} -- {h.get('type')}: "
                         f"{(h.get('message') or '')[:100]}")
        for r in request.rejected:
            lines.append(f"- REJECTED, never use: {r}")
        rest = [a.script() for a in request.remaining()]
        if rest:
            lines.append("The old plan from the failed step: " + "; ".join(rest[:10]))
        if request.hint:
            lines.append(f"A human says: {request.hint}")
        if getattr(request, "explanation", None):
            lines.append(f"Explanation of the failure: {request.explanation}")
        known = _retrieved_lines(request.retrieved)
        if known:
            lines += ["Experience:", *known]
        lines.append("Give the steps from now on that reach the goals despite the failures.")
        messages = self._task_messages(lines)
        reading, calls = self._ask("replan", messages, REPLAN_TOKENS)
        plan = [a for a in reading.actions if reading.usable or _runnable(a, self.env)]
        again = repeats([a.script() for a in plan], request.history, request.rejected)
        if again:
            messages = [*messages, {"role": "assistant", "content": calls[-1].response},
                        {"role": "user", "content": "That plan repeats marked actions: "
                         + "; ".join(again) + ". Give another plan that does not."}]
            res = self.backend.chat(messages, self.schema, max_tokens=REPLAN_TOKENS)
            calls.append(res.exchange("replan:repeat", messages))
            second = read_answer(res.text, self.env, self.prompt)
            plan = [a for a in second.actions if _runnable(a, self.env)]
            again = repeats([a.script() for a in plan], request.history, request.rejected)
            if again:   # still: leave the marked actions out
                drop = set(again)
                plan = [a for k, a in enumerate(plan)
                        if a.script() not in set(request.rejected) and
                        not (k == 0 and a.script() in drop)]
        return plan, calls


def _runnable(action: Action, env: Environment) -> bool:
    vocab = env.action_vocabulary()
    return vocab.get(action.name) == len(action.args) and all(i >= 0 for i in action.object_ids)


def add_alternatives(g: PlanGraph, env: Environment, reading: AnswerReading,
                     prompt: PromptInfo | None) -> list[str]:
    """Opt edges to the objects the model offered as alternatives; returns the new node ids.

    A step's alternative replaces its first object (the rest of the plan then uses it, as
    with the framework's own ``alternative`` edges); names that do not ground, or that name
    the step's own object or the framework's alternative, add nothing.
    """
    grounder = Grounder(env, prompt, strict=False)
    added = []
    for k, (action, alts) in enumerate(zip(reading.actions, reading.alternatives, strict=False)):
        nid = f"n{k}"
        if not alts or not action.args or not g.has_node(nid) or action.args[0][1] < 0:
            continue
        own = action.args[0][1]
        taken = {own} | {e.substitute[0][1] for e in g.out_edges(nid) if e.substitute}
        for j, name in enumerate(alts):
            found = grounder.candidates(name)
            ids = [i for i in (found[1] if found else []) if i not in taken]
            if not ids or env.room_of(ids[0]) is not None and env.room_of(ids[0]).id == ids[0]:
                continue
            alt = Action(action.name, ((found[0], ids[0]),) + action.args[1:])
            aid = f"{nid}.llmalt{j}"
            node = make_node(aid, alt, env, origin="alternative", eps=g.node(nid).eps,
                             eps_max=g.node(nid).eps_max)
            nxt = g.main_successor(nid)
            node.terminal = nxt is None
            g.add_node(node)
            g.add_edge(nid, aid, OPT, Handler.ALTERNATIVE, substitute=((own, ids[0]),))
            if nxt is not None:
                g.add_edge(aid, nxt, MAIN)
            g.add_edge(aid, aid, CORR, Handler.RETRY)
            add_fallbacks(g, aid)
            taken.add(ids[0])
            added.append(aid)
    return added


__all__ = ["LLMPlanner", "plan_schema", "describe_task", "task_prompt", "repeats",
           "marked_failures", "add_alternatives"]
