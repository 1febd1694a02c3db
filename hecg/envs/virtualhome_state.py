"""The simulator's state as a VirtualHome environment reads it: diffs between two states and
the canonical delta behind the state hash, both computed from the small deltas an
``EnvironmentState`` keeps over its base graph (never from the full graph), and the view of
a state the goal checker reads.

Examples
--------
>>> from hecg.envs.virtualhome_data import load_task, name_equivalence
>>> graph = load_task("11_1").graph
>>> state = EnvironmentState(graph, name_equivalence(), instance_selection=True)
>>> canonical_delta(state, graph)
{'added': [], 'removed': [], 'nodes': [], 'records': []}
>>> SimStateView(state, graph).class_name(65)
'character'
"""

from __future__ import annotations

from typing import Any

from virtualhome_eval.simulation.evolving_graph.environment import (
    EnvironmentGraph,
    EnvironmentState,
    Relation,
)

from hecg.envs.base import Condition

HOLDS = "HOLDS"
"""Pseudo relation of conditions: the character holds the object in either hand."""


def _effective(state: EnvironmentState, graph: EnvironmentGraph, key) -> set[int]:
    """The to-ids of the edges ``key = (from_id, relation)`` in ``state``."""
    ids = set(graph.get_node_ids_from(*key))
    ids.update(state._new_edges_from.get(key, ()))
    ids.difference_update(state._removed_edges_from.get(key, ()))
    return ids


def _cond(relation: str, from_id: int, to_id: int | None = None) -> dict[str, Any]:
    return Condition(relation, from_id, to_id).to_json()


def delta_diff(old: EnvironmentState, new: EnvironmentState, graph: EnvironmentGraph,
                ids: set[int]) -> dict[str, list]:
    """Conditions added and removed between two states, restricted to nodes in ``ids``.

    Only the entries of the two deltas are compared (an action touches a handful), never the
    whole graph.
    """
    added: list[tuple] = []
    removed: list[tuple] = []
    on, rn = old._new_edges_from, new._new_edges_from
    orm, nrm = old._removed_edges_from, new._removed_edges_from
    changed = _changed_keys(on, rn)
    changed.update(_changed_keys(orm, nrm))
    for key in changed:
        # an edge can only differ where the deltas do: skip a key of another node whose
        # delta entries name none of ``ids``
        if key[0] not in ids and ids.isdisjoint(
                _moved(on.get(key), rn.get(key)) | _moved(orm.get(key), nrm.get(key))):
            continue
        before, after = _effective(old, graph, key), _effective(new, graph, key)
        f, rel = key
        for t in after - before:
            if f in ids or t in ids:
                added.append((rel.name, f, t))
        for t in before - after:
            if f in ids or t in ids:
                removed.append((rel.name, f, t))
    for node_id in (old._new_nodes.keys() | new._new_nodes.keys()) & ids:
        a, b = old.get_node(node_id), new.get_node(node_id)
        if a is b:
            continue
        added += [(s.name, node_id, None) for s in b.states - a.states]
        removed += [(s.name, node_id, None) for s in a.states - b.states]
    return {"added": [_cond(*c) for c in sorted(added, key=_order)],
            "removed": [_cond(*c) for c in sorted(removed, key=_order)]}


def _changed_keys(before: dict, after: dict) -> set:
    """The keys whose entry differs between two deltas (each key looked up once: a key
    holds a relation, whose hash is slow)."""
    changed = {key for key, value in after.items() if before.get(key) != value}
    changed.update(key for key in before if key not in after)
    return changed


def _moved(before: set | None, after: set | None) -> set:
    """The to-ids in one of two delta entries but not in both."""
    return (before or set()) ^ (after or set())


def _order(c: tuple) -> tuple:
    return c[0], c[1], -1 if c[2] is None else c[2]


def canonical_delta(state: EnvironmentState, graph: EnvironmentGraph) -> dict[str, list]:
    """The state's delta against the base graph, normalised and sorted.

    The simulator's delta sets may hold entries with no effect (an added edge that is in the
    base graph, an edge both added and removed); only effective changes are kept.
    """
    added, removed = [], []
    for (f, rel), tos in state._new_edges_from.items():
        gone = state._removed_edges_from.get((f, rel), ())
        base = graph.get_node_ids_from(f, rel)
        added += [(f, rel.name, t) for t in tos if t not in gone and t not in base]
    for (f, rel), tos in state._removed_edges_from.items():
        base = graph.get_node_ids_from(f, rel)
        removed += [(f, rel.name, t) for t in tos if t in base]
    nodes = []
    for node_id, node in state._new_nodes.items():
        b = graph.get_node(node_id)
        if (b is None or node.states != b.states or node.properties != b.properties
                or node.class_name != b.class_name):
            nodes.append((node_id, node.class_name, sorted(s.name for s in node.states),
                          sorted(p.name for p in node.properties)))
    records = []
    for key, value in state.executor_data.items():
        records.append((repr(getattr(key[0], "name", key[0])), *map(repr, key[1:]),
                        *(repr(getattr(v, "id", getattr(v, "name", v))) for v in value)))
    return {"added": sorted(added), "removed": sorted(removed), "nodes": sorted(nodes),
            "records": sorted(records)}


class SimStateView:
    """A goal-checker view (:class:`hecg.envs.goals.StateView`) of a simulator state."""

    def __init__(self, state: EnvironmentState, graph: EnvironmentGraph):
        self._state, self._graph = state, graph

    def node_states(self, node_id: int) -> frozenset[str] | None:
        node = self._state.get_node(node_id)
        return None if node is None else frozenset(s.name for s in node.states)

    def has_edge(self, from_id: int, relation: str, to_id: int) -> bool:
        return has_edge(self._state, from_id, relation, to_id)

    def class_name(self, node_id: int) -> str | None:
        node = self._state.get_node(node_id)
        return None if node is None else node.class_name


def has_edge(state: EnvironmentState, from_id: int, relation: str, to_id: int) -> bool:
    a, b = state.get_node(from_id), state.get_node(to_id)
    if a is None or b is None:
        return False
    if relation == HOLDS:
        return (state.has_edge(a, Relation.HOLDS_RH, b)
                or state.has_edge(a, Relation.HOLDS_LH, b))
    rel = Relation.__members__.get(relation)
    return rel is not None and state.has_edge(a, rel, b)


def precondition_text(negate: bool, pre: dict) -> str:
    if "state" in pre:
        return Condition(pre["state"], int(pre["id"]), None, negate).describe()
    to = "any" if pre.get("to_id") == -1 else pre.get("to_id")
    return ("not " if negate else "") + f"{pre['relation']}({pre['from_id']}, {to})"
