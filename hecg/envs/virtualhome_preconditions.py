"""What a VirtualHome action needs of the state: the assertions of an assertion-style method.

Each precondition comes with the action that establishes it (standing up before a walk,
holding the object that is put or poured, being close to the action's object, the target of
a ``PUTIN`` open, the closed containers of a grabbed object open). Most of them depend on
the scene alone (which objects exist, their class, whether one is a room, whether it can
open): that part is made once per task and action (:class:`PreconditionTable`, shared by
the task's episodes like its nodes). What depends on the state is read at each call:
whether the character sits (before a walk) and which closed containers hold a grabbed
object.

Examples
--------
>>> from hecg.envs.virtualhome_data import load_task
>>> task = load_task("11_1")
>>> table = PreconditionTable(task.nodes_by_id)
>>> light = Action("SWITCHON", (("light", 245),))
>>> [(c.describe(), a.script()) for c, a in table.fixed(light, task.graph)[0]]
[('CLOSE(65, 245)', '[WALK] <light> (245)')]
>>> table.fixed(light, task.graph) is table.fixed(light, task.graph)
True
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from functools import lru_cache
from typing import Any

from virtualhome_eval.simulation.evolving_graph.environment import Property

from hecg.core.environment import Action, Condition
from hecg.envs.virtualhome_data import CHARACTER_ID, load_task
from hecg.envs.virtualhome_state import HOLDS

Pair = tuple[Condition, Action]

#: the actions that move the character: it must not sit (else not lie) first
MOVES = frozenset({"WALK", "RUN", "FIND"})
#: standing up, the recovery of a character that sits, then of one that lies
STAND = ((Condition("SITTING", CHARACTER_ID, None, True), Action("STANDUP")),
         (Condition("LYING", CHARACTER_ID, None, True), Action("STANDUP")))
_HELD = frozenset({"PUTBACK", "PUTIN", "POUR", "PUTOBJBACK", "DROP", "RELEASE", "PUTON"})
_ONTO = frozenset({"PUTBACK", "PUTIN", "POUR"})       # close to the target, not the object
_NOT_NEAR = frozenset({"DROP", "RELEASE", "PUTON", "PUTOFF", "STANDUP"})


def fixed_preconditions(action: Action, node_of: Callable[[int], Any]
                        ) -> tuple[tuple[Pair, ...], int | None]:
    """The preconditions of ``action`` (not a move) that depend on the scene alone, in the
    order they are asserted, and the object whose closed containers are asserted open
    after them (a ``GRAB``'s object; ``None`` otherwise). ``node_of`` gives a scene node
    by id (``None``: no such object, nothing is asserted about it)."""
    name, ids = action.name, action.object_ids

    def named(i: int) -> tuple[str, int] | None:
        node = node_of(i)
        return (node.class_name, i) if node is not None else None

    x = named(ids[0]) if ids else None
    y = named(ids[1]) if len(ids) > 1 else None
    if x is None:
        return (), None
    out: list[Pair] = []
    if name in _HELD:
        out.append((Condition(HOLDS, CHARACTER_ID, x[1]), Action("GRAB", (x,))))
    near = y if name in _ONTO and y is not None else x
    room = node_of(near[1])
    if name not in _NOT_NEAR and room is not None and room.category != "Rooms":
        out.append((Condition("CLOSE", CHARACTER_ID, near[1]), Action("WALK", (near,))))
    if name == "PUTIN" and y is not None:
        target = node_of(y[1])
        if target is not None and Property.CAN_OPEN in target.properties:
            out.append((Condition("CLOSED", y[1], None, True), Action("OPEN", (y,))))
    return tuple(out), (x[1] if name == "GRAB" else None)


class PreconditionTable:
    """The scene-only preconditions of each action of one task, made on first use.

    An action is kept only when every object it names is one of the scene's initial
    objects (``nodes``): their class, category and properties never change, and they are
    never removed; an action naming any other id is worked out again at every call.
    """

    def __init__(self, nodes: Mapping[int, Any]):
        self._nodes = nodes
        # by (name, args): the action's own hash is a Python function, the tuple's is not
        self._fixed: dict[tuple, tuple[tuple[Pair, ...], int | None]] = {}
        self._open: dict[tuple[str, int], Pair] = {}

    def fixed(self, action: Action, state: Any) -> tuple[tuple[Pair, ...], int | None]:
        """:func:`fixed_preconditions` of ``action`` in ``state`` (the simulator's), kept
        where its objects allow."""
        key = (action.name, action.args)
        hit = self._fixed.get(key)
        if hit is None:
            hit = fixed_preconditions(action, state.get_node)
            if all(i in self._nodes for i in action.object_ids[:2]):
                self._fixed[key] = hit
        return hit

    def open_first(self, class_name: str, box: int) -> Pair:
        """The assertion that closed container ``box`` is open, and its ``OPEN``."""
        key = (class_name, box)
        pair = self._open.get(key)
        if pair is None:
            pair = self._open[key] = (Condition("CLOSED", box, None, True),
                                      Action("OPEN", (key,)))
        return pair


@lru_cache(maxsize=64)
def precondition_table(task_id: str) -> PreconditionTable:
    """The :class:`PreconditionTable` of a task, one for all its episodes (as
    :func:`~hecg.envs.virtualhome_data.load_task` keeps one scene)."""
    return PreconditionTable(load_task(task_id).nodes_by_id)


__all__ = ["PreconditionTable", "precondition_table", "fixed_preconditions", "MOVES", "STAND"]
