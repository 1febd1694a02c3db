"""Seeded fault injection around any :class:`~hecg.core.environment.Environment`.

:class:`FaultInjector` wraps an environment and, step by step, draws whether a fault hits
the action about to run. Each fault kind leaves a signature in the observation that an error
classifier can read, and a ground-truth label (``Observation.injected``, mapped to an
:class:`~hecg.error_types.ErrorType` by :data:`FAULT_TO_ERROR_TYPE`) that it must not read.

======================  ==========================  ===========================================
kind                    applies to                  what happens
======================  ==========================  ===========================================
grasp_slip              GRAB                        executed, then the hold is lost
perception_mismatch     WALK FIND TURNTO LOOKAT     executed on another instance of the class;
                        GRAB (with another          ``perceived`` names that instance
                        instance of the class)
sensor_dropout          any                         executed; ``diff`` is ``None`` and
                                                    ``holds()`` answers ``None`` until
                                                    ``reinit_sensors()``
timeout                 any                         not executed; status ``timeout``
positioning_error       WALK FIND (not a room)      executed, then the agent stops short: no
                                                    ``CLOSE`` edge to the target
collision               WALK                        not executed; status ``blocked``
state_reverted          OPEN CLOSE SWITCHON         executed, then the state flips back
                        SWITCHOFF
hardware_fault          any                         not executed; status ``fault`` on this and
                                                    every later step until ``human_reset()``
======================  ==========================  ===========================================

Faults that change the world after the action (slip, stopping short, reverting) need the
wrapped environment to be :class:`~hecg.core.environment.Perturbable` (as :class:`VirtualHomeEnv`
is); a kind that needs it, or that has nothing to act on (the action was refused), does not
fire.

Examples
--------
>>> from hecg.core.environment import Action
>>> from hecg.envs.virtualhome import VirtualHomeEnv
>>> env = FaultInjector(VirtualHomeEnv("11_1"), rates={"timeout": 1.0}, seed=3)
>>> obs = env.execute(Action("WALK", (("bedroom", 67),)))
>>> obs.status, obs.injected, FAULT_TO_ERROR_TYPE[obs.injected].value
('timeout', 'timeout', 'Timeout')
>>> parse_faults("grasp_slip=0.1,timeout=0.05")
{'grasp_slip': 0.1, 'timeout': 0.05}
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, replace
from typing import Any

from hecg.core.environment import (
    BLOCKED,
    FAULT,
    OK,
    TIMEOUT,
    Action,
    Condition,
    Environment,
    GoalReport,
    Observation,
    Perturbable,
    SceneObject,
    is_room,
)
from hecg.error_types import ErrorType
from hecg.exceptions import ConfigError
from hecg.seeding import LazyRandom

GRASP_SLIP = "grasp_slip"
PERCEPTION_MISMATCH = "perception_mismatch"
SENSOR_DROPOUT = "sensor_dropout"
TIMEOUT_FAULT = "timeout"
POSITIONING_ERROR = "positioning_error"
COLLISION = "collision"
STATE_REVERTED = "state_reverted"
HARDWARE_FAULT = "hardware_fault"

RECOVERABLE_KINDS = (GRASP_SLIP, PERCEPTION_MISMATCH, SENSOR_DROPOUT, TIMEOUT_FAULT,
                     POSITIONING_ERROR, COLLISION, STATE_REVERTED)
"""The kinds ``fault_rate`` spreads over (all but the hardware fault)."""

FAULT_KINDS = (*RECOVERABLE_KINDS, HARDWARE_FAULT)

FAULT_TO_ERROR_TYPE: dict[str, ErrorType] = {
    GRASP_SLIP: ErrorType.EXECUTION_RECOVERABLE,
    PERCEPTION_MISMATCH: ErrorType.PERCEPTION_MISMATCH,
    SENSOR_DROPOUT: ErrorType.SENSOR_FAILURE,
    TIMEOUT_FAULT: ErrorType.TIMEOUT,
    POSITIONING_ERROR: ErrorType.POSITIONING,
    COLLISION: ErrorType.COLLISION,
    STATE_REVERTED: ErrorType.EXECUTION_RECOVERABLE,
    HARDWARE_FAULT: ErrorType.HARDWARE_FAULT,
    # the realistic world's (hecg.envs.realistic): lasting causes, and a misread check
    "stuck": ErrorType.EXECUTION_RECOVERABLE,
    "misplaced": ErrorType.EXECUTION_UNRECOVERABLE,
    "blocked_path": ErrorType.COLLISION,
    "broken_appliance": ErrorType.EXECUTION_UNRECOVERABLE,
    "false_alarm": ErrorType.NONE,
}
"""The ground-truth error type of each fault kind (and of each label of the realistic
world, :mod:`hecg.envs.realistic`)."""

TIMEOUT_S = 5.0
"""The deadline a ``timeout`` fault reports."""

_MISMATCH_ACTIONS = {"WALK", "FIND", "TURNTO", "LOOKAT", "GRAB"}
_REVERSE_STATE = {"OPEN": ("OPEN", "CLOSED"), "CLOSE": ("CLOSED", "OPEN"),
                  "SWITCHON": ("ON", "OFF"), "SWITCHOFF": ("OFF", "ON")}


def parse_faults(spec: str) -> dict[str, float]:
    """Fault rates from ``"kind=rate,kind=rate"``; raises :class:`ConfigError` when bad.

    Examples
    --------
    >>> parse_faults("timeout=0.5, collision=0")
    {'timeout': 0.5, 'collision': 0.0}
    >>> parse_faults("")
    {}
    >>> parse_faults("grasp_slipp=0.1")
    Traceback (most recent call last):
    ...
    hecg.exceptions.ConfigError: unknown fault kind 'grasp_slipp' (did you mean grasp_slip?)
    """
    rates: dict[str, float] = {}
    for item in (p.strip() for p in spec.split(",")):
        if not item:
            continue
        kind, sep, value = (s.strip() for s in item.partition("="))
        if not sep:
            raise ConfigError(f"fault {item!r} is not of the form kind=rate")
        if kind not in FAULT_KINDS:
            close = difflib.get_close_matches(kind, FAULT_KINDS, n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            raise ConfigError(f"unknown fault kind {kind!r}{hint}")
        try:
            rate = float(value)
        except ValueError:
            raise ConfigError(f"fault rate of {kind} is not a number: {value!r}") from None
        if not 0.0 <= rate <= 1.0:
            raise ConfigError(f"fault rate of {kind} must lie in [0, 1], got {value}")
        rates[kind] = rate
    return rates


def _check_rate(name: str, rate: float) -> float:
    if not isinstance(rate, int | float) or not 0.0 <= rate <= 1.0:
        raise ConfigError(f"{name} must be a number in [0, 1], got {rate!r}")
    return float(rate)


@dataclass(frozen=True)
class FaultSnapshot:
    """A :class:`FaultInjector` snapshot: the world's, plus the fault RNG and fault flags."""

    env: Any
    rng_state: tuple
    sensors_down: bool
    hardware_down: bool
    last_injected: str | None


class FaultInjector:
    """An environment wrapper that injects seeded faults.

    Parameters
    ----------
    env : the environment to wrap.
    rates : ``{kind: rate}``: each kind fires independently with its rate, on the actions it
        applies to (the first that fires, in :data:`FAULT_KINDS` order, wins).
    fault_rate : with this probability per step one fault, its kind uniform among the
        recoverable kinds that apply to the action.
    hardware_rate : the probability per step of a hardware fault.
    seed : with the task id, seeds the RNG (``random.Random(f"{seed}:{task_id}")``).

    A fault that persists (sensors down, hardware stopped) labels every observation it shapes.

    Examples
    --------
    >>> from hecg.envs.virtualhome import VirtualHomeEnv, gold_program
    >>> env = FaultInjector(VirtualHomeEnv("11_1"), hardware_rate=1.0)
    >>> env.execute(gold_program("11_1")[0]).status
    'fault'
    >>> env.execute(gold_program("11_1")[0]).message
    'hardware fault: the robot stopped and needs a human reset'
    >>> env.human_reset(); env.hardware_rate = 0.0
    >>> env.execute(gold_program("11_1")[0]).status
    'ok'
    """

    def __init__(self, env: Environment, rates: dict[str, float] | None = None,
                 fault_rate: float = 0.0, hardware_rate: float = 0.0, seed: int = 0):
        self.env = env
        self.rates = {}
        for kind, rate in (rates or {}).items():
            if kind not in FAULT_KINDS:
                raise ConfigError(f"unknown fault kind {kind!r}")
            self.rates[kind] = _check_rate(f"rate of {kind}", rate)
        self.fault_rate = _check_rate("fault_rate", fault_rate)
        self.hardware_rate = _check_rate("hardware_rate", hardware_rate)
        self.seed = seed
        self._reseed()

    def _reseed(self) -> None:
        self._rng, self._rng_seed = None, f"{self.seed}:{self.env.task_id}"
        self.sensors_down = False
        self.hardware_down = False
        self.last_injected: str | None = None

    #: the fault draws' random numbers, seeded by ``seed`` and the task (made on first use:
    #: an episode without fault rates draws none)
    rng = LazyRandom()

    @property
    def task_id(self) -> str:
        return self.env.task_id

    @property
    def task_name(self) -> str:
        return self.env.task_name

    # episode ---------------------------------------------------------------

    def reset(self) -> None:
        """Reset the world and re-seed the faults."""
        self.env.reset()
        self._reseed()

    def reinit_sensors(self) -> None:
        """Bring the sensors back after a dropout."""
        self.sensors_down = False
        self.env.reinit_sensors()

    def human_reset(self) -> None:
        """Clear a hardware fault (what a human does at an escalation)."""
        self.hardware_down = False
        self.env.human_reset()

    # drawing ---------------------------------------------------------------

    def applicable(self, action: Action) -> list[str]:
        """The fault kinds that can hit this action (in :data:`FAULT_KINDS` order)."""
        name, ids = action.name, action.object_ids
        can_perturb = self._can_perturb()
        kinds = []
        for kind in FAULT_KINDS:
            if kind == GRASP_SLIP:
                ok = name == "GRAB" and bool(ids) and can_perturb
            elif kind == PERCEPTION_MISMATCH:
                ok = name in _MISMATCH_ACTIONS and bool(ids) and bool(self._stand_in(ids[0]))
            elif kind == POSITIONING_ERROR:
                ok = (name in ("WALK", "FIND") and bool(ids) and can_perturb
                      and not is_room(self.env, ids[0]))
            elif kind == COLLISION:
                ok = name == "WALK"
            elif kind == STATE_REVERTED:
                ok = name in _REVERSE_STATE and bool(ids) and can_perturb
            else:
                ok = True
            if ok:
                kinds.append(kind)
        return kinds

    def _can_perturb(self) -> bool:
        """Whether the wrapped environment is :class:`Perturbable` (asked once per
        environment: a protocol check costs more than a step's bookkeeping)."""
        known = self.__dict__.get("_perturbable")
        if known is None or known[0] is not self.env:
            known = self._perturbable = (self.env, isinstance(self.env, Perturbable))
        return known[1]

    def _stand_in(self, object_id: int) -> SceneObject | None:
        others = self.env.alternatives(object_id)
        return others[0] if others else None

    def _draw(self, action: Action) -> str | None:
        """Which fault (if any) hits this step; consumes the RNG the same way every time.

        The applicable kinds are only asked for when a rate needs them (they draw nothing).
        """
        kinds: list[str] | None = None
        chosen = None
        if self.hardware_rate > 0 and self.rng.random() < self.hardware_rate:
            chosen = HARDWARE_FAULT
        for kind in FAULT_KINDS if self.rates else ():
            rate = self.rates.get(kind, 0.0)
            if rate > 0:
                if kinds is None:
                    kinds = self.applicable(action)
                if kind in kinds and self.rng.random() < rate and chosen is None:
                    chosen = kind
        if self.fault_rate > 0 and self.rng.random() < self.fault_rate:
            if kinds is None:
                kinds = self.applicable(action)
            recoverable = [k for k in kinds if k in RECOVERABLE_KINDS]
            if recoverable:
                pick = recoverable[self.rng.randrange(len(recoverable))]
                chosen = chosen or pick
        return chosen

    # acting ----------------------------------------------------------------

    def execute(self, action: Action) -> Observation:
        """Execute, possibly with a fault; ``Observation.injected`` names it."""
        if self.hardware_down:
            obs = self._not_executed(action, FAULT, _hardware_message(), HARDWARE_FAULT)
            return self._finish(obs, HARDWARE_FAULT)
        kind = self._draw(action)
        obs = self._instead(action, kind)
        if obs is not None:
            return obs
        obs = self.env.execute(action)
        if kind == SENSOR_DROPOUT:
            self.sensors_down = True
            return self._finish(obs, kind)
        if kind in (GRASP_SLIP, POSITIONING_ERROR, STATE_REVERTED) and obs.status == OK:
            remove, add = self._aftermath(kind, action)
            diff = self.env.perturb(remove=remove, add=add)
            return self._finish(replace(obs, diff=merge_diffs(obs.diff, diff)), kind)
        return self._finish(obs, None)

    #: the deadline a timed-out action reports, as its message writes it
    timeout_text = str(TIMEOUT_S)
    #: the kinds whose action is stopped on a blocked path
    blocking_kinds = frozenset({COLLISION})

    def _instead(self, action: Action, kind: str | None) -> Observation | None:
        """The observation of a fault that stops the action (a hardware stop, a timeout, a
        blocked path) or sends it to another instance (a perception mismatch); ``None`` for
        any other kind, whose action runs as planned."""
        if kind == HARDWARE_FAULT:
            self.hardware_down = True
            return self._finish(self._not_executed(action, FAULT, _hardware_message(), kind), kind)
        if kind == TIMEOUT_FAULT:
            msg = f"no completion within {self.timeout_text} s: {action.script()}"
            return self._finish(self._not_executed(action, TIMEOUT, msg, kind), kind)
        if kind in self.blocking_kinds:
            target = action.args[0] if action.args else ("target", -1)
            msg = f"path blocked: collision on the way to <{target[0]}> ({target[1]})"
            return self._finish(self._not_executed(action, BLOCKED, msg, kind), kind)
        if kind == PERCEPTION_MISMATCH:
            wrong = self._stand_in(action.args[0][1])
            swapped = Action(action.name, ((wrong.class_name, wrong.id), *action.args[1:]))
            obs = self.env.execute(swapped)
            obs = replace(obs, action=action, perceived=(wrong.id, *action.object_ids[1:]))
            return self._finish(obs, kind)
        return None

    def _aftermath(self, kind: str, action: Action) -> tuple[list[Condition], list[Condition]]:
        ch = self.env.character_id
        x = action.object_ids[0]
        if kind == GRASP_SLIP:
            return [Condition("HOLDS_RH", ch, x), Condition("HOLDS_LH", ch, x)], []
        if kind == POSITIONING_ERROR:
            return [Condition("CLOSE", ch, x), Condition("CLOSE", x, ch)], []
        reached, previous = _REVERSE_STATE[action.name]
        return [Condition(reached, x)], [Condition(previous, x)]

    def _not_executed(self, action: Action, status: str, message: str, kind: str) -> Observation:
        return Observation(action, status, message, diff={"added": [], "removed": []},
                           perceived=action.object_ids, injected=kind)

    def _finish(self, obs: Observation, kind: str | None) -> Observation:
        if self.sensors_down:
            kind = kind or SENSOR_DROPOUT
            obs = replace(obs, diff=None, perceived=None)
        if obs.injected != kind:
            obs = replace(obs, injected=kind)
        self.last_injected = kind
        return obs

    # passing through -------------------------------------------------------

    def holds(self, cond: Condition) -> bool | None:
        """``None`` while the sensors are down, else the wrapped environment's answer."""
        return None if self.sensors_down else self.env.holds(cond)

    def expected_outcome(self, action: Action) -> list[Condition]:
        return self.env.expected_outcome(action)

    def action_vocabulary(self) -> dict[str, int]:
        return self.env.action_vocabulary()

    def objects(self) -> list[SceneObject]:
        return self.env.objects()

    def alternatives(self, object_id: int) -> list[SceneObject]:
        return self.env.alternatives(object_id)

    def room_of(self, object_id: int) -> SceneObject | None:
        return self.env.room_of(object_id)

    def goal_report(self, executed: list[Action] | None = None) -> GoalReport:
        return self.env.goal_report(executed)

    def snapshot(self) -> FaultSnapshot:
        """The world's snapshot plus the fault RNG state and the fault flags."""
        return FaultSnapshot(self.env.snapshot(), self.rng.getstate(), self.sensors_down,
                             self.hardware_down, self.last_injected)

    def restore(self, snap: FaultSnapshot) -> None:
        self.env.restore(snap.env)
        self.rng.setstate(snap.rng_state)
        self.sensors_down, self.hardware_down = snap.sensors_down, snap.hardware_down
        self.last_injected = snap.last_injected

    def state_hash(self) -> str:
        """The wrapped world's hash (fault flags and RNG are not part of the world)."""
        return self.env.state_hash()

    def __getattr__(self, name: str):
        # anything else (e.g. ``executed``, ``task``) comes from the wrapped environment, the
        # optional hooks of hecg.core.environment too: the wrapper offers those the environment does
        if name == "env" or name.startswith("__"):
            raise AttributeError(name)
        return getattr(self.env, name)


def _hardware_message() -> str:
    return "hardware fault: the robot stopped and needs a human reset"


def merge_diffs(first: dict[str, list] | None, second: dict[str, list]) -> dict[str, list] | None:
    """The net diff of two successive diffs (a condition added then removed cancels out).

    Examples
    --------
    >>> a = {"added": [{"relation": "HOLDS_RH", "from_id": 65, "to_id": 7}], "removed": []}
    >>> b = {"added": [], "removed": [{"relation": "HOLDS_RH", "from_id": 65, "to_id": 7}]}
    >>> merge_diffs(a, b)
    {'added': [], 'removed': []}
    """
    if first is None:
        return None
    added, removed = list(first["added"]), list(first["removed"])
    for c in second["removed"]:
        (added.remove if c in added else removed.append)(c)
    for c in second["added"]:
        (removed.remove if c in removed else added.append)(c)
    return {"added": added, "removed": removed}
