"""The tabletop's actions as motions of the Panda: each ``_do_<action>(action, name)`` moves
the simulated arm and returns ``(status, message, injected disturbance)``.

:class:`TabletopSkills` is mixed into :class:`robots.env.TabletopEnv`, whose ``scene``,
``st`` (the Python side of the world state), ``rng``, ``faults``, ``names`` and sensing
(``_observe``, ``_movable``, ``_grasp_z``, ``_tolerances``) it uses.

Examples
--------
>>> from robots.env import TabletopEnv
>>> env = TabletopEnv("noisy_mug", seed=3)
>>> move_to = env.plan_actions()[0]
>>> move_to.script(), env.execute(move_to).status      # runs TabletopSkills._do_move_to
('[MOVE_TO] <mug> (10)', 'ok')
>>> env.close()
"""

from __future__ import annotations

import numpy as np

from hecg.core.environment import BLOCKED, OK, REFUSED
from robots.kinematics import capture_mask, grasp_offsets
from robots.scene import CUBE_SIZE, MUG_HEIGHT, MUG_RADIUS, TABLE_TOP, TabletopScene

WRIST_HEIGHT = 0.20       # the wrist camera looks down from this far above the object
PREGRASP_DZ = 0.12
RETREAT_Z = 0.17
PAD_HALF = 0.00875      # half the width of a fingertip pad, across the closing axis
LIFT_HEIGHT = 0.10
CARRY_Z = 0.22
HIGH_Z = 0.6              # the way over an obstacle
SLIP_FRICTION = 0.002
SLIP_PUSH = 8.0          # N, for a quarter second


class TabletopSkills:
    """The motions behind the tabletop's actions (a mixin of :class:`robots.env.TabletopEnv`)."""

    def _move(self, goal: np.ndarray, yaw: float = 0.0, via_high: bool = False,
              guard: set[str] | None = None) -> str | None:
        """Move the tool to ``goal``; returns the body that stopped the motion, if any."""
        s = self.scene
        self.st.goal = goal.copy()
        path = []
        if via_high:
            up = s.tcp().copy()
            up[2] = max(up[2], HIGH_Z)
            first = s.cartesian_path(up, yaw, n=4)
            over = goal.copy()
            over[2] = HIGH_Z
            mid = first and s.cartesian_path(over, yaw, n=6, q0=first[-1])
            last = mid and s.cartesian_path(goal, yaw, n=4, q0=mid[-1])
            path = (first + mid[1:] + last[1:]) if last else None
        else:
            tcp = s.tcp()
            path = [s.q()]
            if np.linalg.norm(goal[:2] - tcp[:2]) > 0.02 and goal[2] > tcp[2] + 0.01:
                # lift off first, so the hand never drags through what it stands beside
                up = np.array([tcp[0], tcp[1], goal[2]])
                path = s.cartesian_path(up, yaw, n=4)
            rest = path and s.cartesian_path(goal, yaw, n=8, q0=path[-1])
            path = path + rest[1:] if rest else None
        if path is None:
            return "ik"
        stop = set(s.bodies) if guard is None else guard
        return s.follow(path, 24, stop_on=stop)

    def _do_move_to(self, action, name):
        self._retreat()
        goal = self._pregrasp(name)
        inj = None
        if self.faults.get("collision", 0.0) and self.rng.random() < self.faults["collision"]:
            self._place_obstacle(goal)
            inj = "collision"
        hit = self._move(goal)
        if inj:      # whoever put the box in the way takes it back once the arm stopped on it
            self._stow_obstacle()
            self.st.obstacle = False
        if hit == "ik":
            return REFUSED, f"no IK solution to above the {name}", inj
        if hit is not None:
            return BLOCKED, f"motion stopped: contact with {hit}", inj
        return OK, "", inj

    def _do_move_over(self, action, name):
        self._retreat()
        hit = self._move(self._pregrasp(name), via_high=True)
        if hit == "ik":
            return REFUSED, f"no IK solution over the {name}", None
        if hit is not None:
            return BLOCKED, f"motion stopped: contact with {hit}", None
        return OK, "", None

    def _retreat(self) -> None:
        """From low beside the objects: open (unless holding something) and go straight up."""
        s = self.scene
        tcp = s.tcp()
        if tcp[2] >= RETREAT_Z - 0.01:
            return
        if not any(s.held(n) for n in self._movable()):
            s.open_gripper()
        path = s.cartesian_path(np.array([tcp[0], tcp[1], RETREAT_Z]), self._yaw(), n=4)
        if path is not None:
            s.follow(path, 20)

    def _pregrasp(self, name: str) -> np.ndarray:
        m = self.st.beliefs[name].mean()
        return np.array([m[0], m[1], self._grasp_z(name) + PREGRASP_DZ])

    def _do_grasp(self, action, name):
        xy = self.st.beliefs[name].mean()
        return self._grasp_at(name, xy, 0.0)

    def _do_grasp_offset(self, action, name):
        b = self.st.beliefs[name]
        along, across = self._tolerances(name)
        cands = grasp_offsets(self.scene.kin, b.particles, b.weights, self._grasp_z(name),
                              PREGRASP_DZ, self.scene.q(), along=along, across=across)
        if not cands:
            return REFUSED, f"no feasible grasp offset around the {name}", None
        best = cands[0]
        status, msg, inj = self._grasp_at(name, np.array(best.xy), best.yaw)
        note = (f"offset grasp at ({best.xy[0]:.3f}, {best.xy[1]:.3f}) yaw {best.yaw:.2f}, "
                f"belief mass {best.score:.2f}")
        return status, (note + "; " + msg) if msg else note, inj

    def _grasp_at(self, name: str, xy: np.ndarray, yaw: float):
        s = self.scene
        z = self._grasp_z(name)
        along, across = self._tolerances(name)
        truth = s.pose(name)[0][:2][None, :]
        off = None if capture_mask(truth, xy, yaw, along, across)[0] else "positioning_error"
        self._retreat()
        s.open_gripper()
        if self._move(np.array([xy[0], xy[1], z + PREGRASP_DZ]), yaw) == "ik":
            return REFUSED, f"no IK solution above the {name}", None
        hit = self._move(np.array([xy[0], xy[1], z]), yaw)
        self.st.goal = None
        s.close_gripper()
        # the belief is updated about where the hand really closed (its joints say so)
        b, width, xy = self.st.beliefs[name], s.finger_opening(), s.tcp()[:2]
        if s.finger_contacts(name) < 2:
            # no firm grasp (the finger sensors say so): the positions this grasp would have
            # caught are ruled out
            b.exclude(capture_mask(b.particles, xy, yaw, along, across))
        elif name == "mug":
            # closed on the mug: the flat pads (PAD_HALF wide each side) touch it at full
            # width while its axis is between them; further off, the chord they hold says
            # how far off-centre it sits
            r = MUG_RADIUS
            chord = float(np.sqrt(max(r * r - (width / 2) ** 2, 0.0)))
            offset = PAD_HALF + chord if width < 2 * r - 0.001 else PAD_HALF / 2
            b.felt(xy, yaw, offset, 0.003, self.rng)
        if width < 0.004:
            return OK, "the fingers closed on nothing" + (f" (stopped by {hit})" if hit else ""), off
        return OK, "", off

    def _do_lift(self, action, name):
        s = self.scene
        inj = None
        if self.faults.get("grasp_slip", 0.0) and self.rng.random() < self.faults["grasp_slip"]:
            s.set_friction(name, SLIP_FRICTION)
            inj = "grasp_slip"
        up = s.tcp() + np.array([0.0, 0.0, LIFT_HEIGHT + 0.02])
        path = s.cartesian_path(up, self._yaw(), n=6)
        if path is None:
            s.reset_friction()
            return REFUSED, "no IK solution for the lift", inj
        if inj:      # the grip slides as the lift starts: the object is tugged down
            s.push_body(name, (0.0, 0.0, -SLIP_PUSH), steps=60)
        s.follow(path, 30)
        s.step(120)      # hold it for half a second
        s.reset_friction()
        if not s.held(name):
            s.open_gripper()
            s.settle(30)
            self._observe(name)
            return OK, f"the {name} is not in the gripper after the lift", inj
        return OK, "", inj

    def _let_go(self, name: str) -> None:
        """Open, step back up, and look again at where the object went."""
        s = self.scene
        s.open_gripper()
        tcp = s.tcp()
        self._move(np.array([tcp[0], tcp[1], max(tcp[2], 0.25)]), self._yaw(), guard=set())
        s.settle(30)
        self._observe(name)

    def _yaw(self) -> float:
        """The current closing-axis yaw of the hand (kept through lifts and carries)."""
        R = self.scene.kin.fk(self.scene.q()).rotation
        return float(np.arctan2(R[0, 1], -R[1, 1])) if abs(R[2, 2]) > 0.5 else 0.0

    def _do_place(self, action, name):
        s = self.scene
        target = self.names[action.object_ids[1]]
        tpos = s.pose(target)[0]
        if not s.held(name):
            return OK, f"not holding the {name}: nothing to place", None
        yaw = self._yaw()
        inj = None
        if self.faults.get("grasp_slip", 0.0) and self.rng.random() < self.faults["grasp_slip"]:
            s.set_friction(name, SLIP_FRICTION)
            s.push_body(name, (0.0, 0.0, -SLIP_PUSH), steps=60)
            inj = "grasp_slip"
        hit = self._move(np.array([tpos[0], tpos[1], CARRY_Z]), yaw, guard={"occluder0"})
        s.reset_friction()
        if hit == "ik":
            return REFUSED, "no IK solution above the target", inj
        if hit is not None:
            return BLOCKED, f"motion stopped: contact with {hit}", inj
        # down until the object stands on the table (its grasp height above the top)
        self._move(np.array([tpos[0], tpos[1], self._grasp_z(name) + 0.008]), yaw, guard=set())
        self._let_go(name)
        return OK, "", inj

    def _do_reposition_gripper(self, action, name):
        self._retreat()
        m = self.st.beliefs[name].mean()
        top = TABLE_TOP + (MUG_HEIGHT if name == "mug" else CUBE_SIZE)
        hit = self._move(np.array([m[0], m[1], top + WRIST_HEIGHT]), 0.0)
        if hit == "ik":
            return REFUSED, f"no IK solution above the {name}", None
        if hit is not None:
            return BLOCKED, f"motion stopped: contact with {hit}", None
        self.st.goal = None
        self._observe(name, wrist=True)
        return OK, "", None

    def _occluders_of(self, name: str) -> list[str]:
        pos = self.scene.pose(name)[0]
        return [n for n in self.scene.bodies if n.startswith("occluder")
                and np.linalg.norm(self.scene.pose(n)[0][:2] - pos[:2]) < 0.25]

    def _push(self, box: str, away_from: np.ndarray) -> str | None:
        """Push a box sideways, off the line between the camera and ``away_from``."""
        s = self.scene
        bpos = s.pose(box)[0]
        side = 1.0 if away_from[1] < 0 else -1.0          # towards the middle of the table
        start = np.array([bpos[0], bpos[1] - side * 0.11, 0.06])
        end = np.array([bpos[0], bpos[1] + side * 0.07, 0.06])
        s.close_gripper()
        above = start.copy()
        above[2] = 0.28
        for goal, guard in ((above, set()), (start, {"table"}), (end, {"table"})):
            hit = self._move(goal, np.pi / 2, guard=guard)
            if hit is not None:
                return hit
        self._move(np.array([end[0], end[1], 0.28]), np.pi / 2, guard=set())
        s.open_gripper()
        return None

    def _do_clear_obstacle(self, action, name):
        self._retreat()
        pos = self.scene.pose(name)[0]
        for box in self._occluders_of(name):
            hit = self._push(box, pos)
            if hit == "ik":
                return REFUSED, f"cannot reach behind the {box}", None
            if hit is not None:
                return BLOCKED, f"motion stopped: contact with {hit}", None
        self.st.goal = None
        self._observe(name)
        return OK, "", None

    def _do_push(self, action, name):
        if not name.startswith("occluder"):
            return REFUSED, f"the {name} is not something to push aside", None
        hit = self._push(name, self.scene.pose("mug")[0])
        if hit is not None:
            return (REFUSED if hit == "ik" else BLOCKED), f"push stopped: {hit}", None
        self._observe("mug")
        return OK, "", None

    # -- the collision disturbance ----------------------------------------------------------
    def _place_obstacle(self, goal: np.ndarray) -> None:
        s = self.scene
        mid = s.tcp() + 0.4 * (goal - s.tcp())
        uid = s.bodies["obstacle"].uid
        height = 2 * s.bodies["obstacle"].size[2]
        s.c.resetBasePositionAndOrientation(uid, (mid[0], mid[1], mid[2] + 0.02 - height / 2),
                                            (0, 0, 0, 1))
        self.st.obstacle = True

    def _stow_obstacle(self) -> None:
        s = self.scene
        s.c.resetBasePositionAndOrientation(s.bodies["obstacle"].uid, (-2.0, 0.0, -3.0),
                                            (0, 0, 0, 1))


def tilt_of(scene: TabletopScene, orn) -> float:
    """How far (rad) the orientation ``orn`` tilts a body's up axis from the vertical."""
    z = np.array(scene.c.getMatrixFromQuaternion(orn)).reshape(3, 3)[:, 2]
    return float(np.arccos(np.clip(z[2], -1.0, 1.0)))
