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

import copy
import itertools
from collections.abc import Mapping
from typing import Any

from virtualhome_eval.simulation.evolving_graph.environment import (
    EnvironmentGraph,
    EnvironmentState,
    Relation,
    State,
)

from hecg.core.environment import Condition

HOLDS = "HOLDS"
"""Pseudo relation of conditions: the character holds the object in either hand."""

#: the simulator's relations and node states by name (the enums' ``__members__`` makes a
#: new mapping at every read: these are read at every condition checked)
RELATIONS: dict[str, Relation] = dict(Relation.__members__)
STATES: dict[str, State] = dict(State.__members__)


def _cond(relation: str, from_id: int, to_id: int | None = None) -> dict[str, Any]:
    """``Condition(relation, from_id, to_id).to_json()``, without making the condition."""
    if to_id is None:
        return {"relation": relation, "from_id": from_id}
    return {"relation": relation, "from_id": from_id, "to_id": to_id}


def delta_diff(old: EnvironmentState, new: EnvironmentState, graph: EnvironmentGraph,
                ids: set[int]) -> dict[str, list]:
    """Conditions added and removed between two states, restricted to nodes in ``ids``.

    Only the entries of the two deltas are compared (an action touches a handful), never the
    whole graph: an edge ``(from, relation, to)`` can only have changed where ``to`` entered
    or left the delta entry of ``(from, relation)``, and it is effective in a state when it
    is in the base graph or the state's added edges, and not in its removed edges.
    """
    added: list[tuple] = []
    removed: list[tuple] = []
    on, rn = old._new_edges_from, new._new_edges_from
    orm, nrm = old._removed_edges_from, new._removed_edges_from
    moved = _moved_ids(on, rn)
    for key, tos in _moved_ids(orm, nrm).items():
        moved[key] = moved[key] | tos if key in moved else tos
    for key, tos in moved.items():
        f, rel = key
        if f not in ids:
            tos = tos & ids
            if not tos:
                continue
        base = graph.get_node_ids_from(f, rel)
        o_add, o_rm = on.get(key, _NONE), orm.get(key, _NONE)
        n_add, n_rm = rn.get(key, _NONE), nrm.get(key, _NONE)
        for t in tos:
            was = (t in base or t in o_add) and t not in o_rm
            now = (t in base or t in n_add) and t not in n_rm
            if now and not was:
                added.append((rel.name, f, t))
            elif was and not now:
                removed.append((rel.name, f, t))
    for node_id in (old._new_nodes.keys() | new._new_nodes.keys()) & ids:
        a, b = old.get_node(node_id), new.get_node(node_id)
        if a is b:
            continue
        added += [(s.name, node_id, None) for s in b.states - a.states]
        removed += [(s.name, node_id, None) for s in a.states - b.states]
    return {"added": [_cond(*c) for c in sorted(added, key=_order)],
            "removed": [_cond(*c) for c in sorted(removed, key=_order)]}


class StepDiff(Mapping):
    """The :func:`delta_diff` of one step, made when it is first read.

    A step's diff is only read where something shows or records it (a session, a front
    end); the two states it compares never change once the simulator has made them, so
    making it later gives the same diff. Copied, pickled or compared, it is the plain dict.

    Examples
    --------
    >>> from hecg.envs.virtualhome_data import load_task, name_equivalence
    >>> graph = load_task("11_1").graph
    >>> state = EnvironmentState(graph, name_equivalence(), instance_selection=True)
    >>> diff = StepDiff(state, state, graph, {65})
    >>> diff == {"added": [], "removed": []}, diff
    (True, {'added': [], 'removed': []})
    """

    __slots__ = ("_args", "_value")

    def __init__(self, old: EnvironmentState, new: EnvironmentState, graph: EnvironmentGraph,
                 ids: set[int]):
        self._args: tuple | None = (old, new, graph, ids)
        self._value: dict[str, list] | None = None

    def _diff(self) -> dict[str, list]:
        if self._value is None:
            self._value = delta_diff(*self._args)
            self._args = None       # the states are not kept once the diff is made
        return self._value

    def __getitem__(self, key: str) -> list:
        return self._diff()[key]

    def __iter__(self):
        return iter(self._diff())

    def __len__(self) -> int:
        return len(self._diff())

    def __repr__(self) -> str:
        return repr(self._diff())

    def __reduce__(self):
        return dict, (self._diff(),)

    def __deepcopy__(self, memo: dict) -> dict[str, list]:
        return copy.deepcopy(self._diff(), memo)


_NONE: frozenset = frozenset()


def _moved_ids(before: dict, after: dict) -> dict:
    """``{key: to-ids in one of the two entries but not in both}`` for the keys whose entry
    differs between two deltas.

    The simulator makes a state's deltas by copying the previous ones (the same key objects,
    in the same order) and adding to them, so the two are walked side by side while their
    keys are the same objects, without hashing a key (a key holds a relation, whose hash is
    slow); from the first key that is not, they are compared by lookup.
    """
    out = {}
    n = 0
    for (kb, vb), (ka, va) in zip(before.items(), after.items(), strict=False):
        if kb is not ka:
            break
        if vb != va:
            out[ka] = vb ^ va
        n += 1
    for key, value in itertools.islice(after.items(), n, None):
        held = before.get(key)
        if held != value:
            out[key] = (held or _NONE) ^ value
    for key, value in itertools.islice(before.items(), n, None):
        if key not in after:
            out[key] = set(value)
    return out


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
    """Whether the edge ``(from_id, relation, to_id)`` exists in ``state`` (``HOLDS``: either
    hand), as ``state.has_edge`` of its two nodes says: the state's delta and base graph are
    read directly (a condition is checked before and after every action)."""
    new, base = state._new_nodes, state._graph._node_map
    if (from_id not in new and from_id not in base) or (to_id not in new and to_id not in base):
        return False        # no such node (``state.get_node`` gives None)
    if relation == HOLDS:
        return (_has_edge(state, from_id, Relation.HOLDS_RH, to_id)
                or _has_edge(state, from_id, Relation.HOLDS_LH, to_id))
    rel = RELATIONS.get(relation)
    return rel is not None and _has_edge(state, from_id, rel, to_id)


def node_of(state: EnvironmentState, node_id: int) -> Any:
    """``state.get_node(node_id)``, read directly."""
    node = state._new_nodes.get(node_id)
    return state._graph._node_map.get(node_id) if node is None else node


def _has_edge(state: EnvironmentState, from_id: int, rel: Relation, to_id: int) -> bool:
    # EnvironmentState.has_edge over its delta, then its base graph's, with the key made once
    key = (from_id, rel)
    removed = state._removed_edges_from.get(key)
    if removed is not None and to_id in removed:
        return False
    added = state._new_edges_from.get(key)
    if added is not None and to_id in added:
        return True
    return to_id in state._graph._edge_map.get(key, ())


def precondition_text(negate: bool, pre: dict) -> str:
    if "state" in pre:
        return Condition(pre["state"], int(pre["id"]), None, negate).describe()
    to = "any" if pre.get("to_id") == -1 else pre.get("to_id")
    return ("not " if negate else "") + f"{pre['relation']}({pre['from_id']}, {to})"
