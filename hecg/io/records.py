"""Checking the fields of records read from files that nobody trusts.

A session step, an annotation, a plan-graph node or a results row is a JSON object that
someone else may have written. Before the fields are used, :func:`check` compares each
one with the kind it must have and raises the reader's own error, naming where the record
came from (file and line) and the field, never the value itself (it may be huge, or hold
markup and terminal escapes).

Kinds
-----
``str``, ``int`` (not a bool), ``num`` (an int or a finite float, not a bool), ``float``
(a ``num``, ``inf``/``-inf``/``nan`` or their names as a session writes them), ``bool``,
``dict``, ``list``, ``any``; ``list[K]`` is a list of ``K``, ``dict[K]`` an object whose
values are ``K``. A trailing ``?`` also accepts ``null``.

Examples
--------
>>> from hecg.exceptions import SessionCorruptError
>>> check({"index": 3, "kind": "action"}, {"index": "int", "kind": "str"},
...       where="s.jsonl: line 4", error=SessionCorruptError)
{'index': 3, 'kind': 'action'}
>>> check({"index": [1, 2]}, {"index": "int"}, where="s.jsonl: line 4",
...       error=SessionCorruptError)
Traceback (most recent call last):
...
hecg.exceptions.SessionCorruptError: s.jsonl: line 4: field 'index' must be an integer, not a list
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

from hecg.exceptions import HECGError
from hecg.io.jsonvalues import FLOAT_NAMES

_WORDS = {"str": "a string", "int": "an integer", "num": "a finite number",
          "float": "a number", "bool": "true or false", "dict": "an object",
          "list": "a list", "any": "a JSON value"}


def type_name(value: Any) -> str:
    """How a message names the JSON type of ``value``.

    >>> type_name([1]), type_name("x"), type_name(None), type_name(True), type_name(2.5)
    ('a list', 'a string', 'null', 'true/false', 'a number')
    """
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true/false"
    if isinstance(value, int | float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list | tuple):
        return "a list"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__


def describe(kind: str) -> str:
    """The kind in words: ``list[str]?`` is ``a list of a string (or null)``."""
    optional = kind.endswith("?")
    base = kind.rstrip("?")
    if base.startswith(("list[", "dict[")):
        inner = describe(base[5:-1])
        text = f"a list of {inner}s" if base.startswith("list") else f"an object of {inner}s"
        text = text.replace("of a ", "of ").replace("of an ", "of ")
    else:
        text = _WORDS[base]
    return text + (" (or null)" if optional else "")


def is_kind(value: Any, kind: str) -> bool:
    """Whether ``value`` is of ``kind`` (see the module docstring).

    >>> is_kind("inf", "float"), is_kind("inf", "num"), is_kind(True, "int")
    (True, False, False)
    >>> is_kind({"a": 1, "b": 2}, "dict[int]"), is_kind(["a", 3], "list[str]")
    (True, False)
    """
    if kind.endswith("?"):
        if value is None:
            return True
        kind = kind[:-1]
    if kind == "any":
        return True
    if kind == "str":
        return isinstance(value, str)
    if kind == "bool":
        return isinstance(value, bool)
    if kind == "int":
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == "num":
        return (isinstance(value, float) and math.isfinite(value)) or _float_int(value)
    if kind == "float":
        if isinstance(value, str):
            return value in FLOAT_NAMES
        return isinstance(value, float) or _float_int(value)
    if kind == "dict":
        return isinstance(value, dict)
    if kind == "list":
        return isinstance(value, list)
    if kind.startswith("list[") and kind.endswith("]"):
        inner = kind[5:-1]
        return isinstance(value, list) and all(is_kind(v, inner) for v in value)
    if kind.startswith("dict[") and kind.endswith("]"):
        inner = kind[5:-1]
        return isinstance(value, dict) and all(is_kind(v, inner) for v in value.values())
    raise ValueError(f"unknown field kind {kind!r}")


def _float_int(value: Any) -> bool:
    """Whether ``value`` is an int (not a bool) that a float can hold.

    >>> _float_int(3), _float_int(10**400), _float_int(True)
    (True, False, False)
    """
    return isinstance(value, int) and not isinstance(value, bool) and abs(value) <= 2**1023


def check(record: Any, spec: Mapping[str, str], *, where: str, error: type[HECGError],
          required: Iterable[str] = (), what: str = "record", closed: bool = False,
          prefix: str = "") -> dict[str, Any]:
    """Return ``record`` once every field named in ``spec`` that it has is of its kind.

    Parameters
    ----------
    record : the parsed JSON value.
    spec : field name -> kind.
    where : how the message names the record's place (``"s.jsonl: line 4"``).
    error : the reader's error class.
    required : fields that must be present.
    what : what the record is, for the message when it is not a JSON object.
    closed : refuse fields that ``spec`` does not name (for records built with ``cls(**d)``).
    prefix : put before field names in messages (``"event."`` names ``'event.index'``).
    """
    if not isinstance(record, dict):
        raise error(f"{where}: {what} must be a JSON object, not {type_name(record)}")
    for name in required:
        if name not in record:
            raise error(f"{where}: {what} has no field {prefix + name!r}")
    for name, kind in spec.items():
        if name in record and not is_kind(record[name], kind):
            raise error(f"{where}: field {prefix + name!r} must be {describe(kind)}, "
                        f"not {type_name(record[name])}")
    if closed:
        extra = [k for k in record if k not in spec]
        if extra:
            raise error(f"{where}: {what} has an unknown field "
                        f"{prefix + short(str(extra[0]))!r}")
    return record


def short(text: str, limit: int = 60) -> str:
    """``text`` cut to ``limit`` characters (for names quoted in one-line messages)."""
    return text if len(text) <= limit else text[: limit - 3] + "..."


__all__ = ["check", "is_kind", "describe", "type_name", "short"]
