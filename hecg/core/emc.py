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
(:class:`~hecg.core.params.PolicyParams`, which also names the table files). Classification
reads the observation only; an injected fault's label (``Observation.injected``) is never
looked at.

A third table, optional, gives the error matrix a **belief**: a *likelihood table*
(``hecg/data/likelihoods/<name>.tsv``, named by a world profile's ``[emc] likelihoods`` or by
``PolicyParams.likelihoods``) with the signature table's five pattern columns and ``type
source severity p``. Rows with the same five pattern cells form one pattern; the first
pattern that matches the observation gives the distribution over error types (its ``p``
normalised to sum 1), a pattern none matches gives the signature's type with ``p`` 1. The
most likely type (ties: file order) is the report's; :attr:`ErrorReport.belief` holds the
distribution and :attr:`ErrorReport.hypotheses` the report each type would be, for the
transition policy's expectation. Without a likelihood table the belief is empty and the
report is the signature's, as it always was.

A likelihood table may come with a **calibration map** (``<name>.calibration.json`` beside
it, :mod:`hecg.core.calibration`), read with it: :attr:`ErrorReport.confidence` is then the
map's value at the belief's probability of the report's type -- how often a report stating
that much was right on the episodes it was fitted on -- and :meth:`ErrorReport.stated_belief`
the belief with the other types rescaled to the rest. The map is monotone and the report
keeps its type; the belief and the hypotheses stay the posterior, so the policy's decisions
are those of the uncalibrated error matrix. A separate field rather than a rewritten belief:
the logged belief is what replay checks against the likelihood table, so old sessions replay
unchanged, and a refitted map changes what a report says, never a recorded decision.

Examples
--------
>>> from hecg.core.environment import Action, Observation, TIMEOUT
>>> emc = ErrorMatrix.default()
>>> r = emc.classify(Observation(Action("GRAB", (("cup", 7),)), status=TIMEOUT), e=1.0)
>>> (r.type, r.level, r.handler)
('Timeout', 'L1', 'wait_retry')
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

from hecg.core.calibration import Calibration, calibration_for
from hecg.core.environment import Observation
from hecg.core.params import PolicyParams
from hecg.exceptions import ConfigError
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
    #: error type -> probability given the observation, most likely first (empty: no belief)
    belief: dict[str, float] = field(default_factory=dict)
    #: the probability the report states for its own type: the belief's, through the
    #: likelihood table's calibration map where it has one (:mod:`hecg.core.calibration`);
    #: ``None`` without a belief. What a person is shown; never what the policy scores
    confidence: float | None = None
    #: ``(p, report)`` for each type of the belief: the report that type would be (its
    #: source, severity, level and handler); not logged
    hypotheses: list[tuple[float, ErrorReport]] = field(default_factory=list, repr=False,
                                                        compare=False)

    @property
    def is_error(self) -> bool:
        return self.type != "None"

    def top(self, n: int = 3) -> list[tuple[str, float]]:
        """The ``n`` most likely types of the belief with their probabilities.

        >>> ErrorReport("Timeout", belief={"Timeout": 0.9, "CollisionDetected": 0.1}).top(1)
        [('Timeout', 0.9)]
        """
        return sorted(self.belief.items(), key=lambda kv: -kv[1])[:n]

    def stated_belief(self) -> dict[str, float]:
        """The belief as the report states it: its own type at :attr:`confidence`, the other
        types' posterior shares rescaled to the rest (the posterior itself without a
        confidence). A belief of one type leaves the rest to no type: "right 84 % of the
        time" says nothing of what else it might be.

        >>> r = ErrorReport("Timeout", belief={"Timeout": 0.8, "CollisionDetected": 0.2},
        ...                 confidence=0.6)
        >>> r.stated_belief()
        {'Timeout': 0.6, 'CollisionDetected': 0.4}
        >>> ErrorReport("Timeout", belief={"Timeout": 1.0}, confidence=0.84).stated_belief()
        {'Timeout': 0.84}
        """
        if self.confidence is None or self.type not in self.belief:
            return dict(self.belief)
        rest = sum(p for t, p in self.belief.items() if t != self.type)
        scale = (1.0 - self.confidence) / rest if rest > 0 else 0.0
        return {t: round(self.confidence if t == self.type else p * scale, 4)
                for t, p in self.belief.items()}

    def to_json(self) -> dict[str, Any]:
        """The report's fields (``belief`` and ``confidence`` only when there is one; never
        ``hypotheses``)."""
        d = {k: getattr(self, k) for k in self.__dataclass_fields__
             if k not in ("belief", "hypotheses", "confidence")}
        d["features"] = dict(self.features)
        if self.belief:
            d["belief"] = dict(self.belief)
        if self.confidence is not None:
            d["confidence"] = self.confidence
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> ErrorReport:
        d = {k: v for k, v in d.items() if k in cls.__dataclass_fields__ and k != "hypotheses"}
        if isinstance(d.get("e"), str):
            d["e"] = float(d["e"])
        belief = d.get("belief")
        if belief is not None:
            if not isinstance(belief, dict) or not all(
                    isinstance(v, int | float) and not isinstance(v, bool) for v in belief.values()):
                raise ValueError("report: belief must be an object of error types and numbers")
            d["belief"] = {str(k): float(v) for k, v in belief.items()}
        conf = d.get("confidence")
        if conf is not None and not (isinstance(conf, int | float)
                                     and not isinstance(conf, bool) and 0 <= conf <= 1):
            raise ValueError("report: confidence must be a number in [0, 1]")
        return cls(**d)


def _read_tsv(path_or_text: str | Path, required: list[str]) -> list[dict[str, str]]:
    if isinstance(path_or_text, Path):
        from hecg.io import safeio

        # a regular file of at most LIMITS["table"] bytes: never a FIFO, a device, a
        # sparse file of gigabytes
        try:
            text = safeio.read_text(path_or_text, kind="table", error=ConfigError,
                                    what=f"table {path_or_text}")
        except ConfigError as exc:
            raise ConfigError(f"cannot read {exc}") from None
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
PATTERN_COLUMNS = SIGNATURE_COLUMNS[:5]
LIKELIHOOD_COLUMNS = [*PATTERN_COLUMNS, "type", "source", "severity", "p"]


def read_likelihoods(path_or_text: str | Path, name: str = "likelihood table") -> list[dict]:
    r"""The rows of a likelihood table (a file, or its text), ``p`` as a number.

    Every way it can be bad is a one-line :class:`ConfigError` naming ``name`` (the file).

    >>> text = "status\tsensors\tperceived\tsim_error\tunmet\ttype\tsource\tseverity\tp\n"
    >>> rows = read_likelihoods(text + "timeout\t*\t*\t*\t*\tTimeout\tlatency\tlow\t0.9\n")
    >>> rows[0]["type"], rows[0]["p"]
    ('Timeout', 0.9)
    >>> read_likelihoods(text + "timeout\t*\t*\t*\t*\tTimeout\tlatency\tlow\tmany\n", "t.tsv")
    Traceback (most recent call last):
    ...
    hecg.exceptions.ConfigError: likelihood table t.tsv: row 2: p must be a number at least 0, got 'many'
    """
    where = str(path_or_text) if isinstance(path_or_text, Path) and name == "likelihood table" \
        else name
    try:
        rows = _read_tsv(path_or_text, LIKELIHOOD_COLUMNS)
    except ConfigError as exc:
        msg = str(exc)
        raise ConfigError(msg.replace("cannot read table", "cannot read likelihood table")
                          if msg.startswith("cannot read") else
                          f"likelihood table {where}: {msg.removeprefix('table ')}") from None
    out, seen = [], {}
    for i, row in enumerate(rows, 2):
        try:
            p = float(row["p"])
        except ValueError:
            p = float("nan")
        if not p >= 0 or p == float("inf"):
            raise ConfigError(f"likelihood table {where}: row {i}: p must be a number at "
                              f"least 0, got {row['p']!r}")
        key = tuple(row[c] for c in PATTERN_COLUMNS)
        if row["type"] in seen.setdefault(key, set()):
            raise ConfigError(f"likelihood table {where}: row {i}: type {row['type']!r} "
                              f"twice in one pattern")
        seen[key].add(row["type"])
        again = row.get("again") or "1"
        mix = parse_again(again)
        if mix is None:
            raise ConfigError(f"likelihood table {where}: row {i}: again must be a "
                              f"probability in [0, 1] or weighed ones (w:a,w:a), "
                              f"got {again!r}")
        out.append({**{c: row[c] for c in LIKELIHOOD_COLUMNS[:-1]}, "p": p,
                    "again": sum(w * a for w, a in mix), "again_mix": mix})
    for key in seen:
        if sum(r["p"] for r in out if tuple(r[c] for c in PATTERN_COLUMNS) == key) <= 0:
            raise ConfigError(f"likelihood table {where}: pattern {' '.join(key)} has no "
                              f"probability (its p sum to 0)")
    return out


def parse_again(cell: str) -> tuple[tuple[float, float], ...] | None:
    """The ``again`` cell of a likelihood row as ``(weight, again)`` components, weights
    summing to 1 (``None``: not a valid cell).

    A type that stands for several causes (a recoverable failure may be a lost grasp, a state
    that reverted or a stuck door) fails again as each of its causes does: after ``k``
    failures at the node its weight is ``E[a ** k] = sum(w * a ** k)``, not ``E[a] ** k``.
    The cell is one probability or comma-separated ``weight:again`` pairs (weights are
    normalised).

    >>> parse_again("0.5")
    ((1.0, 0.5),)
    >>> parse_again("1:0.9,1:0.03")
    ((0.5, 0.9), (0.5, 0.03))
    >>> parse_again("0.5:1.2") is None, parse_again("x") is None
    (True, True)
    """
    parts = []
    for piece in cell.split(","):
        w_text, _, a_text = piece.rpartition(":")
        try:
            w, a = float(w_text) if w_text else 1.0, float(a_text)
        except ValueError:
            return None
        if not (0.0 <= a <= 1.0 and 0.0 <= w < float("inf")):
            return None
        parts.append((w, a))
    total = sum(w for w, _ in parts)
    if total <= 0:
        return None
    return tuple((w / total, a) for w, a in parts)


def again_weight(row: dict, k: int) -> float:
    """How likely ``row``'s cause explains ``k`` earlier failures of the same kind at the
    node: ``sum(w * a ** k)`` over its ``again`` components (1 where the row has none).

    >>> again_weight({"again_mix": ((0.5, 0.9), (0.5, 0.03))}, 2)   # not 0.465 ** 2
    0.40545
    >>> again_weight({}, 3)
    1.0
    """
    mix = row.get("again_mix") or ((1.0, float(row.get("again", 1.0))),)
    return round(sum(w * a ** k for w, a in mix), 12)


def _patterns(rows: list[dict]) -> list[tuple[dict[str, str], list[tuple[dict, float]]]]:
    """The likelihood rows grouped by pattern (file order), each pattern's ``p`` normalised
    and its types most likely first (ties: file order)."""
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault(tuple(row[c] for c in PATTERN_COLUMNS), []).append(row)
    out = []
    for key, members in groups.items():
        total = sum(r["p"] for r in members)
        ranked = sorted(((r, r["p"] / total) for r in members if r["p"] > 0),
                        key=lambda rp: -rp[1])
        out.append((dict(zip(PATTERN_COLUMNS, key, strict=True)), ranked))
    return out


class ErrorMatrix:
    """The signature table and the error matrix, and classification over them.

    Parameters
    ----------
    signatures, matrix : the rows of the two tables.
    repeated_after, persistent_after : failures at one node at which the severity becomes
        ``repeated`` and ``persistent`` (default those of :class:`PolicyParams`).
    likelihoods : the rows of a likelihood table (:func:`read_likelihoods`; ``None``: no
        belief).
    calibration : the likelihood table's calibration map
        (:class:`~hecg.core.calibration.Calibration`; ``None``: the report states the
        posterior's probability as its confidence).
    """

    def __init__(self, signatures: list[dict[str, str]], matrix: list[dict[str, str]],
                 repeated_after: int | None = None, persistent_after: int | None = None,
                 likelihoods: list[dict] | None = None,
                 calibration: Calibration | None = None):
        self.signatures = signatures
        self.matrix = matrix
        self.likelihoods = likelihoods
        self.calibration = calibration
        self._patterns = _patterns(likelihoods) if likelihoods else []
        p = PolicyParams()
        self.repeated_after = p.repeated_after if repeated_after is None else repeated_after
        self.persistent_after = p.persistent_after if persistent_after is None \
            else persistent_after
        for row in matrix:
            if row["level"] not in LEVELS + ("-", "*"):
                raise ConfigError(f"error matrix: unknown level {row['level']!r}")
        for row in likelihoods or []:
            try:
                self.lookup(row["type"], row["source"], row["severity"])
            except ConfigError as exc:
                raise ConfigError(f"likelihood table: {exc}") from None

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
                   persistent_after: int | None = None,
                   likelihoods: str | Path | None = None) -> ErrorMatrix:
        """The tables of these files (the packaged ones for those not given); ``likelihoods``
        is a likelihood table's name (``"realistic"``) or file."""
        base = _default_matrix()
        key = _likelihood_key(likelihoods) if likelihoods else None
        rows = _likelihood_rows(*key) if key else None
        cal = _calibration(*key) if key else None
        try:
            return cls(_read_tsv(Path(signatures), SIGNATURE_COLUMNS) if signatures
                       else base.signatures,
                       _read_tsv(Path(matrix), MATRIX_COLUMNS) if matrix else base.matrix,
                       repeated_after, persistent_after, rows, cal)
        except ConfigError as exc:
            msg = str(exc)
            if not msg.startswith("likelihood table: "):
                raise
            raise ConfigError(f"likelihood table {likelihoods}: "
                              f"{msg.removeprefix('likelihood table: ')}") from None

    @classmethod
    def for_params(cls, params: PolicyParams, likelihoods: str | None = None) -> ErrorMatrix:
        """The error matrix ``params`` names: its table files and its severity thresholds
        (the packaged tables, read once, when it names none), with the likelihood table
        ``params.likelihoods`` or else ``likelihoods`` (a world's: a packaged name or a file).

        >>> ErrorMatrix.for_params(PolicyParams()) is ErrorMatrix.default()
        True
        >>> ErrorMatrix.for_params(PolicyParams(repeated_after=2)).repeated_after
        2
        >>> ErrorMatrix.for_params(PolicyParams(), likelihoods="realistic").likelihoods != []
        True
        """
        key, stamp = _likelihood_key(params.likelihoods or likelihoods or None)
        return _matrix_for(params.signatures, _stamp(params.signatures), params.error_matrix,
                           _stamp(params.error_matrix), params.repeated_after,
                           params.persistent_after, key, stamp)

    # -- features ---------------------------------------------------------------------------
    @staticmethod
    def features(obs: Observation, unmet: list | None = None, sensors_ok: bool = True) -> dict:
        """The observable features the signature table matches on."""
        perceived = "mismatch" if obs.misperceived else "match"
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

    def _memo(self, table: str) -> dict:
        """Answers already found in one of the tables (``signatures``, ``matrix``), kept
        while that table is the same list of the same length."""
        rows = getattr(self, table)
        memos = self.__dict__.get("_memos")
        if memos is None:
            memos = self.__dict__["_memos"] = {}
        held = memos.get(table)
        if held is None or held[0] is not rows or held[1] != len(rows):
            held = memos[table] = (rows, len(rows), {})
        return held[2]

    def _signature(self, feats: dict[str, str]) -> dict[str, str]:
        memo = self._memo("signatures")
        key = tuple(feats.items())
        row = memo.get(key)
        if row is None:
            row = memo[key] = self._match_signature(feats)
        return row

    def _match_signature(self, feats: dict[str, str]) -> dict[str, str]:
        for row in self.signatures:
            if all(row[k] in ("*", feats[k]) for k in feats):
                return row
        return {"type": "ActionExecutionError.recoverable", "source": "unknown",
                "severity": "medium"}

    def lookup(self, type_: str, source: str, severity: str) -> dict[str, str]:
        """The most specific matrix row for ``(type, source, severity)``."""
        memo = self._memo("matrix")
        best = memo.get((type_, source, severity))
        if best is not None:
            return best
        best, best_wild = None, 99
        for row in self.matrix:
            keys = (("type", type_), ("source", source), ("severity", severity))
            if all(row[k] in ("*", v) for k, v in keys):
                wild = sum(row[k] == "*" for k, _ in keys)
                if wild < best_wild:
                    best, best_wild = row, wild
        if best is None:
            raise ConfigError(f"error matrix has no row for ({type_}, {source}, {severity})")
        memo[(type_, source, severity)] = best
        return best

    # -- classification ---------------------------------------------------------------------
    def classify(self, obs: Observation, e: float, unmet: list | None = None,
                 failures_at_node: int = 0, sensors_ok: bool = True,
                 failed: bool = False, repeats: int | None = None) -> ErrorReport:
        """Classify one observation.

        Parameters
        ----------
        obs : the observation of the step.
        e : the measured error ``e_i`` of the step.
        unmet : the expected post-conditions that did not hold (``None``: unknown).
        failures_at_node : failures seen at this node before this one (escalates severity).
        failed : whether the step failed (``e > eps``): with a likelihood table, its top
            type is then the most likely *error* type (``None`` keeps its share of the
            belief, which the policy scores against, but names no handler).

        repeats : the failures at this node before this one that showed the same
            observation pattern (``None``: ``failures_at_node``); the ``k`` of the belief's
            ``again`` weighing. A timeout after a collision at the same node is not a second
            failure of the collision's kind.

        With a likelihood table, each type's probability is weighed by ``E[a ** k]`` (the
        table's ``again`` column: how likely that cause makes the next attempt at the same
        node fail too, one probability or a mixture of its causes'; 1 where the table has
        none; :func:`again_weight`), ``k`` = ``repeats``: a cause that lasts explains
        repeated failures, a transient one or a misread check hardly does. The severity's
        escalation counts every failure at the node (``failures_at_node``).
        """
        feats = self.features(obs, unmet, sensors_ok)
        return self.classify_features(feats, e, failures_at_node, failed, obs.sim_error,
                                      repeats)

    def classify_features(self, feats: dict[str, str], e: float = 1.0,
                          failures_at_node: int = 0, failed: bool = True,
                          sim_error: str | None = None,
                          repeats: int | None = None) -> ErrorReport:
        """Classify a step from its observable features (what a report logs as
        ``features``: :meth:`features`), as :meth:`classify` does from the observation.

        >>> emc = ErrorMatrix.default()
        >>> feats = {"status": "timeout", "sensors": "ok", "perceived": "match",
        ...          "sim_error": "-", "unmet": "none"}
        >>> emc.classify_features(feats).type
        'Timeout'
        """
        sig = self._signature(feats)
        if not self._patterns:
            return self._report(sig["type"], sig["source"], sig["severity"], sim_error, e,
                                failures_at_node, feats)
        pattern = next((ranked for pat, ranked in self._patterns
                        if all(pat[k] in ("*", feats[k]) for k in feats)), None)
        if pattern is None:
            pattern = [(sig, 1.0)]
        k = failures_at_node if repeats is None else repeats
        if k:
            weighed = [(r, p * again_weight(r, k)) for r, p in pattern]
            total = sum(w for _, w in weighed)
            if total > 0:
                pattern = sorted(((r, w / total) for r, w in weighed), key=lambda rw: -rw[1])
        hyps = [(p, self._report(r["type"], r["source"], r["severity"], sim_error, e,
                                 failures_at_node, feats)) for r, p in pattern]
        first = pattern[0][0]
        if failed and first["type"] == "None":
            first = next((r for r, _ in pattern if r["type"] != "None"), first)
        top = self._report(first["type"], first["source"], first["severity"], sim_error, e,
                           failures_at_node, feats)
        top.belief = {h.type: round(p, 4) for p, h in hyps}
        top.hypotheses = hyps
        posterior = top.belief.get(top.type, 0.0)
        top.confidence = posterior if self.calibration is None else \
            self.calibration.apply(posterior, failures_at_node)
        return top

    def _report(self, type_: str, source: str, severity: str, sim_error: str | None, e: float,
                failures_at_node: int, feats: dict[str, str]) -> ErrorReport:
        """The report of one ``(type, source, severity)``, escalated by repeated failure."""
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
                           sim_error, e, failures_at_node, feats)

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
    except (OSError, ValueError):
        return None


@lru_cache(maxsize=8)
def _matrix_for(signatures: str | None, sig_stamp: int | None, matrix: str | None,
                matrix_stamp: int | None, repeated_after: int,
                persistent_after: int, likelihoods: str | None = None,
                lik_stamp: int | None = None) -> ErrorMatrix:
    """The error matrix of some parameters, read once per process while its files are
    unchanged (a bench runs thousands of episodes over them)."""
    default = PolicyParams()
    if signatures is None and matrix is None and repeated_after == default.repeated_after \
            and persistent_after == default.persistent_after and likelihoods is None:
        return _default_matrix()
    return ErrorMatrix.from_files(signatures, matrix, repeated_after, persistent_after,
                                  likelihoods)


def packaged_likelihoods() -> list[str]:
    """The likelihood tables shipped in ``hecg/data/likelihoods``."""
    folder = resources.files("hecg") / "data" / "likelihoods"
    return sorted(p.name.removesuffix(".tsv") for p in folder.iterdir()
                  if p.name.endswith(".tsv"))


def _likelihood_key(name: str | Path | None) -> tuple[str | None, int | None]:
    """``(key, stamp)`` of a likelihood table's name or file: a packaged name stays a name,
    a file becomes its path and when it last changed.

    >>> _likelihood_key("realistic"), _likelihood_key(None)
    (('realistic', None), (None, None))
    >>> _likelihood_key("no-such-table")
    Traceback (most recent call last):
    ...
    hecg.exceptions.ConfigError: unknown likelihood table 'no-such-table': choose realistic or a .tsv file
    """
    if name is None or name == "":
        return None, None
    text = str(name)
    if text in packaged_likelihoods():
        return text, None
    if text.endswith(".tsv") or Path(text).is_file():
        from hecg.io import safeio

        safeio.path_text(text, error=ConfigError, what="likelihood table")
        return str(Path(text)), _stamp(text)
    raise ConfigError(f"unknown likelihood table {text!r}: choose "
                      f"{', '.join(packaged_likelihoods())} or a .tsv file")


def _calibration(key: str, stamp: int | None = None) -> Calibration | None:
    """The calibration map of a likelihood table by its key
    (:func:`hecg.core.calibration.calibration_for`), read once while its file is unchanged.
    """
    beside = None if stamp is None and key in packaged_likelihoods() else \
        _stamp(str(Path(key).with_name(f"{Path(key).stem}.calibration.json")))
    return _calibration_at(key, beside)


@lru_cache(maxsize=8)
def _calibration_at(key: str, stamp: int | None) -> Calibration | None:
    return calibration_for(key)


@lru_cache(maxsize=8)
def _likelihood_rows(key: str, stamp: int | None) -> list[dict]:
    """The rows of a likelihood table by its key (read once while the file is unchanged)."""
    if key in packaged_likelihoods():
        text = (resources.files("hecg") / "data" / "likelihoods" / f"{key}.tsv").read_text()
        return read_likelihoods(text, f"{key}.tsv")
    return read_likelihoods(Path(key))
