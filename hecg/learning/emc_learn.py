"""The error matrix's likelihood table corrected from ``emc_wrong`` / ``emc_correct``
annotations (``hecg learn --emc``).

Each annotated failed step gives one case: the pattern its report logged (``features``) and
the error type it really was (``right_class`` of an ``emc_wrong``, the logged type of an
``emc_correct``). Cases are counted per pattern of the base table: the likelihood table of
the sessions' world (or of their policy), or, for the ideal world, the signature table's
rows as one-type patterns; a case no base pattern matches starts a pattern of its own, its
prior the signature's one type (kept only where a case disagrees with the signature).

Estimator: each pattern's distribution over types is a Dirichlet posterior mean,
``p(type) = (k * p0(type) + n(type)) / (k + N)``, with ``p0`` the base table's normalised
``p``, ``n`` the cases of that type, ``N`` all cases of the pattern and ``k``
(:data:`PRIOR_STRENGTH`) the weight of the base table in cases. It is the conjugate update of
a categorical distribution: with no annotations the table is the base one, with many the
annotated frequencies win, and a type never annotated keeps a share of its prior. Only first
failures at a node are counted (``failures_at_node`` 0): the ``p`` column is the belief at a
first failure, the ``again`` column weighs the repeated ones. That column is corrected too:
each annotated type's ``again`` is the beta posterior mean ``(k a0 + f) / (k + m)`` of its
``m`` annotated failures (at any attempt) whose node was tried again, ``f`` of which failed
again, ``a0`` the base table's value. A type new to a pattern
takes its source and severity from the signature table (checked with
:meth:`~hecg.core.emc.ErrorMatrix.lookup`) and ``again`` from the base table's rows of that type.

The corrected table is written with :func:`hecg.io.safeio.atomic_write` as a ``.tsv`` that
``PolicyParams(likelihoods=PATH)`` (``--policy``) loads. Held-out accuracy re-classifies the
held-out sessions' failed steps with an injected fault (mapped with
:data:`~hecg.envs.faults.FAULT_TO_ERROR_TYPE`; misread checks, ``false_alarm``, left out)
from their logged features, with the base table and with the corrected one.

Under the realistic world (``benchmarks/learn_emc.py``: every other dev task annotated by
the annotator that knows the faults, the other tasks held out), held-out accuracy rose from
73.0 % to 74.7 % (178 steps, seeds 1-5) and from 70.7 % to 72.1 % (348 steps, seeds 1-10)
with every training session annotated; with half of them annotated it moved by +1.1, -1.1
and 0.0 points over three draws of the annotated half (seeds 1-5), +1.7 and -0.9 (seeds
1-10): small gains, not robust with few annotations.
"""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path
from typing import Any

from hecg.core.emc import LIKELIHOOD_COLUMNS, PATTERN_COLUMNS, ErrorMatrix, read_likelihoods
from hecg.core.events import StepEvent
from hecg.core.params import PolicyParams
from hecg.envs.realistic import FALSE_ALARM
from hecg.exceptions import ConfigError, HECGError
from hecg.io import safeio
from hecg.learning.annotator import truth
from hecg.records.annotations import read_annotations
from hecg.records.session import Session, read_session

#: the base table's weight, in annotated cases, in each pattern's posterior
PRIOR_STRENGTH = 10.0


def _read(path: str | os.PathLike[str]) -> Session:
    try:
        return read_session(path)
    except HECGError as exc:
        raise ConfigError(str(exc).splitlines()[0]) from None


def _events(session: Session) -> list[StepEvent]:
    from hecg.records.step_records import step_events

    try:     # checked as replay checks them
        return step_events(session)
    except HECGError as exc:
        raise ConfigError(str(exc).splitlines()[0]) from None


def session_params(session: Session) -> PolicyParams:
    """The policy parameters a session's header records (the defaults without any)."""
    from hecg.episodes.header import header_policy

    return header_policy(session.header, where=f"{session.path}: line 1", error=ConfigError)


def base_likelihoods(session: Session) -> str | None:
    """The likelihood table a session's episode classified with: its policy's, else its
    world's (``None``: no belief, the ideal world)."""
    params = session_params(session)
    if params.likelihoods:
        return params.likelihoods
    from hecg.episodes.header import header_world

    world = header_world(session.header, where=f"{session.path}: line 1",
                         error=ConfigError) or {}
    emc = world.get("emc") if isinstance(world, dict) else None
    value = emc.get("likelihoods") if isinstance(emc, dict) else None
    if value is not None and not isinstance(value, str):
        raise ConfigError(f"{session.path}: line 1: world: key 'emc.likelihoods' must be a "
                          f"likelihood table's name or file")
    return value or None


def base_rows(matrix: ErrorMatrix) -> list[dict]:
    """The base table's rows: the matrix's likelihood rows, or its signature rows as
    one-type patterns."""
    if matrix.likelihoods:
        return [dict(r) for r in matrix.likelihoods]
    return [{**{c: r[c] for c in PATTERN_COLUMNS}, "type": r["type"], "source": r["source"],
             "severity": r["severity"], "p": 1.0, "again": 1.0} for r in matrix.signatures]


def _key(row: dict) -> tuple[str, ...]:
    return tuple(row[c] for c in PATTERN_COLUMNS)


def _pattern_of(keys: list[tuple[str, ...]], feats: dict[str, str]) -> tuple[str, ...] | None:
    for key in keys:
        if all(k in ("*", feats.get(c)) for c, k in zip(PATTERN_COLUMNS, key, strict=True)):
            return key
    return None


def annotated(paths: list[Path]) -> list[tuple[dict[str, str], str, int, bool | None]]:
    """``(features, right type, failures at the node before, whether the node's next
    attempt failed too)`` of every annotated failed step in these sessions (the last
    ``None`` where the node was not tried again)."""
    out = []
    for path in paths:
        session = _read(path)
        try:
            notes = read_annotations(path)
        except HECGError as exc:
            raise ConfigError(str(exc).splitlines()[0]) from None
        verdict: dict[int, tuple[str, str | None]] = {}
        for a in notes:                        # a later verdict on a step supersedes
            if a.label in ("emc_wrong", "emc_correct"):
                verdict[a.step] = (a.label, a.right_class)
        events = _events(session)
        for i, ev in enumerate(events):
            if ev.index not in verdict or not ev.failed:
                continue
            label, right = verdict[ev.index]
            feats = dict(ev.report.features or {})
            if set(feats) != set(PATTERN_COLUMNS):
                raise ConfigError(f"{session.path}: step {ev.index}: the report logs no "
                                  f"features")
            again = next((later.failed for later in events[i + 1:]
                          if later.kind == "action" and later.node == ev.node), None)
            out.append((feats, right if label == "emc_wrong" else ev.report.type,
                        ev.report.failures_at_node, again))
    return out


def cases(paths: list[Path]) -> list[tuple[dict[str, str], str]]:
    """``(features, right type)`` of every annotated first failure in these sessions."""
    return [(f, t) for f, t, n, _ in annotated(paths) if n == 0]


def corrected_again(rows: list[dict], found: list[tuple[dict[str, str], str, int, bool | None]],
                    k: float = PRIOR_STRENGTH) -> dict[str, float]:
    """Each annotated type's ``again`` as a beta posterior mean, ``(k a0 + f) / (k + m)``:
    ``f`` of its ``m`` annotated failures whose node failed again at its next attempt, ``a0``
    its ``again`` in ``rows``; the rows are changed in place, the new values returned.

    >>> rows = [{"type": "Timeout", "again": 0.0}]
    >>> corrected_again(rows, [({}, "Timeout", 0, True)] * 10), rows[0]["again"]
    ({'Timeout': 0.5}, 0.5)
    """
    tries: dict[str, list[bool]] = {}
    for _, t, _, again in found:
        if again is not None:
            tries.setdefault(t, []).append(again)
    new = {}
    for t, seen in tries.items():
        a0 = _again(rows, t)
        new[t] = round((k * a0 + sum(seen)) / (k + len(seen)), 6)
    for r in rows:
        if r["type"] in new:
            r["again"] = new[r["type"]]
            r["again_mix"] = ((1.0, new[r["type"]]),)     # one rate, learned over its causes
    return new


def corrected_rows(base: list[dict], found: list[tuple[dict[str, str], str]],
                   matrix: ErrorMatrix, k: float = PRIOR_STRENGTH) -> list[dict]:
    """The base rows with each annotated pattern's ``p`` the Dirichlet posterior mean.

    >>> m = ErrorMatrix.default()
    >>> base = [{"status": "timeout", "sensors": "*", "perceived": "*", "sim_error": "*",
    ...          "unmet": "*", "type": "Timeout", "source": "latency", "severity": "low",
    ...          "p": 1.0, "again": 0.02}]
    >>> feats = {"status": "timeout", "sensors": "ok", "perceived": "match",
    ...          "sim_error": "-", "unmet": "none"}
    >>> rows = corrected_rows(base, [(feats, "CollisionDetected")] * 10, m)
    >>> [(r["type"], r["p"]) for r in rows]
    [('Timeout', 0.5), ('CollisionDetected', 0.5)]
    """
    groups: dict[tuple[str, ...], list[dict]] = {}
    for row in base:
        groups.setdefault(_key(row), []).append(dict(row))
    keys = list(groups)
    added: set[tuple[str, ...]] = set()
    counts: dict[tuple[str, ...], Counter] = {}
    for feats, right in found:
        key = _pattern_of(keys, feats)
        if key is None:                        # a pattern of its own, from the signature
            sig = matrix._signature(feats)
            key = tuple(feats[c] for c in PATTERN_COLUMNS)
            groups[key] = [{**feats, "type": sig["type"], "source": sig["source"],
                            "severity": sig["severity"], "p": 1.0,
                            "again": _again(base, sig["type"]),
                            "again_mix": _again_mix(base, sig["type"])}]
            keys.append(key)
            added.add(key)
        counts.setdefault(key, Counter())[right] += 1
    out = []
    for key, members in groups.items():
        n = counts.get(key)
        if key in added and set(n) == {members[0]["type"]}:
            continue                           # the signature says as much: no row needed
        if n:
            total = sum(r["p"] for r in members)
            have = {r["type"] for r in members}
            for t in n:
                if t not in have:
                    source, severity = _source_severity(matrix, t)
                    members.append({**dict(zip(PATTERN_COLUMNS, key, strict=True)), "type": t,
                                    "source": source, "severity": severity, "p": 0.0,
                                    "again": _again(base, t),
                                    "again_mix": _again_mix(base, t)})
            big_n = sum(n.values())
            for r in members:
                prior = r["p"] / total if total > 0 else 0.0
                r["p"] = round((k * prior + n.get(r["type"], 0)) / (k + big_n), 6)
        out.extend(members)
    return out


def _again(base: list[dict], type_: str) -> float:
    return next((float(r.get("again", 1.0)) for r in base if r["type"] == type_), 1.0)


def _again_mix(base: list[dict], type_: str) -> tuple[tuple[float, float], ...]:
    row = next((r for r in base if r["type"] == type_), None)
    if row is not None and row.get("again_mix"):
        return tuple(row["again_mix"])
    return ((1.0, _again(base, type_)),)


def _again_text(r: dict) -> str:
    """A row's ``again`` cell: one probability, or ``weight:again`` pairs of its causes."""
    mix = r.get("again_mix")
    if mix and len(mix) > 1:
        return ",".join(f"{w:g}:{a:g}" for w, a in mix)
    return f"{r['again']:g}"


def _source_severity(matrix: ErrorMatrix, type_: str) -> tuple[str, str]:
    if type_ == "None":
        return "-", "none"
    for row in matrix.signatures:
        if row["type"] == type_:
            matrix.lookup(type_, row["source"], row["severity"])
            return row["source"], row["severity"]
    for row in matrix.matrix:
        if row["type"] == type_ and "*" not in (row["source"], row["severity"]):
            return row["source"], row["severity"]
    raise ConfigError(f"error matrix has no source and severity for type {type_!r}")


def render(rows: list[dict], comment: list[str]) -> str:
    """A likelihood table's text: ``#`` comment lines, the header, one row per line."""
    cols = [*LIKELIHOOD_COLUMNS, "again"]
    lines = [f"# {c}" for c in comment] + ["\t".join(cols)]
    for r in rows:
        lines.append("\t".join(_again_text(r) if c == "again" else
                               f"{r[c]:g}" if c == "p" else str(r[c]) for c in cols))
    return "\n".join(lines) + "\n"


def accuracy(matrix: ErrorMatrix, steps: list[tuple[dict[str, str], int, float, str]]) \
        -> float | None:
    """The share of ``(features, failures at node, e, true type)`` steps whose top type
    (as a failed step) is the true one (``None`` for no steps)."""
    if not steps:
        return None
    hits = sum(matrix.classify_features(f, e, n, failed=True).type == t for f, n, e, t in steps)
    return hits / len(steps)


def truth_steps(paths: list[Path]) -> list[tuple[dict[str, str], int, float, str]]:
    """The held-out steps to score: failed steps with an injected fault (no misread check)."""
    out = []
    for path in paths:
        for ev in _events(_read(path)):
            right = truth(ev) if ev.failed else None
            if right is None or ev.injected == FALSE_ALARM or not ev.report.features:
                continue
            out.append((dict(ev.report.features), ev.report.failures_at_node, ev.e, right))
    return out


def learn_emc(train_paths: list[Path], heldout_paths: list[Path], out_path: Path,
              prior_strength: float = PRIOR_STRENGTH) -> dict:
    """Write the likelihood table corrected from the training sessions' annotations
    (``prior_strength``: the ``k`` of both posteriors).

    Returns the report: ``cases`` (annotated first failures used), ``train`` and
    ``heldout`` (sessions), ``heldout_steps`` (scored steps), ``table_size`` (rows written),
    ``patterns_changed``, ``base`` (the base table), ``prior_strength``, ``out``,
    ``accuracy_before`` and ``accuracy_after`` (held-out, ``None`` without scored steps).
    A damaged or unreadable session, annotation file or table is a one-line
    :class:`ConfigError`, as are training sessions of different base tables or without a
    single annotated failure.
    """
    train_paths, heldout_paths = [Path(p) for p in train_paths], [Path(p) for p in heldout_paths]
    if not train_paths:
        raise ConfigError("learn --emc needs at least one annotated training session")
    sessions = [_read(p) for p in train_paths]
    names = {base_likelihoods(s) for s in sessions}
    if len(names) > 1:
        raise ConfigError(f"the training sessions classified with different likelihood "
                          f"tables ({', '.join(sorted(str(n) for n in names))})")
    name = names.pop()
    params = session_params(sessions[0])
    before = ErrorMatrix.for_params(params.replace(likelihoods=None), likelihoods=name)
    every = annotated(train_paths)
    found = [(f, t) for f, t, n, _ in every if n == 0]
    if not found:
        raise ConfigError("no emc_wrong or emc_correct annotation of a failed step in the "
                          "training sessions")
    base = base_rows(before)
    if not prior_strength > 0:
        raise ConfigError(f"prior strength must be above 0, got {prior_strength}")
    rows = corrected_rows(base, found, before, prior_strength)
    again = corrected_again(rows, every, prior_strength)
    changed = len({_key(r) for r in rows if r not in base})
    comment = [f"Likelihood table corrected from {len(found)} annotated failed steps of "
               f"{len(train_paths)} sessions (hecg learn --emc).",
               f"Base: {name or 'the signature table (no likelihood table)'}; each "
               f"annotated pattern's p is the Dirichlet posterior mean",
               f"(k p0 + n) / (k + N), prior strength k = {prior_strength:g}; each annotated "
               f"type's again the beta posterior",
               "(k a0 + f) / (k + m) of its failures whose node failed again at the next "
               "attempt."]
    text = render(rows, comment)
    read_likelihoods(text, str(out_path))      # what is written reads back
    safeio.atomic_write(out_path, text, error=ConfigError)
    after = ErrorMatrix.from_files(
        Path(params.signatures) if params.signatures else None,
        Path(params.error_matrix) if params.error_matrix else None,
        params.repeated_after, params.persistent_after, likelihoods=str(out_path))
    steps = truth_steps(heldout_paths)
    return {"cases": len(found), "train": len(train_paths), "heldout": len(heldout_paths),
            "heldout_steps": len(steps), "table_size": len(rows), "patterns_changed": changed,
            "base": name, "prior_strength": prior_strength, "out": str(out_path),
            "again": again,
            "accuracy_before": accuracy(before, steps), "accuracy_after": accuracy(after, steps)}


def summary(report: dict[str, Any]) -> str:
    """One line of a report (for the command's output)."""
    def pct(x):
        return "-" if x is None else f"{100 * x:.1f}%"
    return (f"{report['cases']} cases from {report['train']} sessions; held-out accuracy "
            f"{pct(report['accuracy_before'])} -> {pct(report['accuracy_after'])} over "
            f"{report['heldout_steps']} steps of {report['heldout']} sessions; "
            f"{report['table_size']} rows written to {report['out']}")


__all__ = ["learn_emc", "corrected_rows", "corrected_again", "annotated", "cases", "truth_steps", "accuracy", "summary",
           "PRIOR_STRENGTH"]
