"""The plan graph of paper section 3.2.

A :class:`PlanGraph` holds nodes ``v_i = <t_i, a_i, o_hat_i, eps_i, eps_max_i, C_i, n_i>`` and
typed edges ``(v_i, k, v_j)`` with ``k`` in ``main | opt | corr | fb`` on a networkx
``MultiDiGraph``. The successors ``n_i`` are the graph's out-edges.

Besides action nodes there are two control nodes: ``fb.replan`` (task-level replanning, L3)
and ``fb.human`` (a human in the loop, L4). They carry no action.

Examples
--------
>>> from hecg.core.environment import Action
>>> g = PlanGraph()
>>> _ = g.add_node(Node("n0", Action("WALK", (("kitchen", 205),)), subtask="walk kitchen"))
>>> _ = g.add_node(Node("n1", Action("SWITCHON", (("stove", 311),)), terminal=True))
>>> g.add_edge("n0", "n1", MAIN)
'n0>n1:main'
>>> validate(g)
[]
>>> [e.kind for e in g.out_edges("n0")]
['main']
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import networkx as nx

from hecg.core.environment import Action, Condition
from hecg.exceptions import PlanError, PlanValidationError
from hecg.io import safeio
from hecg.io.records import check as check_fields
from hecg.io.records import short
from hecg.vocab import EdgeKind

MAIN, OPT, CORR, FB = EdgeKind.MAIN, EdgeKind.OPT, EdgeKind.CORR, EdgeKind.FB
EDGE_KINDS = tuple(EdgeKind)
_KIND_ORDER = {k: i for i, k in enumerate(EDGE_KINDS)}

ACTION, REPLAN, HUMAN = "action", "replan", "human"
NODE_KINDS = (ACTION, REPLAN, HUMAN)
REPLAN_NODE, HUMAN_NODE = "fb.replan", "fb.human"
PARSE_ERROR = "PARSE_ERROR"  # the action of a node standing for a plan that could not be read

DEFAULT_EPS = 0.1
DEFAULT_EPS_MAX = 1.0

GRAPH_FORMAT = "hecg-plan-graph"
GRAPH_VERSION = 1

#: the fields of a node, an edge, an action and a condition in a plan graph file, and their
#: kinds (:mod:`hecg.io.records`)
NODE_FIELDS = {"id": "str", "action": "dict?", "subtask": "str", "o_hat": "list[dict]",
               "eps": "float", "eps_max": "float", "rules": "list[str]", "kind": "str",
               "terminal": "bool", "origin": "str", "corrects": "str?", "index": "int?",
               "parse_error": "str?"}
EDGE_FIELDS = {"source": "str", "target": "str", "kind": "str", "handler": "str",
               "cost": "num?", "substitute": "list[list[int]]"}
ACTION_FIELDS = {"name": "str", "args": "list[list]"}
CONDITION_FIELDS = {"relation": "str", "from_id": "int", "to_id": "int?", "negate": "bool"}


@dataclass
class Node:
    """A plan node.

    Parameters
    ----------
    id : unique name in the graph.
    action : the primitive ``a_i`` (``None`` for the control nodes).
    subtask : ``t_i``, the subtask name; its objects are the action's arguments.
    o_hat : expected outcome, a list of checkable post-conditions.
    eps, eps_max : local and maximum tolerable error.
    rules : ``C_i``, the local correction rules (handler names) this node allows.
    kind : ``action``, ``replan`` or ``human``.
    terminal : the task is done once this node succeeds.
    origin : ``plan``, ``correction``, ``alternative`` or ``replan`` (where the node came from).
    corrects : for correction nodes, the node they return to.
    """

    id: str
    action: Action | None = None
    subtask: str = ""
    o_hat: list[Condition] = field(default_factory=list)
    eps: float = DEFAULT_EPS
    eps_max: float = DEFAULT_EPS_MAX
    rules: tuple[str, ...] = ()
    kind: str = ACTION
    terminal: bool = False
    origin: str = "plan"
    corrects: str | None = None
    index: int | None = None
    parse_error: str | None = None

    @property
    def objects(self) -> tuple[tuple[str, int], ...]:
        return self.action.args if self.action else ()

    def label(self) -> str:
        return self.action.script() if self.action else self.kind.upper()

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {"id": self.id, "kind": self.kind, "subtask": self.subtask,
                             "eps": self.eps, "eps_max": self.eps_max, "origin": self.origin}
        if self.action is not None:
            d["action"] = self.action.to_json()
        if self.o_hat:
            d["o_hat"] = [c.to_json() for c in self.o_hat]
        if self.rules:
            d["rules"] = list(self.rules)
        if self.terminal:
            d["terminal"] = True
        if self.corrects:
            d["corrects"] = self.corrects
        if self.index is not None:
            d["index"] = self.index
        if self.parse_error is not None:
            d["parse_error"] = self.parse_error
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any], where: str = "plan graph") -> Node:
        """A node from its JSON; a field of the wrong kind is a :class:`PlanError`."""
        if not isinstance(d, dict):
            raise PlanError(f"{where}: bad node: not a JSON object")
        name = f"{where}: bad node {short(str(d.get('id')))!r}"
        try:
            check_fields(d, NODE_FIELDS, where=name, error=PlanError, required=("id",),
                         what="node")
            action = d.get("action")
            if action:
                check_fields(action, ACTION_FIELDS, where=name, error=PlanError,
                             required=("name",), what="action", prefix="action.")
                if not all(len(a) == 2 for a in action.get("args", [])):
                    raise PlanError(f"{name}: field 'action.args' must hold "
                                    "[object, id] pairs")
            for c in d.get("o_hat", []):
                check_fields(c, CONDITION_FIELDS, where=name, error=PlanError,
                             required=("relation", "from_id"), what="condition",
                             prefix="o_hat[].")
            return cls(
                id=d["id"],
                action=Action.from_json(action) if action else None,
                subtask=d.get("subtask", ""),
                o_hat=[Condition.from_json(c) for c in d.get("o_hat", [])],
                eps=float(d.get("eps", DEFAULT_EPS)),
                eps_max=float(d.get("eps_max", DEFAULT_EPS_MAX)),
                rules=tuple(d.get("rules", ())),
                kind=d.get("kind", ACTION),
                terminal=d.get("terminal", False),
                origin=d.get("origin", "plan"),
                corrects=d.get("corrects"),
                index=d.get("index"),
                parse_error=d.get("parse_error"),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise PlanError(f"{name}: {short(str(exc), 200)}") from None


@dataclass(frozen=True)
class Edge:
    """A typed transition ``(source, kind, target)``.

    ``handler`` names the correction it performs (``retry``, ``reposition``, ``refind``,
    ``reroute``, ``alternative``, ``replan``, ``human``...); ``substitute`` maps object ids
    for an alternative-object edge (the rest of the plan uses the other instance).
    """

    source: str
    target: str
    kind: str
    handler: str = ""
    cost: float | None = None
    substitute: tuple[tuple[int, int], ...] = ()

    @cached_property
    def key(self) -> str:
        return edge_key(self.source, self.target, self.kind, self.handler)

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {"source": self.source, "target": self.target, "kind": self.kind}
        if self.handler:
            d["handler"] = self.handler
        if self.cost is not None:
            d["cost"] = self.cost
        if self.substitute:
            d["substitute"] = [list(p) for p in self.substitute]
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any], where: str = "plan graph") -> Edge:
        """An edge from its JSON; a field of the wrong kind is a :class:`PlanError`."""
        if not isinstance(d, dict):
            raise PlanError(f"{where}: bad edge: not a JSON object")
        name = (f"{where}: bad edge {short(str(d.get('source')), 40)!r} -> "
                f"{short(str(d.get('target')), 40)!r}")
        check_fields(d, EDGE_FIELDS, where=name, error=PlanError, what="edge",
                     required=("source", "target", "kind"))
        if not all(len(p) == 2 for p in d.get("substitute", [])):
            raise PlanError(f"{name}: field 'substitute' must hold [from, to] pairs")
        return cls(d["source"], d["target"], d["kind"], d.get("handler", ""), d.get("cost"),
                   tuple((a, b) for a, b in d.get("substitute", [])))


def _copy_nx(g: nx.MultiDiGraph) -> nx.MultiDiGraph:
    """A copy of a plan graph's networkx graph, dict order included, with its own nodes."""
    h = nx.MultiDiGraph()
    h.graph.update(g.graph)
    h._node.update((k, {a: (_copy_node(v) if a == "node" else v) for a, v in d.items()})
                   for k, d in g._node.items())
    succ = {u: {v: {k: dict(d) for k, d in kd.items()} for v, kd in nbrs.items()}
            for u, nbrs in g._succ.items()}
    h._succ.update(succ)    # the same key dicts under _succ[u][v] and _pred[v][u]
    h._pred.update((v, {u: succ[u][v] for u in preds}) for v, preds in g._pred.items())
    return h


def _copy_node(node: Node) -> Node:
    """A copy of a node with its own ``o_hat`` list (what ``replace`` makes, quicker)."""
    other = object.__new__(Node)
    other.__dict__.update(node.__dict__)
    other.o_hat = list(node.o_hat)
    return other


def edge_key(source: str, target: str, kind: str, handler: str = "") -> str:
    """The unique key of an edge: ``source>target:kind[/handler]``."""
    return f"{source}>{target}:{kind}" + (f"/{handler}" if handler else "")


class PlanGraph:
    """Nodes and typed edges on a ``networkx.MultiDiGraph`` (edge key = :func:`edge_key`)."""

    def __init__(self, task: str = "", root: str | None = None):
        self._g = nx.MultiDiGraph()
        self._shared = False                     # _g is another graph's (a clone's, unchanged)
        self.task = task
        self.root = root
        self._out: dict[str, list[Edge]] = {}    # node id -> its sorted out-edges
        self._derived: dict[str, Any] = {}       # name -> what a view made of the graph
        self._plan_size: int | None = None       # nodes of origin ``plan``

    @property
    def g(self) -> nx.MultiDiGraph:
        """The networkx graph; a :meth:`clone` makes its own copy on first use of this or on
        its first change (until then it reads the graph it was cloned from)."""
        if self._shared:
            self._g, self._shared = _copy_nx(self._g), False
        return self._g

    @g.setter
    def g(self, value: nx.MultiDiGraph) -> None:
        self._g, self._shared = value, False

    def _changed(self) -> None:
        """Forget what was derived from the nodes and edges (after any change)."""
        self._out.clear()
        self._derived.clear()
        self._plan_size = None

    # -- building ---------------------------------------------------------------------------
    def add_node(self, node: Node) -> Node:
        if node.id in self.g:
            raise PlanError(f"duplicate node id {node.id!r}")
        self.g.add_node(node.id, node=node)
        self._changed()
        if self.root is None and node.kind == ACTION:
            self.root = node.id
        return node

    def add_edge(self, source: str, target: str, kind: str, handler: str = "",
                 cost: float | None = None, substitute: tuple = ()) -> str:
        edge = Edge(source, target, kind, handler, cost, tuple(substitute))
        self.g.add_edge(source, target, key=edge.key, edge=edge)
        self._changed()
        return edge.key

    def remove_edge(self, key: str) -> None:
        e = self.edge(key)
        self.g.remove_edge(e.source, e.target, key=key)
        self._changed()

    def replace_node(self, node: Node) -> None:
        self.g.nodes[node.id]["node"] = node
        self._changed()

    # -- reading ----------------------------------------------------------------------------
    def node(self, node_id: str) -> Node:
        try:
            return self._g.nodes[node_id]["node"]
        except KeyError:
            raise PlanError(f"no node {node_id!r} in the plan graph") from None

    def has_node(self, node_id: str) -> bool:
        return node_id in self._g and "node" in self._g.nodes[node_id]

    def nodes(self) -> list[Node]:
        return [d["node"] for _, d in self._g.nodes(data=True) if "node" in d]

    def edges(self) -> list[Edge]:
        return [d["edge"] for _, _, d in self._g.edges(data=True)]

    def edge(self, key: str) -> Edge:
        for _, _, k, d in self._g.edges(keys=True, data=True):
            if k == key:
                return d["edge"]
        raise PlanError(f"no edge {key!r} in the plan graph")

    def out_edges(self, node_id: str) -> list[Edge]:
        """The outgoing edges ``n_i`` of a node, in a stable order (main, opt, corr, fb);
        sorted once until the graph changes."""
        es = self._out.get(node_id)
        if es is None:
            es = [d["edge"] for _, _, d in self._g.out_edges(node_id, data=True)]
            es.sort(key=lambda e: (_KIND_ORDER.get(e.kind, 9), e.handler, e.target))
            self._out[node_id] = es
        return list(es)

    def derived(self, name: Hashable, make: Callable[[], Any]) -> Any:
        """``make()``, made once and kept until the nodes or edges change: what a view
        derives from the graph alone (``make`` must read nothing else, and its result is
        shared: never changed in place).

        Examples
        --------
        >>> g = PlanGraph()
        >>> _ = g.add_node(Node("n0"))
        >>> g.derived("ids", lambda: tuple(n.id for n in g.nodes()))
        ('n0',)
        >>> _ = g.add_node(Node("n1"))
        >>> g.derived("ids", lambda: tuple(n.id for n in g.nodes()))
        ('n0', 'n1')
        """
        d = self._derived
        if name not in d:
            d[name] = make()
        return d[name]

    def main_successor(self, node_id: str) -> str | None:
        es = self._out.get(node_id)
        for e in es if es is not None else self.out_edges(node_id):
            if e.kind == MAIN:
                return e.target
        return None

    def plan_size(self) -> int:
        """How many nodes come from the plan (origin ``plan``), counted once per change."""
        if self._plan_size is None:
            self._plan_size = sum(1 for n in self.nodes() if n.origin == "plan")
        return self._plan_size

    def main_path(self) -> list[Node]:
        """The nominal path from the root along main edges."""
        out, seen, cur = [], set(), self.root
        while cur is not None and cur not in seen:
            seen.add(cur)
            n = self.node(cur)
            out.append(n)
            if n.terminal:
                break
            cur = self.main_successor(cur)
        return out

    def __len__(self) -> int:
        return self._g.number_of_nodes()

    def copy(self) -> PlanGraph:
        other = PlanGraph(self.task, self.root)
        for n in self.nodes():
            other.g.add_node(n.id, node=replace(n))
        for e in self.edges():
            other.g.add_edge(e.source, e.target, key=e.key, edge=e)
        return other

    def clone(self) -> PlanGraph:
        """An exact copy, node and edge order included (what :meth:`to_json` writes), that
        changes independently, copied on write: it reads this graph until its first change
        (or the first use of :attr:`g`), then copies it (its nodes, their ``o_hat`` lists
        too; the same immutable :class:`Edge` s). Keep this graph unchanged meanwhile
        (a template, as :func:`hecg.episodes.virtualhome_family.gold_graph` keeps)."""
        other = PlanGraph.__new__(PlanGraph)   # no graph of its own until it needs one
        other._g, other._shared = self._g, True
        other.task, other.root = self.task, self.root
        other._plan_size = self._plan_size
        other._out = dict(self._out)    # sorted lists, never changed in place
        other._derived = dict(self._derived)
        return other

    # -- io ---------------------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        return {"format": GRAPH_FORMAT, "version": GRAPH_VERSION, "task": self.task,
                "root": self.root, "nodes": [n.to_json() for n in self.nodes()],
                "edges": [e.to_json() for e in self.edges()]}

    @classmethod
    def from_json(cls, d: dict[str, Any], where: str = "plan graph") -> PlanGraph:
        """A plan graph from its JSON (``where`` names it in messages).

        Raises
        ------
        PlanError
            Not a plan graph, a newer version, or a node or an edge with a missing field or
            a field of the wrong kind (the message names the node or the edge and the field).
        """
        if not isinstance(d, dict) or d.get("format") != GRAPH_FORMAT:
            raise PlanError(f"{where}: not a plan graph (expected format {GRAPH_FORMAT!r})")
        version = d.get("version", 0)
        if not isinstance(version, int) or isinstance(version, bool):
            raise PlanError(f"{where}: plan graph version must be an integer, got "
                            f"{short(repr(version))}")
        if version > GRAPH_VERSION:
            shown = version if version < 10**6 else "(a huge number)"
            raise PlanError(f"{where}: plan graph version {shown} is newer than this hecg "
                            "reads")
        for key in ("nodes", "edges"):
            if not isinstance(d.get(key, []), list) or not all(
                    isinstance(x, dict) for x in d.get(key, [])):
                raise PlanError(f"{where}: plan graph {key!r} must be a list of objects")
        check_fields(d, {"task": "str", "root": "str?"}, where=where, error=PlanError,
                     what="plan graph")
        g = cls(d.get("task", ""), None)
        for nd in d.get("nodes", []):
            g.add_node(Node.from_json(nd, where))
        for ed in d.get("edges", []):
            e = Edge.from_json(ed, where)
            g.g.add_edge(e.source, e.target, key=e.key, edge=e)
        g.root = d.get("root", g.root)
        return g

    def dumps(self) -> str:
        return json.dumps(self.to_json(), indent=1)

    @classmethod
    def loads(cls, text: str | bytes, what: str = "plan graph") -> PlanGraph:
        """A plan graph from JSON text; any way the text is unreadable is a :class:`PlanError`
        (nesting too deep and over-long numbers included; over 16 MiB is refused)."""
        try:
            data = safeio.loads(text, error=PlanError, what=what,
                                limit=safeio.LIMITS["graph"])
        except PlanError as exc:
            detail = str(exc).removeprefix(f"{what}: ")
            if detail.startswith("invalid JSON "):
                raise PlanError(f"{what} is not valid JSON "
                                f"{detail.removeprefix('invalid JSON ')}") from None
            raise PlanError(f"{what}: {detail}") from None
        return cls.from_json(data, what)

    @classmethod
    def read(cls, path: str | os.PathLike[str]) -> PlanGraph:
        """Read a plan graph file (at most 16 MiB, UTF-8 JSON).

        Raises
        ------
        PlanError
            The file is missing, unreadable, too large, not UTF-8, not valid JSON or not a
            plan graph; the message names the file.
        """
        text = safeio.read_text(path, kind="graph", error=PlanError,
                                what=f"plan graph {path}")
        return cls.loads(text, f"plan graph {path}")


def validate(graph: PlanGraph, vocabulary: dict[str, int] | None = None) -> list[str]:
    """Every structural problem of a plan graph, all at once (empty list: valid).

    Checks: a root exists; edges point at existing nodes (dangling edges); edge kinds are
    known; every non-terminal action node has a main successor; no fallback edge loops to
    its own source; action names are in ``vocabulary`` with the right number of arguments;
    every action node's tolerances satisfy ``0 <= eps <= eps_max`` (finite ``eps``: a step
    whose error can never be within them would fail every time).

    Examples
    --------
    >>> from hecg.core.environment import Action
    >>> g = PlanGraph()
    >>> _ = g.add_node(Node("a", Action("JUMP")))
    >>> _ = g.add_edge("a", "a", FB)
    >>> _ = g.add_edge("a", "zz", MAIN)
    >>> for p in validate(g, {"WALK": 1}): print(p)
    fallback edge a>a:fb loops to its own source
    edge a>zz:main points at missing node 'zz'
    node 'a': unknown action 'JUMP'
    >>> g.node("a").eps = -1.0
    >>> validate(g)[-1]
    "node 'a': eps -1 must be at least 0"
    """
    problems: list[str] = []
    if graph.root is None or not graph.has_node(graph.root):
        problems.append(f"root {graph.root!r} is not a node")
    for u, v, k, d in graph._g.edges(keys=True, data=True):
        e = d.get("edge")
        for end in (u, v):
            if not graph.has_node(end):
                problems.append(f"edge {k} points at missing node {end!r}")
        if e is not None and e.kind not in EDGE_KINDS:
            problems.append(f"edge {k} has unknown kind {e.kind!r}")
        if e is not None and e.kind == FB and u == v:
            problems.append(f"fallback edge {k} loops to its own source")
    for n in graph.nodes():
        if n.kind not in NODE_KINDS:
            problems.append(f"node {n.id!r}: unknown node kind {n.kind!r}")
            continue
        if n.kind != ACTION:
            continue
        if not n.terminal:
            succ = graph.main_successor(n.id)
            if succ is None:
                problems.append(f"node {n.id!r} has no main successor and is not terminal")
        why = _tolerance_problem(n.eps, n.eps_max)
        if why is not None:
            problems.append(f"node {n.id!r}: {why}")
        if n.action is None:
            problems.append(f"action node {n.id!r} has no action")
        elif vocabulary is not None and n.parse_error is None:
            if n.action.name not in vocabulary:
                problems.append(f"node {n.id!r}: unknown action {n.action.name!r}")
            elif vocabulary[n.action.name] != len(n.action.args):
                problems.append(f"node {n.id!r}: {n.action.name} takes {vocabulary[n.action.name]} "
                                f"objects, got {len(n.action.args)}")
    return problems


def _tolerance_problem(eps: float, eps_max: float) -> str | None:
    """Why a node's ``eps`` and ``eps_max`` cannot be its tolerances (``None``: they can)."""
    if not math.isfinite(eps) or eps < 0:
        return f"eps {eps:g} must be at least 0"
    if math.isnan(eps_max) or eps_max < eps:
        return f"eps_max {eps_max:g} must be at least eps ({eps:g})"
    return None


def made_for(graph: PlanGraph) -> str | None:
    """The task id a plan graph was made for (the first word of its ``task``: graphs are
    made with ``"<task id> <task name>"``), or ``None`` when it names none.

    >>> made_for(PlanGraph("27_2 Wash clothes")), made_for(PlanGraph())
    ('27_2', None)
    """
    return graph.task.split(maxsplit=1)[0] if graph.task.strip() else None


def check(graph: PlanGraph, vocabulary: dict[str, int] | None = None) -> PlanGraph:
    """Raise :class:`PlanValidationError` listing every problem, else return the graph."""
    problems = validate(graph, vocabulary)
    if problems:
        raise PlanValidationError(problems)
    return graph


# -- export ---------------------------------------------------------------------------------
_DOT_STYLE = {MAIN: "solid", OPT: "dashed", CORR: "dotted", FB: "bold"}
_COLORS = {MAIN: "black", OPT: "blue", CORR: "darkorange", FB: "red"}


def to_dot(graph: PlanGraph) -> str:
    """Graphviz DOT text; edge kinds told apart by colour and line style."""
    lines = [f'digraph "{graph.task or "plan"}" {{', "  rankdir=TB; node [shape=box];"]
    for n in graph.nodes():
        shape = "box" if n.kind == ACTION else "octagon"
        peri = 2 if n.terminal else 1
        label = n.label().replace('"', "'")
        lines.append(f'  "{n.id}" [label="{n.id}\\n{label}", shape={shape}, peripheries={peri}];')
    for e in graph.edges():
        lab = e.kind + (f"/{e.handler}" if e.handler else "")
        lines.append(f'  "{e.source}" -> "{e.target}" [label="{lab}", style={_DOT_STYLE[e.kind]},'
                     f' color={_COLORS[e.kind]}];')
    lines.append("}")
    return "\n".join(lines) + "\n"


_MERMAID_ARROW = {MAIN: "-->", OPT: "-.->", CORR: "-.->", FB: "==>"}


def to_mermaid(graph: PlanGraph) -> str:
    """Mermaid flowchart text."""
    ids = {n.id: f"N{i}" for i, n in enumerate(graph.nodes())}
    lines = ["flowchart TD"]
    for n in graph.nodes():
        label = n.label().replace('"', "'").replace("<", "").replace(">", "")
        open_, close = ("[", "]") if n.kind == ACTION else ("{{", "}}")
        lines.append(f'  {ids[n.id]}{open_}"{n.id}: {label}"{close}')
    for e in graph.edges():
        lab = e.kind + (f"/{e.handler}" if e.handler else "")
        lines.append(f"  {ids[e.source]} {_MERMAID_ARROW[e.kind]}|{lab}| {ids[e.target]}")
    return "\n".join(lines) + "\n"
