"""Error Matrix Classification (paper section 3.4).

Two tables, both data (``hecg/data/*.tsv``, printable with ``hecg emc``, replaceable with
files of one's own):

- the **signature table** maps what an agent observes (actuator status, whether the sensors
  answered, whether the perceived objects are the intended ones, the simulator's runtime
  class, which expected post-conditions failed) to an error *type*, *source* and base
  *severity*;
- the **error matrix** maps ``(type, source, severity)`` to a *correction level* (L1 local
  correction, L2 option switch, L3 replanning, L4 human) and a *handler*.

Repeated failures at one node raise the severity to ``repeated`` (L3) and ``persistent``
(L4), after ``repeated_after`` and ``persistent_after`` failures
(:class:`~hecg.params.PolicyParams`, which also names the table files). Classification
reads the observation only; an injected fault's label (``Observation.injected``) is never
looked at.

Examples
--------
>>> from hecg.envs.base import Action, Observation, TIMEOUT
>>> emc = ErrorMatrix.default()
>>> r = emc.classify(Observation(Action("GRAB", (("cup", 7),)), status=TIMEOUT), e=1.0)
>>> (r.type, r.level, r.handler)
('Timeout', 'L1', 'wait_retry')
"""

from __future__ import annotations

import csv
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

from hecg.envs.base import Observation
from hecg.exceptions import ConfigError
from hecg.params import PolicyParams
from hecg.vocab import LEVELS

MOTION_RELATIONS = frozenset({"CLOSE", "INSIDE"})


@dataclass
class ErrorReport:
    """The EMC class of one step's outcome."""

    type: str = "None"
    source: str = "-"
    severity: str = "none"
    category: str = "-"
    level: str = "-"
    handler: str = "-"
    eval_category: str = "-"
    runtime_class: str | None = None
    e: float = 0.0
    failures_at_node: int = 0
    features: dict[str, str] = field(default_factory=dict)

    @property
    def is_error(self) -> bool:
        return self.type != "None"

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> ErrorReport:
        d = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        if isinstance(d.get("e"), str):
            d["e"] = float(d["e"])
        return cls(**d)


def _read_tsv(path_or_text: str | Path, required: list[str]) -> list[dict[str, str]]:
    if isinstance(path_or_text, Path):
        try:
            text = path_or_text.read_text()
        except (OSError, UnicodeDecodeError) as exc:
            why = exc.strerror if isinstance(exc, OSError) else "not UTF-8 text"
            raise ConfigError(f"cannot read table {path_or_text}: {why}") from None
    else:
        text = path_or_text
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    rows = list(csv.DictReader(lines, delimiter="\t"))
    if not rows or any(c not in rows[0] for c in required):
        raise ConfigError(f"table needs the columns {', '.join(required)}")
    for i, row in enumerate(rows, 2):
        if any(row.get(c) in (None, "") for c in required):
            raise ConfigError(f"table row {i} has empty cells: {row}")
    return rows


SIGNATURE_COLUMNS = ["status", "sensors", "perceived", "sim_error", "unmet", "type", "source",
                     "severity"]
MATRIX_COLUMNS = ["type", "source", "severity", "category", "level", "handler", "eval"]


class ErrorMatrix:
    """The signature table and the error matrix, and classification over them.

    Parameters
    ----------
    signatures, matrix : the rows of the two tables.
    repeated_after, persistent_after : failures at one node at which the severity becomes
        ``repeated`` and ``persistent`` (default those of :class:`PolicyParams`).
    """

    def __init__(self, signatures: list[dict[str, str]], matrix: list[dict[str, str]],
                 repeated_after: int | None = None, persistent_after: int | None = None):
        self.signatures = signatures
        self.matrix = matrix
        p = PolicyParams()
        self.repeated_after = p.repeated_after if repeated_after is None else repeated_after
        self.persistent_after = p.persistent_after if persistent_after is None \
            else persistent_after
        for row in matrix:
            if row["level"] not in LEVELS + ("-", "*"):
                raise ConfigError(f"error matrix: unknown level {row['level']!r}")

    @classmethod
    def default(cls) -> ErrorMatrix:
        """The tables shipped in ``hecg/data`` (read once per process)."""
        return _default_matrix()

    @classmethod
    def _read_default(cls) -> ErrorMatrix:
        data = resources.files("hecg") / "data"
        return cls(_read_tsv((data / "error_signatures.tsv").read_text(), SIGNATURE_COLUMNS),
                   _read_tsv((data / "error_matrix.tsv").read_text(), MATRIX_COLUMNS))

    @classmethod
    def from_files(cls, signatures: Path | None = None, matrix: Path | None = None,
                   repeated_after: int | None = None,
                   persistent_after: int | None = None) -> ErrorMatrix:
        base = _default_matrix()
        return cls(_read_tsv(Path(signatures), SIGNATURE_COLUMNS) if signatures
                   else base.signatures,
                   _read_tsv(Path(matrix), MATRIX_COLUMNS) if matrix else base.matrix,
                   repeated_after, persistent_after)

    @classmethod
    def for_params(cls, params: PolicyParams) -> ErrorMatrix:
        """The error matrix ``params`` names: its table files and its severity thresholds
        (the packaged tables, read once, when it names none).

        >>> ErrorMatrix.for_params(PolicyParams()) is ErrorMatrix.default()
        True
        >>> ErrorMatrix.for_params(PolicyParams(repeated_after=2)).repeated_after
        2
        """
        return _matrix_for(params.signatures, _stamp(params.signatures), params.error_matrix,
                           _stamp(params.error_matrix), params.repeated_after,
                           params.persistent_after)

    # -- features ---------------------------------------------------------------------------
    @staticmethod
    def features(obs: Observation, unmet: list | None = None, sensors_ok: bool = True) -> dict:
        """The observable features the signature table matches on."""
        perceived = "match"
        if obs.perceived is not None and tuple(obs.perceived) != obs.action.object_ids:
            perceived = "mismatch"
        if unmet is None:
            unmet_kind = "none"
        elif not unmet:
            unmet_kind = "none"
        elif any(c.relation in MOTION_RELATIONS and c.from_id != c.to_id for c in unmet) and \
                all(c.relation in MOTION_RELATIONS for c in unmet):
            unmet_kind = "close"
        else:
            unmet_kind = "other"
        sensors = "ok" if sensors_ok and obs.diff is not None else "down"
        return {"status": obs.status, "sensors": sensors, "perceived": perceived,
                "sim_error": obs.sim_error or "-", "unmet": unmet_kind}

    def _signature(self, feats: dict[str, str]) -> dict[str, str]:
        for row in self.signatures:
            if all(row[k] in ("*", feats[k]) for k in feats):
                return row
        return {"type": "ActionExecutionError.recoverable", "source": "unknown",
                "severity": "medium"}

    def lookup(self, type_: str, source: str, severity: str) -> dict[str, str]:
        """The most specific matrix row for ``(type, source, severity)``."""
        best, best_wild = None, 99
        for row in self.matrix:
            keys = (("type", type_), ("source", source), ("severity", severity))
            if all(row[k] in ("*", v) for k, v in keys):
                wild = sum(row[k] == "*" for k, _ in keys)
                if wild < best_wild:
                    best, best_wild = row, wild
        if best is None:
            raise ConfigError(f"error matrix has no row for ({type_}, {source}, {severity})")
        return best

    # -- classification ---------------------------------------------------------------------
    def classify(self, obs: Observation, e: float, unmet: list | None = None,
                 failures_at_node: int = 0, sensors_ok: bool = True) -> ErrorReport:
        """Classify one observation.

        Parameters
        ----------
        obs : the observation of the step.
        e : the measured error ``e_i`` of the step.
        unmet : the expected post-conditions that did not hold (``None``: unknown).
        failures_at_node : failures seen at this node before this one (escalates severity).
        """
        feats = self.features(obs, unmet, sensors_ok)
        sig = self._signature(feats)
        type_, source, severity = sig["type"], sig["source"], sig["severity"]
        row = self.lookup(type_, source, severity)
        category, level, handler, ev = row["category"], row["level"], row["handler"], row["eval"]
        if type_ != "None" and severity != "critical":
            n = failures_at_node + 1
            escalated = ("persistent" if n >= self.persistent_after else
                         "repeated" if n >= self.repeated_after else None)
            if escalated:
                severity = escalated
                esc = self.lookup(type_, source, escalated)
                level = esc["level"] if esc["level"] != "*" else level
                handler = esc["handler"] if esc["handler"] != "*" else handler
        return ErrorReport(type_, source, severity, category, level, handler, ev,
                           obs.sim_error, e, failures_at_node, feats)

    def render(self) -> str:
        """Both tables as aligned text."""
        out = []
        for title, rows, cols in (("signatures", self.signatures, SIGNATURE_COLUMNS),
                                  ("error matrix", self.matrix, MATRIX_COLUMNS)):
            widths = [max(len(c), *(len(r[c]) for r in rows)) for c in cols]
            out.append(f"# {title}")
            out.append("  ".join(c.ljust(w) for c, w in zip(cols, widths, strict=True)))
            for r in rows:
                out.append("  ".join(r[c].ljust(w) for c, w in zip(cols, widths, strict=True)))
            out.append("")
        return "\n".join(out)


@lru_cache(maxsize=1)
def _default_matrix() -> ErrorMatrix:
    return ErrorMatrix._read_default()


def _stamp(path: str | None) -> int | None:
    """When a table file last changed (``None``: no file, or none that can be read)."""
    try:
        return Path(path).stat().st_mtime_ns if path else None
    except OSError:
        return None


@lru_cache(maxsize=8)
def _matrix_for(signatures: str | None, sig_stamp: int | None, matrix: str | None,
                matrix_stamp: int | None, repeated_after: int,
                persistent_after: int) -> ErrorMatrix:
    """The error matrix of some parameters, read once per process while its files are
    unchanged (a bench runs thousands of episodes over them)."""
    default = PolicyParams()
    if signatures is None and matrix is None and repeated_after == default.repeated_after \
            and persistent_after == default.persistent_after:
        return _default_matrix()
    return ErrorMatrix.from_files(signatures, matrix, repeated_after, persistent_after)
