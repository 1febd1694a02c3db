"""VirtualHome scene 1 on eai-eval's evolving-graph simulator, as an :class:`Environment`.

The 342 tasks of EAI's VirtualHome set (``task_ids()``) each come with an initial scene graph,
a gold program and symbolic goals. :class:`VirtualHomeEnv` loads one task, executes actions
one at a time in the simulator and reports what changed.

The simulator keeps its world as an ``EnvironmentState``: a delta (changed nodes, added and
removed edges) over a fixed base graph. Every successful action yields a new state, so the
diff of a step and the state hash are computed from those small deltas, never from the full
graph (``to_dict()`` lists ~5700 edges).

Examples
--------
>>> env = VirtualHomeEnv("11_1")
>>> env.task_name
'Turn on light'
>>> [a.script() for a in gold_program("11_1")][:2]
['[WALK] <bedroom> (67)', '[WALK] <floor_lamp> (1000)']
>>> for a in gold_program("11_1"):
...     obs = env.execute(a)
>>> obs.status, obs.diff["added"]
('ok', [{'relation': 'ON', 'from_id': 1000}])
>>> env.goal_report().success
True
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import json
import math
import os
import re
import time
from dataclasses import dataclass
from functools import cache, lru_cache
from typing import Any

import virtualhome_eval
from virtualhome_eval.simulation.evolving_graph import eval_utils
from virtualhome_eval.simulation.evolving_graph import utils as vh_utils
from virtualhome_eval.simulation.evolving_graph.environment import (
    EnvironmentGraph,
    EnvironmentState,
    Property,
    Relation,
    State,
)
from virtualhome_eval.simulation.evolving_graph.execution import (
    ExecutionInfo,
    ScriptExecutor,
    _get_room_node,
)
from virtualhome_eval.simulation.evolving_graph.scripts import Action as SimAction
from virtualhome_eval.simulation.evolving_graph.scripts import Script, ScriptLine, ScriptObject

from hecg.envs.base import (
    OK,
    REFUSED,
    UNKNOWN_ACTION,
    Action,
    Condition,
    GoalReport,
    Observation,
    SceneObject,
)
from hecg.envs.goals import check_goals, split_goals
from hecg.error_types import RuntimeClass
from hecg.exceptions import EnvSetupError, UnknownTaskError

CHARACTER_ID = 65
"""The acting character of scene 1."""

SCENE_ID = 1
PACKAGE_ROOT = os.path.dirname(virtualhome_eval.__file__)
DATASET_ROOT = os.path.join(PACKAGE_ROOT, "dataset",
                            "programs_processed_precond_nograb_morepreconds")
RESOURCE_ROOT = os.path.join(PACKAGE_ROOT, "resources", "virtualhome")
_RUN_DIR = os.path.join(f"TrimmedTestScene{SCENE_ID}_graph", "results_intentions_march-13-18")

HOLDS = "HOLDS"
"""Pseudo relation of conditions: the character holds the object in either hand."""

SIM_ERROR_CLASSES = {
    0: RuntimeClass.WRONG_TEMPORAL_ORDER.value,
    1: RuntimeClass.MISSING_STEP.value,
    2: RuntimeClass.AFFORDANCE.value,
    3: RuntimeClass.UNSEEN_OBJECT.value,
    4: RuntimeClass.ADDITIONAL_STEP.value,
}
"""Simulator error codes (``ExecutionInfo.get_error_type()``) -> runtime class (5: none)."""

_LINE = re.compile(r"\s*\[(\w+)\]\s*(.*)$")
_ARG = re.compile(r"<([^>]+)>\s*\(\s*(?:\d+\.)?(\d+)\s*\)")
_EMPTY_DIFF: dict[str, list] = {"added": [], "removed": []}


# Dataset access, cached once per process
###############################################################################


@lru_cache(maxsize=1)
def _name_equivalence() -> dict:
    return vh_utils.load_name_equivalence()


@lru_cache(maxsize=1)
def _id2task() -> dict[str, str]:
    with open(os.path.join(RESOURCE_ROOT, "id2task.json")) as f:
        return json.load(f)


@lru_cache(maxsize=1)
def _task_goals() -> dict[str, Any]:
    with open(os.path.join(RESOURCE_ROOT, "task_state_LTL_formula_accurate.json")) as f:
        return json.load(f)[f"scene_{SCENE_ID}"]


def _natural_key(task_id: str) -> tuple:
    return tuple(int(p) if p.isdigit() else p for p in re.split(r"[_]", task_id))


@lru_cache(maxsize=1)
def _task_ids() -> tuple[str, ...]:
    return tuple(sorted(_id2task(), key=_natural_key))


def task_ids() -> list[str]:
    """The 342 task ids of scene 1, in numeric order (``"7_1"`` before ``"11_1"``).

    Examples
    --------
    >>> ids = task_ids()
    >>> len(ids), ids[0] in ids
    (342, True)
    """
    return list(_task_ids())


def task_name(task_id: str) -> str:
    """The name of a task, e.g. ``"Turn on light"``.

    Examples
    --------
    >>> task_name("11_1")
    'Turn on light'
    """
    _check_task(task_id)
    return _id2task()[task_id]


def _check_task(task_id: str) -> None:
    if task_id not in _id2task():
        close = difflib.get_close_matches(str(task_id), _task_ids(), n=3)
        hint = f" (close: {', '.join(close)})" if close else ""
        raise UnknownTaskError(f"unknown VirtualHome task id {task_id!r}{hint}")


def parse_program_line(line: str) -> Action:
    """An :class:`Action` from a dataset program line such as ``[WALK] <sink> (1.247)``.

    Examples
    --------
    >>> parse_program_line("[PUTBACK] <bowl> (1.1001) <cupboard> (1.229)").script()
    '[PUTBACK] <bowl> (1001) <cupboard> (229)'
    >>> parse_program_line("[STANDUP]")
    Action(name='STANDUP', args=())
    """
    m = _LINE.match(line)
    if not m:
        raise EnvSetupError(f"not a program line: {line!r}")
    return Action(m.group(1).upper(), tuple((c, int(i)) for c, i in _ARG.findall(m.group(2))))


@dataclass(frozen=True)
class TaskData:
    """One task of the dataset: its scene, gold program and goals."""

    task_id: str
    task_name: str
    description: str
    graph: EnvironmentGraph
    final_graph: dict
    gold: tuple[Action, ...]
    node_goals: tuple[dict, ...]
    edge_goals: tuple[dict, ...]
    action_goals: tuple[str, ...]


@cache
def _program(task_id: str) -> tuple[str, tuple[Action, ...]]:
    _check_task(task_id)
    path = os.path.join(DATASET_ROOT, "executable_programs", _RUN_DIR, f"file{task_id}.txt")
    try:
        with open(path) as f:
            lines = f.read().splitlines()
    except OSError as e:
        raise EnvSetupError(f"VirtualHome dataset file missing: {e.filename}") from e
    description = lines[1].strip() if len(lines) > 1 else ""
    return description, tuple(parse_program_line(ln) for ln in lines if ln.startswith("["))


@lru_cache(maxsize=64)
def load_task(task_id: str) -> TaskData:
    """Load (and cache) a task; raises :class:`UnknownTaskError` for an unknown id."""
    description, gold = _program(task_id)
    path = os.path.join(DATASET_ROOT, "init_and_final_graphs", _RUN_DIR, f"file{task_id}.json")
    try:
        with open(path) as f:
            graphs = json.load(f)
    except OSError as e:
        raise EnvSetupError(f"VirtualHome dataset file missing: {e.filename}") from e
    name = _id2task()[task_id]
    nodes, edges, actions = split_goals(_task_goals()[name][task_id]["vh_goal"])
    return TaskData(task_id, name, description, EnvironmentGraph(graphs["init_graph"]),
                    graphs["final_graph"], gold, tuple(nodes), tuple(edges), tuple(actions))


def gold_program(task_id: str) -> list[Action]:
    """The dataset's gold program of a task (zero-argument actions included).

    Examples
    --------
    >>> [a.name for a in gold_program("11_1")]
    ['WALK', 'WALK', 'FIND', 'TOUCH', 'SWITCHON']
    """
    return list(_program(task_id)[1])


# Simulator state helpers
###############################################################################


def _effective(state: EnvironmentState, graph: EnvironmentGraph, key) -> set[int]:
    """The to-ids of the edges ``key = (from_id, relation)`` in ``state``."""
    ids = set(graph.get_node_ids_from(*key))
    ids.update(state._new_edges_from.get(key, ()))
    ids.difference_update(state._removed_edges_from.get(key, ()))
    return ids


def _cond(relation: str, from_id: int, to_id: int | None = None) -> dict[str, Any]:
    return Condition(relation, from_id, to_id).to_json()


def _delta_diff(old: EnvironmentState, new: EnvironmentState, graph: EnvironmentGraph,
                ids: set[int]) -> dict[str, list]:
    """Conditions added and removed between two states, restricted to nodes in ``ids``.

    Only the entries of the two deltas are compared (an action touches a handful), never the
    whole graph.
    """
    added: list[tuple] = []
    removed: list[tuple] = []
    on, rn = old._new_edges_from, new._new_edges_from
    orm, nrm = old._removed_edges_from, new._removed_edges_from
    for key in on.keys() | rn.keys() | orm.keys() | nrm.keys():
        if on.get(key) == rn.get(key) and orm.get(key) == nrm.get(key):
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


def _order(c: tuple) -> tuple:
    return c[0], c[1], -1 if c[2] is None else c[2]


def _canonical_delta(state: EnvironmentState, graph: EnvironmentGraph) -> dict[str, list]:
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


class _SimStateView:
    """A goal-checker view (:class:`hecg.envs.goals.StateView`) of a simulator state."""

    def __init__(self, state: EnvironmentState, graph: EnvironmentGraph):
        self._state, self._graph = state, graph

    def node_states(self, node_id: int) -> frozenset[str] | None:
        node = self._state.get_node(node_id)
        return None if node is None else frozenset(s.name for s in node.states)

    def has_edge(self, from_id: int, relation: str, to_id: int) -> bool:
        return _has_edge(self._state, from_id, relation, to_id)

    def class_name(self, node_id: int) -> str | None:
        node = self._state.get_node(node_id)
        return None if node is None else node.class_name


def _has_edge(state: EnvironmentState, from_id: int, relation: str, to_id: int) -> bool:
    a, b = state.get_node(from_id), state.get_node(to_id)
    if a is None or b is None:
        return False
    if relation == HOLDS:
        return (state.has_edge(a, Relation.HOLDS_RH, b)
                or state.has_edge(a, Relation.HOLDS_LH, b))
    rel = Relation.__members__.get(relation)
    return rel is not None and state.has_edge(a, rel, b)


def _precondition_text(negate: bool, pre: dict) -> str:
    if "state" in pre:
        return Condition(pre["state"], int(pre["id"]), None, negate).describe()
    to = "any" if pre.get("to_id") == -1 else pre.get("to_id")
    return ("not " if negate else "") + f"{pre['relation']}({pre['from_id']}, {to})"


# The environment
###############################################################################


@dataclass(frozen=True)
class VirtualHomeSnapshot:
    """A copy of a :class:`VirtualHomeEnv`'s world (simulator delta) and executed actions."""

    task_id: str
    delta: tuple
    executed: tuple[Action, ...]


class VirtualHomeEnv:
    """One EAI VirtualHome task (scene 1) on the evolving-graph simulator.

    Parameters
    ----------
    task_id : a task id such as ``"11_1"`` (see :func:`task_ids`).

    Examples
    --------
    >>> env = VirtualHomeEnv("11_1")
    >>> obs = env.execute(Action("SWITCHON", (("floor_lamp", 1000),)))
    >>> obs.status, obs.sim_error, obs.missing_preconditions
    ('refused', 'missing_step', ['CLOSE(65, 1000)'])
    >>> env.execute(Action("FLY", (("floor_lamp", 1000),))).status
    'unknown_action'
    >>> env.expected_outcome(Action("WALK", (("floor_lamp", 1000),)))
    [Condition(relation='CLOSE', from_id=65, to_id=1000, negate=False)]
    """

    character_id = CHARACTER_ID

    def __init__(self, task_id: str):
        self.task = load_task(task_id)
        self.task_id = task_id
        self.task_name = self.task.task_name
        self._graph = self.task.graph
        self._nodes = {n.id: n for n in self._graph.get_nodes()}
        self._vocabulary = dict(action_vocabulary())
        self.reset()

    # episode ---------------------------------------------------------------

    def reset(self) -> None:
        """Back to the task's initial state, with no executed actions."""
        self._state = EnvironmentState(self._graph, _name_equivalence(), instance_selection=True)
        self.executed: list[Action] = []

    def reinit_sensors(self) -> None:
        """No-op: the simulator's sensors never fail (see :mod:`hecg.envs.faults`)."""

    def human_reset(self) -> None:
        """No-op: the simulator has no hardware to fault (see :mod:`hecg.envs.faults`)."""

    @property
    def sim_state(self) -> EnvironmentState:
        """The simulator's current ``EnvironmentState`` (read it, do not change it)."""
        return self._state

    # acting ----------------------------------------------------------------

    def _vet(self, action: Action) -> str | None:
        arity = self._vocabulary.get(action.name)
        if arity is None:
            close = difflib.get_close_matches(action.name, self._vocabulary, n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            return f"unknown action {action.name}{hint}"
        if len(action.args) != arity:
            return f"{action.name} takes {arity} argument(s), got {len(action.args)}"
        for c, i in action.args:
            if i not in self._nodes and self._state.get_node(i) is None:
                return f"no object with id {i} in the scene (<{c}>)"
        return None

    def execute(self, action: Action) -> Observation:
        """Try one action in the simulator; a failed action is reported, never raised.

        Returns an :class:`Observation` with status ``ok``, ``refused`` (with the
        simulator's message, runtime class and missing preconditions) or ``unknown_action``;
        ``diff`` lists the changed conditions that involve the character or the action's
        objects, ``perceived`` the action's object ids.
        """
        start = time.perf_counter()
        ids = action.object_ids
        problem = self._vet(action)
        if problem is not None:
            return Observation(action, UNKNOWN_ACTION, problem, diff=_copy_diff(_EMPTY_DIFF),
                               perceived=ids, elapsed_s=time.perf_counter() - start)
        line = ScriptLine(SimAction[action.name],
                          [ScriptObject(c, i) for c, i in action.args], 1)
        info = ExecutionInfo(eval_mode=True)
        old = self._state
        crash = ""
        try:
            new = next(ScriptExecutor.call_action_method(Script([line]), old, info, 0), None)
        except Exception as e:  # the simulator raises for some unsupported actions
            new, crash = None, str(e) or type(e).__name__
        if new is None:
            message = info.get_error_string() or crash or f"the simulator refused {action.script()}"
            sim_error = SIM_ERROR_CLASSES.get(info.get_error_type())
            missing = [_precondition_text(n, p) for n, p in info.missing_preconds]
            sim_error, missing = self._refine_refusal(action, message, sim_error, missing)
            return Observation(
                action, REFUSED, message, sim_error=sim_error, missing_preconditions=missing,
                diff=_copy_diff(_EMPTY_DIFF), perceived=ids,
                elapsed_s=time.perf_counter() - start)
        self._state = new
        self.executed.append(action)
        diff = _delta_diff(old, new, self._graph, {CHARACTER_ID, *ids})
        return Observation(action, OK, diff=diff, perceived=ids,
                           elapsed_s=time.perf_counter() - start)

    def _closed_containers(self, obj_id: int) -> list[int]:
        """Closed, openable non-room objects that ``obj_id`` is inside."""
        state = self._state
        out = []
        for cid in sorted(state.get_node_ids_from(obj_id, Relation.INSIDE)):
            node = state.get_node(cid)
            if node is not None and node.category != "Rooms" and \
                    State.CLOSED in node.states and Property.CAN_OPEN in node.properties:
                out.append(cid)
        return out

    def _refine_refusal(self, action: Action, message: str, sim_error: str | None,
                        missing: list[str]) -> tuple[str | None, list[str]]:
        """Say what a refusal is missing where the simulator's own report misleads.

        - putting something into a closed container that can open is a missing ``OPEN`` of
          the container, not an affordance error (the simulator calls it "not open or is not
          openable" for both);
        - grabbing an object "inside other closed thing" is missing the ``OPEN`` of that
          container (the simulator names the object itself).
        """
        if action.name == "PUTIN" and len(action.args) == 2 and sim_error == "affordance":
            dest = self._state.get_node(action.args[1][1])
            if dest is not None and State.CLOSED in dest.states and \
                    Property.CAN_OPEN in dest.properties:
                return "missing_step", [f"CLOSE({CHARACTER_ID}, {dest.id})", f"OPEN({dest.id})"]
        if "inside other closed thing" in message and action.args:
            obj = action.args[0][1]
            boxes = self._closed_containers(obj)
            if boxes:
                fixed = [m for m in missing if m != f"OPEN({obj})"]
                for b in boxes:
                    fixed += [f"CLOSE({CHARACTER_ID}, {b})", f"OPEN({b})"]
                return sim_error, fixed
        return sim_error, missing

    def perturb(self, remove=(), add=()) -> dict[str, list]:
        """Change the world outside any action (what a fault does); returns the diff.

        ``remove`` and ``add`` are :class:`Condition` s (``negate`` ignored). Removing a hold
        (``HOLDS``, ``HOLDS_RH``, ``HOLDS_LH``) also puts the object back where it was
        grabbed from (the simulator's grab record), so that it can be grabbed again.

        Examples
        --------
        >>> env = VirtualHomeEnv("11_1")
        >>> env.perturb(add=[Condition("OPEN", 1000)])["added"]
        [{'relation': 'OPEN', 'from_id': 1000}]
        """
        old, new = self._state, self._state.change_state([])
        touched = {CHARACTER_ID}
        for cond in remove:
            touched.update(_ids(cond))
            self._edit(new, cond, present=False)
        for cond in add:
            touched.update(_ids(cond))
            self._edit(new, cond, present=True)
        self._state = new
        return _delta_diff(old, new, self._graph, touched)

    def _edit(self, state: EnvironmentState, cond: Condition, present: bool) -> None:
        node = state.get_node(cond.from_id)
        if node is None:
            return
        if cond.to_id is None:
            value = State.__members__.get(cond.relation)
            if value is not None and (value in node.states) != present:
                changed = node.copy()
                (changed.states.add if present else changed.states.discard)(value)
                state.change_node(changed)
            return
        other = state.get_node(cond.to_id)
        if other is None:
            return
        if cond.relation == HOLDS:
            rels = [Relation.HOLDS_RH] if present else [Relation.HOLDS_RH, Relation.HOLDS_LH]
        else:
            rel = Relation.__members__.get(cond.relation)
            rels = [] if rel is None else [rel]
        for rel in rels:
            if present:
                state.add_edge(node, rel, other)
                continue
            held = state.has_edge(node, rel, other)
            state.delete_edge(node, rel, other)
            record = state.executor_data.get((SimAction.GRAB, other.id))
            if held and rel in (Relation.HOLDS_RH, Relation.HOLDS_LH) and record:
                dest, dest_rel = record
                state.add_edge(other, dest_rel, state.get_node(dest.id))
                del state.executor_data[(SimAction.GRAB, other.id)]

    # sensing ---------------------------------------------------------------

    def holds(self, cond: Condition) -> bool:
        """Whether a condition holds now (``HOLDS`` means either hand).

        Examples
        --------
        >>> env = VirtualHomeEnv("11_1")
        >>> env.holds(Condition("INSIDE", 65, 201)), env.holds(Condition("ON", 1000, None, True))
        (True, True)
        """
        if cond.to_id is None:
            node = self._state.get_node(cond.from_id)
            value = State.__members__.get(cond.relation)
            result = node is not None and value is not None and value in node.states
        else:
            result = _has_edge(self._state, cond.from_id, cond.relation, cond.to_id)
        return result != cond.negate

    def expected_outcome(self, action: Action) -> list[Condition]:
        """The post-conditions the action should establish (from the simulator's semantics).

        ``HOLDS`` stands for either hand. Actions without a state effect (``TOUCH``,
        ``LOOKAT``, ``DRINK``, ...) give ``[]``.

        Examples
        --------
        >>> env = VirtualHomeEnv("11_1")
        >>> [c.describe() for c in env.expected_outcome(Action("WALK", (("bedroom", 67),)))]
        ['INSIDE(65, 67)']
        >>> [c.describe() for c in env.expected_outcome(Action("STANDUP"))]
        ['not SITTING(65)', 'not LYING(65)']
        """
        ch, name, ids = CHARACTER_ID, action.name, action.object_ids
        x = ids[0] if ids else None
        y = ids[1] if len(ids) > 1 else None
        if name in ("WALK", "RUN") and x is not None:
            node = self._state.get_node(x)
            if node is not None and node.category == "Rooms":
                return [Condition("INSIDE", ch, x)]
            return [Condition("CLOSE", ch, x)]
        simple = {
            "FIND": lambda: [Condition("CLOSE", ch, x)],
            "GRAB": lambda: [Condition(HOLDS, ch, x)],
            "OPEN": lambda: [Condition("OPEN", x)],
            "CLOSE": lambda: [Condition("CLOSED", x)],
            "SWITCHON": lambda: [Condition("ON", x)],
            "SWITCHOFF": lambda: [Condition("OFF", x)],
            "PLUGIN": lambda: [Condition("PLUGGED_IN", x)],
            "PLUGOUT": lambda: [Condition("PLUGGED_OUT", x)],
            "PUTBACK": lambda: [Condition("ON", x, y)],
            "PUTIN": lambda: [Condition("INSIDE", x, y)],
            "POUR": lambda: [Condition("INSIDE", x, y)],
            "SIT": lambda: [Condition("SITTING", ch), Condition("ON", ch, x)],
            "LIE": lambda: [Condition("LYING", ch), Condition("ON", ch, x)],
            "STANDUP": lambda: [Condition("SITTING", ch, None, True),
                                Condition("LYING", ch, None, True)],
            "TURNTO": lambda: [Condition("FACING", ch, x)],
            "DROP": lambda: [Condition(HOLDS, ch, x, True)],
            "RELEASE": lambda: [Condition(HOLDS, ch, x, True)],
            "PUTON": lambda: [Condition("ON", x, ch), Condition(HOLDS, ch, x, True)],
            "PUTOFF": lambda: [Condition("ON", x, ch, True)],
            "WIPE": lambda: [Condition("CLEAN", x)],
            "WASH": lambda: [Condition("CLEAN", x)],
            "RINSE": lambda: [Condition("CLEAN", x)],
            "SCRUB": lambda: [Condition("CLEAN", x)],
        }
        if name == "PUTOBJBACK" and x is not None:
            record = self._state.executor_data.get((SimAction.GRAB, x))
            out = [Condition(HOLDS, ch, x, True)]
            if record:
                out.append(Condition(record[1].name, x, record[0].id))
            return out
        if name in simple and (x is not None or name == "STANDUP"):
            return simple[name]()
        return []

    # the scene -------------------------------------------------------------

    def action_vocabulary(self) -> dict[str, int]:
        """Action name -> number of object arguments."""
        return dict(self._vocabulary)

    def _relevant_ids(self) -> list[int]:
        ids: list[int] = []
        for a in self.task.gold:
            ids += a.object_ids
        for g in self.task.node_goals:
            ids.append(g["id"])
        for g in self.task.edge_goals:
            ids += [g["from_id"], g["to_id"]]
        return [i for i in dict.fromkeys(ids) if i in self._nodes and i != CHARACTER_ID]

    def _scene_object(self, node) -> SceneObject:
        room = _get_room_node(self._state, node)
        return SceneObject(node.class_name, node.id, tuple(sorted(p.name for p in node.properties)),
                           None if room is None else room.class_name)

    def objects(self) -> list[SceneObject]:
        """Every object of the scene: the task's relevant objects first (those of the gold
        program and the goals, in that order), then the others by id."""
        relevant = self._relevant_ids()
        rest = sorted(set(self._nodes) - set(relevant))
        return [self._scene_object(self._state.get_node(i)) for i in relevant + rest]

    def alternatives(self, object_id: int) -> list[SceneObject]:
        """Other instances of the same class, nearest first (same room first, then by the
        distance between bounding-box centres, then by id).

        Examples
        --------
        >>> env = VirtualHomeEnv("11_1")
        >>> [(o.id, o.room) for o in env.alternatives(103)]
        [(106, 'bedroom'), (356, 'home_office')]
        """
        node = self._state.get_node(object_id)
        if node is None:
            return []
        room = _get_room_node(self._state, node)
        others = [self._state.get_node(n.id) for n in self._graph.get_nodes_by_attr(
            "class_name", node.class_name) if n.id != object_id]

        def key(other):
            other_room = _get_room_node(self._state, other)
            same = room is not None and other_room is not None and other_room.id == room.id
            return (0 if same else 1, _distance(node, other), other.id)

        return [self._scene_object(o) for o in sorted(others, key=key)]

    def room_of(self, object_id: int) -> SceneObject | None:
        """The room an object is in now (a room is its own room)."""
        node = self._state.get_node(object_id)
        room = None if node is None else _get_room_node(self._state, node)
        return None if room is None else self._scene_object(room)

    # goals -----------------------------------------------------------------

    def goal_report(self, executed: list[Action] | None = None) -> GoalReport:
        """Node / edge / action goal status of the current state.

        ``executed`` defaults to the actions this environment carried out since the reset.
        """
        return check_goals(_SimStateView(self._state, self._graph), self.task.node_goals,
                           self.task.edge_goals, self.task.action_goals,
                           self.executed if executed is None else executed)

    # snapshots -------------------------------------------------------------

    def snapshot(self) -> VirtualHomeSnapshot:
        """A deep copy of the world (the simulator's delta) and the executed actions."""
        s = self._state
        delta = copy.deepcopy((s._new_nodes, s._new_edges_from, s._removed_edges_from,
                               s.executor_data, s._script_objects, s._max_node_id))
        return VirtualHomeSnapshot(self.task_id, delta, tuple(self.executed))

    def restore(self, snap: VirtualHomeSnapshot) -> None:
        """Go back to a snapshot (it stays usable for further restores)."""
        if snap.task_id != self.task_id:
            raise ValueError(f"snapshot of task {snap.task_id} restored into {self.task_id}")
        state = EnvironmentState(self._graph, _name_equivalence(), instance_selection=True)
        (state._new_nodes, state._new_edges_from, state._removed_edges_from,
         state.executor_data, state._script_objects, state._max_node_id) = copy.deepcopy(snap.delta)
        self._state = state
        self.executed = list(snap.executed)

    def state_hash(self) -> str:
        """sha256 (hex) of the task id and the world's normalised delta against the base graph.

        Equal worlds give equal hashes, however they were reached.
        """
        payload = json.dumps([self.task_id, _canonical_delta(self._state, self._graph)],
                             separators=(",", ":"))
        return hashlib.sha256(payload.encode()).hexdigest()


def _ids(cond: Condition) -> tuple[int, ...]:
    return (cond.from_id,) if cond.to_id is None else (cond.from_id, cond.to_id)


def _copy_diff(diff: dict[str, list]) -> dict[str, list]:
    return {"added": list(diff["added"]), "removed": list(diff["removed"])}


def _distance(a, b) -> float:
    if a.bounding_box is None or b.bounding_box is None:
        return math.inf
    return math.dist(a.bounding_box.center, b.bounding_box.center)


@lru_cache(maxsize=1)
def _vocabulary() -> tuple[tuple[str, int], ...]:
    vocab = {name: n for name, (_, n) in eval_utils.valid_actions.items()}
    for name in _GOLD_ONLY_ACTIONS:
        vocab.setdefault(name, SimAction[name].value[1])
    return tuple(vocab.items())


_GOLD_ONLY_ACTIONS = ("PLUGIN", "PLUGOUT")
"""Actions the gold programs use beyond ``eval_utils.valid_actions`` (checked by a test)."""


def action_vocabulary() -> dict[str, int]:
    """Action name -> argument count: EAI's ``valid_actions`` plus what the gold programs use.

    Examples
    --------
    >>> v = action_vocabulary()
    >>> v["PUTBACK"], v["STANDUP"], v["PLUGIN"]
    (2, 0, 1)
    """
    return dict(_vocabulary())
