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
:data:`MAX_ANSWER_BYTES`, nested deeper than :data:`~hecg.safeio.MAX_DEPTH`, or standing for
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

from hecg import safeio
from hecg.exceptions import ConfigError, PlanError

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
#: The most JSON values the lenient reader reads in one answer: an answer within the caps
#: holds at most MAX_STEPS keys and MAX_NAMES names; the rest is room for what is set aside
#: (numbers, nulls, empty names). The longest recorded answer holds about 100 values.
MAX_VALUES = 10_000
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
    except RecursionError:
        raise _Unreadable(_TOO_DEEP) from None
    except ValueError:   # an integer of more digits than int() converts
        raise _Unreadable(f"not valid JSON: a number of more than {_MAX_DIGITS} digits") from None
    if text.count("[", start, end) + text.count("{", start, end) > safeio.MAX_DEPTH and \
            _deeper_than(value, safeio.MAX_DEPTH):
        raise _Unreadable(_TOO_DEEP)
    if _TEXT_AFTER.search(text, end):
        notes.append("text after the JSON")
    return value


_TOO_DEEP = "the answer nests too deeply to read"
_MAX_DIGITS = 4300     # Python's limit on converting decimal text to int
_TEXT_AFTER = re.compile(r"\S")


def _deeper_than(value, limit: int) -> bool:
    """Whether lists and objects nest more than ``limit`` deep in ``value`` (no recursion)."""
    stack = [(value, 1)]
    while stack:
        v, depth = stack.pop()
        if isinstance(v, list):      # _Pairs too: its pairs are tuples of (key, value)
            if depth > limit:
                return True
            for item in v:
                if isinstance(item, tuple):
                    item = item[1]
                if isinstance(item, list):
                    stack.append((item, depth + 1))
    return False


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
_SPACE = re.compile(r"\s+")
_COMMAS = re.compile(r"[\s,]+")
_HEX4 = re.compile(r"[0-9a-fA-F]{4}")
# the plain characters of a string up to its closing quote or next backslash
_PLAIN = {'"': re.compile(r'[^"\\]+'), "'": re.compile(r"[^'\\]+")}
_ESCAPES = {'"': '"', "'": "'", "\\": "\\", "/": "/", "b": "\b", "f": "\f", "n": "\n",
            "r": "\r", "t": "\t"}
_LITERALS = {"true": True, "false": False, "null": None}
_PY_LITERALS = {"True": True, "False": False, "None": None}


class _Lenient:
    """A forgiving reader of JSON-like text that records every liberty it takes.

    It reads in one pass (linear time) and refuses nesting deeper than
    :data:`~hecg.safeio.MAX_DEPTH` and more than :data:`MAX_VALUES` values.
    """

    def __init__(self, text: str, notes: list[str]):
        self.s, self.i, self.notes = text, 0, notes
        self.depth = 0
        self.values = 0

    def note(self, what: str) -> None:
        if what not in self.notes:
            self.notes.append(what)

    def enter(self) -> None:
        self.depth += 1
        if self.depth > safeio.MAX_DEPTH:
            raise _Unreadable(_TOO_DEEP)

    def ws(self) -> None:
        s, n = self.s, len(self.s)
        while self.i < n:
            if s[self.i].isspace():
                self.i = _SPACE.match(s, self.i).end()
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
        self.values += 1
        if self.values > MAX_VALUES:
            raise _Unreadable(f"more than {MAX_VALUES} values in the answer")
        if c == "{":
            return self.obj()
        if c in "[(":
            return self.arr()
        if c in "\"'":
            return self.string()
        m = _NUMBER.match(self.s, self.i)
        if m:
            self.i = m.end()
            if any(ch in m.group() for ch in ".eE"):
                return float(m.group())
            if len(m.group()) > _MAX_DIGITS:
                raise _Unreadable(f"a number of more than {_MAX_DIGITS} digits at character "
                                  f"{m.start()}")
            return int(m.group())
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
        plain = _PLAIN[quote]
        while True:
            m = plain.match(s, self.i)
            if m is not None:
                out.append(m.group())
                self.i = m.end()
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
                elif nxt == "u" and _HEX4.fullmatch(s, self.i + 2, self.i + 6):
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
        self.enter()
        try:
            return self._obj()
        finally:
            self.depth -= 1

    def _obj(self) -> _Pairs:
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
                self.i = _COMMAS.match(self.s, self.i).end()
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
                    raise _Unreadable(f"expected ':' after {_short(key)} at character {self.i}")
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
        self.enter()
        try:
            return self._arr()
        finally:
            self.depth -= 1

    def _arr(self) -> list:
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
                    self.i = _COMMAS.match(self.s, self.i).end()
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


_JSON_START = re.compile(r"[\[{]")
_AFTER_VALUE = re.compile(r"[ \t\r\n,]*")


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
        # what follows: another JSON value (after commas and blanks only), or text; found
        # by scanning forward from here, so that many values are read in linear time
        nxt = _JSON_START.search(text, reader.i)
        if nxt is None:
            if _TEXT_AFTER.search(text, reader.i):
                reader.note("text after the JSON")
            break
        if _AFTER_VALUE.match(text, reader.i).end() < nxt.start():
            reader.note("text after the JSON")
            break
        reader.note("several JSON values")
        reader.i = nxt.start()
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
            raise _Unreadable(_too_many_steps())
        if len(args) > MAX_ARGS:
            raise _Unreadable(f"{action}: more than {MAX_ARGS} object names in one step")
        if self.names > MAX_NAMES:
            raise _Unreadable(f"the answer names more than {MAX_NAMES} objects")
        for name in args:
            _check_name(name)
        return action, args


def _too_many_steps() -> str:
    return f"the answer stands for more than {MAX_STEPS} steps"


def _check_name(name: str) -> None:
    """Refuse a name longer than :data:`MAX_NAME_CHARS`."""
    if len(name) > MAX_NAME_CHARS:
        raise _Unreadable(f"a name of {len(name):,} characters (at most {MAX_NAME_CHARS}): "
                          f"{_short(name)}")


def _names(action: str, value, strict: bool, notes: list[str], room: int) -> list[list[str]]:
    """The argument lists a value stands for (one per step, at most ``room`` of them)."""
    if room < 1:
        raise _Unreadable(_too_many_steps())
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
        raise _Unreadable(f"the arguments of {action} are a number: {_short(value)}")
    if isinstance(value, _Pairs):
        _add(notes, "an object as arguments (its values read as the object names)")
        return _names(action, [v for _, v in value], strict, notes, room)
    if isinstance(value, list):
        if all(isinstance(v, list) and not isinstance(v, _Pairs) for v in value):
            _add(notes, "several argument lists under one action (one step each)")
            out: list[list[str]] = []
            for v in value:
                out.extend(_names(action, v, strict, notes, room - len(out)))
            return out
        return _combinations(action, value, notes, room)
    raise _Unreadable(f"the arguments of {action} cannot be read: {_short(value)}")


def _combinations(action: str, value: list, notes: list[str], room: int) -> list[list[str]]:
    """An argument list of names and lists of alternative names: one step per combination.

    The number of combinations is counted before any is made, and refused past
    :data:`MAX_COMBINATIONS` (or past ``room`` steps).
    """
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
    if len(options) > MAX_ARGS:
        raise _Unreadable(f"{action}: more than {MAX_ARGS} object names in one step")
    count = 1
    for o in options:
        count *= len(o)
        if count > MAX_COMBINATIONS:
            raise _Unreadable(f"the alternatives of {action} stand for more than "
                              f"{MAX_COMBINATIONS} steps")
    if count > room:
        raise _Unreadable(_too_many_steps())
    _add(notes, "alternatives in an argument list (one step per combination)")
    return [list(c) for c in itertools.product(*options)]


def _action(key: str, strict: bool) -> str:
    _check_name(key)
    return key if strict else key.strip()


def _steps(value, strict: bool, notes: list[str], tally: _Tally | None = None) -> list[Step]:
    tally = _Tally() if tally is None else tally
    if isinstance(value, _Pairs):
        out: list[Step] = []
        for key, val in value:
            name = _action(key, strict)
            for args in _names(name, val, strict, notes, tally.room()):
                out.append(tally.step(name, args))
        return out
    if strict:
        raise _Unreadable(f"not a JSON object of actions: {_short(value)}")
    if isinstance(value, list):
        out = []
        for item in value:
            if isinstance(item, _Pairs):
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
                raise _Unreadable(f"a list item is not an action: {_short(item)}")
        return out
    raise _Unreadable(f"not a JSON object of actions: {_short(value)}")


def _add(notes: list[str], what: str) -> None:
    if what not in notes:
        notes.append(what)


class _Full(Exception):
    """The short text of a value is long enough."""


def _short(value, n: int = 60) -> str:
    """``repr`` of ``value`` (objects as dicts) cut to ``n`` characters, in ``O(n)`` time.

    Only the first ``n`` characters are ever made, however large or deep the value.

    Examples
    --------
    >>> _short(_Pairs([("WALK", ["tv"])]))
    "{'WALK': ['tv']}"
    >>> _short(["x" * 1000, 1])
    "['xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx..."
    """
    out: list[str] = []
    room = [n + 1]

    def put(text: str) -> None:
        out.append(text)
        room[0] -= len(text)
        if room[0] <= 0:
            raise _Full

    def walk(v) -> None:
        if isinstance(v, _Pairs):
            put("{")
            for k, (key, item) in enumerate(v):
                put(", " if k else "")
                walk(key)
                put(": ")
                walk(item)
            put("}")
        elif isinstance(v, list):
            put("[")
            for k, item in enumerate(v):
                put(", " if k else "")
                walk(item)
            put("]")
        elif isinstance(v, str):
            put(repr(v[: n + 1]) if len(v) > n else repr(v))
        elif isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 10 ** (n + 1):
            put(str(v)[: n + 2])
        else:
            put(repr(v))

    try:
        walk(value)
    except _Full:
        pass
    text = "".join(out)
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
    too_large = answer_too_large(text)
    if too_large is not None:
        return ParsedAnswer(error=too_large)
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
        return ParsedAnswer(error=_TOO_DEEP, repairs=notes)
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
        raise PlanError(f"{what} file {path}: an identifier is not a task id: {_short(value)}")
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
