"""What every workbench view shows, as plain rows and strings.

The Textual app and the notebook widgets both render a step from these functions (through
the frames of :mod:`workbench.driver`), so the numbers they show are the same by
construction. Nothing here imports a UI toolkit.

Every number goes through :func:`hecg.cli.formatting.num` (three decimals, ``inf`` / ``-inf`` /
``nan`` spelled out, ``-`` for nothing), the format ``hecg run`` prints too; the event log's
line is :func:`hecg.cli.formatting.step_line` and the EMC panel's guard
:func:`hecg.cli.formatting.verdict` (the policy's own guard).

Examples
--------
>>> from hecg.core.events import StepEvent
>>> from hecg.core.policy import EdgeScore
>>> ev = StepEvent(0, "action", "n0", "[WALK] <kitchen> (1)", e=1.0, eps=0.1, eps_max=1.0,
...                scores=[EdgeScore("n0>n0:corr/retry", "corr", "n0", "retry", True,
...                                  "eps < e <= eps_max", Q=1.0, C=0.2, logit=1.8, p=1.0)],
...                chosen="n0>n0:corr/retry")
>>> row = edge_rows(ev)[0]
>>> row.kind, row.target, row.p, row.chosen
('corr', 'n0', '1.000', True)
>>> emc_panel(ev).verdict
'eps < e <= eps_max'
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from hecg.cli.formatting import as_event, handler_gap, num, step_line, verdict
from hecg.core.events import StepEvent
from hecg.core.graph import HUMAN_NODE, REPLAN_NODE, PlanGraph
from hecg.core.params import PolicyParams
from hecg.core.policy import probabilities
from hecg.exceptions import HECGError
from hecg.io.jsonvalues import float_or_none
from hecg.research.graph_draw import statuses_of
from hecg.vocab import EdgeKind, StepKind

#: glyph of each edge kind (told apart without colour too)
EDGE_GLYPH = {EdgeKind.MAIN: "→", EdgeKind.OPT: "⇢", EdgeKind.CORR: "↺", EdgeKind.FB: "⇑"}
#: colour name of each edge kind (Rich / CSS colour names)
EDGE_COLOUR = {EdgeKind.MAIN: "green", EdgeKind.OPT: "cyan", EdgeKind.CORR: "yellow",
               EdgeKind.FB: "magenta"}
#: glyph of each node status in the plan graph panel
STATUS_GLYPH = {"pending": "·", "current": "▶", "ok": "✓", "failed": "✗", "retried": "↺",
                "recovered": "+", "skipped": "»", "awaiting": "?"}

EDGE_COLUMNS = ("", "kind", "target", "handler", "Q", "C", "R", "Phi", "logit", "p", "guard")
#: the edge table of a method without softmax terms (a peer's rule): each edge's reason
RULE_COLUMNS = ("", "kind", "target", "handler", "reason")
#: the two probability columns of an episode whose policy parameters are not the defaults
P_POLICY, P_DEFAULTS = "p (policy)", "p (defaults)"


# -- edge table -----------------------------------------------------------------------------
@dataclass(frozen=True)
class EdgeRow:
    """One outgoing edge of the decided node, as the edge table shows it."""

    key: str
    kind: str
    glyph: str
    colour: str
    target: str
    handler: str
    Q: str
    C: str
    R: str
    Phi: str
    logit: str
    p: str
    admissible: bool
    guard: str          # why it is admissible, or why it was guarded out
    chosen: bool
    p_default: str | None = None   # p under the default parameters (None: not compared)
    softmax: bool = True    # the method scored softmax terms (else a rule chose the edge)
    rule: str = ""          # the method's rule that chose the edge

    def cells(self) -> tuple[str, ...]:
        """The row's cells in :func:`edge_columns` order (first cell: the chosen mark)."""
        if not self.softmax:
            return ("*" if self.chosen else "", f"{self.glyph} {self.kind}", self.target,
                    self.handler or "-", self.guard)
        p = (self.p,) if self.p_default is None else (self.p, self.p_default)
        return ("*" if self.chosen else "", f"{self.glyph} {self.kind}", self.target,
                self.handler or "-", self.Q, self.C, self.R, self.Phi, self.logit, *p,
                ("" if self.admissible else "guarded: ") + self.guard)


def edge_columns(rows: list[EdgeRow]) -> tuple[str, ...]:
    """The edge table's headers: :data:`EDGE_COLUMNS`, or with ``p`` split into
    :data:`P_POLICY` and :data:`P_DEFAULTS` when the rows compare with the defaults.

    >>> edge_columns([])[-2:]
    ('p', 'guard')
    """
    if rows and not rows[0].softmax:
        return RULE_COLUMNS
    if not any(r.p_default is not None for r in rows):
        return EDGE_COLUMNS
    k = EDGE_COLUMNS.index("p")
    return EDGE_COLUMNS[:k] + (P_POLICY, P_DEFAULTS) + EDGE_COLUMNS[k + 1:]


def default_comparison(params: PolicyParams | None, variant: str) -> PolicyParams | None:
    """The parameters to show each edge's probability under beside the episode's: the
    defaults of ``variant`` (``PolicyParams().for_variant(variant)``) when ``params`` under
    that variant are not those; ``None`` (nothing to compare) when they are, when no
    parameters are known, and for ``no_transition`` (its p is a fixed priority, not a
    softmax).

    >>> default_comparison(PolicyParams(), "full") is None
    True
    >>> default_comparison(PolicyParams(beta=5.0), "full").beta
    1.0
    >>> default_comparison(PolicyParams(beta=5.0), "no_cost") is None   # beta is 0 in both
    True
    """
    if params is None or variant == "no_transition":
        return None
    defaults = PolicyParams().for_variant(variant)
    return None if params.for_variant(variant) == defaults else defaults


def recorded_comparison(header: dict[str, Any]) -> PolicyParams | None:
    """:func:`default_comparison` of a session header's policy and variant (``None``
    where the header holds no readable policy).

    >>> recorded_comparison({"variant": "full", "policy": {"beta": 5.0}}).beta
    1.0
    >>> recorded_comparison({"variant": "full"}) is None
    True
    """
    policy, variant = header.get("policy"), header.get("variant", "full")
    if not isinstance(policy, dict) or not isinstance(variant, str):
        return None
    try:
        return default_comparison(PolicyParams.from_json(policy), variant)
    except HECGError:
        return None


def edge_rows(ev: StepEvent | dict[str, Any],
              defaults: PolicyParams | None = None, taken: str | None = None) -> list[EdgeRow]:
    """The edge table of a decision: every scored edge, admissible ones first by p.

    ``defaults``: parameters to compare with (:func:`default_comparison`); each row's
    ``p_default`` is then its probability under them (:func:`hecg.core.policy.probabilities`).
    ``taken``: the edge a human override took instead of the policy's choice (the row
    marked chosen; ``None``: the policy's).
    """
    ev = as_event(ev)
    chosen = taken or ev.chosen
    softmax = has_softmax_terms(ev.scores)
    other = probabilities(ev.scores, defaults) if defaults is not None and softmax else {}
    scores = sorted(ev.scores, key=lambda s: (not s.admissible,
                                                -(float_or_none(s.p) or 0.0), s.key))
    return [EdgeRow(s.key, s.kind, EDGE_GLYPH.get(s.kind, "?"), EDGE_COLOUR.get(s.kind, "white"),
                    s.target, s.handler, num(s.Q), num(s.C), num(s.R), num(s.Phi), num(s.logit),
                    num(s.p), bool(s.admissible), s.guard, s.key == chosen,
                    num(other[s.key]) if other else None, softmax, ev.rule)
            for s in scores]


def overridden(events: list[StepEvent], decided: StepEvent | None) -> str | None:
    """The edge a human override took after the decision ``decided`` (the last of
    ``events`` with scores), or ``None`` when the policy's choice stood."""
    for ev in reversed(events):
        if ev is decided:
            return None
        if ev.kind == StepKind.OVERRIDE and ev.chosen:
            return ev.chosen
    return None


def fork_note(parent_step: int, path: object) -> str:
    """What a front end says of a fork: the parent's steps it kept and the step it goes on
    from, which is the ``step`` of its header's ``parent``.

    >>> print(fork_note(13, "sessions/x.jsonl"))
    forked at step 13 (steps 0..12 of the parent kept): sessions/x.jsonl
    """
    return f"forked at step {parent_step} (steps 0..{parent_step - 1} of the parent kept): {path}"


def has_softmax_terms(scores: list) -> bool:
    """Whether a decision's edge scores carry the softmax's terms: some edge has a finite
    logit (a rule-based method, a peer, leaves every logit at ``-inf``).

    >>> from hecg.core.policy import EdgeScore
    >>> has_softmax_terms([EdgeScore("a", "main", "n1", "", True, "chosen", p=1.0)])
    False
    >>> has_softmax_terms([EdgeScore("a", "main", "n1", "", True, "e <= eps", logit=2.0)])
    True
    """
    for s in scores:
        x = float_or_none(s.logit)
        if x is not None and math.isfinite(x):
            return True
    return False


def override_choices(graph: PlanGraph, node_id: str | None) -> list[tuple[str, str]]:
    """``(edge key, label)`` of the outgoing edges a human may take instead."""
    if node_id is None or not graph.has_node(node_id):
        return []
    return [(e.key, f"{EDGE_GLYPH.get(e.kind, '?')} {e.kind}/{e.handler or '-'} -> {e.target}")
            for e in graph.out_edges(node_id)]


# -- EMC panel ------------------------------------------------------------------------------
@dataclass(frozen=True)
class EmcFields:
    """The error matrix's class of a step, and the error against its thresholds."""

    type: str
    source: str
    severity: str
    level: str
    handler: str
    category: str
    e: str
    eps: str
    eps_max: str
    verdict: str        # "e <= eps", "eps < e <= eps_max" or "e > eps_max"
    injected: str
    belief: str = ""    # the three most likely types, "Timeout 0.90 · CollisionDetected 0.10"
    #                     (as the report states them: its type at its calibrated confidence)
    belief_rows: tuple[tuple[str, str], ...] = ()   # the same as (type, probability) pairs
    taken: str = ""     # the edge taken where it carries out another handler, and why
    explanation: str = ""   # a recovery method's explanation of the failure (``reflect``)
    rule: str = ""          # the recovery method's rule that chose the edge

    def lines(self) -> list[tuple[str, str]]:
        belief = [("belief", self.belief)] if self.belief else []
        explained = [("why", self.explanation)] if self.explanation else []
        return [("type", self.type), *explained, *belief, ("source", self.source),
                ("severity", self.severity),
                ("level", self.level), ("handler", self.handler),
                *([("taken", self.taken)] if self.taken else []), ("category", self.category),
                ("e", f"{self.e}  (eps {self.eps}, eps_max {self.eps_max})"),
                ("guard", self.verdict), ("injected", self.injected)]


def belief_text(belief: dict[str, float], n: int = 3) -> str:
    """The ``n`` most likely types of an EMC belief with their probabilities (``""``: none).

    >>> belief_text({"Timeout": 0.38, "CollisionDetected": 0.62})
    'CollisionDetected 0.62 · Timeout 0.38'
    >>> belief_text({})
    ''
    """
    return " · ".join(f"{t} {p}" for t, p in belief_rows(belief, n))


def belief_rows(belief: dict[str, float], n: int = 3) -> tuple[tuple[str, str], ...]:
    """``(type, probability)`` of the ``n`` most likely types of an EMC belief.

    >>> belief_rows({"Timeout": 0.9, "CollisionDetected": 0.1}, 1)
    (('Timeout', '0.90'),)
    """
    top = sorted(belief.items(), key=lambda kv: -kv[1])[:n]
    return tuple((t, f"{p:.2f}") for t, p in top)


def emc_panel(ev: StepEvent | dict[str, Any]) -> EmcFields:
    ev = as_event(ev)
    r = ev.report
    if ev.kind != StepKind.ACTION and ev.escalation is not None:
        r = ev.escalation.report
    gap = handler_gap(ev) if ev.kind == StepKind.ACTION else None
    taken = f"{gap[1]} ({r.handler} {gap[0]})" if gap else ""
    stated = r.stated_belief()     # the report's type at its calibrated confidence
    return EmcFields(r.type, r.source, r.severity, r.level, r.handler, r.category, num(ev.e),
                     num(ev.eps), num(ev.eps_max),
                     verdict(ev.e, ev.eps, ev.eps_max) if ev.kind == StepKind.ACTION else "-",
                     ev.injected or "-", belief_text(stated), belief_rows(stated), taken,
                     str((ev.explanation or {}).get("text", "")), ev.rule)


# -- retrieval panel ------------------------------------------------------------------------
@dataclass(frozen=True)
class RetrievalItem:
    """One retrieved experience subgraph."""

    rank: int
    score: str
    semantic: str
    structural: str
    reason: str
    recovery: str
    task: str
    nodes: list[str] = field(default_factory=list)
    edges: list[str] = field(default_factory=list)

    @property
    def title(self) -> str:
        return f"#{self.rank} score {self.score}  {self.recovery}"


def _node_label(n: Any) -> str:
    if not isinstance(n, dict):
        return str(n)
    extra = [str(n[k]) for k in ("type", "action", "error", "handler") if n.get(k)]
    return f"{n.get('id', '?')}" + (f" ({', '.join(extra)})" if extra else "")


def retrieval_items(ev: StepEvent | dict[str, Any]) -> list[RetrievalItem]:
    """The top-k subgraphs retrieved at a failure, best first, with nodes and edges."""
    ev = as_event(ev)
    out = []
    for i, r in enumerate(ev.retrieved, start=1):
        rec = r.get("recovery") or {}
        recovery = (f"{rec.get('kind', '?')}/{rec.get('handler', '?')} worked "
                    f"{num(rec.get('success_rate'))} of n={rec.get('n', 0)}") if rec else "-"
        edges = [f"{e.get('source')} -{e.get('type', e.get('kind', '?'))}-> {e.get('target')}"
                 if isinstance(e, dict) else str(e) for e in r.get("edges", [])]
        out.append(RetrievalItem(i, num(r.get("score")), num(r.get("semantic")),
                                 num(r.get("structural")), str(r.get("reason", "")), recovery,
                                 str(r.get("task", "")),
                                 [_node_label(n) for n in r.get("nodes", [])], edges))
    return out


# -- world-state diff -----------------------------------------------------------------------
def object_names(env) -> dict[int, str]:
    """``{object id: class name}`` of an environment's scene (for :func:`world_diff`)."""
    try:
        return {o.id: o.class_name for o in env.objects()}
    except (AttributeError, TypeError):
        return {}


def _cond(c: dict[str, Any], name_of) -> str:
    def obj(i):
        name = name_of(i) if name_of is not None else None
        return f"{name}.{i}" if name else str(i)

    if c.get("to_id") is None:          # a state of one object (ON, OPEN, ...)
        return f"{c.get('relation', '?')}({obj(c.get('from_id'))})"
    return f"{c.get('relation', '?')}({obj(c.get('from_id'))}, {obj(c.get('to_id'))})"


def world_diff(ev: StepEvent | dict[str, Any], name_of=None) -> list[str]:
    """The last step's world-state change: ``+ REL(a, b)`` added, ``- REL(a, b)`` removed.

    ``name_of(id)`` gives an object's class name (e.g. ``object_names(env).get``), if known.

    >>> ev = StepEvent(0, "action", "n0", observation={"diff": {
    ...     "added": [{"relation": "INSIDE", "from_id": 65, "to_id": 201}], "removed": []}})
    >>> world_diff(ev)
    ['+ INSIDE(65, 201)']
    >>> world_diff(StepEvent(0, "action", "n0", observation={"diff": {"added": [
    ...     {"relation": "ON", "from_id": 7, "to_id": None}], "removed": []}}), {7: "tv"}.get)
    ['+ ON(tv.7)']
    """
    ev = as_event(ev)
    obs = ev.observation or {}
    diff = obs.get("diff")
    if ev.kind != StepKind.ACTION:
        return []
    if diff is None:
        return ["(no state reading: sensors gave nothing)"] if obs else []
    lines = [f"+ {_cond(c, name_of)}" for c in diff.get("added", [])]
    lines += [f"- {_cond(c, name_of)}" for c in diff.get("removed", [])]
    for s in diff.get("states", []) if isinstance(diff.get("states"), list) else []:
        lines.append(f"~ {s}")
    return lines or ["(no change)"]


# -- goal progress --------------------------------------------------------------------------
@dataclass(frozen=True)
class GoalProgress:
    met: int
    total: int
    ratio: str
    success: bool
    unmet: list[str]

    @property
    def text(self) -> str:
        return (f"goals {self.met}/{self.total} ({self.ratio})"
                + (" reached" if self.success else ""))


def goal_progress(report: Any) -> GoalProgress:
    """Goal progress from a goal report (its object or its JSON)."""
    d = report.to_json() if hasattr(report, "to_json") else dict(report or {})
    met = sum(int(d.get(f"{k}_met", 0)) for k in ("node", "edge", "action"))
    total = sum(int(d.get(f"{k}_total", 0)) for k in ("node", "edge", "action"))
    return GoalProgress(met, total, num(d.get("ratio", met / total if total else 1.0)),
                        bool(d.get("success", False)), list(d.get("unmet", [])))


# -- plan graph -----------------------------------------------------------------------------
@dataclass(frozen=True)
class NodeRow:
    """One node of the plan graph panel."""

    id: str
    label: str
    status: str
    glyph: str
    origin: str         # plan | correction | replan | framework
    current: bool
    replanned: bool
    out_edges: list[str]

    def text(self) -> str:
        mark = "R " if self.replanned else ""
        return f"{self.glyph} {mark}{self.id:<14} {self.label}"


def node_statuses(events: list[StepEvent]) -> dict[str, str]:
    """The status of each plan node after ``events``: :func:`hecg.research.graph_draw.statuses_of`
    (the drawing's statuses), without its mark of the current or awaited node (the driver
    says where the executor is: :func:`node_rows`) and of the replan and human nodes.

    ``ok`` (succeeded at once), ``recovered`` (succeeded after failing), ``failed`` (failed
    once, last try), ``retried`` (failed more than once), ``skipped`` (by a human answer).
    """
    status = statuses_of([_status_fields(ev) for ev in events])
    return {n: s for n, s in status.items() if n not in (REPLAN_NODE, HUMAN_NODE)}


def _status_fields(ev: StepEvent) -> dict[str, Any]:
    """What :func:`~hecg.research.graph_draw.statuses_of` reads of a step, but where it went next."""
    return {"kind": ev.kind, "node": ev.node, "e": ev.e, "eps": ev.eps,
            "new_nodes": ev.new_nodes,
            "escalation": {"node": ev.escalation.node} if ev.escalation else None,
            "answer": {"kind": ev.answer.kind} if ev.answer else None}


def node_rows(graph: PlanGraph, events: list[StepEvent], current: str | None,
              awaiting: bool = False) -> list[NodeRow]:
    """The plan graph panel: the main path first, then every other node, with statuses.

    Edge kinds of each node's outgoing edges are shown by glyph (:data:`EDGE_GLYPH`).
    """
    status = node_statuses(events)
    rows = []
    for nid, label, origin, outs in graph.derived(("node_rows", graph.root),
                                                  lambda: _node_lines(graph)):
        st = status.get(nid, "pending")
        if nid == current:
            st = "awaiting" if awaiting else "current"
        rows.append(NodeRow(nid, label, st, STATUS_GLYPH.get(st, "?"), origin, nid == current,
                            origin == "replan", list(outs)))
    return rows


def _node_lines(graph: PlanGraph) -> tuple[tuple[str, str, str, tuple[str, ...]], ...]:
    """What :func:`node_rows` shows of each node that the graph alone decides, in order:
    its id, label, origin and out-edges (made once until the graph changes)."""
    order = [n.id for n in graph.main_path()]
    seen = set(order)
    order += [n.id for n in graph.nodes() if n.id not in seen]
    lines = []
    for nid in order:
        n = graph.node(nid)
        label = n.action.script() if n.action is not None else n.subtask
        outs = tuple(f"{EDGE_GLYPH.get(e.kind, '?')}{e.target}" for e in graph.out_edges(nid))
        lines.append((nid, label, n.origin, outs))
    return tuple(lines)


# -- escalation -----------------------------------------------------------------------------
def escalation_lines(ev: StepEvent | dict[str, Any],
                     retrieved: list[dict[str, Any]] | None = None) -> dict[str, list[str]]:
    """Why an L4 escalation happened: reason, EMC report, failure history, retrieved cases.

    ``retrieved``: what retrieval returned at the last failure (the escalation step itself
    retrieves nothing).
    """
    ev = as_event(ev)
    esc = ev.escalation
    if esc is None:
        return {"reason": [], "emc": [], "history": [], "retrieved": [], "options": []}
    r = esc.report
    emc = [f"{r.type} / {r.source} / {r.severity} -> {r.level} ({r.handler})",
           f"e={num(r.e)}, failures at node {r.failures_at_node}"]
    hist = [f"step {h.get('step')}: {h.get('node')} {h.get('action')} -> {h.get('type')} "
            f"({h.get('level')}) {h.get('message') or ''}".rstrip() for h in esc.history]
    return {"reason": [esc.reason, f"node {esc.node}: {esc.action or '-'}"], "emc": emc,
            "history": hist,
            "retrieved": [f"{it.title}: {it.reason}" for it in
                          retrieval_items(StepEvent(0, StepKind.ACTION, "",
                                                   retrieved=retrieved or []))],
            "options": list(esc.options)}


__all__ = ["num", "as_event", "EdgeRow", "edge_rows", "override_choices", "EmcFields",
           "emc_panel", "belief_text", "verdict", "RetrievalItem", "retrieval_items", "world_diff",
           "GoalProgress", "goal_progress", "object_names", "NodeRow", "node_rows", "node_statuses",
           "step_line", "escalation_lines", "EDGE_GLYPH", "EDGE_COLOUR", "STATUS_GLYPH",
           "EDGE_COLUMNS", "P_POLICY", "P_DEFAULTS", "edge_columns", "default_comparison",
           "recorded_comparison"]
