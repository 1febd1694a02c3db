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
never raises.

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

Step = tuple[str, list[str]]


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


# Locating the JSON in an answer
###############################################################################

_FENCE = re.compile(r"```[ \t]*([A-Za-z0-9_+-]*)[ \t]*\n?(.*?)(?:```|\Z)", re.S)


def _unwrap(text: str, notes: list[str]) -> tuple[str, int] | None:
    """The text holding the JSON and the index where the JSON starts (``None``: no JSON)."""
    m = _FENCE.search(text)
    if m is not None:
        notes.append("markdown fence")
        text = m.group(2)
    starts = [i for i in (text.find("{"), text.find("[")) if i >= 0]
    if not starts:
        return None
    start = min(starts)
    if text[:start].strip():
        notes.append("text before the JSON")
    return text, start


# Strict reading
###############################################################################


class _Pairs(list):
    """A JSON object as its list of ``(key, value)`` pairs (order and duplicates kept)."""


def _strict_value(text: str, start: int, notes: list[str]):
    decoder = json.JSONDecoder(object_pairs_hook=_Pairs)
    try:
        value, end = decoder.raw_decode(text, start)
    except json.JSONDecodeError as e:
        raise _Unreadable(f"not valid JSON: {e.msg} (line {e.lineno}, column {e.colno})") from None
    if text[end:].strip():
        notes.append("text after the JSON")
    return value


# Lenient reading
###############################################################################


class _Unreadable(Exception):
    """The answer cannot be read; the message says why."""


class _EOF(Exception):
    """The text ended inside a value; ``partial`` holds the complete items read so far."""

    def __init__(self, partial=None):
        super().__init__("unexpected end")
        self.partial = partial


_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_\-]*")
_NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:[eE][+-]?\d+)?")
_ESCAPES = {'"': '"', "'": "'", "\\": "\\", "/": "/", "b": "\b", "f": "\f", "n": "\n",
            "r": "\r", "t": "\t"}
_LITERALS = {"true": True, "false": False, "null": None}
_PY_LITERALS = {"True": True, "False": False, "None": None}


class _Lenient:
    """A forgiving reader of JSON-like text that records every liberty it takes."""

    def __init__(self, text: str, notes: list[str]):
        self.s, self.i, self.notes = text, 0, notes

    def note(self, what: str) -> None:
        if what not in self.notes:
            self.notes.append(what)

    def ws(self) -> None:
        s, n = self.s, len(self.s)
        while self.i < n:
            if s[self.i].isspace():
                self.i += 1
            elif s.startswith("//", self.i) or s[self.i] == "#":
                self.note("comments")
                end = s.find("\n", self.i)
                self.i = n if end < 0 else end
            else:
                break

    def peek(self) -> str:
        self.ws()
        if self.i >= len(self.s):
            raise _EOF()
        return self.s[self.i]

    def value(self):
        c = self.peek()
        if c == "{":
            return self.obj()
        if c in "[(":
            return self.arr()
        if c in "\"'":
            return self.string()
        m = _NUMBER.match(self.s, self.i)
        if m:
            self.i = m.end()
            return float(m.group()) if any(ch in m.group() for ch in ".eE") else int(m.group())
        m = _WORD.match(self.s, self.i)
        if m:
            self.i = m.end()
            word = m.group()
            if word in _LITERALS:
                return _LITERALS[word]
            if word in _PY_LITERALS:
                self.note("Python literals")
                return _PY_LITERALS[word]
            self.note("unquoted names")
            return word
        raise _Unreadable(f"unexpected {c!r} at character {self.i}")

    def string(self) -> str:
        quote = self.s[self.i]
        if quote == "'":
            self.note("single-quoted strings")
        self.i += 1
        out = []
        s, n = self.s, len(self.s)
        while True:
            if self.i >= n:
                raise _EOF()
            c = s[self.i]
            if c == quote:
                self.i += 1
                return "".join(out)
            if c == "\\":
                if self.i + 1 >= n:
                    raise _EOF()
                nxt = s[self.i + 1]
                if nxt in _ESCAPES:
                    out.append(_ESCAPES[nxt])
                    self.i += 2
                elif nxt == "u" and re.fullmatch(r"[0-9a-fA-F]{4}", s[self.i + 2:self.i + 6]):
                    out.append(chr(int(s[self.i + 2:self.i + 6], 16)))
                    self.i += 6
                else:
                    self.note("invalid escapes")
                    out.append(nxt)
                    self.i += 2
                continue
            out.append(c)
            self.i += 1

    def obj(self) -> _Pairs:
        self.i += 1
        pairs = _Pairs()
        while True:
            try:
                c = self.peek()
            except _EOF:
                raise _EOF(pairs) from None
            if c == "}":
                self.i += 1
                return pairs
            if c == ",":
                self.note("extra commas")
                self.i += 1
                continue
            try:
                if c in "\"'":
                    key = self.string()
                else:
                    m = _WORD.match(self.s, self.i)
                    if not m:
                        raise _Unreadable(f"unexpected {c!r} at character {self.i}")
                    self.note("unquoted names")
                    self.i = m.end()
                    key = m.group()
                if self.peek() != ":":
                    raise _Unreadable(f"expected ':' after {key!r} at character {self.i}")
                self.i += 1
                val = self.value()
            except _EOF:
                raise _EOF(pairs) from None
            pairs.append((key, val))
            try:
                c = self.peek()
            except _EOF:
                raise _EOF(pairs) from None
            if c == ",":
                self.i += 1
                try:
                    if self.peek() == "}":
                        self.note("trailing comma")
                except _EOF:
                    raise _EOF(pairs) from None
            elif c != "}":
                if c in "\"'" or _WORD.match(c):
                    self.note("missing commas")
                else:
                    raise _Unreadable(f"unexpected {c!r} at character {self.i}")

    def arr(self) -> list:
        close = "]" if self.s[self.i] == "[" else ")"
        if close == ")":
            self.note("Python tuples")
        self.i += 1
        items: list = []
        while True:
            try:
                c = self.peek()
                if c in "])":
                    self.i += 1
                    return items
                if c == ",":
                    self.note("extra commas")
                    self.i += 1
                    continue
                items.append(self.value())
                c = self.peek()
                if c == ",":
                    self.i += 1
                    if self.peek() in "])":
                        self.note("trailing comma")
                elif c not in "])":
                    if c in "\"'{[(" or _WORD.match(c):
                        self.note("missing commas")
                    else:
                        raise _Unreadable(f"unexpected {c!r} at character {self.i}")
            except _EOF:
                raise _EOF(items) from None


def _lenient_value(text: str, start: int, notes: list[str]):
    reader = _Lenient(text, notes)
    reader.i = start
    values = []
    while True:
        try:
            values.append(reader.value())
        except _EOF as e:
            partial = e.partial if e.partial is not None else []
            kept = len(partial)
            reader.note(f"truncated tail (kept {kept} complete item{'s' if kept != 1 else ''})")
            if partial:
                values.append(partial)
            break
        rest = text[reader.i:]
        nxt = min((i for i in (rest.find("{"), rest.find("[")) if i >= 0), default=-1)
        if nxt < 0:
            if rest.strip():
                reader.note("text after the JSON")
            break
        if rest[:nxt].strip(" \t\r\n,"):
            reader.note("text after the JSON")
            break
        reader.note("several JSON values")
        reader.i += nxt
    if not values:
        raise _Unreadable("the answer ends before its first complete item")
    if len(values) == 1:
        return values[0]
    merged: list = []
    for v in values:
        if isinstance(v, _Pairs):
            merged.append(v)
        elif isinstance(v, list):
            merged.extend(v)
        else:
            merged.append(v)
    return merged


# From JSON values to steps
###############################################################################


def _names(action: str, value, strict: bool, notes: list[str]) -> list[list[str]]:
    """The argument lists a value stands for (one per step)."""
    if isinstance(value, list) and not isinstance(value, _Pairs) and \
            all(isinstance(v, str) for v in value):
        args = [v for v in value if v.strip()] if not strict else list(value)
        if len(args) != len(value):
            _add(notes, "empty object names dropped")
        return [args]
    if strict:
        raise _Unreadable(f"the arguments of {action} are not a list of object names: "
                          f"{_short(value)}")
    if value is None:
        _add(notes, "null arguments read as none")
        return [[]]
    if isinstance(value, str):
        _add(notes, "a single object name not in a list")
        return [[value]] if value.strip() else [[]]
    if isinstance(value, int | float) and not isinstance(value, bool):
        raise _Unreadable(f"the arguments of {action} are a number: {value!r}")
    if isinstance(value, _Pairs):
        _add(notes, "an object as arguments (its values read as the object names)")
        return _names(action, [v for _, v in value], strict, notes)
    if isinstance(value, list):
        if all(isinstance(v, list) and not isinstance(v, _Pairs) for v in value):
            _add(notes, "several argument lists under one action (one step each)")
            out = []
            for v in value:
                out.extend(_names(action, v, strict, notes))
            return out
        options = []
        for v in value:
            if isinstance(v, list) and not isinstance(v, _Pairs) and \
                    all(isinstance(x, str) for x in v):
                options.append([x for x in v if x.strip()])
            elif isinstance(v, str):
                options.append([v] if v.strip() else [])
            elif isinstance(v, int | float) and not isinstance(v, bool):
                _add(notes, "numbers in argument lists dropped")
                continue
            else:
                raise _Unreadable(f"the arguments of {action} cannot be read: {_short(value)}")
        options = [o for o in options if o]
        if not options:
            return [[]]
        _add(notes, "alternatives in an argument list (one step per combination)")
        return [list(c) for c in itertools.product(*options)]
    raise _Unreadable(f"the arguments of {action} cannot be read: {_short(value)}")


def _steps(value, strict: bool, notes: list[str]) -> list[Step]:
    if isinstance(value, _Pairs):
        out: list[Step] = []
        for key, val in value:
            name = key if strict else key.strip()
            for args in _names(name, val, strict, notes):
                out.append((name, args))
        return out
    if strict:
        raise _Unreadable(f"not a JSON object of actions: {_short(value)}")
    if isinstance(value, list):
        out = []
        for item in value:
            if isinstance(item, _Pairs):
                _add(notes, "a list of one-key objects")
                out.extend(_steps(item, strict, notes))
            elif isinstance(item, list) and item and isinstance(item[0], str):
                _add(notes, "a list of [action, objects...] lists")
                rest = item[1:]
                if len(rest) == 1 and isinstance(rest[0], list):
                    rest = rest[0]
                for args in _names(item[0], rest, strict, notes):
                    out.append((item[0].strip(), args))
            else:
                raise _Unreadable(f"a list item is not an action: {_short(item)}")
        return out
    raise _Unreadable(f"not a JSON object of actions: {_short(value)}")


def _add(notes: list[str], what: str) -> None:
    if what not in notes:
        notes.append(what)


def _plain(value):
    """``value`` with its objects as dicts, for messages."""
    if isinstance(value, _Pairs):
        return {k: _plain(v) for k, v in value}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value


def _short(value, n: int = 60) -> str:
    text = repr(_plain(value))
    return text if len(text) <= n else text[: n - 3] + "..."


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
    if not text.strip():
        return ParsedAnswer(error="empty answer")
    found = _unwrap(text, notes)
    if found is None:
        return ParsedAnswer(error="no JSON object in the answer", repairs=notes)
    body, start = found
    try:
        if strict:
            value = _strict_value(body, start, notes)
        else:
            try:
                value = _strict_value(body, start, notes)
            except _Unreadable:
                value = _lenient_value(body, start, notes)
        steps = _steps(value, strict, notes)
    except _Unreadable as e:
        return ParsedAnswer(error=str(e), repairs=notes)
    except RecursionError:
        return ParsedAnswer(error="the answer nests too deeply to read", repairs=notes)
    return ParsedAnswer(steps, None, notes)


# Files
###############################################################################

_OBJECT_LINE = re.compile(r"^\s*(\S+), id: (\d+), properties: (\[.*\])\s*$")
_OBJECTS_START = "Objects in the scene:"


def _read_json(path: str | Path, what: str):
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{what} file {p} not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{what} file {p} is a folder") from None
    except UnicodeDecodeError:
        raise PlanError(f"{what} file {p} is not UTF-8 text") from None
    except OSError as e:
        raise ConfigError(f"cannot read {what} file {p}: {e.strerror}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise PlanError(f"{what} file {p} is not JSON: {e.msg} (line {e.lineno})") from None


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
        if not m:
            continue
        try:
            props = tuple(str(p) for p in ast.literal_eval(m.group(3)))
        except (ValueError, SyntaxError, TypeError):
            props = ()
        out.append((m.group(1), int(m.group(2)), props))
    return tuple(out)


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
        if not isinstance(text, str):
            raise PlanError(f"prompts file {path}: the prompt of {rec['identifier']} is not text")
        out.setdefault(str(rec["identifier"]), PromptInfo(prompt_objects(text), text))
    return out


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
        raw = rec["llm_output"]
        if raw is None:
            raw = ""
        elif not isinstance(raw, str):
            raw = json.dumps(raw)
        out.setdefault(str(rec["identifier"]), raw)
    return out


def model_name(outputs_path: str | Path) -> str:
    """The model name of an outputs file.

    Examples
    --------
    >>> model_name("data/outputs/gpt-3.5-turbo-0125_outputs.json")
    'gpt-3.5-turbo-0125'
    """
    return Path(outputs_path).name.removesuffix(".json").removesuffix("_outputs")
