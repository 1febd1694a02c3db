"""The oracle planner: the dataset's gold program, and a replanner over it.

The replanner needs no language model: it re-approaches the failed node's object and
continues with the nominal remainder of the plan, leaving out actions the failure history
rejected. It is the L3 of the gold-program benchmarks and of the w/o-LLM ablation.
"""

from __future__ import annotations

from hecg.core.build import MOTION, near_object
from hecg.core.environment import Action
from hecg.core.events import LLMExchange


class OraclePlanner:
    """Plans from a fixed program (the gold program of a task)."""

    name = "oracle"

    def __init__(self, program: list[Action]):
        self.program = list(program)

    def plan(self) -> list[Action]:
        return list(self.program)

    def replan(self, request) -> tuple[list[Action], list[LLMExchange]]:
        """Re-approach the failed node's object, then the rest of the nominal plan.

        Actions in ``request.rejected`` are left out, so the new plan cannot repeat them.
        """
        rest = [a for a in request.remaining() if a.script() not in request.rejected]
        if not rest:
            return [], []
        first = rest[0]
        near = near_object(first)
        prefix = []
        if near is not None and first.name not in MOTION:
            room = request.env.room_of(near[1])
            if room is not None and room.id != near[1]:
                prefix.append(Action("WALK", ((room.class_name, room.id),)))
            prefix.append(Action("WALK", (near,)))
        return prefix + rest, []
