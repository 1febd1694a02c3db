"""The counts of the reference programs that the realistic likelihood table is weighed by
(``hecg/data/likelihoods/realistic.tsv``, its comments show the arithmetic).

    python benchmarks/likelihood_counts.py

Runs each VirtualHome task's reference program once in the ideal world and counts, over
its actions:

- the approaches (actions whose expected outcome is CLOSE / INSIDE only), the actions
  expecting another condition, and the approaches to a grabbable object (WALK / FIND to an
  object that is not a room and carries GRABBABLE: where a misplaced object is met);
- what a stale reading does. A stale reading lasts until the sensors are re-initialised
  (the error matrix seldom calls a failure SensorFailure, so in practice until the episode
  ends) and reads each action's expected outcome as it was before the action: every later
  action whose outcome did not already hold fails once, and its retry reads what the
  failed attempt did (success, unless that attempt did not take). For an onset at each
  action of a program, the script counts the later actions (the onset's own included) of
  each pattern that fail so, and those that read as success (outcome already held).
"""

from __future__ import annotations

import sys

from hecg.core.emc import MOTION_RELATIONS
from hecg.envs.virtualhome import VirtualHomeEnv, gold_program
from hecg.envs.virtualhome_data import task_ids


def kind_of(env: VirtualHomeEnv, action) -> str:
    """``close``, ``other`` or ``none`` (no expected outcome): the pattern a failed check of
    ``action`` would show."""
    exp = env.expected_outcome(action)
    if not exp:
        return "none"
    return "close" if all(c.relation in MOTION_RELATIONS for c in exp) else "other"


def counts() -> dict[str, float]:
    out = {"programs": 0, "actions": 0, "close": 0, "other": 0, "grabbable_approaches": 0,
           "stale_close": 0, "stale_other": 0, "stale_reads_ok": 0}
    for task in task_ids():
        env = VirtualHomeEnv(task)
        program = gold_program(task)
        steps = []
        for a in program:
            exp = env.expected_outcome(a)
            held = bool(exp) and all(env.holds(c) for c in exp)
            kind = kind_of(env, a)
            steps.append((kind, held))
            if kind in ("close", "other"):
                out[kind] += 1
            ids = a.object_ids
            if a.name in ("WALK", "FIND") and ids:
                obj = next((o for o in env.objects() if o.id == ids[0]), None)
                if obj is not None and "GRABBABLE" in obj.properties and \
                        env.room_of(ids[0]) is not None and obj.id != env.room_of(ids[0]).id:
                    out["grabbable_approaches"] += 1
            env.execute(a)
        out["programs"] += 1
        out["actions"] += len(program)
        for i in range(len(program)):
            for kind, held in steps[i:]:
                if held or kind == "none":
                    out["stale_reads_ok"] += 1
                else:
                    out[f"stale_{kind}"] += 1
    return out


def main() -> int:
    c = counts()
    print(f"{c['programs']} reference programs, {c['actions']} actions: "
          f"{c['close']} approaches, {c['other']} expecting another condition, "
          f"{c['grabbable_approaches']} approaches to a grabbable object")
    print("an onset of a stale reading at each action, the later actions that then fail: "
          f"{c['stale_close']} approaches ({c['stale_close'] / c['close']:.4f} an approach), "
          f"{c['stale_other']} others ({c['stale_other'] / c['other']:.4f} an action "
          f"expecting another condition); read as success (outcome already held, or none): "
          f"{c['stale_reads_ok']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
