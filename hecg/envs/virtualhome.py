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
import time
from dataclasses import dataclass

from virtualhome_eval.simulation.evolving_graph.environment import (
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

from hecg.core.environment import (
    OK,
    REFUSED,
    UNKNOWN_ACTION,
    Action,
    Condition,
    GoalReport,
    Observation,
    SceneObject,
)
from hecg.envs.goals import check_goals
from hecg.envs.virtualhome_data import (
    CHARACTER_ID,
    DATASET_ROOT,
    PACKAGE_ROOT,
    RESOURCE_ROOT,
    SCENE_ID,
    TaskData,
    action_vocabulary,
    gold_program,
    load_task,
    name_equivalence,
    parse_program_line,
    task_ids,
    task_name,
)
from hecg.envs.virtualhome_preconditions import MOVES, STAND, precondition_table
from hecg.envs.virtualhome_state import (
    HOLDS,
    RELATIONS,
    STATES,
    SimStateView,
    StepDiff,
    canonical_delta,
    delta_diff,
    has_edge,
    node_of,
    precondition_text,
)
from hecg.error_types import RuntimeClass

SIM_ERROR_CLASSES = {
    0: RuntimeClass.WRONG_TEMPORAL_ORDER.value,
    1: RuntimeClass.MISSING_STEP.value,
    2: RuntimeClass.AFFORDANCE.value,
    3: RuntimeClass.UNSEEN_OBJECT.value,
    4: RuntimeClass.ADDITIONAL_STEP.value,
}
"""Simulator error codes (``ExecutionInfo.get_error_type()``) -> runtime class (5: none)."""

_EMPTY_DIFF: dict[str, list] = {"added": [], "removed": []}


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
        self._nodes = self.task.nodes_by_id     # shared by the task's episodes, read only
        self._vocabulary = action_vocabulary()     # a copy of its own
        self._preconditions = precondition_table(task_id)   # shared by the task's episodes
        self.reset()

    @property
    def task_description(self) -> str:
        """The dataset's description of the task (:class:`~hecg.core.environment.DescribesTask`)."""
        return self.task.description

    # episode ---------------------------------------------------------------

    def reset(self) -> None:
        """Back to the task's initial state, with no executed actions."""
        self._state = EnvironmentState(self._graph, name_equivalence(), instance_selection=True)
        self.executed: list[Action] = []
        self._pristine = True

    @property
    def pristine(self) -> bool:
        """Whether the world is the task's initial state: reset, and nothing executed,
        perturbed or restored since (what may be derived once per task is derived there)."""
        return self._pristine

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
        self._pristine = False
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
            missing = [precondition_text(n, p) for n, p in info.missing_preconds]
            sim_error, missing = self._refine_refusal(action, message, sim_error, missing)
            return Observation(
                action, REFUSED, message, sim_error=sim_error, missing_preconditions=missing,
                diff=_copy_diff(_EMPTY_DIFF), perceived=ids,
                elapsed_s=time.perf_counter() - start)
        self._state = new
        self.executed.append(action)
        diff = StepDiff(old, new, self._graph, {CHARACTER_ID, *ids})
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
        self._pristine = False
        old, new = self._state, self._state.change_state([])
        touched = {CHARACTER_ID}
        for cond in remove:
            touched.update(_ids(cond))
            self._edit(new, cond, present=False)
        for cond in add:
            touched.update(_ids(cond))
            self._edit(new, cond, present=True)
        self._state = new
        return delta_diff(old, new, self._graph, touched)

    def _edit(self, state: EnvironmentState, cond: Condition, present: bool) -> None:
        node = state.get_node(cond.from_id)
        if node is None:
            return
        if cond.to_id is None:
            value = STATES.get(cond.relation)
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
            rel = RELATIONS.get(cond.relation)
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
            node = node_of(self._state, cond.from_id)
            value = STATES.get(cond.relation)
            result = node is not None and value is not None and value in node.states
        else:
            result = has_edge(self._state, cond.from_id, cond.relation, cond.to_id)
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

    def preconditions(self, action: Action) -> list[tuple[Condition, Action]]:
        """What ``action`` needs of the state, each with the action that establishes it (the
        assertions of an assertion-style method, checked with :meth:`holds`): standing up
        before a walk, holding the object it puts or pours, being close to its object (the
        target of a put), the target of a ``PUTIN`` open, the closed containers of a grabbed
        object open. What depends on the scene alone is made once per task and action
        (:mod:`hecg.envs.virtualhome_preconditions`).

        Examples
        --------
        >>> env = VirtualHomeEnv("11_1")
        >>> [(c.describe(), a.script()) for c, a in env.preconditions(
        ...     Action("SWITCHON", (("light", 245),)))]
        [('CLOSE(65, 245)', '[WALK] <light> (245)')]
        >>> env.preconditions(Action("WALK", (("bedroom", 67),)))[0][1].script()
        '[STANDUP]'
        """
        if action.name in MOVES:
            return [STAND[0]] if self.holds(STAND[0][0]) is False else [STAND[1]]
        fixed, grabbed = self._preconditions.fixed(action, self._state)
        if grabbed is None:
            return list(fixed)
        out = list(fixed)
        for c in self._closed_containers(grabbed):
            out.append(self._preconditions.open_first(self._state.get_node(c).class_name, c))
        return out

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
        return check_goals(SimStateView(self._state, self._graph), self.task.node_goals,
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
        state = EnvironmentState(self._graph, name_equivalence(), instance_selection=True)
        (state._new_nodes, state._new_edges_from, state._removed_edges_from,
         state.executor_data, state._script_objects, state._max_node_id) = copy.deepcopy(snap.delta)
        self._state = state
        self.executed = list(snap.executed)
        self._pristine = False

    def state_hash(self) -> str:
        """sha256 (hex) of the task id and the world's normalised delta against the base graph.

        Equal worlds give equal hashes, however they were reached.
        """
        payload = json.dumps([self.task_id, canonical_delta(self._state, self._graph)],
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


__all__ = ["VirtualHomeEnv", "VirtualHomeSnapshot", "HOLDS", "SIM_ERROR_CLASSES", "CHARACTER_ID",
           "SCENE_ID", "PACKAGE_ROOT", "DATASET_ROOT", "RESOURCE_ROOT", "TaskData",
           "action_vocabulary", "gold_program", "load_task", "name_equivalence",
           "parse_program_line", "task_ids", "task_name"]
