"""Goal checking for EAI's VirtualHome tasks: node, edge and action goals.

A task's ``vh_goal`` holds node goals (``{id, class_name, state}``: the node must have the
state), edge goals (``{from_id, relation_type, to_id}``: the edge must exist) and action goals
(an ordered list of groups such as ``"LOOKAT|WATCH"``: the executed actions must contain one
action of each group, in that order).

The checker here differs from EAI's scorer on purpose: every edge goal is counted (EAI's
``scene_evaluate_wID`` stops after the first matched one), action goals keep their order and
their duplicates (EAI puts them through ``set()``), and zero-argument actions such as ``SLEEP``
count like any other (EAI's plan parser drops them).

Examples
--------
>>> view = GraphDictView({"nodes": [{"id": 1, "class_name": "lamp", "states": ["ON"]}],
...                       "edges": []})
>>> report = check_goals(view, [{"id": 1, "class_name": "lamp", "state": "ON"}], [],
...                      ["SWITCHON"], ["WALK", "SWITCHON"])
>>> report.success, report.met, report.total
(True, 2, 2)
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any, Protocol

from hecg.core.environment import Action, GoalReport


class StateView(Protocol):
    """Read access to a world state, as the goal checker needs it."""

    def node_states(self, node_id: int) -> frozenset[str] | None:
        """The state names of a node (``None`` if there is no such node)."""

    def has_edge(self, from_id: int, relation: str, to_id: int) -> bool:
        """Whether the edge exists."""

    def class_name(self, node_id: int) -> str | None:
        """The class name of a node (``None`` if there is no such node)."""


class GraphDictView:
    """A :class:`StateView` over a graph dict (``{"nodes": [...], "edges": [...]}``).

    Use it for the dataset's ``final_graph`` or a simulator ``to_dict()``.

    Examples
    --------
    >>> v = GraphDictView({"nodes": [{"id": 65, "class_name": "character", "states": []},
    ...                              {"id": 7, "class_name": "cup", "states": []}],
    ...                    "edges": [{"from_id": 65, "relation_type": "HOLDS_RH", "to_id": 7}]})
    >>> v.has_edge(65, "HOLDS_RH", 7), v.class_name(7), v.node_states(9)
    (True, 'cup', None)
    """

    def __init__(self, graph: dict[str, Any]):
        self._nodes = {n["id"]: n for n in graph["nodes"]}
        self._edges = {(e["from_id"], e["relation_type"], e["to_id"]) for e in graph["edges"]}

    def node_states(self, node_id: int) -> frozenset[str] | None:
        node = self._nodes.get(node_id)
        return None if node is None else frozenset(node.get("states", ()))

    def has_edge(self, from_id: int, relation: str, to_id: int) -> bool:
        return (from_id, relation, to_id) in self._edges

    def class_name(self, node_id: int) -> str | None:
        node = self._nodes.get(node_id)
        return None if node is None else node.get("class_name")


def split_goals(vh_goal: dict[str, Any]) -> tuple[list[dict], list[dict], list[str]]:
    """Node goals, edge goals and action goals of a task's ``vh_goal`` entry.

    Node and edge goals are deduplicated (first occurrence kept, order kept); action goals
    are kept as they are, duplicates included.

    Examples
    --------
    >>> g = {"goal": [{"id": 1, "class_name": "tv", "state": "ON"},
    ...               {"id": 1, "class_name": "tv", "state": "ON"},
    ...               {"from_id": 65, "relation_type": "FACING", "to_id": 1}],
    ...      "actions": ["LOOKAT|WATCH", "LOOKAT|WATCH"]}
    >>> nodes, edges, actions = split_goals(g)
    >>> len(nodes), len(edges), actions
    (1, 1, ['LOOKAT|WATCH', 'LOOKAT|WATCH'])
    """
    nodes, edges = [], []
    for goal in vh_goal.get("goal", []):
        if {"id", "state"} <= goal.keys():
            nodes.append(goal)
        elif {"from_id", "relation_type", "to_id"} <= goal.keys():
            edges.append(goal)
        else:
            raise ValueError(f"goal is neither a node nor an edge goal: {goal!r}")
    return dedupe_node_goals(nodes), dedupe_edge_goals(edges), list(vh_goal.get("actions", []))


def dedupe_node_goals(goals: Iterable[dict]) -> list[dict]:
    """Node goals without repeats of the same ``(id, state)``, order kept."""
    return _dedupe(goals, lambda g: (g["id"], g["state"]))


def dedupe_edge_goals(goals: Iterable[dict]) -> list[dict]:
    """Edge goals without repeats of the same ``(from_id, relation_type, to_id)``, order kept."""
    return _dedupe(goals, lambda g: (g["from_id"], g["relation_type"], g["to_id"]))


def _dedupe(goals, key):
    seen, out = set(), []
    for g in goals:
        k = key(g)
        if k not in seen:
            seen.add(k)
            out.append(g)
    return out


def match_action_goals(groups: Sequence[str], executed: Sequence[Action | str]) -> list[bool]:
    """Which action-goal groups the executed actions meet, as an ordered subsequence.

    Finds the largest number of groups that can be matched, in order, by distinct executed
    actions (a group ``"A|B"`` is matched by an ``A`` or a ``B``), and returns for every group
    whether it is part of that match.

    Examples
    --------
    >>> match_action_goals(["LOOKAT|WATCH", "DRINK"], ["WALK", "WATCH", "DRINK"])
    [True, True]
    >>> match_action_goals(["DRINK", "DRINK"], ["DRINK"])
    [True, False]
    >>> match_action_goals(["SLEEP", "WATCH"], ["WATCH", "SLEEP"])
    [True, False]
    """
    names = [a.name if isinstance(a, Action) else str(a).strip().strip("[]").upper()
             for a in executed]
    options = [{o.strip().upper().replace(" ", "") for o in g.split("|")} for g in groups]
    m, n = len(options), len(names)
    # best[i][j]: most groups of options[i:] matched within names[j:]
    best = [[0] * (n + 1) for _ in range(m + 1)]
    for i in range(m - 1, -1, -1):
        for j in range(n - 1, -1, -1):
            take = best[i + 1][j + 1] + 1 if names[j] in options[i] else 0
            best[i][j] = max(take, best[i + 1][j], best[i][j + 1])
    matched = [False] * m
    i = j = 0
    while i < m and j < n:
        if names[j] in options[i] and best[i][j] == best[i + 1][j + 1] + 1:
            matched[i] = True
            i, j = i + 1, j + 1
        elif best[i][j] == best[i][j + 1]:
            j += 1
        else:
            i += 1
    return matched


def check_goals(state_view: StateView, node_goals: Sequence[dict], edge_goals: Sequence[dict],
                action_goals: Sequence[str], executed_actions: Sequence[Action | str]) -> GoalReport:
    """Goal status of a world state and an executed action sequence.

    Parameters
    ----------
    state_view : the world state (see :class:`StateView`).
    node_goals : ``{id, class_name, state}`` dicts; met iff the node has the state.
    edge_goals : ``{from_id, relation_type, to_id}`` dicts; met iff the edge exists.
    action_goals : groups such as ``"LOOKAT|WATCH"``, met as an ordered subsequence of the
        executed action names (see :func:`match_action_goals`).
    executed_actions : the actions that were carried out (``Action`` or names).

    Identical node and edge goals count once.

    Examples
    --------
    >>> view = GraphDictView({"nodes": [{"id": 65, "class_name": "character", "states": []},
    ...                                 {"id": 3, "class_name": "bed", "states": []}],
    ...                       "edges": [{"from_id": 65, "relation_type": "ON", "to_id": 3}]})
    >>> r = check_goals(view, [{"id": 65, "class_name": "character", "state": "LYING"}],
    ...                 [{"from_id": 65, "relation_type": "ON", "to_id": 3}], ["SLEEP"], [])
    >>> (r.node_met, r.edge_met, r.action_met), r.unmet
    ((0, 1, 0), ['LYING(character.65)', 'action SLEEP'])
    """
    node_goals = dedupe_node_goals(node_goals)
    edge_goals = dedupe_edge_goals(edge_goals)
    unmet: list[str] = []

    def name(i: int, class_name: str | None = None) -> str:
        return f"{class_name or state_view.class_name(i) or 'node'}.{i}"

    node_met = 0
    for g in node_goals:
        states = state_view.node_states(g["id"])
        if states is not None and g["state"] in states:
            node_met += 1
        else:
            unmet.append(f"{g['state']}({name(g['id'], g.get('class_name'))})")
    edge_met = 0
    for g in edge_goals:
        if state_view.has_edge(g["from_id"], g["relation_type"], g["to_id"]):
            edge_met += 1
        else:
            unmet.append(f"{g['relation_type']}({name(g['from_id'])}, {name(g['to_id'])})")
    matched = match_action_goals(action_goals, executed_actions)
    for group, ok in zip(action_goals, matched, strict=True):
        if not ok:
            unmet.append("action " + " or ".join(o.strip() for o in group.split("|")))
    return GoalReport(len(node_goals), node_met, len(edge_goals), edge_met,
                      len(action_goals), sum(matched), unmet)
