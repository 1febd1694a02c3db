"""The decision fields of a logged step that replay re-derives, and the first that differs.

Replay re-executes every step; besides the world-state hash, what the executor decided at
the step must be what the log holds: the measured error ``e``, the EMC report (type,
category, severity, level, handler, its features...), every edge's score (its guard, Q, C,
R, Phi, logit and probability p) and the chosen edge. :func:`first_difference` names the
first of them, in that order, that the log and the replay disagree on.

Numbers are equal within :data:`REL_TOL` (relative) or :data:`ABS_TOL` (absolute): a
session stores floats exactly (shortest round-trip text), so the tolerance only absorbs the
last-bit differences of another machine's floating point; an edited value is far outside
it. A field the log holds and this version no longer derives (or the reverse) is not
compared: old sessions stay checkable. The report's stated ``confidence`` (the belief
through its calibration map, :mod:`hecg.core.calibration`) is not a decision and is not
compared either; its ``belief``, the posterior the policy scores against, is.

Examples
--------
>>> logged = {"e": 1.0, "report": {"type": "Timeout"}, "scores": [], "chosen": "a"}
>>> first_difference(logged, dict(logged)) is None
True
>>> first_difference({**logged, "report": {"type": "SensorFailure"}}, logged)
('report.type', 'SensorFailure', 'Timeout')
>>> first_difference({**logged, "e": 1.0 + 1e-12}, logged) is None
True
"""

from __future__ import annotations

import math
from typing import Any

#: the decision fields compared, in the order the executor derives them
DECISION_FIELDS = ("e", "report", "scores", "chosen")
#: report fields that are what the report states, not what the executor decided: not
#: compared (a refitted calibration map changes them, never a decision)
STATED_ONLY = ("confidence",)
#: relative and absolute tolerance of a number's comparison
REL_TOL = 1e-9
ABS_TOL = 1e-12

_SPECIAL = {"inf": math.inf, "+inf": math.inf, "-inf": -math.inf, "nan": math.nan,
            "infinity": math.inf, "-infinity": -math.inf}

Difference = tuple[str, Any, Any]


def first_difference(logged: dict[str, Any], replayed: dict[str, Any]) -> Difference | None:
    """``(field, logged value, replayed value)`` of the first decision field of a step
    record's event (``logged``) that its replay (``replayed``, an event's ``to_json()``)
    derives otherwise; ``None`` when they agree."""
    for name in DECISION_FIELDS:
        if name not in logged or name not in replayed:
            continue
        if name == "scores":
            diff = _scores(logged[name], replayed[name])
        elif name == "report" and isinstance(logged[name], dict):
            diff = _compare(name, {k: v for k, v in logged[name].items()
                                   if k not in STATED_ONLY}, replayed[name])
        else:
            diff = _compare(name, logged[name], replayed[name])
        if diff is not None:
            return diff
    return None


def _scores(logged: Any, replayed: Any) -> Difference | None:
    if not isinstance(logged, list) or not isinstance(replayed, list):
        return _compare("scores", logged, replayed)
    keys = [s.get("key") if isinstance(s, dict) else s for s in logged]
    again = [s.get("key") if isinstance(s, dict) else s for s in replayed]
    if keys != again:
        return "scores (the edges scored)", keys, again
    for key, a, b in zip(keys, logged, replayed, strict=True):
        diff = _compare(f"scores[{key}]", a, b)
        if diff is not None:
            return diff
    return None


def _compare(path: str, a: Any, b: Any) -> Difference | None:
    """The first place under ``path`` where ``a`` (logged) and ``b`` (replayed) differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k, v in a.items():
            if k in b:
                diff = _compare(f"{path}.{k}", v, b[k])
                if diff is not None:
                    return diff
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return path, a, b
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            diff = _compare(f"{path}[{i}]", x, y)
            if diff is not None:
                return diff
        return None
    x, y = _number(a), _number(b)
    if x is not None and y is not None:
        if x == y or (math.isnan(x) and math.isnan(y)) \
                or math.isclose(x, y, rel_tol=REL_TOL, abs_tol=ABS_TOL):
            return None
        return path, a, b
    return None if a == b else (path, a, b)


def _number(v: Any) -> float | None:
    """``v`` as a float when it is a number (or the text of an infinity or NaN, as a
    session writes them), else ``None`` (a bool is no number)."""
    if isinstance(v, bool):
        return None
    if isinstance(v, int | float):
        return float(v)
    if isinstance(v, str):
        return _SPECIAL.get(v.strip().lower())
    return None


__all__ = ["DECISION_FIELDS", "STATED_ONLY", "REL_TOL", "ABS_TOL", "first_difference"]
