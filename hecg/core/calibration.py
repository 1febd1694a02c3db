"""The belief's calibration map: the confidence an error matrix report states.

The likelihood table's posterior (:attr:`ErrorReport.belief <hecg.core.emc.ErrorReport>`) is
derived from the world profile's rates; measured on the steps the belief judges, its
probability of the report's type is not how often that type is right. A *calibration map*,
fitted on episodes (``benchmarks/belief_calibration.py --write``), maps that probability to
how often the report's type was right at that probability: the report's
:attr:`~hecg.core.emc.ErrorReport.confidence`, what the workbench and ``hecg run`` show a
person and what :func:`hecg.research.stats.emc_ece` scores.

The map is data, shipped next to the likelihood table it belongs to
(``hecg/data/likelihoods/<name>.calibration.json`` for ``<name>.tsv``; for a table of one's
own, ``<stem>.calibration.json`` beside it, when there is one). It is a JSON object::

    {"header": {"likelihoods": ..., "world": ..., "tasks": ..., "seeds": ..., "method": ...,
                "commit": ...},
     "by": "none" | "repeat",
     "maps": {"*": MAP} | {"first": MAP, "again": MAP}}

``by`` says what the map is conditioned on: nothing (one map, ``"*"``), or whether the node
had failed before (``"first"``: no failure at the node yet, ``"again"``: one or more). Each
``MAP`` is one of

- ``{"kind": "identity"}``: the posterior's probability as it is;
- ``{"kind": "step", "x": [...], "y": [...]}``: isotonic regression's blocks, ``x`` the
  largest probability of each block (increasing), ``y`` its accuracy (non-decreasing); a
  probability gets the value of the first block whose ``x`` it does not exceed (the last
  block's past the end); an optional ``n`` holds each block's count of fitted steps;
- ``{"kind": "linear", "x": [...], "y": [...]}``: the same points (each block's mean
  probability and accuracy) joined by straight lines, constant past both ends;
- ``{"kind": "platt", "a": a, "b": b}``: ``sigmoid(a * logit(p) + b)``, ``a > 0`` (``p``
  clipped to ``[1e-4, 1 - 1e-4]``).

Every map is non-decreasing in the probability, and none changes which type a report names:
the report keeps its type, source, level and handler, its ``belief`` stays the posterior, and
the transition policy keeps scoring against the posterior's hypotheses. Calibration changes
what the report *says*, never what the executor *does*.

Examples
--------
>>> cal = Calibration.from_json({"by": "none", "maps": {"*": {"kind": "step",
...                              "x": [0.6, 1.0], "y": [0.4, 0.9]}}})
>>> cal.apply(0.55), cal.apply(0.8), cal.apply(1.0)
(0.4, 0.9, 0.9)
>>> Calibration.from_json({"by": "none", "maps": {"*": {"kind": "step", "x": [0.6, 1.0],
...                        "y": [0.9, 0.4]}}}, "c.json")
Traceback (most recent call last):
...
hecg.exceptions.ConfigError: calibration map c.json: maps.*: y must be numbers in [0, 1], non-decreasing
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from hecg.exceptions import ConfigError

#: what a map may be conditioned on, and the keys of its maps
CONDITIONS = {"none": ("*",), "repeat": ("first", "again")}
KINDS = ("identity", "step", "linear", "platt")
#: the clip of a probability before its logit (Platt scaling)
CLIP = 1e-4


def condition_key(by: str, failures_at_node: int) -> str:
    """The key of the map that applies to a report (``by``: :data:`CONDITIONS`).

    >>> condition_key("repeat", 0), condition_key("repeat", 2), condition_key("none", 2)
    ('first', 'again', '*')
    """
    if by == "repeat":
        return "again" if failures_at_node > 0 else "first"
    return "*"


def _logit(p: float) -> float:
    p = min(1.0 - CLIP, max(CLIP, p))
    return math.log(p / (1.0 - p))


def apply_map(m: dict[str, Any], p: float) -> float:
    """The value of one map (a checked ``MAP`` of the module docstring) at probability ``p``.

    >>> apply_map({"kind": "linear", "x": [0.5, 0.9], "y": [0.3, 0.7]}, 0.7)
    0.5
    >>> apply_map({"kind": "platt", "a": 1.0, "b": 0.0}, 0.25)
    0.25
    """
    p = min(1.0, max(0.0, float(p)))
    kind = m["kind"]
    if kind == "identity":
        return p
    if kind == "platt":
        return round(1.0 / (1.0 + math.exp(-(m["a"] * _logit(p) + m["b"]))), 12)
    x, y = m["x"], m["y"]
    if kind == "step":
        return y[min(bisect.bisect_left(x, p), len(y) - 1)]
    if p <= x[0]:
        return y[0]
    if p >= x[-1]:
        return y[-1]
    i = bisect.bisect_right(x, p)
    x0, x1, y0, y1 = x[i - 1], x[i], y[i - 1], y[i]
    return round(y0 + (y1 - y0) * (p - x0) / (x1 - x0), 12)


def _number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def check_map(m: Any, where: str) -> dict[str, Any]:
    """``m`` as a map, or a :class:`ConfigError` naming ``where`` and what is wrong."""
    if not isinstance(m, dict) or m.get("kind") not in KINDS:
        raise ConfigError(f"{where}: kind must be one of {', '.join(KINDS)}")
    kind = m["kind"]
    if kind == "identity":
        return {"kind": kind}
    if kind == "platt":
        if not (_number(m.get("a")) and m["a"] > 0 and _number(m.get("b"))):
            raise ConfigError(f"{where}: platt needs numbers a > 0 and b")
        return {"kind": kind, "a": float(m["a"]), "b": float(m["b"])}
    x, y = m.get("x"), m.get("y")
    if not (isinstance(x, list) and isinstance(y, list) and x and len(x) == len(y)):
        raise ConfigError(f"{where}: x and y must be lists of the same length, not empty")
    if not all(_number(v) and 0.0 <= v <= 1.0 for v in x) or \
            any(b <= a for a, b in zip(x, x[1:], strict=False)):
        raise ConfigError(f"{where}: x must be numbers in [0, 1], increasing")
    if not all(_number(v) and 0.0 <= v <= 1.0 for v in y) or \
            any(b < a for a, b in zip(y, y[1:], strict=False)):
        raise ConfigError(f"{where}: y must be numbers in [0, 1], non-decreasing")
    out = {"kind": kind, "x": [float(v) for v in x], "y": [float(v) for v in y]}
    n = m.get("n")
    if n is not None:
        if not (isinstance(n, list) and len(n) == len(x) and all(
                isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in n)):
            raise ConfigError(f"{where}: n must be counts, one per point")
        out["n"] = list(n)
    return out


@dataclass(frozen=True)
class Calibration:
    """A checked calibration map (see the module docstring).

    Parameters
    ----------
    by : what it is conditioned on (:data:`CONDITIONS`).
    maps : one map per key of ``CONDITIONS[by]``.
    header : what it was fitted on (kept as the file says it; not read otherwise).
    """

    by: str
    maps: dict[str, dict[str, Any]]
    header: dict[str, Any] = field(default_factory=dict, compare=False)

    @classmethod
    def identity(cls) -> Calibration:
        """The map that states the posterior as it is."""
        return cls("none", {"*": {"kind": "identity"}})

    @classmethod
    def from_json(cls, data: Any, name: str = "calibration map") -> Calibration:
        """A map from its JSON object; every way it can be bad is one :class:`ConfigError`."""
        what = name if name == "calibration map" else f"calibration map {name}"
        if not isinstance(data, dict):
            raise ConfigError(f"{what}: must be a JSON object")
        by = data.get("by", "none")
        if by not in CONDITIONS:
            raise ConfigError(f"{what}: by must be one of {', '.join(CONDITIONS)}, got "
                              f"{str(by)[:40]!r}")
        maps = data.get("maps")
        if not isinstance(maps, dict) or set(maps) != set(CONDITIONS[by]):
            raise ConfigError(f"{what}: maps must have the keys "
                              f"{', '.join(CONDITIONS[by])} (by {by})")
        header = data.get("header", {})
        if not isinstance(header, dict):
            raise ConfigError(f"{what}: header must be an object")
        return cls(by, {k: check_map(maps[k], f"{what}: maps.{k}") for k in CONDITIONS[by]},
                   header)

    @classmethod
    def read(cls, path: str | Path) -> Calibration:
        """The map of a JSON file (at most 1 MiB, a regular file)."""
        from hecg.io import safeio

        text = safeio.read_text(path, kind="profile", error=ConfigError,
                                what=f"calibration map {path}")
        return cls.from_json(safeio.loads(text, error=ConfigError,
                                          what=f"calibration map {path}"), str(path))

    def to_json(self) -> dict[str, Any]:
        return {"header": dict(self.header), "by": self.by, "maps": dict(self.maps)}

    def apply(self, p: float, failures_at_node: int = 0) -> float:
        """The stated confidence of a report whose type has posterior probability ``p``."""
        return apply_map(self.maps[condition_key(self.by, failures_at_node)], p)

    def values(self, ps: Sequence[float], failures: Sequence[int]) -> list[float]:
        """:meth:`apply` over paired probabilities and failure counts."""
        return [self.apply(p, k) for p, k in zip(ps, failures, strict=True)]


def packaged_calibration(name: str) -> Calibration | None:
    """The calibration map shipped for the packaged likelihood table ``name`` (``None``:
    none is shipped)."""
    res = resources.files("hecg") / "data" / "likelihoods" / f"{name}.calibration.json"
    if not res.is_file():
        return None
    from hecg.io import safeio

    what = f"calibration map {name}.calibration.json"
    return Calibration.from_json(safeio.loads(res.read_text(), error=ConfigError, what=what),
                                 f"{name}.calibration.json")


def calibration_for(likelihoods: str) -> Calibration | None:
    """The calibration map of a likelihood table's key: a packaged name's shipped map, or
    the ``<stem>.calibration.json`` beside a table file (``None``: there is none)."""
    path = Path(likelihoods)
    if path.suffix != ".tsv" and not path.is_file():
        return packaged_calibration(likelihoods)
    beside = path.with_name(f"{path.stem}.calibration.json")
    return Calibration.read(beside) if beside.is_file() else None


__all__ = ["CONDITIONS", "KINDS", "Calibration", "apply_map", "check_map", "condition_key",
           "packaged_calibration", "calibration_for"]
