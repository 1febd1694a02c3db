"""A simulated operator: stated rules that answer L4 escalations and override the policy.

An operator file (TOML, ``--operator NAME|PATH.toml``; shipped ones in
``hecg/data/operators/``, a name there works as ``NAME``) holds rules of two kinds:

- ``[[prefer]]`` rules, read in order after a failed action step's decision: the first rule
  whose conditions hold and that names an admissible edge of the decision chooses it.
  Conditions: ``when_type`` (the error matrix's most likely type, a name or a list; ``"*"``
  any), ``when_action`` (action names), ``when_failures_at_least`` (failures at the node so
  far, this one included), ``when_fragile`` (the action's object is of a fragile class: the
  file's ``[operator] fragile`` list, else the world profile's ``consequences.fragile``).
  ``prefer`` is an ordered list of handlers (``"value"``: the edges of highest value ``Q``;
  ``"emc"``: the handler of the error matrix's most likely type, carried out by a retry edge
  for the retry family; ``"cheapest"``: any edge); ``avoid_failed`` passes over an edge
  that already failed after being taken from this node. Of equal candidates the cheaper
  (lower ``C``) wins.
- ``[escalation]`` answers for L4: by error type (``HardwareFault = "retry"``), else
  ``default`` for the first ``retries_per_node`` escalations of a node and ``then`` after;
  with ``never_skip_goal_nodes`` a node whose expected outcome holds one of the task's unmet
  goals is never skipped (``replan`` instead).

The operator sees only what the log holds (the decision's scores, the node, the failures
counted so far, the goal report), so it is deterministic. Its overrides are logged as a
human's (``chosen_by: human``, note ``override by operator:NAME``), its answers with
``by: operator:NAME``.

Examples
--------
>>> op = Operator.load("careful")
>>> op.name, op.answer_for("HardwareFault", "n3"), op.answer_for("Timeout", "n3")
('careful', 'retry', 'retry')
>>> op.answer_for("Timeout", "n3")
'skip'
>>> Operator.from_json({"prefer": [{"prefer": ["teleport"]}]}, where="x.toml")
Traceback (most recent call last):
...
hecg.exceptions.ConfigError: operator file x.toml: key 'prefer[1].prefer': unknown handler 'teleport'; choose from value, emc, cheapest, retry, wait_retry, reinit_sensors, recalibrate, reposition, refind, repair_precondition, repair_name, reroute, alternative, replan, human, clear
"""

from __future__ import annotations

import difflib
import os
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from hecg.core.events import RUNNING, Escalation, HumanAnswer, StepEvent
from hecg.core.policy import RETRY_FAMILY, EdgeScore
from hecg.error_types import ErrorType
from hecg.exceptions import ConfigError
from hecg.vocab import AnswerKind, Handler

#: what a ``prefer`` list may name: the error matrix's handler, or an edge's handler
HANDLERS = ("value", "emc", "cheapest", *(h.value for h in Handler if h.value))
#: the error types a rule may name (``"*"``: any)
TYPES = tuple(t.value for t in ErrorType if t is not ErrorType.NONE)
#: the answers an operator gives (``alternative`` needs an edge: a prefer rule does that)
ANSWERS = (AnswerKind.RETRY, AnswerKind.SKIP, AnswerKind.REPLAN, AnswerKind.ABORT)
RULE_KEYS = ("when_type", "when_action", "when_failures_at_least", "when_fragile", "prefer",
             "avoid_failed")
ESCALATION_KEYS = ("default", "then", "retries_per_node", "never_skip_goal_nodes")
OPERATOR_KEYS = ("description", "fragile")
SECTIONS = ("operator", "prefer", "escalation")


@dataclass(frozen=True)
class PreferRule:
    """One ``[[prefer]]`` rule (see the module notes)."""

    types: tuple[str, ...] = ()           # empty: any type
    actions: tuple[str, ...] = ()         # empty: any action
    failures_at_least: int = 1
    fragile: bool | None = None           # None: either
    prefer: tuple[str, ...] = ()
    avoid_failed: bool = False


@dataclass(frozen=True)
class OperatorRules:
    """An operator file, read and checked (shared by every episode that uses it)."""

    name: str
    source: str
    description: str = ""
    fragile: tuple[str, ...] | None = None
    rules: tuple[PreferRule, ...] = ()
    by_type: tuple[tuple[str, str], ...] = ()
    default: str = AnswerKind.RETRY
    then: str = AnswerKind.SKIP
    retries_per_node: int = 1
    never_skip_goal_nodes: bool = True


@dataclass
class Operator:
    """A simulated operator for one episode: its rules and what it answered so far.

    ``agreed`` and ``overrode`` count the failed-action decisions a rule decided (the
    policy's choice kept, another edge taken); ``answered`` the escalations.
    """

    rules: OperatorRules
    retried: dict[str, int] = field(default_factory=dict)
    agreed: int = 0
    overrode: int = 0
    answered: int = 0

    @property
    def name(self) -> str:
        return self.rules.name

    @property
    def by(self) -> str:
        """Who answers, as the log names it: ``operator:<name>``."""
        return f"operator:{self.name}"

    @classmethod
    def load(cls, spec: str | os.PathLike[str]) -> Operator:
        """A fresh operator from a shipped name or a TOML file (read once per file and
        modification time)."""
        return cls(load_rules(spec))

    @classmethod
    def from_json(cls, data: dict[str, Any], where: str = "(operator)", name: str = "operator",
                  ) -> Operator:
        """An operator from a file's parsed content (``where`` names it in messages)."""
        return cls(parse_rules(data, where, name))

    # -- decisions ---------------------------------------------------------------------------
    def decide(self, event: StepEvent, executor: Any) -> str | None:
        """The edge this operator takes after the failed action step ``event``, when it is
        not the policy's (``event.chosen``); ``None`` to keep the policy's choice.

        Only a failed action step with a decision, the executor still ``RUNNING``, is
        decided; the key returned is always an admissible edge of ``event.scores``.
        """
        if not event.failed or not event.scores or event.chosen is None \
                or executor.state != RUNNING:
            return None
        node = executor.graph.node(event.node) if executor.graph.has_node(event.node) else None
        action = node.action if node is not None else None
        failures = executor.node_failures.get(event.node, 0)
        tried = executor.edge_failures.get(event.node, {})
        fragile = self._fragile(action, executor)
        for rule in self.rules.rules:
            if rule.types and event.report.type not in rule.types:
                continue
            if rule.actions and (action is None or action.name not in rule.actions):
                continue
            if failures < rule.failures_at_least:
                continue
            if rule.fragile is not None and rule.fragile != fragile:
                continue
            key = self._pick(rule, event, tried)
            if key is None:
                continue
            if key == event.chosen:
                self.agreed += 1
                return None
            self.overrode += 1
            return key
        return None

    def _pick(self, rule: PreferRule, event: StepEvent, tried: dict[str, int]) -> str | None:
        ok = [s for s in event.scores if s.admissible
              and not (rule.avoid_failed and tried.get(s.key, 0) > 0)]
        for handler in rule.prefer:
            cands = [s for s in ok if _carries(s, handler, event.report.handler)]
            if handler == "value" and cands:
                top = max(s.Q for s in cands)
                cands = [s for s in cands if s.Q >= top - 1e-9]
            if cands:
                return min(cands, key=lambda s: (s.C, -s.p, s.key)).key
        return None

    def _fragile(self, action, executor: Any) -> bool:
        if action is None or not action.args:
            return False
        names = self.rules.fragile
        if names is None:
            world = getattr(getattr(executor, "env", None), "world", None)
            cons = getattr(world, "consequences", None)
            names = tuple(cons.fragile) if cons is not None else ()
        wanted = {n.lower() for n in names}
        return any(c.lower() in wanted for c, _ in action.args)

    # -- escalations -------------------------------------------------------------------------
    def answer(self, esc: Escalation, executor: Any = None) -> HumanAnswer:
        """The answer to the L4 escalation ``esc`` (``by="operator:<name>"``); with the
        ``executor``, a node holding an unmet goal of the task is replanned, never skipped."""
        kind = self.answer_for(esc.report.type, esc.node)
        if kind == AnswerKind.SKIP and self.rules.never_skip_goal_nodes and executor is not None \
                and holds_goal(executor, esc.node):
            kind = AnswerKind.REPLAN
        if kind not in esc.options:
            kind = AnswerKind.RETRY if AnswerKind.RETRY in esc.options else esc.options[0]
        self.answered += 1
        return HumanAnswer(kind, by=self.by)

    def answer_for(self, error_type: str, node: str) -> str:
        """The answer by the rules alone: the type's own, else ``default`` for the first
        ``retries_per_node`` escalations at ``node`` and ``then`` after (counted here)."""
        own = dict(self.rules.by_type).get(error_type)
        if own is not None:
            return own
        n = self.retried.get(node, 0)
        if n < self.rules.retries_per_node:
            self.retried[node] = n + 1
            return self.rules.default
        return self.rules.then


def _carries(s: EdgeScore, handler: str, emc_handler: str) -> bool:
    """Whether the edge of ``s`` carries out ``handler`` (``emc``: the error matrix's)."""
    if handler in ("cheapest", "value"):
        return True
    if handler != "emc":
        return s.handler == handler
    return s.handler == emc_handler or (s.handler == Handler.RETRY and emc_handler in RETRY_FAMILY)


_GOAL = re.compile(r"^(\w+)\((?:[^(),]*\.)?(-?\d+)(?:, (?:[^(),]*\.)?(-?\d+))?\)$")


def unmet_goals(unmet: list[str]) -> tuple[set[tuple[str, int, int | None]], set[str]]:
    """The conditions and action names of a goal report's ``unmet`` lines.

    >>> conds, actions = unmet_goals(["ON(tv.1)", "HOLDS_RH(character.65, cup.7)",
    ...                               "action LOOKAT or WATCH"])
    >>> sorted(conds, key=str), sorted(actions)
    ([('HOLDS_RH', 65, 7), ('ON', 1, None)], ['LOOKAT', 'WATCH'])
    """
    conds: set[tuple[str, int, int | None]] = set()
    actions: set[str] = set()
    for line in unmet:
        if line.startswith("action "):
            actions.update(a.strip().upper() for a in line[len("action "):].split(" or "))
        elif (m := _GOAL.match(line)) is not None:
            conds.add((m[1], int(m[2]), int(m[3]) if m[3] is not None else None))
    return conds, actions


def holds_goal(executor: Any, node_id: str) -> bool:
    """Whether node ``node_id``'s expected outcome (``o_hat``) holds a goal of the task that
    is unmet now, or its action is an unmet action goal (the environment's goal report)."""
    if not node_id or not executor.graph.has_node(node_id):
        return False
    node = executor.graph.node(node_id)
    conds, actions = unmet_goals(list(executor.goal_report().unmet))
    if node.action is not None and node.action.name in actions:
        return True
    return any(not c.negate and (c.relation, c.from_id, c.to_id) in conds for c in node.o_hat)


# -- reading operator files ------------------------------------------------------------------
_CACHE: dict[tuple[str, int], OperatorRules] = {}


def packaged_operators() -> list[str]:
    """The names of the shipped operators (``hecg/data/operators/*.toml``)."""
    folder = resources.files("hecg") / "data" / "operators"
    if not folder.is_dir():
        return []
    return sorted(p.name.removesuffix(".toml") for p in folder.iterdir()
                  if p.name.endswith(".toml"))


def operator_path(spec: str | os.PathLike[str]) -> Path:
    """The file of ``spec``: a shipped operator's name or a TOML file's path."""
    text = str(spec)
    names = packaged_operators()
    if text in names:
        return Path(str(resources.files("hecg") / "data" / "operators" / f"{text}.toml"))
    if text.endswith(".toml") or os.sep in text or "/" in text:
        path = Path(text)
        if not path.exists():
            raise ConfigError(f"operator file {text}: no such file")
        return path
    raise ConfigError(f"unknown operator {text!r}: choose {', '.join(names) or '(none shipped)'} "
                      f"or a .toml file")


def load_rules(spec: str | os.PathLike[str]) -> OperatorRules:
    """The rules of ``spec`` (cached per file and modification time); every way a file can
    be wrong is a one-line :class:`ConfigError` naming the file and the key."""
    from hecg.io import safeio

    path = operator_path(spec)
    try:
        key = (str(path.resolve()), path.stat().st_mtime_ns)
    except OSError as exc:
        raise ConfigError(f"operator file {path}: cannot read it ({exc.strerror})") from None
    if key not in _CACHE:
        text = safeio.read_text(path, kind="profile", error=ConfigError,
                                what=f"operator file {path}")
        data = safeio.loads_toml(text, error=ConfigError, what=f"operator file {path}")
        _CACHE[key] = parse_rules(data, str(path), path.stem)
    return _CACHE[key]


def parse_rules(data: dict[str, Any], where: str, name: str) -> OperatorRules:
    """Check an operator file's content and build its rules (see the module notes)."""

    def bad(key: str, why: str) -> ConfigError:
        return ConfigError(f"operator file {where}: key {quote(key)}: {why}")

    _known(data, SECTIONS, "", bad)
    head = data.get("operator", {})
    if not isinstance(head, dict):
        raise bad("operator", "must be a table")
    _known(head, OPERATOR_KEYS, "operator.", bad)
    description = _text(head.get("description", ""), "operator.description", bad)
    fragile = None
    if "fragile" in head:
        fragile = tuple(_names(head["fragile"], "operator.fragile", bad))
    rules_in = data.get("prefer", [])
    if not isinstance(rules_in, list) or not all(isinstance(r, dict) for r in rules_in):
        raise bad("prefer", "must be an array of tables ([[prefer]])")
    rules = tuple(_rule(r, f"prefer[{i}]", bad) for i, r in enumerate(rules_in, 1))
    esc = data.get("escalation", {})
    if not isinstance(esc, dict):
        raise bad("escalation", "must be a table")
    _known(esc, ESCALATION_KEYS + TYPES, "escalation.", bad)
    by_type = tuple((t, _answer(esc[t], f"escalation.{t}", bad)) for t in TYPES if t in esc)
    return OperatorRules(
        name=name, source=where, description=description, fragile=fragile, rules=rules,
        by_type=by_type,
        default=_answer(esc.get("default", AnswerKind.RETRY), "escalation.default", bad),
        then=_answer(esc.get("then", AnswerKind.SKIP), "escalation.then", bad),
        retries_per_node=_count(esc.get("retries_per_node", 1), "escalation.retries_per_node",
                                bad),
        never_skip_goal_nodes=_flag(esc.get("never_skip_goal_nodes", True),
                                    "escalation.never_skip_goal_nodes", bad))


def _rule(d: dict[str, Any], where: str, bad) -> PreferRule:
    _known(d, RULE_KEYS, f"{where}.", bad)
    if "prefer" not in d:
        raise bad(f"{where}.prefer", "is required (an ordered list of handlers)")
    types = _names(d.get("when_type", "*"), f"{where}.when_type", bad)
    types = [] if types == ["*"] else types
    for t in types:
        if t not in TYPES:
            raise bad(f"{where}.when_type", f"unknown error type {quote(t)}{_hint(t, TYPES)}")
    prefer = _names(d["prefer"], f"{where}.prefer", bad)
    if not prefer:
        raise bad(f"{where}.prefer", "names no handler")
    for h in prefer:
        if h not in HANDLERS:
            raise bad(f"{where}.prefer", f"unknown handler {quote(h)}; choose from {', '.join(HANDLERS)}")
    fragile = d.get("when_fragile")
    return PreferRule(
        types=tuple(types),
        actions=tuple(a.upper() for a in _names(d.get("when_action", []),
                                                f"{where}.when_action", bad)),
        failures_at_least=_count(d.get("when_failures_at_least", 1),
                                 f"{where}.when_failures_at_least", bad),
        fragile=None if fragile is None else _flag(fragile, f"{where}.when_fragile", bad),
        prefer=tuple(prefer),
        avoid_failed=_flag(d.get("avoid_failed", False), f"{where}.avoid_failed", bad))


def _known(d: dict[str, Any], keys: tuple[str, ...], prefix: str, bad) -> None:
    for k in d:
        if k not in keys:
            raise bad(f"{prefix}{k}", f"unknown key{_hint(k, keys)}")


def _hint(word: str, choices: tuple[str, ...]) -> str:
    close = difflib.get_close_matches(word, choices, n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def quote(v: Any) -> str:
    """A value as an error line quotes it (at most 60 characters).

    >>> quote("x" * 100)[-5:], quote(["a"])
    ('xx...', "['a']")
    """
    from hecg.io.safeio import quote as cut

    return cut(v)


def _names(v: Any, key: str, bad) -> list[str]:
    v = [v] if isinstance(v, str) else v
    if not isinstance(v, list) or not all(isinstance(x, str) and x for x in v):
        raise bad(key, f"must be a name or a list of names, got {quote(v)}")
    return list(v)


def _text(v: Any, key: str, bad) -> str:
    if not isinstance(v, str):
        raise bad(key, f"must be a string, got {quote(v)}")
    return v


def _flag(v: Any, key: str, bad) -> bool:
    if not isinstance(v, bool):
        raise bad(key, f"must be true or false, got {quote(v)}")
    return v


def _count(v: Any, key: str, bad) -> int:
    if not isinstance(v, int) or isinstance(v, bool) or v < 0:
        raise bad(key, f"must be a whole number at least 0, got {quote(v)}")
    return v


def _answer(v: Any, key: str, bad) -> str:
    if v not in ANSWERS:
        raise bad(key, f"unknown answer {quote(v)}; choose from {', '.join(ANSWERS)}")
    return str(v)


__all__ = ["Operator", "OperatorRules", "PreferRule", "load_rules", "parse_rules",
           "packaged_operators", "operator_path", "holds_goal", "unmet_goals", "HANDLERS",
           "TYPES", "ANSWERS"]
