"""The tabletop tasks: what stands where (drawn from the seed) and what counts as done.

==============  ===================================================================
task            what
==============  ===================================================================
occluded_mug    pick up the mug that a box hides from the camera (paper, section 3.3)
noisy_mug       pick up a mug in the open, the camera's estimate 1.5 cm off (std)
pick_place      put the mug on the green target
multi_object    the cube on the first target, then the mug on the second
==============  ===================================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hecg.exceptions import UnknownTaskError

BASE_NOISE = 0.004      # std (m) of the camera's position estimate of an object in the open


@dataclass(frozen=True)
class TabletopTask:
    id: str
    name: str
    pose_noise: float = BASE_NOISE
    occluded: bool = False
    place: tuple[tuple[str, int], ...] = ()     # (object, target index) in order
    pick: str = "mug"


TASKS: dict[str, TabletopTask] = {t.id: t for t in (
    TabletopTask("occluded_mug", "pick up the occluded mug", occluded=True),
    TabletopTask("noisy_mug", "pick up the mug under 1.5 cm pose noise", pose_noise=0.015),
    TabletopTask("pick_place", "put the mug on the target", place=(("mug", 0),)),
    TabletopTask("multi_object", "put the cube and the mug on their targets",
                 place=(("cube", 0), ("mug", 1))),
)}


def task_ids() -> list[str]:
    return list(TASKS)


def get_task(task_id: str) -> TabletopTask:
    try:
        return TASKS[task_id]
    except KeyError:
        import difflib

        close = difflib.get_close_matches(task_id, list(TASKS), n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise UnknownTaskError(f"unknown tabletop task {task_id!r}{hint} "
                               f"(tabletop tasks: {', '.join(TASKS)})") from None


def seed_word(seed: int) -> int:
    """A seed as numpy's generators take it: any integer, negative ones folded into 64 bits.

    >>> seed_word(3), seed_word(-1) == 2**64 - 1
    (3, True)
    """
    return seed if seed >= 0 else seed % 2**64


def layout_for(task: TabletopTask, seed: int):
    """The scene layout of a task under a seed (positions jittered within the workspace)."""
    from robots.scene import SceneLayout

    rng = np.random.default_rng([seed_word(seed), sum(map(ord, task.id))])
    mug = (float(rng.uniform(0.50, 0.60)), float(rng.uniform(-0.10, 0.10)))
    layout = SceneLayout(mug=mug)
    if task.occluded:
        # between the camera (beyond the table, +x) and the mug
        layout.occluders = [(mug[0] + 0.095, mug[1] + float(rng.uniform(-0.01, 0.01)))]
    if task.place:
        side = -1.0 if mug[1] > 0 else 1.0
        layout.targets = [(float(rng.uniform(0.45, 0.55)), side * float(rng.uniform(0.15, 0.22)))]
        if len(task.place) > 1:
            layout.cube = (mug[0] - 0.15, mug[1])
            layout.targets.append((layout.targets[0][0] + 0.12, layout.targets[0][1]))
    return layout
