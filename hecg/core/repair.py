"""Missing-step repair: the actions that establish a refused action's missing preconditions.

When the simulator refuses an action for a missing step (EAI's ``missing_step`` runtime
class), its message lists the unmet preconditions as conditions, e.g. ``CLOSE(65, 1000)``
(the agent is not close to object 1000) or ``OPEN(1001)``. Each maps onto the primitive that
establishes it; the executor inserts them as a chain of correction nodes in front of the
refused action (the L1 handler ``repair_precondition``).

Examples
--------
>>> names = {1000: "fridge", 1001: "milk"}
>>> [a.script() for a in repair_actions(["CLOSE(65, 1000)", "OPEN(1000)"], names.get)]
['[WALK] <fridge> (1000)', '[OPEN] <fridge> (1000)']
>>> repair_actions(["not SITTING(65)"], names.get)[0].name
'STANDUP'
>>> repair_actions(["HOLDS_RH(65, any)"], names.get)
[]
"""

from __future__ import annotations

import re
from collections.abc import Callable

from hecg.core.environment import Action

# (negated?, relation) -> the action that makes the condition hold
STATE_FIX = {
    (False, "OPEN"): "OPEN", (True, "CLOSED"): "OPEN",
    (False, "CLOSED"): "CLOSE", (True, "OPEN"): "CLOSE",
    (False, "ON"): "SWITCHON", (True, "OFF"): "SWITCHON",
    (False, "OFF"): "SWITCHOFF", (True, "ON"): "SWITCHOFF",
    (False, "PLUGGED_IN"): "PLUGIN", (True, "PLUGGED_OUT"): "PLUGIN",
}
EDGE_FIX = {"CLOSE": "WALK", "INSIDE": "WALK", "FACING": "TURNTO", "HOLDS_RH": "GRAB",
            "HOLDS_LH": "GRAB", "HOLDS": "GRAB"}
_COND = re.compile(r"^(not\s+)?([A-Z_]+)\((\d+)(?:,\s*(\d+|any))?\)$")


def repair_actions(missing: list[str], class_of: Callable[[int], str | None],
                   character_id: int = 65) -> list[Action]:
    """The actions, in order, that establish the ``missing`` preconditions (readable text).

    Conditions nothing can establish (an unknown object, "holds anything") are left out.
    """
    out: list[Action] = []
    for text in missing:
        m = _COND.match(text.strip())
        if not m:
            continue
        neg, rel, a, b = bool(m.group(1)), m.group(2), int(m.group(3)), m.group(4)
        act = None
        if b is None:
            if a == character_id and neg and rel in ("SITTING", "LYING"):
                act = Action("STANDUP")
            elif (neg, rel) in STATE_FIX and class_of(a):
                act = Action(STATE_FIX[(neg, rel)], ((class_of(a), a),))
        elif not neg and a == character_id and b != "any" and rel in EDGE_FIX:
            target = int(b)
            if class_of(target):
                act = Action(EDGE_FIX[rel], ((class_of(target), target),))
        if act is not None and act not in out:
            out.append(act)
    # being close comes first: the other fixes need the agent next to the object
    out.sort(key=lambda x: 0 if x.name in ("STANDUP",) else 1 if x.name == "WALK" else 2)
    return out
