"""The Environment protocol that the executor drives, and the small value types it speaks.

An environment executes one :class:`Action` at a time and answers with an
:class:`Observation`: what an agent can see of the result (the actuator status, the
simulator's message, the state diff). It also answers post-condition queries
(:meth:`Environment.holds`) through its sensors, which may fail.

The ground truth (goal status, injected fault labels) is reachable only through
:meth:`Environment.goal_report` and ``Observation.injected``; the error matrix never
reads either.

Optional hooks
--------------
What only some environments offer is declared here as a protocol of its own, and a caller
asks ``isinstance(env, Hook)`` (never ``getattr`` for a name):

* :class:`MeasuresError`: the environment measures a step's error itself (continuous
  deviations, e.g. millimetres off on the tabletop) instead of counting unmet conditions;
* :class:`Perturbable`: faults may edit its world after an action (``perturb``), about the
  acting character ``character_id``;
* :class:`OffersWorkbenchActions`: keys the workbench binds on its live screen (a 3D view);
* :class:`DescribesTask`: the task comes with a description in words (for a prompt);
* :class:`Clocked`: the world keeps robot time against a budget and may suffer
  irreversible consequences (a world profile's ``[budget]`` and ``[consequences]``,
  :class:`hecg.envs.world_env.WorldEnv`).

A wrapper such as :class:`hecg.envs.faults.FaultInjector` offers a hook when the environment
it wraps does.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, fields
from typing import Any, Protocol, runtime_checkable


@dataclass(frozen=True)
class Action:
    """An executable primitive: a name and its object arguments as ``(class_name, id)``.

    Examples
    --------
    >>> a = Action("PUTBACK", (("soap", 1002), ("washing_machine", 1001)))
    >>> a.script()
    '[PUTBACK] <soap> (1002) <washing_machine> (1001)'
    >>> Action.from_script(a.script()) == a
    True
    """

    name: str
    args: tuple[tuple[str, int], ...] = ()

    def script(self) -> str:
        line = self.__dict__.get("_script")     # made once: the action never changes
        if line is None:
            line = " ".join([f"[{self.name}]"] + [f"<{c}> ({i})" for c, i in self.args])
            self.__dict__["_script"] = line
        return line

    @property
    def object_ids(self) -> tuple[int, ...]:
        ids = self.__dict__.get("_ids")         # made once, as the script line
        if ids is None:
            ids = self.__dict__["_ids"] = tuple(i for _, i in self.args)
        return ids

    @classmethod
    def from_script(cls, line: str) -> Action:
        import re

        m = re.match(r"\s*\[(\w+)\]\s*(.*)$", line)
        if not m:
            from hecg.exceptions import PlanError

            raise PlanError(f"not an action line: {line!r}")
        args = tuple((c, int(i)) for c, i in re.findall(r"<([^>]+)>\s*\((\d+)\)", m.group(2)))
        return cls(m.group(1).upper(), args)

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "args": [list(a) for a in self.args]}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Action:
        return cls(d["name"], tuple((str(c), int(i)) for c, i in d.get("args", [])))


@dataclass(frozen=True)
class Condition:
    """A checkable post-condition.

    ``to_id is None``: node ``from_id`` has the state ``relation`` (e.g. ``OPEN``).
    Otherwise: the edge ``(from_id, relation, to_id)`` exists (e.g. ``HOLDS_RH``).
    ``negate`` flips it (the state or edge must be absent).

    Examples
    --------
    >>> Condition("OPEN", 1001).describe()
    'OPEN(1001)'
    >>> Condition("HOLDS_RH", 65, 1002).describe()
    'HOLDS_RH(65, 1002)'
    """

    relation: str
    from_id: int
    to_id: int | None = None
    negate: bool = False

    def describe(self) -> str:
        inner = f"{self.from_id}" if self.to_id is None else f"{self.from_id}, {self.to_id}"
        return ("not " if self.negate else "") + f"{self.relation}({inner})"

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {"relation": self.relation, "from_id": self.from_id}
        if self.to_id is not None:
            d["to_id"] = self.to_id
        if self.negate:
            d["negate"] = True
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Condition:
        return cls(d["relation"], int(d["from_id"]),
                   None if d.get("to_id") is None else int(d["to_id"]), bool(d.get("negate", False)))


# Actuator statuses an observation can carry.
OK = "ok"                  # the action was carried out
REFUSED = "refused"        # the simulator refused it (a precondition did not hold)
TIMEOUT = "timeout"        # no completion within the deadline; nothing changed
BLOCKED = "blocked"        # motion stopped by a collision / blocked path; nothing changed
FAULT = "fault"            # hardware fault; the robot stopped (needs a human)
UNKNOWN_ACTION = "unknown_action"  # the action name is not in the vocabulary
BROKEN = "broken"          # the action broke its object (an irreversible consequence)


@dataclass
class Observation:
    """What the agent observes after trying an action.

    Attributes
    ----------
    status : one of ``ok, refused, timeout, blocked, fault, unknown_action``.
    message : the simulator's / actuator's message (empty when all went well).
    sim_error : the simulator's runtime class when it refused an action
        (``wrong_temporal_order, missing_step, affordance, unseen_object, additional_step``).
    missing_preconditions : preconditions the simulator reported as unmet, readable text.
    diff : the state change the sensors saw, ``{"added": [...], "removed": [...]}`` of
        conditions as json; ``None`` when the sensors returned nothing.
    perceived : object ids the sensors attribute to the action's arguments, in order
        (may differ from the intended ids under a perception mismatch).
    injected : the injected fault's kind, kept aside for scoring; never read by the EMC.
    """

    action: Action
    status: str = OK
    message: str = ""
    sim_error: str | None = None
    missing_preconditions: list[str] = field(default_factory=list)
    diff: dict[str, list] | None = field(default_factory=lambda: {"added": [], "removed": []})
    perceived: tuple[int, ...] | None = None
    elapsed_s: float = 0.0
    injected: str | None = None

    @property
    def executed(self) -> bool:
        return self.status == OK

    @property
    def misperceived(self) -> bool:
        """Whether the sensors attribute the action to other objects than it names.

        >>> a = Action("GRAB", (("cup", 7),))
        >>> Observation(a, perceived=(7,)).misperceived, Observation(a, perceived=(8,)).misperceived
        (False, True)
        """
        seen, ids = self.perceived, self.action.object_ids
        return seen is not None and seen is not ids and tuple(seen) != ids

    def to_json(self) -> dict[str, Any]:
        return {
            "action": self.action.to_json(), "status": self.status, "message": self.message,
            "sim_error": self.sim_error, "missing_preconditions": list(self.missing_preconditions),
            "diff": None if self.diff is None else {k: list(v) for k, v in self.diff.items()},
            "perceived": list(self.perceived) if self.perceived is not None else None,
            "elapsed_s": self.elapsed_s, "injected": self.injected,
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Observation:
        d = dict(d)
        d["action"] = Action.from_json(d["action"])
        if d.get("perceived") is not None:
            d["perceived"] = tuple(d["perceived"])
        return cls(**d)


@dataclass
class GoalReport:
    """Ground-truth goal status of the current world state (for metrics, not for the policy)."""

    node_total: int
    node_met: int
    edge_total: int
    edge_met: int
    action_total: int
    action_met: int
    unmet: list[str] = field(default_factory=list)

    @property
    def total(self) -> int:
        return self.node_total + self.edge_total + self.action_total

    @property
    def met(self) -> int:
        return self.node_met + self.edge_met + self.action_met

    @property
    def ratio(self) -> float:
        return 1.0 if self.total == 0 else self.met / self.total

    @property
    def success(self) -> bool:
        return self.met == self.total

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {}
        for f in fields(self):          # what asdict gives (no field nests a dataclass)
            v = getattr(self, f.name)
            d[f.name] = list(v) if isinstance(v, list) else v
        d.update(ratio=self.ratio, success=self.success)
        return d


@dataclass(frozen=True)
class SceneObject:
    """An object of the scene as a planner may name it."""

    class_name: str
    id: int
    properties: tuple[str, ...] = ()
    room: str | None = None


@runtime_checkable
class Environment(Protocol):
    """What the executor needs of a world.

    Implementations: :class:`hecg.envs.virtualhome.VirtualHomeEnv` (and its
    :class:`hecg.envs.faults.FaultInjector` wrapper), ``robots.env.TabletopEnv``. The
    optional hooks are the protocols below.
    """

    task_id: str
    task_name: str

    def reset(self) -> None:
        """Back to the task's initial state (faults re-seeded)."""

    def execute(self, action: Action) -> Observation:
        """Try one action; never raises for a failed action, reports it instead."""

    def holds(self, cond: Condition) -> bool | None:
        """Whether a condition holds as the sensors see it; ``None`` if the sensors are down."""

    def reinit_sensors(self) -> None:
        """Bring the sensors back after a dropout."""

    def human_reset(self) -> None:
        """What a human does at an L4 escalation: clears hardware faults."""

    def expected_outcome(self, action: Action) -> list[Condition]:
        """The post-conditions ``o_hat`` that the action should establish."""

    def action_vocabulary(self) -> dict[str, int]:
        """Action name -> number of object arguments."""

    def objects(self) -> list[SceneObject]:
        """The objects a plan may refer to (the relevant objects of the task first)."""

    def alternatives(self, object_id: int) -> list[SceneObject]:
        """Other instances of the same class as ``object_id``, nearest first."""

    def room_of(self, object_id: int) -> SceneObject | None:
        """The room an object is in, if any."""

    def goal_report(self, executed: list[Action]) -> GoalReport:
        """Ground-truth node / edge / action goal status for the current state."""

    def snapshot(self) -> Any:
        """An opaque copy of the world state (and fault RNG) for fork and replay."""

    def restore(self, snap: Any) -> None:
        """Go back to a snapshot taken by :meth:`snapshot`."""

    def state_hash(self) -> str:
        """A stable hash of the world state (hex)."""


@runtime_checkable
class MeasuresError(Protocol):
    """An environment that measures the local error ``e`` of an executed action itself.

    :func:`hecg.core.measure.measure` calls it for an action that ran (status ``ok``, sensors up)
    instead of counting the unmet post-conditions.
    """

    def measure_error(self, obs: Observation, o_hat: list[Condition]
                      ) -> tuple[float, list[Condition] | None, bool]:
        """``(e, unmet conditions, sensors_ok)`` of an executed action."""


def measures_error(env: Any) -> bool:
    """Whether ``env`` is a :class:`MeasuresError` (the attribute asked first: a protocol
    check is slow, and most environments have none)."""
    return hasattr(env, "measure_error") and isinstance(env, MeasuresError)


@runtime_checkable
class Perturbable(Protocol):
    """An environment whose world faults may edit after an action (a slip, stopping short).

    Attributes
    ----------
    character_id : the acting character, as conditions such as ``CLOSE(character, x)`` name it.
    """

    character_id: int

    def perturb(self, remove: Iterable[Condition] = (), add: Iterable[Condition] = ()
                ) -> dict[str, list]:
        """Remove and add conditions in the world; returns the diff it made."""


@runtime_checkable
class OffersWorkbenchActions(Protocol):
    """An environment with actions of its own for the workbench (e.g. open a 3D view)."""

    def workbench_actions(self) -> list[tuple[str, str, Callable[[Any], None]]]:
        """``(key, description, callback(app))`` for each action."""


@runtime_checkable
class DescribesTask(Protocol):
    """An environment whose task comes with a description in words (a prompt shows it)."""

    task_description: str


@runtime_checkable
class Clocked(Protocol):
    """A world that keeps robot time against the episode's budget and may end it.

    Every action costs its duration as it executes; the executor charges what happens off
    the world (``charge("replan")``, ``charge("human")``). ``time_left()`` is ``None``
    without a budget; ``irreversible`` says what can no longer be undone (``None``: nothing).
    """

    irreversible: str | None

    def charge(self, what: str) -> None:
        """Add the robot time of ``what`` (``"replan"``, ``"human"``) to the clock."""

    def time_left(self) -> float | None:
        """Robot seconds left of the budget (``None``: no budget)."""

    def clock_s(self) -> float:
        """Robot seconds spent so far."""


def is_room(env: Environment | None, object_id: int) -> bool:
    """Whether ``object_id`` is a room of ``env``'s scene (``False`` without an environment).

    >>> is_room(None, 7)
    False
    """
    if env is None:
        return False
    room = env.room_of(object_id)
    return room is not None and room.id == object_id
