"""A world profile's robot time and irreversible consequences around any environment.

:class:`WorldEnv` wraps an environment (a VirtualHome :class:`~hecg.envs.faults.FaultInjector`,
the tabletop's ``TabletopEnv``) and makes it :class:`~hecg.core.environment.Clocked`: it keeps the
episode's robot time against the budget of the profile's ``[budget]`` section and applies
the consequences of its ``[consequences]`` section.

- **the clock**: every executed action costs ``world.duration(name)`` robot seconds, a
  ``timeout`` observation ``budget.timeout_s`` more (the deadline it waited for); the
  executor charges a replan (``budget.replan_s``) and a human's answer (``budget.human_s``);
- **consequences**: a grasp (``consequences.grasp_actions``) of a fragile object
  (``consequences.fragile``, its class compared lower-case) that grasps it again after a
  failed grasp of the same object id (one that did not run, or that a slip, a positioning
  error or a wrong instance left without the object, seen or not: :data:`GRASP_FAILURES`) breaks it with probability ``consequences.regrasp_break``, as the profile
  states; a program that grasps an object twice by design, with no failed grasp between,
  breaks nothing. A re-grasp that holds the object settles it until a grasp fails again. the observation's status becomes
  :data:`~hecg.core.environment.BROKEN` and :attr:`WorldEnv.irreversible` says what broke, which
  ends the episode (``end_reason`` ``irreversible``). The goals cannot be reached any more:
  :meth:`WorldEnv.goal_report` says so (a :class:`WorldGoalReport`).

Every draw comes from its own ``random.Random(f"{seed}:{task_id}:{what}:{object_id}:{n}")``
(``n``: the grasp's number for that object), so that a query more or less never shifts a
later draw and a replay reproduces a session exactly. Everything else passes through to the
wrapped environment, its optional hooks of :mod:`hecg.core.environment` too. Under the ideal world
nobody wraps (the families wrap only when ``not world.ideal``).

Examples
--------
>>> from hecg.core.environment import Clocked
>>> from hecg.envs.faults import FaultInjector
>>> from hecg.envs.virtualhome import VirtualHomeEnv, gold_program
>>> from hecg.envs.world import WorldProfile
>>> world = WorldProfile.from_json({"budget": {"slack": 1.0, "replan_s": 10.0},
...                                 "durations": {"WALK": 15.0}})
>>> env = WorldEnv(FaultInjector(VirtualHomeEnv("27_2")), world, budget_s=40.0)
>>> isinstance(env, Clocked), env.task_id
(True, '27_2')
>>> env.execute(gold_program("27_2")[0]).status
'ok'
>>> env.charge("replan"); env.clock_s(), env.time_left()
(25.0, 15.0)
"""

from __future__ import annotations

import hashlib
import random
from dataclasses import dataclass, field, replace
from typing import Any

from hecg.core.environment import BROKEN, OK, TIMEOUT, Action, Environment, GoalReport, Observation
from hecg.envs.faults import GRASP_SLIP, PERCEPTION_MISMATCH, POSITIONING_ERROR
from hecg.envs.world import WorldProfile
from hecg.exceptions import ConfigError

#: injected faults after which a grasp that ran did not leave the object held (seen or not)
GRASP_FAILURES = frozenset({GRASP_SLIP, POSITIONING_ERROR, PERCEPTION_MISMATCH})
#: what :meth:`WorldEnv.charge` knows, and the ``[budget]`` key of its robot seconds
CHARGES = {"replan": "replan_s", "human": "human_s"}


@dataclass
class WorldGoalReport(GoalReport):
    """A goal report of a world where something irreversible happened.

    The counts and ``unmet`` stay what the wrapped environment measured (the conditions
    that hold still hold); ``broken`` names the objects that broke, and :attr:`success` is
    ``False`` while any did: a goal whose object is broken is not reached however its
    conditions read (a broken mug in the gripper is not a mug picked up).

    >>> r = WorldGoalReport(1, 1, 0, 0, 0, 0, [], broken=["<mug> (10)"])
    >>> r.ratio, r.success, r.to_json()["broken"]
    (1.0, False, ['<mug> (10)'])
    """

    broken: list[str] = field(default_factory=list)

    @property
    def success(self) -> bool:
        return not self.broken and super().success


@dataclass(frozen=True)
class WorldSnapshot:
    """A :class:`WorldEnv` snapshot: the wrapped environment's, the clock, the grasps, what
    broke and what can no longer be undone."""

    env: Any
    clock: float
    grasps: tuple[tuple[int, int], ...]
    broken: tuple[tuple[int, str], ...]
    irreversible: str | None
    dropped: tuple[int, ...] = ()


class WorldEnv:
    """An environment under a world profile's clock and consequences.

    Parameters
    ----------
    env : the environment to wrap.
    world : the world profile (its ``[budget]``, ``[durations]`` and ``[consequences]``).
    budget_s : the episode's budget in robot seconds (``world.budget_s(reference)``);
        ``None``: no budget.
    seed : with the task id, seeds every draw.

    Attributes
    ----------
    irreversible : what can no longer be undone (``None``: nothing), e.g.
        ``"<mug> (10) broke: dropped while grasped again"``.
    """

    def __init__(self, env: Environment, world: WorldProfile, budget_s: float | None,
                 seed: int = 0):
        self.env = env
        if not isinstance(world, WorldProfile):
            raise ConfigError(f"a world must be a WorldProfile, not {type(world).__name__}")
        if budget_s is not None and not budget_s >= 0:
            raise ConfigError(f"a time budget must be at least 0 robot seconds, got {budget_s}")
        self.world = world
        self.budget_s = None if budget_s is None else float(budget_s)
        self.seed = seed
        self._fragile = frozenset(n.lower() for n in world.consequences.fragile)
        self._grasp_actions = frozenset(world.consequences.grasp_actions)
        self._start()

    def _start(self) -> None:
        self.clock = 0.0
        self.grasps: dict[int, int] = {}          # object id -> grasp attempts so far
        self.dropped: set[int] = set()            # objects whose latest grasp failed
        self.broken: dict[int, str] = {}          # object id -> "<class> (id)"
        self.irreversible: str | None = None

    @property
    def task_id(self) -> str:
        return self.env.task_id

    @property
    def task_name(self) -> str:
        return self.env.task_name

    # -- Clocked ----------------------------------------------------------------------------
    def charge(self, what: str) -> None:
        """Add the robot seconds of ``what`` (``"replan"``, ``"human"``) to the clock."""
        if what not in CHARGES:
            raise ConfigError(f"nothing to charge for {what!r}; choose {', '.join(CHARGES)}")
        self.clock += getattr(self.world.budget, CHARGES[what])

    def clock_s(self) -> float:
        """Robot seconds spent so far in this episode."""
        return self.clock

    def time_left(self) -> float | None:
        """Robot seconds left of the budget (``None``: no budget; negative: overspent)."""
        return None if self.budget_s is None else self.budget_s - self.clock

    # -- episode ----------------------------------------------------------------------------
    def reset(self) -> None:
        """The wrapped environment's reset; the clock, the grasps and what broke with it."""
        self.env.reset()
        self._start()

    def execute(self, action: Action) -> Observation:
        """Execute in the wrapped environment, then charge the time and apply consequences."""
        obs = self.env.execute(action)
        self.clock += self.world.duration(action.name)
        if obs.status == TIMEOUT:
            self.clock += self.world.budget.timeout_s
        if action.name in self._grasp_actions and action.args:
            obs = self._grasped(action, obs)
        return obs

    def _grasped(self, action: Action, obs: Observation) -> Observation:
        cls, oid = action.args[0]
        n = self.grasps.get(oid, 0)
        self.grasps[oid] = n + 1
        after_failure = oid in self.dropped
        if obs.status != OK or obs.injected in GRASP_FAILURES:
            self.dropped.add(oid)       # this grasp failed: the next one is a re-grasp
        else:
            self.dropped.discard(oid)
        p = self.world.consequences.regrasp_break
        if not after_failure or p <= 0 or obs.status != OK or \
                cls.lower() not in self._fragile or oid in self.broken:
            return obs      # no failed grasp before, a grasp that did not happen, sturdy
        if self.draw("regrasp_break", oid, n) >= p:
            return obs
        what = f"<{cls}> ({oid})"
        message = f"{what} broke: dropped while grasped again"
        self.broken[oid] = what
        self.irreversible = self.irreversible or message
        return replace(obs, status=BROKEN, message=message)

    def draw(self, what: str, object_id: int, n: int) -> float:
        """The uniform draw of consequence ``what`` at the ``n``-th time for an object; the
        same for the same seed, task and arguments, whatever was drawn before.

        >>> from hecg.envs.virtualhome import VirtualHomeEnv
        >>> from hecg.envs.world import IDEAL
        >>> env = WorldEnv(VirtualHomeEnv("27_2"), IDEAL, None, seed=4)
        >>> env.draw("regrasp_break", 1002, 1) == env.draw("regrasp_break", 1002, 1)
        True
        """
        return random.Random(f"{self.seed}:{self.task_id}:{what}:{object_id}:{n}").random()

    def goal_report(self, executed: list[Action] | None = None) -> GoalReport:
        """The wrapped environment's report; once something broke, a
        :class:`WorldGoalReport` that names it and does not succeed."""
        report = self.env.goal_report(executed)
        if not self.broken:
            return report
        fields = {k: getattr(report, k) for k in GoalReport.__dataclass_fields__}
        return WorldGoalReport(**fields, broken=list(self.broken.values()))

    # -- fork and replay --------------------------------------------------------------------
    def snapshot(self) -> WorldSnapshot:
        """The wrapped environment's snapshot, the clock, the grasps and what broke."""
        return WorldSnapshot(self.env.snapshot(), self.clock, tuple(self.grasps.items()),
                             tuple(self.broken.items()), self.irreversible,
                             tuple(sorted(self.dropped)))

    def restore(self, snap: WorldSnapshot) -> None:
        self.env.restore(snap.env)
        self.clock = snap.clock
        self.grasps = dict(snap.grasps)
        self.broken = dict(snap.broken)
        self.irreversible = snap.irreversible
        self.dropped = set(snap.dropped)

    def state_hash(self) -> str:
        """The wrapped world's hash; with the broken objects in it once any broke (a world
        where nothing broke hashes as it does unwrapped)."""
        inner = self.env.state_hash()
        if not self.broken:
            return inner
        text = inner + "|broken:" + ",".join(str(i) for i in sorted(self.broken))
        return hashlib.sha256(text.encode()).hexdigest()[:len(inner)]

    def __getattr__(self, name: str):
        # anything else (holds, objects, close, plan_actions, ...) comes from the wrapped
        # environment, the optional hooks of hecg.core.environment too: the wrapper offers those
        # the environment does
        if name == "env" or name.startswith("__"):
            raise AttributeError(name)
        return getattr(self.env, name)


__all__ = ["WorldEnv", "WorldGoalReport", "WorldSnapshot", "CHARGES", "GRASP_FAILURES"]
