"""The JSON values hecg writes: Python values converted to plain JSON, lines with sorted keys,
and :func:`decode_float`, the one reader of the non-finite floats written as names.

* numpy scalars become Python numbers, numpy arrays and tuples / sets become lists
  (sets sorted);
* enums become their value (so a ``str`` enum such as ``ErrorType`` becomes its string);
* dataclasses become ``obj.to_json()`` when they have it, else ``dataclasses.asdict(obj)``;
* ``pathlib.Path`` becomes a string; dict keys become strings, as JSON writes them;
* the floats ``inf``, ``-inf`` and ``nan`` become the *strings* ``"inf"``, ``"-inf"`` and
  ``"nan"`` (strict JSON has no such numbers); :func:`decode_float` turns them back.

Anything else that JSON cannot hold raises ``TypeError``.

Examples
--------
>>> encode_line({"b": float("inf"), "a": (1, 2)})
b'{"a":[1,2],"b":"inf"}'
>>> decode_float("inf")
inf
"""

from __future__ import annotations

import dataclasses
import json
import math
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

FLOAT_NAMES = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}
"""The names non-finite floats are written as, and their values."""


def _encode_float(x: float) -> float | str:
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def _encode_key(k: Any) -> str:
    """Dict keys become strings, as JSON would write them (so that mixed keys can be sorted)."""
    if isinstance(k, Enum):
        k = k.value
    if isinstance(k, np.generic):
        k = k.item()
    if isinstance(k, str):
        return str(k)
    if k is None or isinstance(k, bool):
        return json.dumps(k)
    if isinstance(k, int):
        return str(int(k))
    if isinstance(k, float):
        return str(_encode_float(float(k)))
    raise TypeError(f"cannot write a dict key of type {type(k).__name__} to a session")


def to_jsonable(obj: Any) -> Any:
    """Convert ``obj`` into plain JSON values, following the rules of the module docstring.

    Examples
    --------
    >>> from hecg.error_types import ErrorType
    >>> to_jsonable({"t": ErrorType.TIMEOUT, "xs": (1, 2.5), "e": float("-inf")})
    {'t': 'Timeout', 'xs': [1, 2.5], 'e': '-inf'}
    """
    if obj is None or isinstance(obj, bool):
        return obj
    if isinstance(obj, Enum):
        return to_jsonable(obj.value)
    if isinstance(obj, str):
        return str(obj)
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        return _encode_float(float(obj))
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    if isinstance(obj, dict):
        return {_encode_key(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, set | frozenset):
        return [to_jsonable(v) for v in sorted(obj)]
    if isinstance(obj, Path):
        return str(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        to_json = getattr(obj, "to_json", None)
        return to_jsonable(to_json() if callable(to_json) else dataclasses.asdict(obj))
    raise TypeError(f"cannot write a value of type {type(obj).__name__} to a session")


def decode_float(value: Any) -> float | None:
    """Read back a float written by a session: numbers and ``"inf"/"-inf"/"nan"``.

    ``None`` stays ``None``; anything else raises ``ValueError``.

    Examples
    --------
    >>> decode_float("inf"), decode_float(0.25), decode_float(3), decode_float(None)
    (inf, 0.25, 3.0, None)
    """
    if value is None:
        return None
    if isinstance(value, bool):
        raise ValueError(f"not a float: {value!r}")
    if isinstance(value, int | float):
        try:
            return float(value)
        except OverflowError:
            raise ValueError("not a float: an integer too large") from None
    if isinstance(value, str) and value in FLOAT_NAMES:
        return FLOAT_NAMES[value]
    raise ValueError(f"not a float: {value!r}")


def float_or_none(value: Any) -> float | None:
    """:func:`decode_float`, with ``None`` for what it cannot read (a reader of damaged files).

    >>> float_or_none("-inf"), float_or_none("x"), float_or_none(True)
    (-inf, None, None)
    """
    try:
        return decode_float(value)
    except ValueError:
        return None


def encode_line(record: dict[str, Any]) -> bytes:
    r"""One session line (without its newline) as UTF-8 bytes.

    Text is written as it is, except in a line holding a lone surrogate (``"\ud800"``, which
    UTF-8 cannot encode, e.g. from a model's broken answer): that line is written with every
    non-ASCII character escaped, so it reads back as the very same strings.

    Examples
    --------
    >>> encode_line({"a": "é"})
    b'{"a":"\xc3\xa9"}'
    >>> encode_line({"a": "\ud800é"})
    b'{"a":"\\ud800\\u00e9"}'
    >>> json.loads(encode_line({"a": "\ud800"}))["a"] == "\ud800"
    True
    """
    value = to_jsonable(record)
    line = json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False,
                      ensure_ascii=False)
    try:
        return line.encode("utf-8")
    except UnicodeEncodeError:
        return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False,
                          ensure_ascii=True).encode("ascii")
