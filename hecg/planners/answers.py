"""Reading an LLM's plan answer, and classifying what is wrong with it.

An answer is either our plan schema (``{"steps": [{"action", "objects", "expected",
"alternatives"}, ...]}``) or EAI's format (``{"WALK": ["sink"], ...}``); anything else is read
by the lenient parser of :mod:`hecg.planners.eai_format`. Names are grounded by the
:class:`~hecg.planners.recorded.Grounder` (action-name correction, spelling, plural, the
simulator's equivalences: the L1 name repair), so nothing here duplicates them.

Every answer gets one of the error matrix's types:

- ``ScriptParsingError``: the text is not a plan (unreadable, or JSON that had to be repaired,
  or holding no step). ``usable`` is false when even the lenient reading found no step.
- ``ActionNameMismatch``: a plan whose action or object names are not the environment's
  (or whose argument counts are off); ``usable`` is false when repair left any step that
  the environment cannot run, and ``problems`` says which.
- ``None``: a clean plan.

Reading never raises, and is bounded: an answer over the caps of
:mod:`hecg.planners.eai_format` (its size, steps, object names, name lengths) is a
``ScriptParsingError`` whatever its form.

Examples
--------
>>> from hecg.envs.virtualhome import VirtualHomeEnv
>>> env = VirtualHomeEnv("11_1")
>>> r = read_answer('{"steps": [{"action": "WALK", "objects": ["floor_lamp"]}]}', env)
>>> r.error_type, r.usable, [a.script() for a in r.actions]
(None, True, ['[WALK] <floor_lamp> (1000)'])
>>> read_answer("I cannot help with that", env).error_type
'ScriptParsingError'
>>> r = read_answer('{"steps": [{"action": "FLY", "objects": ["floor_lamp"]}]}', env)
>>> r.error_type, r.usable, r.problems
('ActionNameMismatch', False, ['step 1: FLY is not an action'])
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hecg.core.environment import Action, Environment
from hecg.error_types import ErrorType
from hecg.exceptions import HECGError
from hecg.io import safeio
from hecg.planners.eai_format import (
    MAX_ANSWER_BYTES,
    MAX_ARGS,
    MAX_NAME_CHARS,
    MAX_NAMES,
    MAX_STEPS,
    PromptInfo,
    answer_too_large,
    parse_answer,
)
from hecg.planners.grounder import UNKNOWN_ID, Grounder

PARSE = ErrorType.SCRIPT_PARSING.value
NAMES = ErrorType.ACTION_NAME_MISMATCH.value


@dataclass
class AnswerReading:
    """One answer, read, grounded and classified.

    Attributes
    ----------
    actions : the grounded plan (unrunnable steps kept, ids ``-1``, when not usable).
    expected : per step, the outcome the model expects (may be empty).
    alternatives : per step, other object names the model offers for it.
    error_type : ``ScriptParsingError``, ``ActionNameMismatch`` or ``None``.
    usable : whether every step can be sent to the environment.
    problems : what makes it unusable (or what was wrong, when repaired), one per line.
    notes : repairs made while reading and grounding.
    """

    actions: list[Action] = field(default_factory=list)
    expected: list[str] = field(default_factory=list)
    alternatives: list[list[str]] = field(default_factory=list)
    error_type: str | None = None
    usable: bool = False
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def feedback(self) -> str:
        """What to tell the model when asking it again."""
        what = "could not be read as a plan" if self.error_type == PARSE else \
            "uses names the robot does not know"
        return f"Your answer {what}: " + "; ".join(self.problems[:6])


class _OverCap(Exception):
    """A plan in our schema over a cap of :mod:`hecg.planners.eai_format`; says which."""


def _schema_steps(value) -> tuple[list, list[str], list[list[str]]] | None:
    """Steps of our plan schema, or ``None`` when ``value`` is not in it.

    Raises
    ------
    _OverCap
        More steps, object names (alternatives included) or longer names than the caps.
    """
    if not isinstance(value, dict) or set(value) - {"steps"} or not isinstance(
            value.get("steps"), list):
        return None
    if len(value["steps"]) > MAX_STEPS:
        raise _OverCap(f"the answer has more than {MAX_STEPS} steps")
    steps, expected, alts = [], [], []
    names = 0
    for item in value["steps"]:
        if not isinstance(item, dict) or not isinstance(item.get("action"), str):
            return None
        objs = item.get("objects", [])
        if isinstance(objs, str):
            objs = [objs]
        if not isinstance(objs, list) or not all(isinstance(o, str) for o in objs):
            return None
        alt = item.get("alternatives") or []
        alt = alt if isinstance(alt, list) else []
        if len(objs) > MAX_ARGS or len(alt) > MAX_ARGS:
            raise _OverCap(f"a step names more than {MAX_ARGS} objects")
        alt = [a if isinstance(a, str) else _clip(str(a)) for a in alt]
        names += len(objs) + len(alt)
        if names > MAX_NAMES:
            raise _OverCap(f"the answer names more than {MAX_NAMES} objects")
        longest = max(map(len, [item["action"], *objs, *alt]))
        if longest > MAX_NAME_CHARS:
            raise _OverCap(f"a name of {longest:,} characters (at most {MAX_NAME_CHARS})")
        steps.append((item["action"], list(objs)))
        expected.append(_clip(str(item.get("expected") or "")))
        alts.append(alt)
    return steps, expected, alts


def _clip(text: str) -> str:
    """``text`` cut to :data:`~hecg.planners.eai_format.MAX_NAME_CHARS` + 1 characters."""
    return text[:MAX_NAME_CHARS + 1]


def read_answer(text, env: Environment, prompt: PromptInfo | None = None) -> AnswerReading:
    """Read, ground and classify one answer (see the module notes)."""
    out = AnswerReading()
    if not isinstance(text, str):
        text = "" if text is None else str(text)
    too_large = answer_too_large(text)
    if too_large is not None:
        out.error_type, out.problems = PARSE, [too_large]
        return out
    if not text.strip():
        out.error_type, out.problems = PARSE, ["the answer is empty"]
        return out
    parsed = None
    try:
        parsed = _schema_steps(safeio.loads(text, what="the answer", limit=MAX_ANSWER_BYTES))
    except HECGError:   # not JSON (or too large, too deep): the EAI reader says why below
        parsed = None
    except _OverCap as e:
        out.error_type, out.problems = PARSE, [str(e)]
        return out
    if parsed is not None:
        steps, out.expected, out.alternatives = parsed
    else:
        try:
            eai = parse_answer(text, strict=False)
        except RecursionError:
            out.error_type, out.problems = PARSE, ["the answer nests too deeply to read"]
            return out
        if eai.error is not None:
            out.error_type, out.problems = PARSE, [eai.error]
            return out
        steps = [(a, list(o)) for a, o in eai.steps]
        if len(eai.steps) == 1 and eai.steps[0][0] == "steps":
            steps = []
        out.notes += [f"answer read with: {r}" for r in eai.repairs]
        if eai.repairs:
            out.error_type = PARSE
            out.problems.append("not valid plan JSON; read with " + ", ".join(eai.repairs))
        out.expected = [""] * len(steps)
        out.alternatives = [[] for _ in steps]
    if not steps:
        out.error_type, out.problems = PARSE, ["the answer holds no step"]
        return out
    grounder = Grounder(env, prompt, strict=False)
    try:
        out.actions = grounder.ground(steps)
    except (TypeError, ValueError, AttributeError) as exc:   # e.g. non-string names
        out.error_type, out.problems = PARSE, [f"steps of an unexpected shape ({exc})"]
        out.actions = []
        return out
    out.notes += grounder.notes
    repaired = [n for n in grounder.notes
                if ": instance " not in n and not n.endswith("not in the prompt)")]
    vocab = env.action_vocabulary()
    bad = []
    for k, a in enumerate(out.actions, start=1):
        if a.name not in vocab:
            bad.append(f"step {k}: {a.name} is not an action")
        elif vocab[a.name] != len(a.args):
            bad.append(f"step {k}: {a.name} takes {vocab[a.name]} object(s), got {len(a.args)}")
        for cls, oid in a.args:
            if oid == UNKNOWN_ID:
                bad.append(f"step {k}: no object {cls!r} here")
    if len(out.expected) != len(out.actions):   # the grounder split or merged steps
        out.expected = [""] * len(out.actions)
        out.alternatives = [[] for _ in out.actions]
    out.usable = not bad
    if bad or repaired:
        out.error_type = out.error_type or NAMES
        if out.error_type == PARSE and bad:
            out.error_type = NAMES
        out.problems += bad or [f"repaired: {n}" for n in repaired]
    return out


__all__ = ["AnswerReading", "read_answer", "PARSE", "NAMES"]
