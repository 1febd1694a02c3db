"""The experience graph (the model): executed episodes as typed nodes (task, state, action,
outcome, recovery) joined by typed edges, and every failure outcome read back as a
:class:`Case` with its context and recovery chain."""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import networkx as nx

from hecg.ccgr.schema import (
    ACTION,
    CAUSES,
    EDGE_TYPES,
    ENABLES,
    FLR,
    FORMAT,
    NEXT,
    NO_ERROR,
    NODE_TYPES,
    OUTCOME,
    RECOVERY,
    START,
    STATE,
    TASK,
    VERSION,
    shape_problem,
    show,
)
from hecg.core.environment import Action
from hecg.exceptions import ConfigError, HECGError
from hecg.io.jsonvalues import decode_float
from hecg.io.safeio import atomic_write, locked
from hecg.io.safeio import load as load_json
from hecg.vocab import StepKind

_STOP = frozenset({"a", "an", "the", "to", "of", "in", "on", "and", "with", "for", "at",
                   "into", "from", "up", "off", "some", "my", "your", "it"})
_WORD = re.compile(r"[a-z0-9_]+")


def tokens(text: str) -> frozenset[str]:
    """The task-name tokens matched semantically (lower case, stop words dropped).

    >>> sorted(tokens("27_2 Wash the clothes"))
    ['27_2', 'clothes', 'wash']
    """
    return frozenset(t for t in _WORD.findall(str(text).lower()) if t not in _STOP)


def parse_script(script: str | None) -> tuple[str, tuple[str, ...]]:
    """An action script's name and object classes (an unparsable script: its upper-cased text).

    >>> parse_script("[PUTBACK] <cup> (7) <table> (2)"), parse_script("walk"), parse_script(None)
    (('PUTBACK', ('cup', 'table')), ('WALK', ()), ('', ()))
    """
    if not script:
        return "", ()
    try:
        a = Action.from_script(script)
    except HECGError:
        return str(script).strip().upper(), ()
    return a.name, tuple(c for c, _ in a.args)


def attempt_bucket(attempt: int) -> int:
    """The attempt count as matched: 0, 1, 2, or 3 for three and more."""
    return min(int(attempt), 3)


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
            e = decode_float(ev.get("e")) or 0.0
            ans = ev.get("answer")
            return cls(kind, str(ev.get("node", "")), ev.get("action"),
                       kind == StepKind.ACTION and e > (decode_float(ev.get("eps")) or 0.0),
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
        :func:`hecg.research.sweep.merge_experience`), so that a merge happens once.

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

    @property
    def n_cases(self) -> int:
        """How many failure cases (as :class:`~hecg.ccgr.store.ExperienceStore` counts
        them, without reading them)."""
        return len(self.cases)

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
            if s.kind != StepKind.ACTION:
                continue
            name, objs = parse_script(s.action)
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
            if s.kind == StepKind.ACTION and s.failed:
                self._add_case(f"ep{ep}/o{i}")
        return ep

    def _recovery(self, ep: int, i: int, s: _Step, steps: list[_Step]) -> str | None:
        chosen, handler, level, by = s.chosen, s.handler, s.correction, "policy"
        if i + 1 < len(steps) and steps[i + 1].kind == StepKind.OVERRIDE:
            o = steps[i + 1]
            chosen, handler, level, by = o.chosen, o.handler, o.correction, "human"
        kind, key_handler = _edge_kind(chosen)
        if kind is None:
            return None
        worked = recovered = False
        clean, cost, answer, replanned = True, 0, None, False
        for t in steps[i + 1:]:
            cost += t.kind != StepKind.HUMAN      # a human's answer is no step of its own
            if t.kind != StepKind.ACTION:
                answer = answer or t.answer
                replanned = replanned or (t.kind == StepKind.REPLAN and t.new_plan > 0)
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
        from hecg.records.session import read_session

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
        nodes = [{"id": n, **jsonable(g.nodes[n])} for n in ids]
        edges = [{"source": u, "target": v, "type": k}
                 for u in ids for v, keys in g.succ[u].items() if v in keep for k in keys]
        return nodes, edges

    # -- persistence --------------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        out = {"format": FORMAT, "version": VERSION, "episodes": self.episodes,
               "nodes": [[n, jsonable(d)] for n, d in self.g.nodes(data=True)],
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
        atomic_write(path, text, error=ConfigError, replace_kind="an experience file")

    @classmethod
    @contextlib.contextmanager
    def updating(cls, path: str | os.PathLike[str]) -> Iterator[ExperienceGraph]:
        """Load ``path`` (an absent file is an empty graph), let the block add to it, save.

        The whole load -> add -> save holds the file's lock (:func:`hecg.io.safeio.locked`), so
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
            raise ConfigError(f"{what} has version {show(version)}; "
                              f"this hecg reads version {VERSION}")
        problem = shape_problem(data)
        if problem is not None:
            raise ConfigError(f"{what} is damaged: {problem}")
        from hecg.io.safeio import text_ok

        if not text_ok(data):
            raise ConfigError(f"{what} is damaged: a string holds a lone surrogate or a NUL")
        try:
            return cls.from_json(data)
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise ConfigError(f"{what} is damaged: {type(exc).__name__}: "
                              f"{show(str(exc), 120)}") from None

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


def jsonable(d: dict[str, Any]) -> dict[str, Any]:
    """Node attributes as JSON holds them (tuples as lists)."""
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
