"""Comparing two sessions of one task: where they part, and how their outcomes differ.

Two sessions are aligned step by step when they ran the same task in the same environment:
the same seed under two variants or two policy profiles, or a fork and its parent (whose
first steps the fork copied). Their steps are compared by what the episode did, not by how
the policy scored it: the step's kind, node and action, the error measured, the edge taken,
the node that follows and the world-state hash after it (:data:`ALIGN_FIELDS`). The first
step where any of these differ is the *first divergence*; each side's edge table at that
step says why the two took different ways.

Everything here is a pure function over :class:`hecg.records.session.Session` objects returning
plain data (dicts and lists of JSON values), for ``hecg diff`` and the front ends alike.

Examples
--------
>>> import tempfile, pathlib
>>> from hecg.records.session import SessionWriter, read_session
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> def record(name, chosen):
...     with SessionWriter(d / name, {"task_id": "t1", "variant": "full", "seed": 1}) as w:
...         for i, c in enumerate(chosen):
...             _ = w.write_step({"index": i, "event": {"index": i, "kind": "action",
...                                                     "node": f"n{i}", "chosen": c}})
...     return read_session(d / name)
>>> a, b = record("a.jsonl", ["n0>n1:main", "n1>n2:main"]), record("b.jsonl", ["n0>n1:main", "n1>n1:corr/retry"])
>>> first_divergence(a, b)["step"], first_divergence(a, a)
(1, None)
"""

from __future__ import annotations

from collections import Counter
from typing import Any

from hecg.exceptions import ConfigError
from hecg.io.jsonvalues import float_or_none
from hecg.records.session import Session
from hecg.records.sessions_index import session_meta
from hecg.records.step_records import step_event
from hecg.vocab import LEVELS, StepKind

#: the fields of a step that say what the episode did; two steps differ when one of these
#: does (the policy's scores, ``chosen_by`` and timings do not count)
ALIGN_FIELDS = ("kind", "node", "action", "e", "chosen", "next_node", "state_hash")

#: configuration fields compared and shown when they differ
CONFIG_FIELDS = ("variant", "seed", "fault_rate", "faults", "hardware_rate", "plans",
                 "threshold_scale", "retrieval", "planner", "llm", "env", "world")

#: the outcome fields compared by :func:`compare_outcomes`
OUTCOME_FIELDS = ("status", "success", "goals_met", "goals_total", "steps", "failures",
                  "corrections", "escalations", "replans", "overrides", "human_answers")



def events(session: Session) -> list[dict[str, Any]]:
    """The event of every step record, each checked (:func:`hecg.records.step_records.step_event`).

    Raises
    ------
    SessionCorruptError
        A step record that cannot be read, naming the file, the line and the field.
    """
    out = []
    for k in range(len(session.steps)):
        ev = dict(step_event(session, k, required=("kind", "node")))
        if ev.get("state_hash") is None:
            ev["state_hash"] = session.steps[k].get("state_hash")
        out.append(ev)
    return out


def edge_table(ev: dict[str, Any]) -> list[dict[str, Any]]:
    """The edge table of a step: one row per scored outgoing edge, ``chosen`` marking the
    edge taken (values as logged; the non-finite ones as numbers)."""
    rows = []
    for s in ev.get("scores") or []:
        row = {k: s.get(k) for k in ("key", "kind", "target", "handler", "admissible",
                                     "guard")}
        for k in ("Q", "C", "R", "Phi", "logit", "p"):
            row[k] = float_or_none(s.get(k))
        row["chosen"] = s.get("key") == ev.get("chosen")
        rows.append(row)
    return rows


def step_summary(ev: dict[str, Any], index: int) -> dict[str, Any]:
    """What one step did, in plain values (its EMC class, the edge and the level)."""
    rep = ev.get("report") or {}
    answer = ev.get("answer") or {}
    return {"step": ev.get("index", index), "kind": ev.get("kind"), "node": ev.get("node"),
            "action": ev.get("action"), "e": float_or_none(ev.get("e")),
            "eps": float_or_none(ev.get("eps")), "eps_max": float_or_none(ev.get("eps_max")),
            "emc_type": rep.get("type"),
            "emc_level": rep.get("level"), "injected": ev.get("injected"),
            "chosen": ev.get("chosen"), "chosen_by": ev.get("chosen_by"),
            "correction": ev.get("correction"), "handler": ev.get("handler"),
            "answer": answer.get("kind"), "next_node": ev.get("next_node"),
            "state": ev.get("state"), "state_hash": ev.get("state_hash"),
            "note": ev.get("note", "")}


def differing_fields(ea: dict[str, Any], eb: dict[str, Any]) -> list[str]:
    """The :data:`ALIGN_FIELDS` on which two step events differ."""
    out = []
    for name in ALIGN_FIELDS:
        x, y = ea.get(name), eb.get(name)
        if name == "e":       # numbers as logged ("inf" a name); nan is equal to nan here
            x, y = float_or_none(x), float_or_none(y)
            if x is not None and y is not None and x != x and y != y:
                continue
        if x != y:
            out.append(name)
    return out


def first_divergence(a: Session, b: Session, *, events_a: list | None = None,
                     events_b: list | None = None) -> dict[str, Any] | None:
    """The first step where two aligned sessions part, or ``None`` when they never do.

    Returns
    -------
    dict or None
        ``{"step": k, "differs": [field, ...], "a": {...}, "b": {...}}`` where each side is
        the step's :func:`step_summary` with its ``"edges"`` (:func:`edge_table`), or
        ``None`` for a session that has no step ``k`` (it ended before; ``differs`` is then
        ``["length"]``).
    """
    ea = events(a) if events_a is None else events_a
    eb = events(b) if events_b is None else events_b
    for k in range(max(len(ea), len(eb))):
        x = ea[k] if k < len(ea) else None
        y = eb[k] if k < len(eb) else None
        differs = ["length"] if x is None or y is None else differing_fields(x, y)
        if differs:
            return {"step": k, "differs": differs,
                    "a": None if x is None else {**step_summary(x, k), "edges": edge_table(x)},
                    "b": None if y is None else {**step_summary(y, k), "edges": edge_table(y)}}
    return None


def outcome(session: Session, evs: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """How an episode ended, counted from its log the way the metrics count it: goals (from
    the footer), steps (every logged event, docs/steps.md), failures, corrections by level (of
    the failed steps), escalations, replans, overrides and human answers."""
    evs = events(session) if evs is None else evs
    info = session_meta(session.header, session.path, session.footer)
    corrections = Counter(ev.get("correction") for ev in evs
                          if ev.get("kind") == StepKind.ACTION and _failed(ev))
    kinds = Counter(ev.get("kind") for ev in evs)
    return {"status": info.status or ("interrupted" if session.footer is None else ""),
            "outcome": info.outcome, "success": info.outcome == "success",
            "goals_met": info.goals_met, "goals_total": info.goals_total,
            "steps": len(evs),
            "failures": sum(ev.get("kind") == StepKind.ACTION and _failed(ev) for ev in evs),
            "corrections": {lvl: corrections.get(lvl, 0) for lvl in LEVELS},
            "escalations": kinds.get(StepKind.ESCALATE, 0),
            "replans": sum(ev.get("kind") == StepKind.REPLAN and bool(ev.get("new_nodes"))
                           for ev in evs),
            "overrides": kinds.get(StepKind.OVERRIDE, 0),
            "human_answers": kinds.get(StepKind.HUMAN, 0)}


def _failed(ev: dict[str, Any]) -> bool:
    e, eps = float_or_none(ev.get("e")), float_or_none(ev.get("eps"))
    return e is not None and eps is not None and e > eps


def compare_outcomes(oa: dict[str, Any], ob: dict[str, Any]) -> dict[str, Any]:
    """Both outcomes and the names of the fields where they differ (``corrections`` named
    by level: ``corrections.L1``...)."""
    differs = []
    for name in OUTCOME_FIELDS:
        if name == "corrections":
            differs += [f"corrections.{lvl}" for lvl in LEVELS
                        if oa["corrections"][lvl] != ob["corrections"][lvl]]
        elif oa.get(name) != ob.get(name):
            differs.append(name)
    return {"a": oa, "b": ob, "differs": differs}


def _config(s: Session) -> dict[str, Any]:
    cfg = s.header.get("config")
    return cfg if isinstance(cfg, dict) else {}


def _config_defaults() -> dict[str, Any]:
    """What a configuration field is when a header leaves it out (``EpisodeConfig``'s
    defaults: an older header lacks the fields added since)."""
    from dataclasses import MISSING, fields

    from hecg.episodes.episode import EpisodeConfig

    out = {}
    for f in fields(EpisodeConfig):
        if f.name in ("task_id", "policy", "world"):
            continue
        out[f.name] = f.default_factory() if f.default_factory is not MISSING else f.default
    return out


def effective_settings(s: Session) -> tuple[dict[str, Any], Any]:
    """The configuration and policy parameters a session ran with: its header's, with what
    an older header leaves out filled in as replay fills it (the configuration's defaults;
    no ``policy``: the default parameters at the configured temperature; no ``world``: the
    ideal world).

    Examples
    --------
    >>> from hecg.records.session import Session
    >>> old = Session(path="old.jsonl", header={"config": {"task_id": "27_2", "seed": 3}})
    >>> cfg, policy = effective_settings(old)
    >>> cfg["env"], cfg["world"], cfg["seed"], policy["alpha"]
    ('virtualhome', 'ideal', 3, 2.0)
    """
    from hecg.core.params import PolicyParams
    from hecg.exceptions import HECGError

    cfg = {**_config_defaults(), **_config(s)}
    world = s.header.get("world")
    cfg["world"] = (world.get("world", {}).get("name", "?") if isinstance(world, dict)
                    else "ideal")
    policy = s.header.get("policy")
    try:
        params = (PolicyParams.from_json(policy) if isinstance(policy, dict)
                  else PolicyParams(temperature=float(cfg.get("temperature", 1.0))))
    except (HECGError, TypeError, ValueError):
        return cfg, policy          # as logged: unreadable parameters are shown as they are
    return cfg, params.to_json()


def check_alignable(a: Session, b: Session) -> None:
    """Refuse two sessions that cannot be aligned (other tasks, other environments).

    Raises
    ------
    ConfigError
        One line naming both tasks (or environments).
    """
    ma, mb = session_meta(a.header, a.path), session_meta(b.header, b.path)
    if not ma.task_id or not mb.task_id:
        which = a.path if not ma.task_id else b.path
        raise ConfigError(f"sessions cannot be aligned: {which} names no task")
    if ma.task_id != mb.task_id:
        raise ConfigError(f"sessions cannot be aligned: they ran different tasks "
                          f"({ma.task_id!r} and {mb.task_id!r})")
    if ma.env != mb.env:
        raise ConfigError(f"sessions cannot be aligned: they ran in different environments "
                          f"({ma.env!r} and {mb.env!r})")


def relation(a: Session, b: Session) -> str | None:
    """``"b forks a at step k"`` (or the other way round) when one is the other's fork."""
    for child, parent, name in ((b, a, "b forks a"), (a, b, "a forks b")):
        p = child.header.get("parent")
        if isinstance(p, dict) and p.get("session_id") and \
                p.get("session_id") == parent.session_id:
            step = p.get("step")
            return f"{name} at step {step}" if isinstance(step, int) else name
    return None


def diff_sessions(a: Session, b: Session) -> dict[str, Any]:
    """The whole comparison of two sessions, as ``hecg diff --json`` writes it.

    Returns
    -------
    dict
        ``a`` and ``b`` (path, session id, task, variant, seed, steps), ``relation`` (a fork
        and its parent, else ``None``), ``config_differs`` (field -> ``[a, b]``, the policy
        parameters as ``policy``), ``notes``, ``aligned_steps`` (how many first steps are
        the same), ``first_divergence`` (:func:`first_divergence`) and ``outcomes``
        (:func:`compare_outcomes`).

    Raises
    ------
    ConfigError
        The sessions cannot be aligned (:func:`check_alignable`).
    SessionCorruptError
        A step record of either cannot be read.
    """
    check_alignable(a, b)
    ea, eb = events(a), events(b)
    (ca, pa), (cb, pb) = effective_settings(a), effective_settings(b)
    ma, mb = session_meta(a.header, a.path), session_meta(b.header, b.path)
    config_differs = {k: [ca.get(k), cb.get(k)] for k in CONFIG_FIELDS if ca.get(k) != cb.get(k)}
    if pa != pb:
        if isinstance(pa, dict) and isinstance(pb, dict):
            config_differs["policy"] = {k: [pa.get(k), pb.get(k)] for k in sorted({*pa, *pb})
                                        if pa.get(k) != pb.get(k)}
        else:
            config_differs["policy"] = [pa, pb]
    notes = []
    if ma.seed != mb.seed:
        notes.append(f"the seeds differ ({ma.seed} and {mb.seed}): the faults are drawn "
                     "differently, so the steps part early")
    for s in (a, b):
        if s.footer is None:
            notes.append(f"{s.path} has no footer (interrupted)")
        if s.torn:
            notes.append(f"{s.path}: its torn last line was dropped")
    div = first_divergence(a, b, events_a=ea, events_b=eb)

    def side(s: Session, m, evs) -> dict[str, Any]:
        return {"path": str(s.path), "session_id": s.session_id, "task_id": m.task_id,
                "variant": m.variant, "seed": m.seed, "steps": len(evs)}

    return {"format": "hecg-diff", "version": 1, "a": side(a, ma, ea), "b": side(b, mb, eb),
            "relation": relation(a, b), "config_differs": config_differs, "notes": notes,
            "aligned_steps": div["step"] if div else len(ea),
            "first_divergence": div,
            "outcomes": compare_outcomes(outcome(a, ea), outcome(b, eb))}


__all__ = ["ALIGN_FIELDS", "CONFIG_FIELDS", "OUTCOME_FIELDS", "events", "edge_table",
           "step_summary", "differing_fields", "first_divergence", "outcome",
           "compare_outcomes", "check_alignable", "relation", "diff_sessions", "effective_settings"]
