"""Causal-Context Graph Retrieval (paper section 3.2): experience as a graph, recovered by
subgraph matching at failure decision points.

The **model** is an :class:`ExperienceGraph`, a networkx ``MultiDiGraph`` of typed nodes

=============  ==========================================================================
node type      what it holds
=============  ==========================================================================
``task``       one episode: its task name, whether it reached the goal, its length
``state``      the situation of one decision: action name, object classes, the preceding
               action and the outcome before it, the error observed, the attempt count
``action``     the action executed (name, object classes, script, plan node)
``outcome``    success or failure, with the EMC type, level and suggested handler
``recovery``   the edge taken after a failure (kind + handler), whether it worked, what it
               cost in steps
=============  ==========================================================================

joined by typed edges: ``causes`` (action -> outcome), ``enables`` (state -> action, and a
successful outcome -> the next action), ``failure_leads_to_recovery`` (failure outcome ->
recovery -> the outcome after it) and ``next`` (task -> first state, state -> next state).
Every failure outcome is a *case*: the failure with its context and its recovery chain.

The **index** (:class:`CaseIndex`) is separate from the model: inverted lists from keys
(action name, object class, EMC type, task-name token, preceding action, the transition
pattern ``(prev_action, action, error)``, the preceding outcome, the attempt count) to
cases, grown incrementally as episodes are added.

:class:`CCGR` scores cases against a failure context: a *semantic* match (task tokens,
objects, action) plus a *structural* match (same error type, same preceding action, same
transition pattern, same preceding outcome, same attempt), and aggregates the best cases
per recovery handler, so that the policy gets statistics (success rate, evidence, steps)
rather than one anecdote. :class:`FlatRetriever` is the bag-of-words baseline over whole
episodes; :func:`brute_force_retrieve` is CCGR's scoring over every case without the index.
:class:`ExperienceValue` and :class:`ExperienceRisk` turn retrieved statistics into the
policy's ``Q`` and ``R``.

Examples
--------
>>> from hecg.runner import EpisodeConfig, start_episode
>>> ep = start_episode(EpisodeConfig("27_2", "full", 1, faults={"timeout": 0.4}), record=False)
>>> _ = ep.executor.run()
>>> xg = ExperienceGraph()
>>> xg.add_episode(ep.executor.events, "27_2 Wash clothes", success=True)
0
>>> len(xg.cases), sorted(xg.node_types())
(4, ['action', 'outcome', 'recovery', 'state', 'task'])
>>> hit = CCGR(xg).retrieve({"task": "Wash clothes", "action": "[FIND] <washing_machine> (1)",
...                          "objects": ["washing_machine"], "error": "Timeout"}, k=1)[0]
>>> hit["recovery"]["handler"], hit["recovery"]["n"], hit["recovery"]["success_rate"]
('retry', 3, 0.333333)
>>> hit["reason"].split(";")[0]
'same error Timeout'
"""

from __future__ import annotations

import contextlib
import heapq
import json
import math
import os
import re
from collections import Counter, defaultdict
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np

from hecg.envs.base import Action
from hecg.exceptions import ConfigError, HECGError
from hecg.graph import Edge
from hecg.policy import Context, FailureRisk, ProgressValue
from hecg.safeio import atomic_write, locked
from hecg.safeio import load as load_json

FORMAT = "hecg-experience"
VERSION = 1

TASK, STATE, ACTION, OUTCOME, RECOVERY = "task", "state", "action", "outcome", "recovery"
NODE_TYPES = (TASK, STATE, ACTION, OUTCOME, RECOVERY)
CAUSES, ENABLES, FLR, NEXT = "causes", "enables", "failure_leads_to_recovery", "next"
EDGE_TYPES = (CAUSES, ENABLES, FLR, NEXT)

START = "START"               # the preceding action of an episode's first step
NO_ERROR = "None"             # the EMC type of a successful outcome

# Match weights (semantic: task tokens, objects, action; structural: the rest).
W_TASK, W_OBJ, W_ACT = 1.0, 1.0, 1.0
W_ERR, W_PREV, W_PATTERN, W_PREV_ERR, W_ATTEMPT = 2.0, 0.5, 1.0, 0.5, 0.5
UNIT = 1_000_000              # scores are summed in integer micro-units (exact, order-free)
_TIE = 1 << 32                # rank key = score * _TIE + case id (newer cases first on ties)
POOL = 100                    # best cases kept per recovery handler
BAND = 0.8                    # cases counted in a handler's statistics: score >= BAND * best
EVIDENCE_PRIOR = 5.0          # cases at which retrieved evidence gets half the weight
STEP_DISCOUNT = 0.8           # a recovery's value shrinks by this per extra step it takes

_STOP = frozenset({"a", "an", "the", "to", "of", "in", "on", "and", "with", "for", "at",
                   "into", "from", "up", "off", "some", "my", "your", "it"})
_WORD = re.compile(r"[a-z0-9_]+")


def tokens(text: str) -> frozenset[str]:
    """The task-name tokens matched semantically (lower case, stop words dropped).

    >>> sorted(tokens("27_2 Wash the clothes"))
    ['27_2', 'clothes', 'wash']
    """
    return frozenset(t for t in _WORD.findall(str(text).lower()) if t not in _STOP)


def _parse(script: str | None) -> tuple[str, tuple[str, ...]]:
    if not script:
        return "", ()
    try:
        a = Action.from_script(script)
    except HECGError:
        return str(script).strip().upper(), ()
    return a.name, tuple(c for c, _ in a.args)


def _name(action: str | None) -> str | None:
    """An action's name from its script or its name (``None`` stays ``None``)."""
    if action is None:
        return None
    return _parse(action)[0] if "[" in action else str(action).upper()


def _float(x: Any) -> float:
    if isinstance(x, str):
        return float(x)
    return float(x or 0.0)


def _bucket(attempt: int) -> int:
    return min(int(attempt), 3)


# ---------------------------------------------------------------------------------------------
# the model


@dataclass(frozen=True, slots=True)
class _Step:
    """What the graph needs of one StepEvent, read from the object or its ``to_json()``."""

    kind: str
    node: str
    action: str | None
    failed: bool
    error: str
    level: str
    emc_handler: str
    severity: str
    e: float
    chosen: str | None
    handler: str | None
    correction: str | None
    answer: str | None
    injected: str | None
    new_plan: int

    @classmethod
    def of(cls, ev: Any) -> _Step:
        if isinstance(ev, dict):
            rep = ev.get("report") or {}
            kind = str(ev.get("kind", ""))
            e = _float(ev.get("e", 0.0))
            ans = ev.get("answer")
            return cls(kind, str(ev.get("node", "")), ev.get("action"),
                       kind == "action" and e > _float(ev.get("eps", 0.0)),
                       str(rep.get("type", NO_ERROR)), str(rep.get("level", "-")),
                       str(rep.get("handler", "-")), str(rep.get("severity", "none")), e,
                       ev.get("chosen"), ev.get("handler"), ev.get("correction"),
                       ans.get("kind") if isinstance(ans, dict) else None, ev.get("injected"),
                       len(ev.get("new_plan") or ()))
        rep = ev.report
        return cls(ev.kind, ev.node, ev.action, ev.failed, rep.type, rep.level, rep.handler,
                   rep.severity, float(ev.e), ev.chosen, ev.handler, ev.correction,
                   ev.answer.kind if ev.answer is not None else None, ev.injected,
                   len(ev.new_plan))


def _edge_kind(key: str | None) -> tuple[str | None, str | None]:
    """``'n3>n3:corr/retry'`` -> ``('corr', 'retry')``."""
    if not key or ":" not in key:
        return None, None
    tail = key.rsplit(":", 1)[-1]
    kind, _, handler = tail.partition("/")
    return kind, handler or None


def _corrects(node: str, of: str) -> bool:
    """Whether plan node ``node`` belongs to a correction of ``of`` (a re-walk, re-find,
    reroute or inserted repair step, which return to ``of``; not its ``.alt`` substitute).

    >>> _corrects("n3.reposition", "n3"), _corrects("n3.repair1.0", "n3"), _corrects("n3.alt", "n3")
    (True, True, False)
    """
    if not node.startswith(of + "."):
        return False
    return node[len(of) + 1:].split(".", 1)[0] != "alt"


@dataclass(frozen=True, slots=True)
class Case:
    """A failure with its context and recovery chain (read from the graph)."""

    cid: int
    episode: int
    outcome: str
    task_tokens: frozenset[str]
    action: str
    objects: frozenset[str]
    error: str
    prev_action: str
    prev_error: str
    attempt: int
    kind: str | None           # recovery edge kind (None: nothing was admissible)
    handler: str | None
    worked: bool
    recovered: bool
    steps: int
    next_action: str | None
    next_objects: tuple[str, ...]
    after_error: str | None    # the EMC type right after the recovery, when it failed again

    @property
    def group(self) -> tuple[str, str] | None:
        return None if self.kind is None else (self.kind, self.handler or "")


class ExperienceGraph:
    """Executed episodes as a typed graph of states, actions, outcomes and recoveries.

    Starts empty: add episodes with :meth:`add_episode` (or :meth:`add_executor`,
    :meth:`add_session`), or read a saved graph with :meth:`load`.

    Attributes
    ----------
    g : the ``networkx.MultiDiGraph``; edge keys are the edge types.
    episodes : one dict per episode (``id, task, success, steps``), in the order added.
    cases : every failure outcome as a :class:`Case`, in the order added.
    merged : ids of what was merged in already (``<sweep id>/<episode key>``, see
        :func:`hecg.sweep.merge_experience`), so that a merge happens once.

    Examples
    --------
    >>> xg = ExperienceGraph()
    >>> ev = [{"kind": "action", "node": "n0", "action": "[GRAB] <cup> (7)", "e": 1.0,
    ...        "eps": 0.1, "report": {"type": "Timeout"}, "chosen": "n0>n0:corr/retry",
    ...        "handler": "retry"},
    ...       {"kind": "action", "node": "n0", "action": "[GRAB] <cup> (7)", "e": 0.0,
    ...        "eps": 0.1, "report": {"type": "None"}}]
    >>> xg.add_episode(ev, "grab cup", success=True)
    0
    >>> c = xg.cases[0]
    >>> (c.action, c.error, c.kind, c.handler, c.worked, c.steps)
    ('GRAB', 'Timeout', 'corr', 'retry', True, 1)
    >>> sorted({d["type"] for _, _, d in xg.g.edges(data=True)})
    ['causes', 'enables', 'failure_leads_to_recovery', 'next']
    """

    def __init__(self):
        self.g = nx.MultiDiGraph()
        self.episodes: list[dict[str, Any]] = []
        self.cases: list[Case] = []
        self.episode_cases: list[list[int]] = []
        self.merged: set[str] = set()

    # -- size ---------------------------------------------------------------------------------
    def __len__(self) -> int:
        return self.g.number_of_nodes()

    @property
    def n_nodes(self) -> int:
        return self.g.number_of_nodes()

    @property
    def n_edges(self) -> int:
        return self.g.number_of_edges()

    def node_types(self) -> Counter:
        """How many nodes of each type."""
        return Counter(t for _, t in self.g.nodes(data="type"))

    # -- building -----------------------------------------------------------------------------
    def _node(self, nid: str, **attrs) -> str:
        self.g.add_node(nid, **attrs)
        return nid

    def _edge(self, u: str, v: str, kind: str) -> None:
        self.g.add_edge(u, v, key=kind, type=kind)

    def add_episode(self, events: Sequence[Any], task: str, success: bool) -> int:
        """Add one episode's StepEvents (or their ``to_json()`` dicts); returns its id.

        Parameters
        ----------
        events : the episode's events in order (``Executor.events``, or the ``event`` of
            each step record of a session file).
        task : the task, e.g. ``"27_2 Wash clothes"`` (its words are matched semantically).
        success : whether the episode reached its goals.
        """
        steps = [_Step.of(ev) for ev in events]
        ep = len(self.episodes)
        root = self._node(f"ep{ep}", type=TASK, episode=ep, task=str(task),
                          success=bool(success), steps=len(steps))
        self.episodes.append({"id": ep, "task": str(task), "success": bool(success),
                              "steps": len(steps)})
        self.episode_cases.append([])
        prev_state, prev_ok, prev_rec = root, None, None
        prev_name, prev_err = START, NO_ERROR
        failures: Counter = Counter()
        for i, s in enumerate(steps):
            if s.kind != "action":
                continue
            name, objs = _parse(s.action)
            error = s.error if s.failed else NO_ERROR
            st = self._node(f"ep{ep}/s{i}", type=STATE, episode=ep, step=i, node=s.node,
                            action=name, objects=list(objs), prev_action=prev_name,
                            prev_error=prev_err, error=error, attempt=failures[s.node])
            act = self._node(f"ep{ep}/a{i}", type=ACTION, episode=ep, step=i, node=s.node,
                             name=name, objects=list(objs), script=s.action or "")
            out = self._node(f"ep{ep}/o{i}", type=OUTCOME, episode=ep, step=i,
                             success=not s.failed, error=error, level=s.level if s.failed else "-",
                             handler=s.emc_handler if s.failed else "-",
                             severity=s.severity if s.failed else "none",
                             e=s.e if math.isfinite(s.e) else "inf", injected=s.injected)
            self._edge(prev_state, st, NEXT)
            self._edge(st, act, ENABLES)
            self._edge(act, out, CAUSES)
            if prev_ok is not None:
                self._edge(prev_ok, act, ENABLES)
            if prev_rec is not None:
                self._edge(prev_rec, out, FLR)
            prev_rec = None
            if s.failed:
                failures[s.node] += 1
                rec = self._recovery(ep, i, s, steps)
                if rec is not None:
                    self._edge(out, rec, FLR)
                    prev_rec = rec
            prev_state, prev_ok = st, (None if s.failed else out)
            prev_name, prev_err = name, error
        for i, s in enumerate(steps):
            if s.kind == "action" and s.failed:
                self._add_case(f"ep{ep}/o{i}")
        return ep

    def _recovery(self, ep: int, i: int, s: _Step, steps: list[_Step]) -> str | None:
        chosen, handler, level, by = s.chosen, s.handler, s.correction, "policy"
        if i + 1 < len(steps) and steps[i + 1].kind == "override":
            o = steps[i + 1]
            chosen, handler, level, by = o.chosen, o.handler, o.correction, "human"
        kind, key_handler = _edge_kind(chosen)
        if kind is None:
            return None
        worked = recovered = False
        clean, cost, answer, replanned = True, 0, None, False
        for t in steps[i + 1:]:
            cost += 1
            if t.kind != "action":
                answer = answer or t.answer
                replanned = replanned or (t.kind == "replan" and t.new_plan > 0)
                continue
            if _corrects(t.node, s.node):
                clean = clean and not t.failed
                continue
            if t.failed:
                clean = False
                continue
            worked, recovered = clean, True
            break
        return self._node(f"ep{ep}/r{i}", type=RECOVERY, episode=ep, step=i, kind=kind,
                          handler=handler or key_handler or "", level=level or "-", edge=chosen,
                          by=by, worked=worked, recovered=recovered, steps=cost, answer=answer,
                          replanned=replanned)

    def _add_case(self, outcome: str) -> Case:
        c = _case_from_graph(self, outcome, len(self.cases))
        self.cases.append(c)
        self.episode_cases[c.episode].append(c.cid)
        return c

    def add_executor(self, executor) -> int:
        """Add a finished executor's episode (its events, task and goal status)."""
        return self.add_episode(executor.events, executor.graph.task,
                                executor.goal_report().success)

    def add_session(self, path: str | os.PathLike[str]) -> int:
        """Add the episode recorded in a session file."""
        from hecg.session import read_session

        s = read_session(path)
        task = f"{s.header.get('task_id', '')} {s.header.get('task_name', '')}".strip()
        result = (s.footer or {}).get("result") or {}
        success = bool((result.get("goal") or {}).get("success", False))
        return self.add_episode([r.get("event") or {} for r in s.steps], task, success)

    # -- reading ------------------------------------------------------------------------------
    def case_subgraph(self, case: Case) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        """The nodes and typed edges around a case: task, state, action, failure, recovery,
        and the action and outcome after the recovery."""
        g, ep, step = self.g, case.episode, int(self.g.nodes[case.outcome]["step"])
        ids = [f"ep{ep}", f"ep{ep}/s{step}", f"ep{ep}/a{step}", case.outcome]
        rec = f"ep{ep}/r{step}"
        if g.has_node(rec):
            ids.append(rec)
            after = [v for v, keys in g.succ[rec].items() if FLR in keys]
            for v in after:
                ids.extend(u for u, keys in g.pred[v].items() if CAUSES in keys)
                ids.append(v)
        keep = set(ids)
        nodes = [{"id": n, **_jsonable(g.nodes[n])} for n in ids]
        edges = [{"source": u, "target": v, "type": k}
                 for u in ids for v, keys in g.succ[u].items() if v in keep for k in keys]
        return nodes, edges

    # -- persistence --------------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        out = {"format": FORMAT, "version": VERSION, "episodes": self.episodes,
               "nodes": [[n, _jsonable(d)] for n, d in self.g.nodes(data=True)],
               "edges": [[u, v, k] for u, v, k in self.g.edges(keys=True)]}
        if self.merged:       # (absent from files that never had a merge, as before)
            out["merged"] = sorted(self.merged)
        return out

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the graph as versioned JSON, atomically: a unique temporary file, fsync'd,
        renamed over ``path`` (and the folder fsync'd). A failure is a one-line
        :class:`ConfigError`, leaves ``path`` as it was and no temporary file behind. Writers
        in other processes should hold the file's lock (:meth:`updating`)."""
        text = json.dumps(self.to_json(), separators=(",", ":"), allow_nan=False)
        atomic_write(path, text, error=ConfigError)

    @classmethod
    @contextlib.contextmanager
    def updating(cls, path: str | os.PathLike[str]) -> Iterator[ExperienceGraph]:
        """Load ``path`` (an absent file is an empty graph), let the block add to it, save.

        The whole load -> add -> save holds the file's lock (:func:`hecg.safeio.locked`), so
        processes learning into one file at once lose none of each other's episodes. A block
        that added nothing leaves the file untouched; an exception in the block saves
        nothing.

        >>> import tempfile, pathlib
        >>> path = pathlib.Path(tempfile.mkdtemp()) / "xp.json"
        >>> with ExperienceGraph.updating(path) as xg:
        ...     _ = xg.add_episode([], "27_2 Wash clothes", success=True)
        >>> len(ExperienceGraph.load(path).episodes)
        1
        """
        path = Path(path)
        with locked(path, error=ConfigError):
            xg = cls.load(path) if path.exists() else cls()
            before = xg._size()
            yield xg
            if xg._size() != before or not path.exists():
                xg.save(path)

    def _size(self) -> tuple[int, ...]:
        return self.n_nodes, self.n_edges, len(self.episodes), len(self.merged)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> ExperienceGraph:
        """Read a graph written by :meth:`save`.

        Raises
        ------
        ConfigError
            The file is missing, unreadable, too large, not JSON, not an experience graph,
            from a newer version, or damaged: a field of the wrong type, a node or edge that
            does not fit the graph's shape (the message is one line and names the file).
        """
        path = Path(path)
        what = f"experience file {path}"
        data = load_json(path, kind="experience", error=ConfigError, what=what)
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise ConfigError(f"{path} is not a hecg experience graph (format {FORMAT!r})")
        version = data.get("version")
        if type(version) is not int or version > VERSION or version < 1:
            raise ConfigError(f"{what} has version {_show(version)}; "
                              f"this hecg reads version {VERSION}")
        problem = _shape_problem(data)
        if problem is not None:
            raise ConfigError(f"{what} is damaged: {problem}")
        try:
            return cls.from_json(data)
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise ConfigError(f"{what} is damaged: {type(exc).__name__}: "
                              f"{_show(str(exc), 120)}") from None

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> ExperienceGraph:
        xg = cls()
        for nid, attrs in data["nodes"]:
            if not isinstance(attrs, dict) or attrs.get("type") not in NODE_TYPES:
                raise ValueError(f"node {nid!r} has no known type")
            xg.g.add_node(str(nid), **attrs)
        for u, v, k in data["edges"]:
            if k not in EDGE_TYPES or u not in xg.g or v not in xg.g:
                raise ValueError(f"edge {u!r} -> {v!r} ({k!r}) is not a typed edge between nodes")
            xg._edge(u, v, k)
        for ep in data["episodes"]:
            if int(ep["id"]) != len(xg.episodes) or f"ep{ep['id']}" not in xg.g:
                raise ValueError(f"episode {ep.get('id')!r} out of order or without its node")
            xg.episodes.append({"id": int(ep["id"]), "task": str(ep["task"]),
                                "success": bool(ep["success"]), "steps": int(ep["steps"])})
            xg.episode_cases.append([])
        fails = [(d["episode"], d["step"], n) for n, d in xg.g.nodes(data=True)
                 if d["type"] == OUTCOME and not d["success"]]
        for _, _, n in sorted(fails):
            xg._add_case(n)
        xg.merged = set(data.get("merged") or ())
        return xg


# -- the shape of a saved graph (checked before anything is built from it) --------------------

_INT, _STR, _BOOL, _OPT_STR, _NUM, _STRS = "int", "str", "bool", "str|null", "number", "[str]"
#: per node type, the fields retrieval reads and their types (other fields: any JSON scalar)
_FIELDS: dict[str, dict[str, str]] = {
    TASK: {"episode": _INT, "task": _STR, "success": _BOOL, "steps": _INT},
    STATE: {"episode": _INT, "step": _INT, "node": _STR, "action": _STR, "objects": _STRS,
            "prev_action": _STR, "prev_error": _STR, "error": _STR, "attempt": _INT},
    ACTION: {"episode": _INT, "step": _INT, "node": _STR, "name": _STR, "objects": _STRS,
             "script": _STR},
    OUTCOME: {"episode": _INT, "step": _INT, "success": _BOOL, "error": _STR, "level": _STR,
              "handler": _STR, "severity": _STR, "e": _NUM, "injected": _OPT_STR},
    RECOVERY: {"episode": _INT, "step": _INT, "kind": _STR, "handler": _STR, "level": _STR,
               "edge": _STR, "by": _STR, "worked": _BOOL, "recovered": _BOOL, "steps": _INT,
               "answer": _OPT_STR, "replanned": _BOOL},
}
_LETTER = {STATE: "s", ACTION: "a", OUTCOME: "o", RECOVERY: "r"}
#: each edge type joins these (source type, target type) within one episode
_ENDS = {CAUSES: {(ACTION, OUTCOME)}, ENABLES: {(STATE, ACTION), (OUTCOME, ACTION)},
         FLR: {(OUTCOME, RECOVERY), (RECOVERY, OUTCOME)}, NEXT: {(TASK, STATE), (STATE, STATE)}}
MAX_INT = 2**53              # ids, steps and counts above this are damage, not data
MAX_EPISODE_STEPS = 100_000  # events per episode (the executor's budget is far smaller)


def _show(x: Any, n: int = 60) -> str:
    """``repr(x)``, cut to ``n`` characters (messages stay one short line)."""
    r = repr(x)
    return r if len(r) <= n else r[: n - 1] + "…"


def _type_ok(value: Any, kind: str) -> bool:
    if kind == _INT:
        return type(value) is int and 0 <= value <= MAX_INT
    if kind == _STR:
        return isinstance(value, str)
    if kind == _BOOL:
        return isinstance(value, bool)
    if kind == _OPT_STR:
        return value is None or isinstance(value, str)
    if kind == _NUM:
        return value == "inf" or (type(value) in (int, float) and math.isfinite(value))
    return isinstance(value, list) and all(isinstance(x, str) for x in value)   # _STRS


def _node_problem(nid: Any, attrs: Any) -> str | None:
    if not isinstance(nid, str) or not isinstance(attrs, dict):
        return f"node {_show(nid)} is not [id, fields]"
    kind = attrs.get("type")
    if kind not in NODE_TYPES:
        return f"node {_show(nid)} has no known type"
    for name, want in _FIELDS[kind].items():
        if not _type_ok(attrs.get(name), want):
            return f"node {_show(nid)}: {name} is not {want}"
    for name, value in attrs.items():
        if name not in _FIELDS[kind] and isinstance(value, (dict, list)):
            return f"node {_show(nid)}: {_show(name)} is not a plain value"
    own = f"ep{attrs['episode']}" + (f"/{_LETTER[kind]}{attrs['step']}" if kind != TASK else "")
    if nid != own:
        return f"node {_show(nid)} should be named {own!r} (its episode and step)"
    return None


def _shape_problem(data: dict[str, Any]) -> str | None:
    """What is wrong with the structure of a saved graph (``None``: nothing).

    Checks every field that building and retrieval read, so that a file that loads can be
    retrieved from: types, node names that match their episode and step, edges of a known
    type between nodes of the right types in one episode, episodes in order with their
    nodes, and the nodes of a failure case (state, action, outcome) all present.
    """
    nodes, edges, episodes = data.get("nodes"), data.get("edges"), data.get("episodes")
    merged = data.get("merged", [])
    for name, value in (("nodes", nodes), ("edges", edges), ("episodes", episodes),
                        ("merged", merged)):
        if not isinstance(value, list):
            return f"{name} is not a list"
    if not all(isinstance(m, str) for m in merged):
        return "merged holds something other than names"
    types: dict[str, dict[str, Any]] = {}
    for item in nodes:
        if not isinstance(item, list) or len(item) != 2:
            return f"node {_show(item)} is not [id, fields]"
        problem = _node_problem(*item)
        if problem is not None:
            return problem
        if item[0] in types:
            return f"node {_show(item[0])} appears twice"
        types[item[0]] = item[1]
    total = 0
    for n, ep in enumerate(episodes):
        if not isinstance(ep, dict) or ep.get("id") != n or type(ep.get("id")) is not int:
            return f"episode {n} is out of order or has no id"
        task = types.get(f"ep{n}")
        if task is None or task["type"] != TASK:
            return f"episode {n} has no task node"
        if not (isinstance(ep.get("task"), str) and isinstance(ep.get("success"), bool)
                and type(ep.get("steps")) is int and 0 <= ep["steps"] <= MAX_EPISODE_STEPS):
            return f"episode {n}: task, success or steps of the wrong type"
        total += ep["steps"]
    if total > MAX_EPISODE_STEPS + 64 * len(nodes):
        return f"its episodes claim {total:,} steps for {len(nodes):,} nodes"
    for nid, attrs in types.items():
        ep, kind = attrs["episode"], attrs["type"]
        if ep >= len(episodes):
            return f"node {_show(nid)} belongs to no episode"
        if kind != TASK and attrs["step"] >= episodes[ep]["steps"]:
            return f"node {_show(nid)}: step {attrs['step']} beyond its episode's steps"
        if kind in (ACTION, OUTCOME):
            for letter in "sao":
                if f"ep{ep}/{letter}{attrs['step']}" not in types:
                    return f"node {_show(nid)} lacks ep{ep}/{letter}{attrs['step']}"
    for item in edges:
        if not (isinstance(item, list) and len(item) == 3
                and all(isinstance(x, str) for x in item)):
            return f"edge {_show(item)} is not [source, target, type]"
        u, v, k = item
        if k not in EDGE_TYPES or u not in types or v not in types:
            return f"edge {_show(u)} -> {_show(v)} ({_show(k)}) is not a typed edge between nodes"
        a, b = types[u], types[v]
        if (a["type"], b["type"]) not in _ENDS[k] or a["episode"] != b["episode"]:
            return f"edge {_show(u)} -> {_show(v)}: a {k} edge cannot join these nodes"
    return None


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


def _case_from_graph(xg: ExperienceGraph, outcome: str, cid: int) -> Case:
    g = xg.g
    o = g.nodes[outcome]
    ep, step = int(o["episode"]), int(o["step"])
    st = g.nodes[f"ep{ep}/s{step}"]
    task = g.nodes[f"ep{ep}"]["task"]
    rec_id = f"ep{ep}/r{step}"
    kind = handler = next_action = after_error = None
    next_objects: tuple[str, ...] = ()
    worked = recovered = False
    cost = 0
    if g.has_node(rec_id):
        r = g.nodes[rec_id]
        kind, handler = r["kind"], r["handler"]
        worked, recovered, cost = bool(r["worked"]), bool(r["recovered"]), int(r["steps"])
        for _, after, k in g.out_edges(rec_id, keys=True):
            if k != FLR:
                continue
            a = g.nodes[after]
            if not a["success"]:
                after_error = a["error"]
            nxt = g.nodes[f"ep{ep}/a{a['step']}"]
            next_action, next_objects = nxt["name"], tuple(nxt["objects"])
    return Case(cid, ep, outcome, tokens(task), st["action"], frozenset(st["objects"]),
                o["error"], st["prev_action"], st["prev_error"], int(st["attempt"]), kind,
                handler, worked, recovered, cost, next_action, next_objects, after_error)


# ---------------------------------------------------------------------------------------------
# the index


class _Postings:
    """A growing int64 array of case ids."""

    __slots__ = ("buf", "n")

    def __init__(self):
        self.buf = np.empty(8, dtype=np.int64)
        self.n = 0

    def append(self, cid: int) -> None:
        if self.n == len(self.buf):
            self.buf = np.concatenate([self.buf, np.empty(len(self.buf), dtype=np.int64)])
        self.buf[self.n] = cid
        self.n += 1

    def view(self) -> np.ndarray:
        return self.buf[: self.n]


def case_keys(c: Case) -> Iterable[tuple]:
    """The index keys of a case (the same keys a query is scored on)."""
    for t in c.task_tokens:
        yield ("t", t)
    for o in c.objects:
        yield ("o", o)
    yield ("a", c.action)
    yield ("e", c.error)
    yield ("p", c.prev_action)
    yield ("x", c.prev_action, c.action, c.error)
    yield ("pe", c.prev_error)
    yield ("n", _bucket(c.attempt))


class CaseIndex:
    """Inverted lists from keys to case ids, and case ids per recovery handler.

    Examples
    --------
    >>> idx = CaseIndex()
    >>> idx.size, idx.postings(("e", "Timeout"))
    (0, None)
    """

    def __init__(self):
        self.lists: dict[tuple, _Postings] = defaultdict(_Postings)
        self.groups: dict[tuple[str, str], _Postings] = defaultdict(_Postings)
        self.size = 0

    def add(self, c: Case) -> None:
        if c.cid != self.size:
            raise ValueError(f"cases must be indexed in order: got {c.cid}, expected {self.size}")
        for key in case_keys(c):
            self.lists[key].append(c.cid)
        if c.group is not None:
            self.groups[c.group].append(c.cid)
        self.size += 1

    def sync(self, cases: Sequence[Case]) -> None:
        """Index the cases added to the graph since the last call."""
        for c in cases[self.size:]:
            self.add(c)

    def postings(self, key: tuple) -> np.ndarray | None:
        p = self.lists.get(key)
        return None if p is None else p.view()


# ---------------------------------------------------------------------------------------------
# queries and scoring


@dataclass(frozen=True)
class Query:
    """A failure context as CCGR matches it, with its integer key weights."""

    tokens: frozenset[str]
    action: str
    objects: frozenset[str]
    error: str
    prev_action: str | None
    prev_error: str | None
    bucket: int
    w_tok: int
    w_obj: int

    @classmethod
    def of(cls, context: dict[str, Any], prev: tuple[int, str, str] | None = None) -> Query:
        """Read an executor retrieval context (``task, node, action, objects, error,
        history``; optionally ``prev_action``, ``prev_error``, ``step``).

        ``prev`` is ``(step, action name, error)`` of the previous action step as an observer
        saw it; it is used when the context does not name the preceding action.
        """
        name, objs = _parse(context.get("action"))
        objects = frozenset(context.get("objects") or objs)
        toks = tokens(context.get("task", ""))
        error = str(context.get("error") or NO_ERROR)
        history = [h for h in (context.get("history") or []) if isinstance(h, dict)]
        node = context.get("node")
        step = context.get("step")
        if step is None and history and history[-1].get("node") == node:
            step = history[-1].get("step")
        prev_action = _name(context.get("prev_action"))
        prev_error = context.get("prev_error")
        if prev_action is None and prev is not None and step is not None and prev[0] < step:
            prev_action, prev_error = prev[1], prev[2]
        if prev_action is None and step is not None and len(history) >= 2 and \
                history[-2].get("step") == step - 1:
            prev_action, prev_error = _name(history[-2].get("action")), history[-2].get("type")
        attempt = sum(1 for h in history if node is not None and h.get("node") == node)
        attempt = max(attempt - 1, 0) if history and history[-1].get("node") == node else attempt
        return cls(toks, name, objects, error, prev_action,
                   None if prev_error is None else str(prev_error), _bucket(attempt),
                   round(W_TASK * UNIT / len(toks)) if toks else 0,
                   round(W_OBJ * UNIT / len(objects)) if objects else 0)

    def weights(self) -> list[tuple[tuple, int]]:
        """Every key this query scores on, with its weight in micro-units."""
        out: list[tuple[tuple, int]] = [(("t", t), self.w_tok) for t in self.tokens]
        out += [(("o", o), self.w_obj) for o in self.objects]
        out += [(("a", self.action), round(W_ACT * UNIT)), (("e", self.error), round(W_ERR * UNIT))]
        if self.prev_action is not None:
            out.append((("p", self.prev_action), round(W_PREV * UNIT)))
            out.append((("x", self.prev_action, self.action, self.error),
                        round(W_PATTERN * UNIT)))
        if self.prev_error is not None:
            out.append((("pe", self.prev_error), round(W_PREV_ERR * UNIT)))
        out.append((("n", self.bucket), round(W_ATTEMPT * UNIT)))
        return out

    @property
    def max_semantic(self) -> int:
        return (self.w_tok * len(self.tokens) + self.w_obj * len(self.objects)
                + round(W_ACT * UNIT))

    @property
    def max_structural(self) -> int:
        m = round(W_ERR * UNIT) + round(W_ATTEMPT * UNIT)
        if self.prev_action is not None:
            m += round(W_PREV * UNIT) + round(W_PATTERN * UNIT)
        if self.prev_error is not None:
            m += round(W_PREV_ERR * UNIT)
        return m


def score_parts(q: Query, c: Case) -> tuple[int, int, dict[str, Any]]:
    """``(semantic, structural, what matched)`` of a case, in micro-units."""
    common_t = q.tokens & c.task_tokens
    common_o = q.objects & c.objects
    sem = len(common_t) * q.w_tok + len(common_o) * q.w_obj
    m: dict[str, Any] = {"tokens": sorted(common_t), "objects": sorted(common_o)}
    if q.action == c.action:
        sem += round(W_ACT * UNIT)
        m["action"] = c.action
    st = 0
    if q.error == c.error:
        st += round(W_ERR * UNIT)
        m["error"] = c.error
    if q.prev_action is not None and q.prev_action == c.prev_action:
        st += round(W_PREV * UNIT)
        m["prev_action"] = c.prev_action
        if q.action == c.action and q.error == c.error:
            st += round(W_PATTERN * UNIT)
            m["pattern"] = (c.prev_action, c.action, c.error)
    if q.prev_error is not None and q.prev_error == c.prev_error:
        st += round(W_PREV_ERR * UNIT)
        m["prev_error"] = c.prev_error
    if q.bucket == _bucket(c.attempt):
        st += round(W_ATTEMPT * UNIT)
        m["attempt"] = c.attempt
    return sem, st, m


def score(q: Query, c: Case) -> int:
    """A case's total score in micro-units (what the index sums key by key)."""
    s = len(q.tokens & c.task_tokens) * q.w_tok + len(q.objects & c.objects) * q.w_obj
    if q.action == c.action:
        s += round(W_ACT * UNIT)
    if q.error == c.error:
        s += round(W_ERR * UNIT)
    if q.prev_action is not None and q.prev_action == c.prev_action:
        s += round(W_PREV * UNIT)
        if q.action == c.action and q.error == c.error:
            s += round(W_PATTERN * UNIT)
    if q.prev_error is not None and q.prev_error == c.prev_error:
        s += round(W_PREV_ERR * UNIT)
    if q.bucket == _bucket(c.attempt):
        s += round(W_ATTEMPT * UNIT)
    return s


def _reason(m: dict[str, Any]) -> list[str]:
    out = []
    if "error" in m:
        out.append(f"same error {m['error']}")
    if "action" in m:
        out.append(f"same action {m['action']}")
    if m["objects"]:
        out.append("objects " + ", ".join(m["objects"]))
    if m["tokens"]:
        out.append("task words " + ", ".join(m["tokens"]))
    if "pattern" in m:
        out.append("same transition " + " -> ".join(m["pattern"]))
    elif "prev_action" in m:
        out.append(f"same preceding action {m['prev_action']}")
    if "prev_error" in m:
        pe = m["prev_error"]
        out.append("after a successful step" if pe == NO_ERROR else f"after {pe}")
    if "attempt" in m:
        out.append(f"failure {m['attempt'] + 1} at the node" if m["attempt"] < 3
                   else "after repeated failures at the node")
    return out


def _results(xg: ExperienceGraph, q: Query, ranked: dict[tuple[str, str], list[tuple[int, int]]],
             k: int, band: float = BAND) -> list[dict[str, Any]]:
    """Aggregate each handler's best cases (``(score, case id)`` best first) into results."""
    total = max(q.max_semantic + q.max_structural, 1)
    permille = round(band * 1000)
    groups = []
    for group, top in ranked.items():
        if not top:
            continue
        best = top[0][0]
        members = [xg.cases[cid] for s, cid in top if s * 1000 >= best * permille]
        groups.append((-best, -len(members), group, top[0][1], members))
    groups.sort(key=lambda t: t[:3])
    out = []
    for neg_best, _, (kind, handler), best_cid, members in groups[:k]:
        best = xg.cases[best_cid]
        sem, st, matched = score_parts(q, best)
        n = len(members)
        worked = sum(c.worked for c in members)
        modes: Counter = Counter((c.error, c.action, "before") for c in members)
        modes.update((c.after_error, c.next_action or "", "after") for c in members
                     if c.after_error)
        cand: dict[tuple[str, tuple[str, ...]], list[int]] = {}
        for c in members:
            if c.next_action is not None:
                cand.setdefault((c.next_action, c.next_objects), []).append(int(c.after_error
                                                                                is None))
        nodes, edges = xg.case_subgraph(best)
        rate = worked / n
        steps = sum(c.steps for c in members) / n
        reason = _reason(matched) + [f"{kind}/{handler} worked in {worked} of {n} similar "
                                     f"case{'s' if n != 1 else ''}, {steps:.1f} steps on average"]
        out.append({
            "score": round(-neg_best / total, 6),
            "semantic": round(sem / max(q.max_semantic, 1), 6),
            "structural": round(st / max(q.max_structural, 1), 6),
            "reason": "; ".join(reason),
            "case": best.outcome, "task": xg.episodes[best.episode]["task"],
            "nodes": nodes, "edges": edges,
            "recovery": {"kind": kind, "handler": handler, "success_rate": round(rate, 6),
                         "n": n, "mean_steps": round(steps, 6)},
            "failure_modes": [{"error": e, "action": a, "stage": stage, "n": cnt}
                              for (e, a, stage), cnt in modes.most_common()],
            "candidate_actions": [{"action": a, "objects": list(o), "n": len(v),
                                   "success_rate": round(sum(v) / len(v), 6)}
                                  for (a, o), v in sorted(cand.items(),
                                                          key=lambda kv: (-len(kv[1]), kv[0]))],
        })
    return out


class _PrevTracker:
    """An executor observer remembering the previous action step (for structural match)."""

    _prev: tuple[int, str, str] | None = None

    def on_step(self, event, executor=None) -> None:
        if getattr(event, "index", None) == 0:
            self._prev = None
        if getattr(event, "kind", None) == "action":
            err = event.report.type if event.failed else NO_ERROR
            self._prev = (event.index, _parse(event.action)[0], err)


class CCGR(_PrevTracker):
    """Causal-Context Graph Retrieval over an :class:`ExperienceGraph`.

    Parameters
    ----------
    graph : the experience; episodes added to it later are indexed at the next query.
    pool : best cases kept per recovery handler.
    band : a handler's statistics count its cases scoring at least ``band`` times its best.

    Also an executor observer: registered in ``observers``, it remembers the previous action
    step so the transition pattern can be matched when the context does not name it.

    Examples
    --------
    >>> xg = ExperienceGraph()
    >>> _ = xg.add_episode([{"kind": "action", "node": "n0", "action": "[WALK] <sink> (3)",
    ...     "e": 1.0, "eps": 0.1, "report": {"type": "CollisionDetected"},
    ...     "chosen": "n0>n0.reroute:opt/reroute", "handler": "reroute"},
    ...     {"kind": "action", "node": "n0.reroute", "action": "[WALK] <bathroom> (1)"},
    ...     {"kind": "action", "node": "n0", "action": "[WALK] <sink> (3)"}], "wash hands", True)
    >>> [r["recovery"]["handler"] for r in CCGR(xg).retrieve(
    ...     {"task": "wash face", "action": "[WALK] <sink> (3)", "error": "CollisionDetected"})]
    ['reroute']
    """

    def __init__(self, graph: ExperienceGraph, pool: int = POOL, band: float = BAND):
        self.graph = graph
        self.index = CaseIndex()
        self.pool = max(int(pool), 1)
        self.band = band
        self.index.sync(graph.cases)

    def ranked(self, q: Query) -> dict[tuple[str, str], list[tuple[int, int]]]:
        """Each handler's best ``(score, case id)`` pairs, best first, from the index."""
        self.index.sync(self.graph.cases)
        n = self.index.size
        out: dict[tuple[str, str], list[tuple[int, int]]] = {}
        if n == 0:
            return out
        scores = np.zeros(n, dtype=np.int64)
        for key, w in q.weights():
            ids = self.index.postings(key)
            if ids is not None:
                scores[ids] += w
        for group in sorted(self.index.groups):
            ids = self.index.groups[group].view()
            s = scores[ids]
            hit = s > 0
            if not hit.any():
                continue
            keys = s[hit] * _TIE + ids[hit]
            if len(keys) > self.pool:
                keys = keys[np.argpartition(keys, len(keys) - self.pool)[-self.pool:]]
            keys = np.sort(keys)[::-1]
            out[group] = [divmod(x, _TIE) for x in keys.tolist()]
        return out

    def retrieve(self, context: dict[str, Any], k: int = 3) -> list[dict[str, Any]]:
        """The ``k`` best-matching recovery subgraphs for a failure context, best first.

        Each result: ``score`` (0..1), ``semantic`` and ``structural`` (0..1, of the best
        case), ``reason`` (what matched), ``case`` and ``task`` (the best case), ``nodes`` and
        ``edges`` (its subgraph), ``recovery`` (``kind, handler, success_rate, n,
        mean_steps`` over the handler's similar cases), ``failure_modes`` (errors matched
        and errors that followed the recovery) and ``candidate_actions`` (what was executed
        right after the recovery, with how often it then succeeded).
        """
        q = Query.of(context, self._prev)
        return _results(self.graph, q, self.ranked(q), k, self.band)


def brute_force_retrieve(graph: ExperienceGraph, context: dict[str, Any], k: int = 3,
                         pool: int = POOL, band: float = BAND,
                         prev: tuple[int, str, str] | None = None) -> list[dict[str, Any]]:
    """CCGR's scoring over every case of ``graph`` in turn, without the index.

    Returns exactly what ``CCGR(graph).retrieve(context, k)`` returns (the latency baseline).
    """
    q = Query.of(context, prev)
    buckets: dict[tuple[str, str], list[tuple[int, int]]] = defaultdict(list)
    for c in graph.cases:
        if c.kind is None:
            continue
        s = score(q, c)
        if s > 0:
            buckets[(c.kind, c.handler or "")].append((s, c.cid))
    ranked = {g: heapq.nlargest(pool, buckets[g]) for g in sorted(buckets)}
    return _results(graph, q, ranked, k, band)


# ---------------------------------------------------------------------------------------------
# the baseline: bag of words over whole episodes


def _episode_words(xg: ExperienceGraph, ep: int) -> Counter:
    g = xg.g
    words: Counter = Counter(tokens(xg.episodes[ep]["task"]))
    for i in range(xg.episodes[ep]["steps"]):
        a = f"ep{ep}/a{i}"
        if not g.has_node(a):
            continue
        d = g.nodes[a]
        words[d["name"].lower()] += 1
        words.update(o.lower() for o in d["objects"])
        o = g.nodes[f"ep{ep}/o{i}"]
        if not o["success"]:
            words[o["error"].lower()] += 1
        r = f"ep{ep}/r{i}"
        if g.has_node(r):
            words[g.nodes[r]["handler"].lower()] += 1
    return words


class FlatRetriever(_PrevTracker):
    """The flat baseline: TF-IDF cosine between the context's words and whole episodes.

    Each episode is one document (task words, action names, object classes, error types,
    handlers); the ``k`` most similar episodes that recovered from something are returned,
    each with its most used recovery, in the shape :meth:`CCGR.retrieve` returns
    (``structural`` is always 0).

    Examples
    --------
    >>> xg = ExperienceGraph()
    >>> _ = xg.add_episode([{"kind": "action", "node": "n0", "action": "[GRAB] <cup> (7)",
    ...     "e": 1.0, "eps": 0.1, "report": {"type": "Timeout"}, "chosen": "n0>n0:corr/retry",
    ...     "handler": "retry"}, {"kind": "action", "node": "n0", "action": "[GRAB] <cup> (7)"}],
    ...     "drink coffee", True)
    >>> r = FlatRetriever(xg).retrieve({"task": "drink tea", "action": "[GRAB] <cup> (7)",
    ...                                 "objects": ["cup"], "error": "Timeout"}, k=1)[0]
    >>> r["recovery"]["handler"], r["structural"]
    ('retry', 0.0)
    """

    def __init__(self, graph: ExperienceGraph):
        self.graph = graph
        self.docs: list[Counter] = []
        self.postings: dict[str, list[tuple[int, float]]] = defaultdict(list)
        self.df: Counter = Counter()
        self._norms: list[float] | None = None
        self._sync()

    def _sync(self) -> None:
        for ep in range(len(self.docs), len(self.graph.episodes)):
            words = _episode_words(self.graph, ep)
            self.docs.append(words)
            for w, tf in words.items():
                self.postings[w].append((ep, 1.0 + math.log(tf)))
                self.df[w] += 1
            self._norms = None

    def _idf(self, w: str) -> float:
        return math.log((len(self.docs) + 1) / (self.df.get(w, 0) + 1)) + 1.0

    def retrieve(self, context: dict[str, Any], k: int = 3) -> list[dict[str, Any]]:
        self._sync()
        if self._norms is None:
            self._norms = [math.sqrt(sum(((1.0 + math.log(tf)) * self._idf(w)) ** 2
                                         for w, tf in d.items())) or 1.0 for d in self.docs]
        name, objs = _parse(context.get("action"))
        qw: Counter = Counter(tokens(context.get("task", "")))
        qw.update(o.lower() for o in (context.get("objects") or objs))
        if name:
            qw[name.lower()] += 1
        if context.get("error"):
            qw[str(context["error"]).lower()] += 1
        qv = {w: (1.0 + math.log(tf)) * self._idf(w) for w, tf in qw.items()}
        qn = math.sqrt(sum(v * v for v in qv.values())) or 1.0
        acc: dict[int, float] = defaultdict(float)
        for w, v in qv.items():
            idf = self._idf(w)
            for ep, tfw in self.postings.get(w, ()):
                acc[ep] += v * tfw * idf
        ranked = sorted(((s / (qn * self._norms[ep]), ep) for ep, s in acc.items()
                         if self.graph.episode_cases[ep]), key=lambda t: (-t[0], -t[1]))
        return [self._result(ep, s, qw) for s, ep in ranked[:k]]

    def _result(self, ep: int, sim: float, qw: Counter) -> dict[str, Any]:
        xg = self.graph
        cases = [xg.cases[i] for i in xg.episode_cases[ep] if xg.cases[i].kind is not None]
        if not cases:
            cases_all = [xg.cases[i] for i in xg.episode_cases[ep]]
            return self._shape(ep, sim, qw, cases_all, None, [])
        counts = Counter(c.group for c in cases)
        group = max(counts, key=lambda g: (counts[g], -next(i for i, c in enumerate(cases)
                                                            if c.group == g)))
        return self._shape(ep, sim, qw, cases, group, [c for c in cases if c.group == group])

    def _shape(self, ep, sim, qw, cases, group, members) -> dict[str, Any]:
        xg = self.graph
        shared = sorted(w for w in qw if w in self.docs[ep])
        nodes: list[dict[str, Any]] = [{"id": f"ep{ep}", **_jsonable(xg.g.nodes[f"ep{ep}"])}]
        edges: list[dict[str, Any]] = []
        for c in members:
            cn, ce = xg.case_subgraph(c)
            nodes += [n for n in cn if n["type"] in (OUTCOME, RECOVERY)]
            edges += [e for e in ce if e["type"] == FLR]
        n = len(members)
        kind, handler = group if group else (None, None)
        rate = sum(c.worked for c in members) / n if n else 0.0
        steps = sum(c.steps for c in members) / n if n else 0.0
        modes = Counter((c.error, c.action) for c in cases)
        cand = Counter((c.next_action, c.next_objects) for c in members if c.next_action)
        task = xg.episodes[ep]["task"]
        return {
            "score": round(sim, 6), "semantic": round(sim, 6), "structural": 0.0,
            "reason": f"episode {task!r} shares the words {', '.join(shared) or '-'} "
                      f"(cosine {sim:.2f}); its most used recovery {kind}/{handler} worked in "
                      f"{sum(c.worked for c in members)} of {n}",
            "case": members[0].outcome if members else None, "task": task,
            "nodes": nodes, "edges": edges,
            "recovery": {"kind": kind, "handler": handler, "success_rate": round(rate, 6),
                         "n": n, "mean_steps": round(steps, 6)},
            "failure_modes": [{"error": e, "action": a, "stage": "before", "n": cnt}
                              for (e, a), cnt in modes.most_common()],
            "candidate_actions": [{"action": a, "objects": list(o), "n": cnt, "success_rate": None}
                                  for (a, o), cnt in cand.most_common()],
        }


# ---------------------------------------------------------------------------------------------
# policy hooks


def handler_evidence(edge: Edge, ctx: Context,
                     prior: float = EVIDENCE_PRIOR) -> tuple[float, float] | None:
    """``(success rate, weight)`` the retrieved results give ``edge``'s handler, or ``None``.

    The results whose recovery has the edge's kind and handler are pooled (success rates
    weighted by their case counts ``n``); the weight is ``relevance * n / (n + prior)`` with
    the relevance the best of their scores (0..1).

    >>> from hecg.emc import ErrorReport
    >>> from hecg.graph import CORR, Node
    >>> ctx = Context(Node("n0"), 1.0, ErrorReport("Timeout"), 0.0, {}, 1, extra={"retrieved": [
    ...     {"score": 1.0, "recovery": {"kind": "corr", "handler": "retry", "success_rate": 0.8,
    ...                                 "n": 5}}]})
    >>> handler_evidence(Edge("n0", "n0", CORR, "retry"), ctx)
    (0.8, 0.5)
    """
    results = (ctx.extra.get("retrieved") or []) if ctx.extra else []
    n = acc = 0.0
    rel = 0.0
    for r in results:
        rec = r.get("recovery") if isinstance(r, dict) else None
        if not rec or rec.get("handler") != edge.handler or rec.get("kind") != edge.kind:
            continue
        m = float(rec.get("n") or 0)
        if m <= 0:
            continue
        n += m
        acc += m * float(rec.get("success_rate") or 0.0)
        rel = max(rel, min(max(float(r.get("score") or 0.0), 0.0), 1.0))
    if n <= 0:
        return None
    return acc / n, rel * n / (n + prior)


def handler_steps(edge: Edge, ctx: Context) -> float:
    """Mean steps the retrieved recoveries of ``edge``'s handler took (1 when unknown)."""
    n = acc = 0.0
    for r in (ctx.extra.get("retrieved") or []) if ctx.extra else []:
        rec = r.get("recovery") if isinstance(r, dict) else None
        if not rec or rec.get("handler") != edge.handler or rec.get("kind") != edge.kind:
            continue
        m = float(rec.get("n") or 0)
        if m > 0 and rec.get("mean_steps") is not None:
            n += m
            acc += m * float(rec["mean_steps"])
    return acc / n if n else 1.0


class ExperienceValue:
    """``Q`` = the base value blended with the retrieved value of the edge's handler.

    ``Q = (1 - w) Q_base + w * success_rate * d ** (mean_steps - 1)`` with ``w`` from
    :func:`handler_evidence` and ``d`` = :data:`STEP_DISCOUNT`: a recovery that works as often
    but takes more steps is worth less, as in a discounted action value. With nothing
    retrieved for the edge, ``Q = Q_base`` exactly.

    >>> from hecg.emc import ErrorReport
    >>> from hecg.graph import CORR, Node
    >>> ctx = Context(Node("n0"), 1.0, ErrorReport("Timeout", handler="reposition"), 0.0, {}, 1)
    >>> e = Edge("n0", "n0", CORR, "retry")
    >>> ExperienceValue().q(e, ctx) == ProgressValue().q(e, ctx)
    True
    """

    def __init__(self, base=None, prior: float = EVIDENCE_PRIOR,
                 discount: float = STEP_DISCOUNT):
        self.base = base if base is not None else ProgressValue()
        self.prior = prior
        self.discount = discount

    def q(self, edge: Edge, ctx: Context) -> float:
        base = self.base.q(edge, ctx)
        ev = handler_evidence(edge, ctx, self.prior)
        if ev is None:
            return base
        rate, w = ev
        steps = handler_steps(edge, ctx)
        return (1.0 - w) * base + w * rate * self.discount ** max(steps - 1.0, 0.0)


class ExperienceRisk:
    """``R`` = the base risk plus the retrieved failure rate of the edge's handler.

    ``R = R_base + scale * w * (1 - success_rate)``; with nothing retrieved, ``R = R_base``.

    >>> from hecg.emc import ErrorReport
    >>> from hecg.graph import CORR, Node
    >>> ctx = Context(Node("n0"), 1.0, ErrorReport("Timeout"), 0.0, {}, 2)
    >>> e = Edge("n0", "n0", CORR, "retry")
    >>> ExperienceRisk().r(e, ctx) == FailureRisk().r(e, ctx)
    True
    """

    def __init__(self, base=None, scale: float = 1.0, prior: float = EVIDENCE_PRIOR):
        self.base = base if base is not None else FailureRisk()
        self.scale = scale
        self.prior = prior

    def r(self, edge: Edge, ctx: Context) -> float:
        base = self.base.r(edge, ctx)
        ev = handler_evidence(edge, ctx, self.prior)
        if ev is None:
            return base
        rate, w = ev
        return base + self.scale * w * (1.0 - rate)


def make_retriever(kind: str, experience: str | os.PathLike[str] | None
                   ) -> tuple[CCGR | FlatRetriever | None, ExperienceGraph | None]:
    """The retriever of ``--retrieval ccgr|flat|none`` over ``--experience PATH``.

    A missing experience file starts an empty graph (to be filled and saved); a corrupt one
    is a :class:`~hecg.exceptions.ConfigError`.

    >>> make_retriever("none", None)
    (None, None)
    """
    if kind == "none":
        return None, None
    if kind not in ("ccgr", "flat"):
        raise ConfigError(f"unknown retrieval {kind!r}; choose from none, ccgr, flat")
    xg = ExperienceGraph.load(experience) if experience and Path(experience).exists() \
        else ExperienceGraph()
    return (CCGR(xg) if kind == "ccgr" else FlatRetriever(xg)), xg


__all__ = ["ExperienceGraph", "CaseIndex", "Case", "Query", "CCGR", "FlatRetriever",
           "brute_force_retrieve", "ExperienceValue", "ExperienceRisk", "handler_evidence",
           "make_retriever", "tokens", "score", "score_parts", "NODE_TYPES", "EDGE_TYPES"]
