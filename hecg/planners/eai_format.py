"""Read EAI's action-sequencing files: the prompts, and the answers models gave to them.

EAI (the Embodied Agent Interface benchmark) asked models for a JSON object whose keys are
action names and whose values are lists of object names, in execution order::

    {"WALK": ["washing_machine"], "OPEN": ["washing_machine"], "STANDUP": []}

Keys repeat and their order is the plan's order, so an answer is read as a list of pairs,
never as a dict. :func:`parse_answer` reads one answer in one of two modes:

- ``strict=True``: what a careful reader of valid JSON accepts. Markdown fences and text
  around the JSON object are set aside; nothing else is repaired. Zero-argument actions
  (``"STANDUP": []``) are kept; EAI's own reader drops them.
- ``strict=False``: also repairs broken JSON where the intent is unambiguous (single quotes,
  trailing or missing commas, a truncated tail, Python literals, invalid escapes, a list of
  one-key objects, a value listing several argument lists, ...); every repair is recorded.

An answer that cannot be read gives a :class:`ParsedAnswer` with ``error`` set; reading
never raises. Reading is linear in the answer's length and bounded: an answer larger than
:data:`MAX_ANSWER_BYTES`, nested deeper than :data:`~hecg.io.safeio.MAX_DEPTH`, or standing for
more steps, object names, combinations of alternatives or longer names than the caps below
allow is unreadable (a ScriptParsingError when executed), never a crash or a huge allocation.

Examples
--------
>>> a = parse_answer('```json\\n{"WALK": ["sink"], "WALK": ["cup"], "STANDUP": []}\\n```',
...                  strict=True)
>>> a.steps, a.error
([('WALK', ['sink']), ('WALK', ['cup']), ('STANDUP', [])], None)
>>> parse_answer("{'WALK': ['sink'],}", strict=True).error
'not valid JSON: Expecting property name enclosed in double quotes (line 1, column 2)'
>>> b = parse_answer("{'WALK': ['sink'],}", strict=False)
>>> b.steps, b.repairs
([('WALK', ['sink'])], ['single-quoted strings', 'trailing comma'])
"""

from __future__ import annotations

import ast
import itertools
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

from hecg.exceptions import ConfigError, PlanError
from hecg.io import safeio
from hecg.planners.answer_json import (
    TOO_DEEP,
    Pairs,
    Unreadable,
    lenient_value,
    locate_json,
    short,
    strict_value,
)

Step = tuple[str, list[str]]

# Caps on what one answer may stand for. The dataset's longest gold program has 54 steps and
# 70 object names (task 826_1); the ten models' recorded answers reach 36 steps, 52 names, 24
# names under one action key (claude-3-haiku, 826_1: "PUTIN": [24 names]), 7 combinations of
# alternatives and names of 18 characters; the prompts list at most 31 objects, named in at
# most 18 characters. The caps leave an order of magnitude of room above that, and keep the
# work of grounding (a fuzzy match per distinct name) well under a second.

#: The most bytes of one answer (UTF-8); a larger one is refused unread.
MAX_ANSWER_BYTES = safeio.LIMITS["answer"]
#: The most steps one answer may stand for (about 10x the longest gold program).
MAX_STEPS = 500
#: The most object names in all the steps of one answer (about 14x the longest gold program).
MAX_NAMES = 1000
#: The most object names under one action key, in one step (the answers reach 24).
MAX_ARGS = 64
#: The most steps one argument list of alternatives may stand for (the answers reach 7).
MAX_COMBINATIONS = 64
#: The longest action or object name, in characters (the dataset's longest has 18).
MAX_NAME_CHARS = 256
# (The lenient reader's cap on JSON values, MAX_VALUES, is in hecg.planners.answer_json.)
#: The most objects one prompt may list (the dataset's prompts list at most 31).
MAX_PROMPT_OBJECTS = 2000


@dataclass
class ParsedAnswer:
    """One answer read into ordered ``(action, object names)`` steps.

    Attributes
    ----------
    steps : the steps in order, repeated keys kept.
    error : why the answer could not be read (``None`` when it could).
    repairs : what was set aside or repaired to read it, in the order first met.

    Examples
    --------
    >>> ParsedAnswer([("STANDUP", [])]).ok, ParsedAnswer(error="empty answer").ok
    (True, False)
    """

    steps: list[Step] = field(default_factory=list)
    error: str | None = None
    repairs: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass(frozen=True)
class PromptInfo:
    """One prompt: its relevant objects ``(name, id, properties)`` in order, and its text."""

    objects: tuple[tuple[str, int, tuple[str, ...]], ...]
    text: str

    def ids_of(self, name: str) -> list[int]:
        """The ids of the prompt's objects called ``name``, in prompt order.

        Examples
        --------
        >>> PromptInfo((("cup", 7, ()), ("sink", 9, ()), ("cup", 8, ())), "").ids_of("cup")
        [7, 8]
        """
        return [i for n, i, _ in self.objects if n == name]


# From JSON values to steps
###############################################################################


class _Tally:
    """What the steps read so far stand for, against the caps (past one: unreadable)."""

    def __init__(self):
        self.steps = 0
        self.names = 0

    def room(self) -> int:
        """How many more steps the answer may stand for."""
        return MAX_STEPS - self.steps

    def step(self, action: str, args: list[str]) -> Step:
        """Count one step, refusing it past a cap."""
        self.steps += 1
        self.names += len(args)
        if self.steps > MAX_STEPS:
            raise Unreadable(_too_many_steps())
        if len(args) > MAX_ARGS:
            raise Unreadable(f"{action}: more than {MAX_ARGS} object names in one step")
        if self.names > MAX_NAMES:
            raise Unreadable(f"the answer names more than {MAX_NAMES} objects")
        for name in args:
            _check_name(name)
        return action, args


def _too_many_steps() -> str:
    return f"the answer stands for more than {MAX_STEPS} steps"


def _check_name(name: str) -> None:
    """Refuse a name longer than :data:`MAX_NAME_CHARS`."""
    if len(name) > MAX_NAME_CHARS:
        raise Unreadable(f"a name of {len(name):,} characters (at most {MAX_NAME_CHARS}): "
                          f"{short(name)}")


def _names(action: str, value, strict: bool, notes: list[str], room: int) -> list[list[str]]:
    """The argument lists a value stands for (one per step, at most ``room`` of them)."""
    if room < 1:
        raise Unreadable(_too_many_steps())
    if isinstance(value, list) and not isinstance(value, Pairs) and \
            all(isinstance(v, str) for v in value):
        args = [v for v in value if v.strip()] if not strict else list(value)
        if len(args) != len(value):
            _add(notes, "empty object names dropped")
        return [args]
    if strict:
        raise Unreadable(f"the arguments of {action} are not a list of object names: "
                          f"{short(value)}")
    if value is None:
        _add(notes, "null arguments read as none")
        return [[]]
    if isinstance(value, str):
        _add(notes, "a single object name not in a list")
        return [[value]] if value.strip() else [[]]
    if isinstance(value, int | float) and not isinstance(value, bool):
        raise Unreadable(f"the arguments of {action} are a number: {short(value)}")
    if isinstance(value, Pairs):
        _add(notes, "an object as arguments (its values read as the object names)")
        return _names(action, [v for _, v in value], strict, notes, room)
    if isinstance(value, list):
        if all(isinstance(v, list) and not isinstance(v, Pairs) for v in value):
            _add(notes, "several argument lists under one action (one step each)")
            out: list[list[str]] = []
            for v in value:
                out.extend(_names(action, v, strict, notes, room - len(out)))
            return out
        return _combinations(action, value, notes, room)
    raise Unreadable(f"the arguments of {action} cannot be read: {short(value)}")


def _combinations(action: str, value: list, notes: list[str], room: int) -> list[list[str]]:
    """An argument list of names and lists of alternative names: one step per combination.

    The number of combinations is counted before any is made, and refused past
    :data:`MAX_COMBINATIONS` (or past ``room`` steps).
    """
    options = []
    for v in value:
        if isinstance(v, list) and not isinstance(v, Pairs) and \
                all(isinstance(x, str) for x in v):
            options.append([x for x in v if x.strip()])
        elif isinstance(v, str):
            options.append([v] if v.strip() else [])
        elif isinstance(v, int | float) and not isinstance(v, bool):
            _add(notes, "numbers in argument lists dropped")
            continue
        else:
            raise Unreadable(f"the arguments of {action} cannot be read: {short(value)}")
    options = [o for o in options if o]
    if not options:
        return [[]]
    if len(options) > MAX_ARGS:
        raise Unreadable(f"{action}: more than {MAX_ARGS} object names in one step")
    count = 1
    for o in options:
        count *= len(o)
        if count > MAX_COMBINATIONS:
            raise Unreadable(f"the alternatives of {action} stand for more than "
                              f"{MAX_COMBINATIONS} steps")
    if count > room:
        raise Unreadable(_too_many_steps())
    _add(notes, "alternatives in an argument list (one step per combination)")
    return [list(c) for c in itertools.product(*options)]


def _action(key: str, strict: bool) -> str:
    _check_name(key)
    return key if strict else key.strip()


def _steps(value, strict: bool, notes: list[str], tally: _Tally | None = None) -> list[Step]:
    tally = _Tally() if tally is None else tally
    if isinstance(value, Pairs):
        out: list[Step] = []
        for key, val in value:
            name = _action(key, strict)
            for args in _names(name, val, strict, notes, tally.room()):
                out.append(tally.step(name, args))
        return out
    if strict:
        raise Unreadable(f"not a JSON object of actions: {short(value)}")
    if isinstance(value, list):
        out = []
        for item in value:
            if isinstance(item, Pairs):
                _add(notes, "a list of one-key objects")
                out.extend(_steps(item, strict, notes, tally))
            elif isinstance(item, list) and item and isinstance(item[0], str):
                _add(notes, "a list of [action, objects...] lists")
                name = _action(item[0], strict=False)
                rest = item[1:]
                if len(rest) == 1 and isinstance(rest[0], list):
                    rest = rest[0]
                for args in _names(item[0], rest, strict, notes, tally.room()):
                    out.append(tally.step(name, args))
            else:
                raise Unreadable(f"a list item is not an action: {short(item)}")
        return out
    raise Unreadable(f"not a JSON object of actions: {short(value)}")


def _add(notes: list[str], what: str) -> None:
    if what not in notes:
        notes.append(what)


def parse_answer(text: str, strict: bool) -> ParsedAnswer:
    """Read one answer into ordered steps; never raises.

    Parameters
    ----------
    text : the model's raw answer.
    strict : read valid JSON only (markdown fences and text around the object set aside);
        ``False`` also repairs broken JSON where that can be done soundly.

    Returns
    -------
    ParsedAnswer
        ``steps`` in order with repeated keys kept, ``error`` when unreadable, ``repairs``
        listing what was set aside or repaired.

    Examples
    --------
    >>> parse_answer('{"WALK": ["tv"], "SWITCHON": ["tv"], "WALK": ["sofa"', strict=False).steps
    [('WALK', ['tv']), ('SWITCHON', ['tv'])]
    >>> parse_answer('[{"WALK": ["tv"]}, {"TURNTO": ["tv"]}]', strict=True).error
    "not a JSON object of actions: [{'WALK': ['tv']}, {'TURNTO': ['tv']}]"
    >>> parse_answer('[{"WALK": ["tv"]}, {"TURNTO": ["tv"]}]', strict=False).steps
    [('WALK', ['tv']), ('TURNTO', ['tv'])]
    >>> parse_answer("I cannot help with that.", strict=False).error
    'no JSON object in the answer'
    """
    notes: list[str] = []
    if not isinstance(text, str):
        return ParsedAnswer(error=f"the answer is not text: {type(text).__name__}")
    too_large = answer_too_large(text)
    if too_large is not None:
        return ParsedAnswer(error=too_large)
    if not text.strip():
        return ParsedAnswer(error="empty answer")
    found = locate_json(text, notes)
    if found is None:
        return ParsedAnswer(error="no JSON object in the answer", repairs=notes)
    body, start = found
    try:
        if strict:
            value = strict_value(body, start, notes)
        else:
            try:
                value = strict_value(body, start, notes)
            except Unreadable:
                value = lenient_value(body, start, notes)
        steps = _steps(value, strict, notes)
    except Unreadable as e:
        return ParsedAnswer(error=str(e), repairs=notes)
    except RecursionError:
        return ParsedAnswer(error=TOO_DEEP, repairs=notes)
    return ParsedAnswer(steps, None, notes)


def answer_too_large(text: str) -> str | None:
    """Why an answer is too large to read (``None`` when it is not), in linear time.

    Examples
    --------
    >>> answer_too_large("{}") is None, answer_too_large("x" * (MAX_ANSWER_BYTES + 1))
    (True, 'the answer is too large (more than 1,048,576 bytes)')
    """
    if len(text) <= MAX_ANSWER_BYTES // 4:      # 4 bytes per character at most
        return None
    if len(text) <= MAX_ANSWER_BYTES and \
            len(text.encode("utf-8", "surrogatepass")) <= MAX_ANSWER_BYTES:
        return None
    return f"the answer is too large (more than {MAX_ANSWER_BYTES:,} bytes)"


# Files
###############################################################################

_OBJECT_LINE = re.compile(r"^\s*(\S+), id: (\d+), properties: (\[.*\])\s*$")
_OBJECTS_START = "Objects in the scene:"


def _read_json(path: str | Path, what: str):
    """The JSON value of a prompts or outputs file (at most ``LIMITS["answers"]`` bytes)."""
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"{what} file {p} not found")
    if p.is_dir():
        raise ConfigError(f"{what} file {p} is a folder")
    data = safeio.read_bytes(p, kind="answers", error=PlanError, what=f"{what} file {p}")
    return safeio.loads(data, error=PlanError, what=f"{what} file {p} is not JSON")


def _records(data, path, what: str, field_name: str) -> list[dict]:
    if not isinstance(data, list):
        raise PlanError(f"{what} file {path} must hold a list of {{identifier, {field_name}}}")
    for k, rec in enumerate(data):
        if not isinstance(rec, dict) or "identifier" not in rec or field_name not in rec:
            raise PlanError(f"{what} file {path}: entry {k} lacks identifier or {field_name}")
    return data


def prompt_objects(text: str) -> tuple[tuple[str, int, tuple[str, ...]], ...]:
    """The relevant objects a prompt lists, as ``(name, id, properties)``.

    Examples
    --------
    >>> prompt_objects("Objects in the scene:\\nsink, id: 9, properties: ['RECIPIENT']\\n---")
    (('sink', 9, ('RECIPIENT',)),)
    """
    start = text.find(_OBJECTS_START)
    if start < 0:
        return ()
    out = []
    for line in text[start + len(_OBJECTS_START):].splitlines():
        if line.startswith("---"):
            break
        m = _OBJECT_LINE.match(line)
        if not m or len(m.group(1)) > MAX_NAME_CHARS or len(m.group(2)) > 18:
            continue     # not an object line, or a name or id no object has
        out.append((m.group(1), int(m.group(2)), _properties(m.group(3))))
    return tuple(out)


def _properties(text: str) -> tuple[str, ...]:
    """The property names of a prompt's ``[...]`` list (none when it is not one)."""
    if len(text) > 64 * MAX_NAME_CHARS:
        return ()
    try:
        props = ast.literal_eval(text)
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
        return ()
    if not isinstance(props, list | tuple):
        return ()
    return tuple(str(p) for p in props)


def load_prompts(path: str | Path) -> dict[str, PromptInfo]:
    """EAI's ``helm_prompts.json``: task id -> :class:`PromptInfo`.

    Raises :class:`~hecg.exceptions.ConfigError` for a missing file and
    :class:`~hecg.exceptions.PlanError` for one that is not a list of
    ``{identifier, llm_prompt}``.

    Examples
    --------
    >>> import json, pathlib, tempfile
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "helm_prompts.json"
    >>> text = "Objects in the scene:\\nsink, id: 9, properties: []\\n-----"
    >>> _ = path.write_text(json.dumps([{"identifier": "1_1", "llm_prompt": text}]))
    >>> load_prompts(path)["1_1"].objects
    (('sink', 9, ()),)
    """
    data = _records(_read_json(path, "prompts"), path, "prompts", "llm_prompt")
    out: dict[str, PromptInfo] = {}
    for rec in data:
        text = rec["llm_prompt"]
        task = _identifier(rec["identifier"], path, "prompts")
        if not isinstance(text, str):
            raise PlanError(f"prompts file {path}: the prompt of {task} is not text")
        if task in out:
            continue
        objects = prompt_objects(text)
        if len(objects) > MAX_PROMPT_OBJECTS:
            raise PlanError(f"prompts file {path}: the prompt of {task} lists more than "
                            f"{MAX_PROMPT_OBJECTS} objects")
        out[task] = PromptInfo(objects, text)
    return out


def _identifier(value, path, what: str) -> str:
    """A task id of a prompts or outputs file, as text (a short string or a number)."""
    if isinstance(value, bool) or not isinstance(value, str | int | float) or \
            len(str(value)) > MAX_NAME_CHARS:
        raise PlanError(f"{what} file {path}: an identifier is not a task id: {short(value)}")
    return str(value)


def load_outputs(path: str | Path) -> dict[str, str]:
    """A recorded outputs file (``<model>_outputs.json``): task id -> raw answer text.

    The first answer of a task id wins. An answer that is not text is kept as its JSON
    text (``null`` as the empty string), for :func:`parse_answer` to judge.

    Examples
    --------
    >>> import json, pathlib, tempfile
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "m_outputs.json"
    >>> _ = path.write_text(json.dumps([{"identifier": "1_1", "llm_output": '{"WALK": []}'}]))
    >>> load_outputs(path)
    {'1_1': '{"WALK": []}'}
    >>> load_outputs(path.with_name("missing.json"))
    Traceback (most recent call last):
    ...
    hecg.exceptions.ConfigError: outputs file ... not found
    """
    data = _records(_read_json(path, "outputs"), path, "outputs", "llm_output")
    out: dict[str, str] = {}
    for rec in data:
        task = _identifier(rec["identifier"], path, "outputs")
        if task in out:
            continue
        raw = rec["llm_output"]
        if raw is None:
            raw = ""
        elif not isinstance(raw, str):
            raw = json.dumps(raw)
        out[task] = raw
    return out


def model_name(outputs_path: str | Path) -> str:
    """The model name of an outputs file.

    Examples
    --------
    >>> model_name("data/outputs/gpt-3.5-turbo-0125_outputs.json")
    'gpt-3.5-turbo-0125'
    """
    return Path(outputs_path).name.removesuffix(".json").removesuffix("_outputs")
