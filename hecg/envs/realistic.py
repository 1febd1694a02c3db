"""The realistic world's VirtualHome faults: partial observability and lasting causes.

:class:`RealisticInjector` is a :class:`~hecg.envs.faults.FaultInjector` whose faults follow
a world profile (:mod:`hecg.envs.world`, ``[faults]``, ``[observability]``, ``[lasting]`` and the
forcing consequence of ``[consequences]``):

- **natural faults** at the profile's rates per kind, on top of ``--fault-rate``;
- **partial observability**: a slip, a stop short of the target or a state that reverted
  is seen at its step with ``detect_<kind>``; unseen, the post-condition check reads what
  was expected and the fault surfaces downstream (a failed precondition). A timed-out walk
  may be reported as blocked and a blocked one as timed out; a sensor dropout may return a
  stale reading (an empty diff, the conditions as they were before the action) instead of
  none; each checked post-condition is misread with the profile's false-negative and
  false-positive rates (a false alarm is labelled ``false_alarm``, truth ``None``);
- **lasting causes**, drawn once per object and episode: a door or drawer that sticks
  (``OPEN`` leaves it closed until a different approach, a lucky pull or a human frees
  it; pulling again may trip a hardware fault), an object that is elsewhere (walking to or
  finding it at the expected place stops short of it until a walk into a room finds it, a
  human shows it, or another instance is used), a path that stays blocked (until it clears
  by itself, a walk by the room's way gets round it, or a human clears it), an appliance
  that does not switch on (only another instance, or a human's skip, gets past it).

The world's own draws (lasting causes, what is seen, stale readings, misread checks,
confusions, what clears) are each a function of the seed, the task, what is drawn and the
step it is drawn at (a hash of ``f"{seed}:{task}:{what}:{key}"``), so that queries never
shift them. The natural and ``--fault-rate`` faults come from the wrapped
:class:`~hecg.envs.faults.FaultInjector`'s seeded generator, drawn in sequence once per
executed action (a query draws nothing from it): an episode is deterministic and a session
replays exactly, but a different sequence of actions sees different faults after the point
where it departs. One step has one cause: an active lasting cause replaces the fault drawn
at the same step, except a hardware fault, which stops the arm whatever the door or the
object. The ideal world never builds one of these.

Examples
--------
>>> from hecg.core.environment import Action
>>> from hecg.envs.virtualhome import VirtualHomeEnv
>>> from hecg.envs.world import WorldProfile
>>> world = WorldProfile.from_json({"lasting": {"stuck": 1.0, "stuck_retry_frees": 0.0,
...                                             "stuck_approach_frees": 0.0}})
>>> env = RealisticInjector(VirtualHomeEnv("11_1"), world, seed=1)
>>> env.latent("stuck", 37), env.latent("misplaced", 37)     # the toilet: it opens
(True, False)
"""

from __future__ import annotations

import copy
import hashlib
from dataclasses import dataclass, replace
from typing import Any

from hecg.core.environment import (
    BLOCKED,
    FAULT,
    OK,
    TIMEOUT,
    Action,
    Condition,
    Observation,
    is_room,
)
from hecg.envs.faults import (
    COLLISION,
    GRASP_SLIP,
    HARDWARE_FAULT,
    POSITIONING_ERROR,
    SENSOR_DROPOUT,
    STATE_REVERTED,
    FaultInjector,
    FaultSnapshot,
    _hardware_message,
    merge_diffs,
)
from hecg.envs.world import WorldProfile

STUCK = "stuck"
MISPLACED = "misplaced"
BLOCKED_PATH = "blocked_path"
BROKEN_APPLIANCE = "broken_appliance"
FALSE_ALARM = "false_alarm"

LASTING_KINDS = (STUCK, MISPLACED, BLOCKED_PATH, BROKEN_APPLIANCE)
"""The latent causes that persist (labels of ``Observation.injected``)."""

#: the fault kinds whose aftermath an agent may not see at their step
DETECTED = {GRASP_SLIP: "detect_grasp_slip", POSITIONING_ERROR: "detect_positioning_error",
            STATE_REVERTED: "detect_state_reverted"}
#: which objects can carry which latent cause (a property of the scene's object)
_CARRIER = {STUCK: "CAN_OPEN", MISPLACED: "GRABBABLE", BROKEN_APPLIANCE: "HAS_SWITCH"}


#: the objects of the scene of the task last used, by id
_SCENE_OBJECTS: dict[str, dict[int, Any]] = {}


@dataclass(frozen=True)
class RealisticSnapshot:
    """A :class:`RealisticInjector` snapshot: the fault injector's and the world's state."""

    base: FaultSnapshot
    state: dict[str, Any]


class RealisticInjector(FaultInjector):
    """Fault injection under a world profile (see the module notes).

    Parameters
    ----------
    env : the VirtualHome environment to wrap.
    world : the world profile.
    rates, fault_rate, hardware_rate, seed : as :class:`FaultInjector`; the profile's
        natural rates (``[faults]``) are added to ``rates`` (a kind in ``rates`` wins).
    """

    blocking_kinds = frozenset({COLLISION, BLOCKED_PATH})

    def __init__(self, env, world: WorldProfile, rates: dict[str, float] | None = None,
                 fault_rate: float = 0.0, hardware_rate: float = 0.0, seed: int = 0):
        self.world = world
        self.timeout_text = f"{world.budget.timeout_s:g}"
        self.lasting = world.lasting
        self.observability = world.observability
        self.consequences = world.consequences
        self._objects: dict[int, Any] | None = None
        self._latent: dict[tuple[str, int], bool] = {}
        super().__init__(env, {**world.fault_rates(), **(rates or {})}, fault_rate,
                         hardware_rate, seed)

    def _reseed(self) -> None:
        super()._reseed()
        self.n_exec = 0
        self.freed: set[int] = set()            # stuck objects freed, misplaced ones found
        self.approached: set[int] = set()       # stuck objects approached anew since failing
        self.failed_on: set[int] = set()        # objects a lasting cause made fail
        self.blocked: set[int] = set()          # walk targets whose path stays blocked
        self.stale = False                      # the sensors return stale readings
        self._reading: dict[Condition, bool] = {}   # this step's post-condition reading

    # -- draws ------------------------------------------------------------------------------
    def draw(self, what: str, *key: Any) -> float:
        """A uniform number in [0, 1) for ``what`` at ``key`` (the same every time)."""
        text = f"{self.seed}:{self.env.task_id}:{what}:{key}".encode()
        return int.from_bytes(hashlib.blake2b(text, digest_size=8).digest(), "big") / 2**64

    def _object(self, object_id: int):
        if self._objects is None:      # a task's scene objects and properties never change
            task = self.env.task_id
            if task not in _SCENE_OBJECTS:
                _SCENE_OBJECTS.clear()  # one task's at a time: a bench runs a task's together
                _SCENE_OBJECTS[task] = {o.id: o for o in self.env.objects()}
            self._objects = _SCENE_OBJECTS[task]
        return self._objects.get(object_id)

    def latent(self, kind: str, object_id: int) -> bool:
        """Whether ``object_id`` carries the latent cause ``kind`` in this episode."""
        known = self._latent.get((kind, object_id))
        if known is None:
            obj = self._object(object_id)
            known = obj is not None and _CARRIER[kind] in obj.properties and \
                self.draw(kind, object_id) < getattr(self.lasting, kind)
            self._latent[(kind, object_id)] = known
        return known

    def _active(self, kind: str, object_id: int) -> bool:
        return object_id not in self.freed and self.latent(kind, object_id)

    # -- episode ----------------------------------------------------------------------------
    def human_reset(self) -> None:
        """A person clears what they can see: a hardware stop, the sensors, a stuck door, a
        misplaced object, a blocked path (not a broken appliance)."""
        super().human_reset()
        self.sensors_down = self.stale = False
        self.env.reinit_sensors()
        self.freed |= self.failed_on
        self.blocked.clear()

    def reinit_sensors(self) -> None:
        super().reinit_sensors()
        if self.stale:
            self._reading = {}       # the stale reading is gone with it
        self.stale = False

    # -- acting -----------------------------------------------------------------------------
    def execute(self, action: Action) -> Observation:
        self.n_exec += 1
        self._reading = {}
        n = self.n_exec
        if self.hardware_down:
            obs = self._not_executed(action, FAULT, _hardware_message(), HARDWARE_FAULT)
            return self._finish(obs, HARDWARE_FAULT)
        name, ids = action.name, action.object_ids
        target = ids[0] if ids else None
        self._clear_over_time(action, n)
        kind = self._draw(action)                 # natural and --fault-rate faults
        lasting = self._lasting(action, target)
        if lasting == STUCK and target in self.failed_on:   # pulling again at a stuck door
            if self.draw("force", target, n) < self.consequences.force_damage:
                self.hardware_down = True
                msg = f"forcing <{action.args[0][0]}> ({target}) tripped the arm: " \
                      + _hardware_message()
                return self._finish(self._not_executed(action, FAULT, msg, HARDWARE_FAULT),
                                    HARDWARE_FAULT)
            if self.draw("pull", target, n) < self.lasting.stuck_retry_frees:
                self.freed.add(target)
                lasting = None
        if lasting == STUCK and target in self.approached:
            self.approached.discard(target)
            if self.draw("approach", target, n) < self.lasting.stuck_approach_frees:
                self.freed.add(target)
                lasting = None
        if lasting is not None and kind != HARDWARE_FAULT:
            kind = lasting                        # one cause a step; a hardware stop wins
        expected = self.env.expected_outcome(action)
        pre = {c: bool(self.env.holds(c)) for c in expected} \
            if kind == SENSOR_DROPOUT or (self.sensors_down and self.stale) else {}
        obs = self._act(action, kind, n)
        if obs.injected in LASTING_KINDS and target is not None:
            self.failed_on.add(target)
        if kind == COLLISION and name == "WALK" and target is not None and \
                self.draw("lasts", target, n) < self.lasting.blocked_lasts:
            self.blocked.add(target)              # the obstacle stays
        if kind == SENSOR_DROPOUT:
            self.stale = self.draw("stale", n) < self.observability.stale_reading
            obs = self._finish(obs, kind)
        obs = self._confuse(obs, n)
        if self._read(obs, expected, pre, n) and obs.injected is None:
            obs = replace(obs, injected=FALSE_ALARM)
            self.last_injected = FALSE_ALARM
        return obs

    def _lasting(self, action: Action, target: int | None) -> str | None:
        """The lasting cause that acts on ``action`` (``None``: none)."""
        if target is None:
            return None
        name = action.name
        if name == "OPEN" and self._active(STUCK, target):
            return STUCK
        if name == "SWITCHON" and self.latent(BROKEN_APPLIANCE, target):
            return BROKEN_APPLIANCE
        if name in ("WALK", "FIND") and not is_room(self.env, target) and \
                self._active(MISPLACED, target):
            return MISPLACED
        if name == "WALK" and target in self.blocked:
            return BLOCKED_PATH
        return None

    def _clear_over_time(self, action: Action, n: int) -> None:
        """What a step clears: blocked paths by themselves, and walking into a room (a
        search, a way round) finds misplaced objects and gets round blocked paths."""
        lasting = self.lasting
        for t in sorted(self.blocked):
            if self.draw("clears", t, n) < lasting.blocked_clears:
                self.blocked.discard(t)
        ids = action.object_ids
        if not ids:
            return
        if action.name == "WALK" and is_room(self.env, ids[0]):
            for t in sorted(self.failed_on):
                if self._active(MISPLACED, t) and \
                        self.draw("search", t, n) < lasting.misplaced_search_finds:
                    self.freed.add(t)
            for t in sorted(self.blocked):
                if self.draw("reroute", t, n) < lasting.reroute_clears:
                    self.blocked.discard(t)
        elif action.name in ("WALK", "FIND") and ids[0] in self.failed_on:
            self.approached.add(ids[0])

    def _act(self, action: Action, kind: str | None, n: int) -> Observation:
        """Execute ``action`` under fault ``kind`` (see :meth:`FaultInjector.execute`)."""
        obs = self._instead(action, kind)
        if obs is not None:
            return obs
        obs = self.env.execute(action)
        if kind == SENSOR_DROPOUT:
            self.sensors_down = True
            return obs
        after = {GRASP_SLIP: GRASP_SLIP, POSITIONING_ERROR: POSITIONING_ERROR,
                 STATE_REVERTED: STATE_REVERTED, STUCK: STATE_REVERTED,
                 BROKEN_APPLIANCE: STATE_REVERTED, MISPLACED: POSITIONING_ERROR}.get(kind)
        if after is not None and obs.status == OK:
            remove, add = self._aftermath(after, action)
            diff = self.env.perturb(remove=remove, add=add)
            seen = DETECTED.get(kind)
            if seen and self.draw("detect", n) >= getattr(self.observability, seen):
                # unseen: the check reads what was expected, the diff shows the action only
                self._reading.update({c: True for c in self.env.expected_outcome(action)})
                return self._finish(obs, kind)
            return self._finish(replace(obs, diff=merge_diffs(obs.diff, diff)), kind)
        return self._finish(obs, None)

    def _confuse(self, obs: Observation, n: int) -> Observation:
        """A timed-out walk reported as blocked, a blocked walk as timed out."""
        if obs.action.name != "WALK":
            return obs
        o = self.observability
        target = obs.action.args[0] if obs.action.args else ("target", -1)
        if obs.status == TIMEOUT and self.draw("looks", n) < o.timeout_looks_blocked:
            # reads as a real collision does: the message is no tell of the truth
            return replace(obs, status=BLOCKED, message=f"path blocked: collision on the way "
                                                        f"to <{target[0]}> ({target[1]})")
        if obs.status == BLOCKED and self.draw("looks", n) < o.blocked_looks_timeout:
            return replace(obs, status=TIMEOUT, message=f"no completion within "
                                                        f"{self.timeout_text} s: "
                                                        f"{obs.action.script()}")
        return obs

    def _read(self, obs: Observation, expected: list[Condition], pre: dict, n: int) -> bool:
        """This step's reading of its expected outcome: stale, masked or misread; whether a
        condition that holds after an action that ran was read as not holding."""
        if self.sensors_down and not self.stale:
            return False
        o = self.observability
        false_alarm = False
        for c in expected:
            if c in self._reading:
                continue
            if self.sensors_down and self.stale:
                self._reading[c] = pre.get(c, False)
                continue
            truth = bool(self.env.holds(c))
            u = self.draw("check", n, c.relation, c.from_id, c.to_id)
            if truth and u < o.check_false_negative:
                self._reading[c] = False
                false_alarm = obs.status == OK
            elif not truth and u < o.check_false_positive:
                self._reading[c] = True
        return false_alarm

    def _finish(self, obs: Observation, kind: str | None) -> Observation:
        if self.sensors_down and self.stale:
            kind = kind or SENSOR_DROPOUT
            obs = replace(obs, diff={"added": [], "removed": []}, injected=kind)
            self.last_injected = kind
            return obs
        return super()._finish(obs, kind)

    # -- sensing ----------------------------------------------------------------------------
    def holds(self, cond: Condition) -> bool | None:
        """The reading of ``cond``: ``None`` while the sensors are down (and not stale), this
        step's reading of its expected outcome, else the world's answer."""
        if self.sensors_down and not self.stale:
            return None
        if cond in self._reading:
            return self._reading[cond]
        return self.env.holds(cond)

    # -- snapshots --------------------------------------------------------------------------
    def snapshot(self) -> RealisticSnapshot:
        state = {k: copy.copy(getattr(self, k)) for k in _STATE}
        return RealisticSnapshot(super().snapshot(), state)

    def restore(self, snap: RealisticSnapshot) -> None:
        super().restore(snap.base)
        for k, v in snap.state.items():
            setattr(self, k, copy.copy(v))


#: an action and the one that undoes it
UNDO = {"OPEN": "CLOSE", "CLOSE": "OPEN", "SWITCHON": "SWITCHOFF", "SWITCHOFF": "SWITCHON"}


class UndoingReplanner:
    """A replanner whose new plan may undo what was done (``consequences.replan_undo``).

    With that probability per replan, the new plan starts by undoing the most recent
    action of the episode that has an inverse (closing what was opened, switching off what
    was switched on): a wrong replan that loses a goal already met. Everything else is the
    wrapped planner's.

    >>> from hecg.planners.oracle import OraclePlanner
    >>> p = UndoingReplanner(OraclePlanner([]), 0.5, seed=1, task_id="11_1")
    >>> p.name, p.undo(["[WALK] <bedroom> (67)", "[SWITCHON] <light> (245)"])
    ('oracle', Action(name='SWITCHOFF', args=(('light', 245),)))
    """

    def __init__(self, planner, rate: float, seed: int, task_id: str):
        self.planner = planner
        self.rate = rate
        self.seed = seed
        self.task_id = task_id
        self.replans = 0

    @staticmethod
    def undo(executed: list[str]) -> Action | None:
        """The action that undoes the latest undoable one of ``executed`` (scripts)."""
        for script in reversed(executed):
            act = Action.from_script(script)
            if act.name in UNDO and act.args:
                return Action(UNDO[act.name], act.args)
        return None

    def replan(self, request):
        actions, calls = self.planner.replan(request)
        self.replans += 1
        text = f"{self.seed}:{self.task_id}:undo:{self.replans}".encode()
        u = int.from_bytes(hashlib.blake2b(text, digest_size=8).digest(), "big") / 2**64
        if actions and u < self.rate:
            wrong = self.undo(request.executed)
            if wrong is not None:
                actions = [wrong, *actions]
        return actions, calls

    def __getattr__(self, name: str):
        if name == "planner" or name.startswith("__"):
            raise AttributeError(name)
        return getattr(self.planner, name)


_STATE = ("n_exec", "freed", "approached", "failed_on", "blocked", "stale", "_reading")

__all__ = ["RealisticInjector", "RealisticSnapshot", "UndoingReplanner", "LASTING_KINDS", "STUCK", "MISPLACED",
           "BLOCKED_PATH", "BROKEN_APPLIANCE", "FALSE_ALARM"]
