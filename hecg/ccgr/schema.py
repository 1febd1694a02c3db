"""The experience graph's schema: node and edge types, the fields each node type holds, the
node types each edge type joins, and the check of a saved graph against it (run before
anything is built from a file).

>>> shape_problem({"nodes": [], "edges": [], "episodes": []}) is None
True
>>> print(shape_problem({"nodes": [["ep0", {"type": "task"}]], "edges": [], "episodes": []}))
node 'ep0': episode is not int
"""

from __future__ import annotations

import math
from typing import Any

FORMAT = "hecg-experience"
VERSION = 1

TASK, STATE, ACTION, OUTCOME, RECOVERY = "task", "state", "action", "outcome", "recovery"
NODE_TYPES = (TASK, STATE, ACTION, OUTCOME, RECOVERY)
CAUSES, ENABLES, FLR, NEXT = "causes", "enables", "failure_leads_to_recovery", "next"
EDGE_TYPES = (CAUSES, ENABLES, FLR, NEXT)

START = "START"               # the preceding action of an episode's first step
NO_ERROR = "None"             # the EMC type of a successful outcome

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


def show(x: Any, n: int = 60) -> str:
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
        return f"node {show(nid)} is not [id, fields]"
    kind = attrs.get("type")
    if kind not in NODE_TYPES:
        return f"node {show(nid)} has no known type"
    for name, want in _FIELDS[kind].items():
        if not _type_ok(attrs.get(name), want):
            return f"node {show(nid)}: {name} is not {want}"
    for name, value in attrs.items():
        if name not in _FIELDS[kind] and isinstance(value, (dict, list)):
            return f"node {show(nid)}: {show(name)} is not a plain value"
    own = f"ep{attrs['episode']}" + (f"/{_LETTER[kind]}{attrs['step']}" if kind != TASK else "")
    if nid != own:
        return f"node {show(nid)} should be named {own!r} (its episode and step)"
    return None


def shape_problem(data: dict[str, Any]) -> str | None:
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
            return f"node {show(item)} is not [id, fields]"
        problem = _node_problem(*item)
        if problem is not None:
            return problem
        if item[0] in types:
            return f"node {show(item[0])} appears twice"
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
            return f"node {show(nid)} belongs to no episode"
        if kind != TASK and attrs["step"] >= episodes[ep]["steps"]:
            return f"node {show(nid)}: step {attrs['step']} beyond its episode's steps"
        if kind in (ACTION, OUTCOME):
            for letter in "sao":
                if f"ep{ep}/{letter}{attrs['step']}" not in types:
                    return f"node {show(nid)} lacks ep{ep}/{letter}{attrs['step']}"
    for item in edges:
        if not (isinstance(item, list) and len(item) == 3
                and all(isinstance(x, str) for x in item)):
            return f"edge {show(item)} is not [source, target, type]"
        u, v, k = item
        if k not in EDGE_TYPES or u not in types or v not in types:
            return f"edge {show(u)} -> {show(v)} ({show(k)}) is not a typed edge between nodes"
        a, b = types[u], types[v]
        if (a["type"], b["type"]) not in _ENDS[k] or a["episode"] != b["episode"]:
            return f"edge {show(u)} -> {show(v)}: a {k} edge cannot join these nodes"
    return None
