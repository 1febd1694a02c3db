"""Action-name repair and grounding of object names to ids (the L1 handler ``repair_name``).

A planner may misspell an action (``WLAK``), use a synonym-like name (``TURN_ON``), or name
an object by class only, or with an id that is not in the scene. These functions map such
actions onto the environment's vocabulary and objects.

Examples
--------
>>> correct_action_name("WLAK", {"WALK": 1, "GRAB": 1})
'WALK'
>>> correct_action_name("turn on", {"SWITCHON": 1, "WALK": 1})
'SWITCHON'
>>> correct_action_name("FLY", {"WALK": 1}) is None
True
"""

from __future__ import annotations

import difflib

from hecg.core.environment import Action, Environment, SceneObject

# Names planners use for the same primitive.
ALIASES = {
    "TURNON": "SWITCHON", "TURNOFF": "SWITCHOFF", "SWITCH_ON": "SWITCHON",
    "SWITCH_OFF": "SWITCHOFF", "PICKUP": "GRAB", "PICK": "GRAB", "TAKE": "GRAB",
    "PLACE": "PUTBACK", "PUT": "PUTBACK", "PUTON_TOP": "PUTBACK", "GOTO": "WALK", "GO": "WALK",
    "MOVETO": "WALK", "LOOK": "LOOKAT", "SEARCH": "FIND", "LOCATE": "FIND", "INSERT": "PUTIN",
    "SITDOWN": "SIT", "STAND": "STANDUP", "LIEDOWN": "LIE",
}


def _norm(name: str) -> str:
    return "".join(ch for ch in name.upper() if ch.isalnum() or ch == "_")


def correct_action_name(name: str, vocabulary: dict[str, int]) -> str | None:
    """The vocabulary's action closest to ``name`` (``None`` when nothing is close)."""
    n = _norm(name)
    if n in vocabulary:
        return n
    flat = n.replace("_", "")
    if flat in vocabulary:
        return flat
    if flat in ALIASES and ALIASES[flat] in vocabulary:
        return ALIASES[flat]
    close = difflib.get_close_matches(flat, list(vocabulary), n=1, cutoff=0.75)
    return close[0] if close else None


def ground_object(class_name: str, env: Environment, object_id: int | None = None,
                  near: int | None = None) -> SceneObject | None:
    """The scene object a name refers to.

    An exact ``(class, id)`` pair wins; else an object of that class (the task's relevant
    objects come first in ``env.objects()``, then the same room as ``near``); else the
    closest class name by spelling.
    """
    objs = env.objects()
    if object_id is not None:
        for o in objs:
            if o.id == object_id and o.class_name == class_name:
                return o
    key = class_name.lower().replace(" ", "_")
    same = [o for o in objs if o.class_name == key]
    if not same:
        names = sorted({o.class_name for o in objs})
        close = difflib.get_close_matches(key, names, n=1, cutoff=0.8)
        same = [o for o in objs if close and o.class_name == close[0]]
    if not same:
        return None
    if near is not None:
        room = env.room_of(near)
        if room is not None:
            in_room = [o for o in same if o.room == room.class_name]
            if in_room:
                return in_room[0]
    return same[0]


def repair_action(action: Action, env: Environment) -> Action | None:
    """The action with its name corrected and its objects grounded (``None``: cannot)."""
    vocab = env.action_vocabulary()
    name = correct_action_name(action.name, vocab)
    if name is None:
        return None
    args = []
    prev = None
    for cls, oid in action.args:
        obj = ground_object(cls, env, oid, near=prev)
        if obj is None:
            return None
        args.append((obj.class_name, obj.id))
        prev = obj.id
    if vocab.get(name, len(args)) != len(args):
        return None
    return Action(name, tuple(args))
