"""The tabletop as an hecg :class:`~hecg.core.environment.Environment`.

Actions move the real (simulated) Panda; expected outcomes are conditions whose deviation
is measured in the physics after the action (mm of positioning, cm of lift, fraction of a
view hidden). The error of a step is

``e_i = max_k eps0 * deviation_k / tolerance_k``  (``eps0`` = 0.1, the default ``eps``),

so a node's default ``eps`` = 0.1 means "every condition within its tolerance" and
``eps_max`` = 1.0 means "ten tolerances off": beyond it only fallback edges remain.

Seeded disturbances (``faults``): ``grasp_slip`` (the object's friction drops during a lift or carry
and it is tugged down),
``collision`` (a box appears in the path of a move, and is taken away once the arm has
stopped on it), ``sensor_dropout`` (the sensors return
nothing for a step); pose noise and occlusion come with the task (the camera's estimate).

Examples
--------
>>> env = TabletopEnv("noisy_mug", seed=3)
>>> [a.script() for a in env.plan_actions()]
['[MOVE_TO] <mug> (10)', '[GRASP] <mug> (10)', '[LIFT] <mug> (10)']
>>> env.close()
"""

from __future__ import annotations

import copy
import hashlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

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
from hecg.exceptions import ConfigError
from robots.belief import Belief
from robots.scene import CUBE_SIZE, MUG_HEIGHT, MUG_RADIUS, TABLE_TOP, TabletopScene
from robots.skills import LIFT_HEIGHT, WRIST_HEIGHT, TabletopSkills, tilt_of
from robots.tasks import TabletopTask, get_task, layout_for, seed_word

GRIPPER = ("gripper", 1)
IDS = {"mug": 10, "cube": 30, "occluder0": 20, "target0": 40, "target1": 41, "table": 2}
CAMERA = np.array([1.15, 0.0, 0.55])    # beyond the table, looking back at the robot
OCCLUDED_NOISE = 0.03     # extra std (m) along the viewing ray when the view is fully hidden
EPS0 = 0.1
DISTURBANCES = ("grasp_slip", "collision", "sensor_dropout")

# tolerance of each relation (m; for CLEAR the share of the view hidden, for HOLDS the share
# of the two finger pads not touching the object)
TOLERANCE = {"CLOSE": 0.02, "INSIDE": 0.015, "HOLDS": 0.25, "LIFTED": 0.02, "AT": 0.025,
             "LOCALIZED": 0.006, "CLEAR": 0.1}

VOCABULARY = {"MOVE_TO": 1, "MOVE_OVER": 1, "GRASP": 1, "GRASP_OFFSET": 1, "LIFT": 1,
              "PLACE": 2, "PUSH": 1, "REPOSITION_GRIPPER": 1, "CLEAR_OBSTACLE": 1}


@dataclass
class _State:
    """The Python side of the world state (PyBullet holds the rest)."""

    beliefs: dict[str, Belief] = field(default_factory=dict)
    goal: np.ndarray | None = None          # the last commanded tool position
    sensors_ok: bool = True
    obstacle: bool = False


class TabletopEnv(TabletopSkills):
    """The Panda at a table, one task, one seed.

    Parameters
    ----------
    task_id : one of :func:`robots.tasks.task_ids`.
    seed : decides the layout, the camera noise and every disturbance (same seed, same run).
    faults : disturbance rates, ``{"grasp_slip": 0.5, "collision": 1.0, ...}``.
    pose_noise : the camera's position noise (std, m); default the task's.
    """

    def __init__(self, task_id: str, seed: int = 0, faults: dict[str, float] | None = None,
                 pose_noise: float | None = None):
        self.task: TabletopTask = get_task(task_id)
        self.task_id, self.task_name = task_id, self.task.name
        self.seed = seed
        bad = [k for k in (faults or {}) if k not in DISTURBANCES]
        if bad:
            raise ConfigError(f"the tabletop has no disturbance {bad[0]!r}; "
                              f"choose from {', '.join(DISTURBANCES)}")
        self.faults = {k: float(v) for k, v in (faults or {}).items()}
        if any(not 0.0 <= v <= 1.0 for v in self.faults.values()):
            raise ConfigError("disturbance rates must be within 0..1")
        self.pose_noise = self.task.pose_noise if pose_noise is None else float(pose_noise)
        self.view = None          # a meshcat view, once the workbench opens one
        self.scene = TabletopScene(layout_for(self.task, seed))
        self.scene.add_obstacle("obstacle", (-2.0, 0.0), 0.3)
        self._stow_obstacle()     # out of sight until a collision disturbance needs it
        self.names = {IDS[n]: n for n in self.scene.bodies if n in IDS}
        self._initial = self.scene.save()
        self.reset()

    # -- protocol ---------------------------------------------------------------------------
    def reset(self) -> None:
        self.scene.restore(self._initial)
        self.scene.reset_friction()
        self.rng = np.random.default_rng([seed_word(self.seed), 7919])   # (7919: this stream's id)
        self.st = _State()
        for name in self._movable():
            self._observe(name)

    def close(self) -> None:
        if self.view is not None:
            self.view.close()
            self.view = None
        self.scene.close()

    # -- the workbench's keys (hecg-tui binds them on its live screen) -----------------------
    def workbench_actions(self):
        """``(key, description, callback(app))``: open the 3D view, export its replay.

        The workbench runs each callback in a worker thread, one at a time with the
        executor's steps (they share the PyBullet client and the view's meshcat socket).
        """
        return [("v", "3D view", self._open_view), ("e", "export 3D replay", self._export_view)]

    def _open_view(self, app) -> None:
        if self.view is None:
            from robots.meshcat_view import MeshcatView

            self.view = MeshcatView(self.scene)
        app.notify(f"3D view (meshcat, 127.0.0.1 only): {self.view.url}")

    def _export_view(self, app) -> None:
        from pathlib import Path

        if self.view is None:
            raise ConfigError("open the 3D view first (v): it records from then on")
        folder = Path(getattr(app, "screenshot_dir", "."))
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"cannot create {folder}: {exc.strerror}") from None
        path = folder / f"{self.task_id}-s{self.seed}-3d.html"
        n = self.view.export_html(path)
        app.notify(f"3D replay ({n} frames): {path}")

    def reinit_sensors(self) -> None:
        self.st.sensors_ok = True

    def human_reset(self) -> None:
        self.st.sensors_ok = True

    def action_vocabulary(self) -> dict[str, int]:
        return dict(VOCABULARY)

    def objects(self) -> list[SceneObject]:
        out = [SceneObject(*GRIPPER)]
        for oid, name in sorted(self.names.items()):
            props = ("GRABBABLE", "MOVABLE") if name in ("mug", "cube") else ()
            out.append(SceneObject(self.scene.bodies[name].class_name, oid, props))
        return out

    def alternatives(self, object_id: int) -> list[SceneObject]:
        return []

    def room_of(self, object_id: int) -> SceneObject | None:
        return None

    def expected_outcome(self, action: Action) -> list[Condition]:
        g = GRIPPER[1]
        ids = action.object_ids
        if not ids:
            return []
        o = ids[0]
        return {
            "MOVE_TO": [Condition("CLOSE", g, o)], "MOVE_OVER": [Condition("CLOSE", g, o)],
            "GRASP": [Condition("INSIDE", o, g)], "GRASP_OFFSET": [Condition("INSIDE", o, g)],
            "LIFT": [Condition("HOLDS", g, o), Condition("LIFTED", o)],
            "PLACE": [Condition("AT", o, ids[-1])],
            "REPOSITION_GRIPPER": [Condition("LOCALIZED", o)],
            "CLEAR_OBSTACLE": [Condition("CLEAR", o)],
            "PUSH": [Condition("CLEAR", IDS["mug"])],
        }.get(action.name, [])

    def preconditions(self, action: Action) -> list[tuple[Condition, Action]]:
        """What ``action`` needs of the measured state, each with the action that establishes
        it (an assertion-style method's assertions): a grasp the gripper at its object (a
        move to it), a lift or a place the object between the pads (a grasp again), a place
        the object lifted (a lift).

        >>> env = TabletopEnv("noisy_mug", seed=3)
        >>> [(c.describe(), a.name) for c, a in env.preconditions(env.plan_actions()[2])]
        [('HOLDS(1, 10)', 'GRASP_OFFSET')]
        >>> env.close()
        """
        g, ids = GRIPPER[1], action.object_ids
        if not ids or ids[0] not in self.names:
            return []
        obj = action.args[0]
        if action.name in ("GRASP", "GRASP_OFFSET"):
            return [(Condition("CLOSE", g, obj[1]), Action("MOVE_TO", (obj,)))]
        out = []
        if action.name in ("LIFT", "PLACE"):
            out.append((Condition("HOLDS", g, obj[1]), Action("GRASP_OFFSET", (obj,))))
        if action.name == "PLACE":
            out.append((Condition("LIFTED", obj[1]), Action("LIFT", (obj,))))
        return out

    def holds(self, cond: Condition) -> bool | None:
        if not self.st.sensors_ok:
            return None
        ok = self.deviation(cond) <= TOLERANCE.get(cond.relation, 0.0)
        return (not ok) if cond.negate else ok

    def measure_error(self, obs: Observation, o_hat: list[Condition]):
        """``(e, unmet, sensors_ok)`` from the measured deviations (see the module text)."""
        if not self.st.sensors_ok:
            return 1.0, None, False
        e, unmet = 0.0, []
        for c in o_hat:
            d = self.deviation(c)
            tol = TOLERANCE[c.relation]
            e = max(e, EPS0 * d / tol)
            if d > tol:
                unmet.append(c)
        return e, unmet, True

    def goal_report(self, executed: list[Action] | None = None) -> GoalReport:
        g, unmet = GRIPPER[1], []
        conds: list[Condition] = []
        if self.task.place:
            conds = [Condition("AT", IDS[o], IDS[f"target{k}"]) for o, k in self.task.place]
            nodes = conds
            edges: list[Condition] = []
        else:
            o = IDS[self.task.pick]
            nodes, edges = [Condition("LIFTED", o)], [Condition("HOLDS", g, o)]
        met_n = met_e = 0
        for c in nodes:
            if self.deviation(c) <= TOLERANCE[c.relation]:
                met_n += 1
            else:
                unmet.append(c.describe())
        for c in edges:
            if self.deviation(c) <= TOLERANCE[c.relation]:
                met_e += 1
            else:
                unmet.append(c.describe())
        return GoalReport(len(nodes), met_n, len(edges), met_e, 0, 0, unmet)

    def snapshot(self) -> Any:
        return {"pb": self.scene.save(), "py": copy.deepcopy(self.st),
                "rng": copy.deepcopy(self.rng.bit_generator.state),
}

    def restore(self, snap: Any) -> None:
        self.scene.restore(snap["pb"])
        self.st = copy.deepcopy(snap["py"])
        self.rng.bit_generator.state = copy.deepcopy(snap["rng"])
        self.scene.reset_friction()

    def state_hash(self) -> str:
        h = hashlib.sha256(self.scene.digest().encode())
        for name in sorted(self.st.beliefs):
            h.update(name.encode() + self.st.beliefs[name].digest())
        h.update(bytes([self.st.sensors_ok, self.st.obstacle]))
        return h.hexdigest()[:16]

    # -- the plan ---------------------------------------------------------------------------
    def plan_actions(self) -> list[Action]:
        """The nominal action sequence of the task (the main path of its plan graph)."""
        out: list[Action] = []
        items = self.task.place or ((self.task.pick, None),)
        for obj, k in items:
            a = (obj, IDS[obj])
            out += [Action("MOVE_TO", (a,)), Action("GRASP", (a,)), Action("LIFT", (a,))]
            if k is not None:
                out.append(Action("PLACE", (a, ("target", IDS[f"target{k}"]))))
        return out

    # -- measuring --------------------------------------------------------------------------
    def deviation(self, cond: Condition) -> float:
        """How far the world is from ``cond`` (see :data:`TOLERANCE` for the units)."""
        s, rel = self.scene, cond.relation
        if rel == "CLOSE":
            return float(np.linalg.norm(s.tcp() - self.st.goal)) if self.st.goal is not None \
                else 1.0
        name = self.names.get(cond.to_id if rel == "HOLDS" else cond.from_id)
        if name is None:
            return 1.0
        if rel == "HOLDS":       # the finger pads' touch sensors: the share not touching it
            return (2 - s.finger_contacts(name)) / 2.0
        if rel == "INSIDE":
            d = s.grip_distance(name)
            return d if s.finger_contacts(name) == 2 else max(d, self._radius(name))
        if rel == "LIFTED":
            return max(0.0, LIFT_HEIGHT - s.lift_of(name))
        if rel == "AT":
            target = self.names.get(cond.to_id)
            pos, orn = s.pose(name)
            tpos = s.pose(target)[0]
            d = float(np.linalg.norm(pos[:2] - tpos[:2]))
            tilt = tilt_of(s, orn)
            resting = abs(s.lift_of(name)) < 0.01 and tilt < 0.2 and s.finger_contacts(name) == 0
            return d if resting else d + 0.1
        if rel == "LOCALIZED":
            return self.st.beliefs[name].spread()
        if rel == "CLEAR":
            return 1.0 - self._visible(name)
        return 1.0

    @staticmethod
    def _radius(name: str) -> float:
        return MUG_RADIUS if name == "mug" else CUBE_SIZE / 2

    def _movable(self) -> list[str]:
        return [n for n in ("mug", "cube") if n in self.scene.bodies]

    def _visible(self, name: str) -> float:
        """The fraction of rays from the camera to points on the object that reach it."""
        s = self.scene
        pos = s.pose(name)[0]
        r = self._radius(name) * 0.8
        pts = [pos + np.array([dx, dy, dz]) for dx in (0.0,) for dy in (-r, 0.0, r)
               for dz in (-0.3 * MUG_HEIGHT, 0.0, 0.4 * MUG_HEIGHT)]
        res = s.c.rayTestBatch([CAMERA.tolist()] * len(pts), [p.tolist() for p in pts])
        uid = s.bodies[name].uid
        return sum(1 for hit in res if hit[0] == uid) / len(pts)

    def _observe(self, name: str, wrist: bool = False) -> None:
        """Measure an object's position and set the belief around the measurement."""
        s = self.scene
        true = s.pose(name)[0][:2]
        if wrist:
            dist = WRIST_HEIGHT
            sd_lat = sd_view = self.pose_noise * dist / float(np.linalg.norm(CAMERA - s.pose(name)[0]))
            view = np.array([1.0, 0.0])
        else:
            hidden = 1.0 - self._visible(name)
            sd_lat = self.pose_noise
            sd_view = self.pose_noise + hidden * OCCLUDED_NOISE
            view = (true - CAMERA[:2]) / np.linalg.norm(true - CAMERA[:2])
        rot = np.array([[view[0], -view[1]], [view[1], view[0]]])
        cov = rot @ np.diag([sd_view ** 2, sd_lat ** 2]) @ rot.T
        measured = self.rng.multivariate_normal(true, cov)
        self.st.beliefs[name] = Belief.gaussian(measured, cov, self.rng)

    def _grasp_z(self, name: str) -> float:
        return TABLE_TOP + (MUG_HEIGHT * 0.55 if name == "mug" else CUBE_SIZE * 0.5)

    def _tolerances(self, name: str) -> tuple[float, float]:
        """The capture region of a top-down grasp: along and across the closing axis."""
        r = self._radius(name)
        # along: beyond it a finger lands on the object; across: beyond it the pads hold it
        # further off-centre than the grasp's tolerance
        return 0.04 - r - 0.004, TOLERANCE["INSIDE"]

    # -- executing --------------------------------------------------------------------------
    def execute(self, action: Action) -> Observation:
        if action.name not in VOCABULARY:
            return Observation(action, UNKNOWN_ACTION, f"unknown action {action.name}",
                               diff=None)
        if len(action.args) != VOCABULARY[action.name] or any(
                i not in self.names and i != GRIPPER[1] for i in action.object_ids):
            return Observation(action, REFUSED, "arguments are not objects of this scene",
                               sim_error="unseen_object")
        injected = None
        if self.faults.get("sensor_dropout", 0.0) and \
                self.rng.random() < self.faults["sensor_dropout"]:
            injected = "sensor_dropout"
        t0 = self.scene.steps
        name = self.names[action.object_ids[0]]
        status, message, inj = getattr(self, "_do_" + action.name.lower())(action, name)
        injected = inj or injected
        obs = Observation(action, status, message, elapsed_s=(self.scene.steps - t0) / 240.0,
                          injected=injected)
        if injected == "sensor_dropout":
            self.st.sensors_ok = False
        if status == OK:
            if not self.st.sensors_ok:
                obs.diff = None
            else:
                held = [c.to_json() for c in self.expected_outcome(action) if self.holds(c)]
                obs.diff = {"added": held, "removed": []}
        return obs


__all__ = ["TabletopEnv", "TOLERANCE", "VOCABULARY", "DISTURBANCES", "IDS", "GRIPPER"]
