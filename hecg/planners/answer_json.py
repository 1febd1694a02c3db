"""Reading the JSON of a model's answer: where it starts, a strict reader (valid JSON, objects
kept as ordered pairs) and a lenient one that repairs broken JSON where the intent is
unambiguous and records every repair.

Both read in linear time and refuse nesting deeper than :data:`~hecg.io.safeio.MAX_DEPTH`; the
lenient reader also refuses more than :data:`MAX_VALUES` values. What cannot be read raises
:class:`Unreadable`, whose message says why.

Examples
--------
>>> notes = []
>>> body, start = locate_json('Sure: {"WALK": ["sink"]}', notes)
>>> strict_value(body, start, notes), notes
([('WALK', ['sink'])], ['text before the JSON'])
>>> notes = []
>>> lenient_value("{'WALK': ['sink'],}", 0, notes), notes
([('WALK', ['sink'])], ['single-quoted strings', 'trailing comma'])
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from typing import Any

from hecg.io import safeio

#: The most JSON values the lenient reader reads in one answer: an answer within the caps
#: holds at most MAX_STEPS keys and MAX_NAMES names; the rest is room for what is set aside
#: (numbers, nulls, empty names). The longest recorded answer holds about 100 values.
MAX_VALUES = 10_000


# Locating the JSON in an answer
###############################################################################

_FENCE = re.compile(r"```[ \t]*([A-Za-z0-9_+-]*)[ \t]*\n?(.*?)(?:```|\Z)", re.S)


def locate_json(text: str, notes: list[str]) -> tuple[str, int] | None:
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


class Pairs(list):
    """A JSON object as its list of ``(key, value)`` pairs (order and duplicates kept)."""


def strict_value(text: str, start: int, notes: list[str]):
    decoder = json.JSONDecoder(object_pairs_hook=Pairs)
    try:
        value, end = decoder.raw_decode(text, start)
    except json.JSONDecodeError as e:
        raise Unreadable(f"not valid JSON: {e.msg} (line {e.lineno}, column {e.colno})") from None
    except RecursionError:
        raise Unreadable(TOO_DEEP) from None
    except ValueError:   # an integer of more digits than int() converts
        raise Unreadable(f"not valid JSON: a number of more than {_MAX_DIGITS} digits") from None
    if text.count("[", start, end) + text.count("{", start, end) > safeio.MAX_DEPTH and \
            _deeper_than(value, safeio.MAX_DEPTH):
        raise Unreadable(TOO_DEEP)
    if _TEXT_AFTER.search(text, end):
        notes.append("text after the JSON")
    return value


TOO_DEEP = "the answer nests too deeply to read"
_MAX_DIGITS = 4300     # Python's limit on converting decimal text to int
_TEXT_AFTER = re.compile(r"\S")


def _deeper_than(value, limit: int) -> bool:
    """Whether lists and objects nest more than ``limit`` deep in ``value`` (no recursion)."""
    stack = [(value, 1)]
    while stack:
        v, depth = stack.pop()
        if isinstance(v, list):      # Pairs too: its pairs are tuples of (key, value)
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


class Unreadable(Exception):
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
    :data:`~hecg.io.safeio.MAX_DEPTH` and more than :data:`MAX_VALUES` values.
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
            raise Unreadable(TOO_DEEP)

    def nested(self, read: Callable[[], Any]) -> Any:
        """``read()`` an object or an array, one level deeper (too deep is unreadable)."""
        self.enter()
        try:
            return read()
        finally:
            self.depth -= 1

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
            raise Unreadable(f"more than {MAX_VALUES} values in the answer")
        if c == "{":
            return self.nested(self._obj)
        if c in "[(":
            return self.nested(self._arr)
        if c in "\"'":
            return self.string()
        m = _NUMBER.match(self.s, self.i)
        if m:
            self.i = m.end()
            if any(ch in m.group() for ch in ".eE"):
                return float(m.group())
            if len(m.group()) > _MAX_DIGITS:
                raise Unreadable(f"a number of more than {_MAX_DIGITS} digits at character "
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
        raise Unreadable(f"unexpected {c!r} at character {self.i}")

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

    def _obj(self) -> Pairs:
        self.i += 1
        pairs = Pairs()
        while True:
            try:
                c = self.peek()
                if c == "}":
                    self.i += 1
                    return pairs
                if c == ",":
                    self.note("extra commas")
                    self.i = _COMMAS.match(self.s, self.i).end()
                    continue
                if c in "\"'":
                    key = self.string()
                else:
                    m = _WORD.match(self.s, self.i)
                    if not m:
                        raise Unreadable(f"unexpected {c!r} at character {self.i}")
                    self.note("unquoted names")
                    self.i = m.end()
                    key = m.group()
                if self.peek() != ":":
                    raise Unreadable(f"expected ':' after {short(key)} at character {self.i}")
                self.i += 1
                pairs.append((key, self.value()))
                c = self.peek()
                if c == ",":
                    self.i += 1
                    if self.peek() == "}":
                        self.note("trailing comma")
                elif c != "}":
                    if c in "\"'" or _WORD.match(c):
                        self.note("missing commas")
                    else:
                        raise Unreadable(f"unexpected {c!r} at character {self.i}")
            except _EOF:
                raise _EOF(pairs) from None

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
                        raise Unreadable(f"unexpected {c!r} at character {self.i}")
            except _EOF:
                raise _EOF(items) from None


_JSON_START = re.compile(r"[\[{]")
_AFTER_VALUE = re.compile(r"[ \t\r\n,]*")


def lenient_value(text: str, start: int, notes: list[str]):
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
        raise Unreadable("the answer ends before its first complete item")
    if len(values) == 1:
        return values[0]
    merged: list = []
    for v in values:
        if isinstance(v, Pairs):
            merged.append(v)
        elif isinstance(v, list):
            merged.extend(v)
        else:
            merged.append(v)
    return merged


class _Full(Exception):
    """The short text of a value is long enough."""


def short(value, n: int = 60) -> str:
    """``repr`` of ``value`` (objects as dicts) cut to ``n`` characters, in ``O(n)`` time.

    Only the first ``n`` characters are ever made, however large or deep the value.

    Examples
    --------
    >>> short(Pairs([("WALK", ["tv"])]))
    "{'WALK': ['tv']}"
    >>> short(["x" * 1000, 1])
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
        if isinstance(v, Pairs):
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
