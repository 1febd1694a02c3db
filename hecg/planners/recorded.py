"""Plans from recorded LLM answers (EAI's action-sequencing outputs), and a replanner over them.

An EAI answer names objects, not ids (``{"WALK": ["washing_machine"], ...}``). The prompt the
model answered listed the task's relevant objects with their ids; :func:`load_recorded_plan`
grounds every name through that list first, then through the scene.

Two readings, chosen by the runner:

- ``strict=True`` (the flat variant, what EAI scores): the answer must be valid JSON; a name
  must be one of the prompt's objects, spelled exactly; an unknown name is kept with id
  ``-1``, an action name outside the vocabulary and a wrong argument count are kept as they
  are, so the environment refuses them (``unknown_action``), as EAI counts a hallucination.
- ``strict=False`` (HECG): broken JSON is repaired where that is sound, action names are
  corrected, argument counts fixed where the intent is clear, and object names grounded
  loosely (spelling, plural, the simulator's name equivalences, the scene); each repair is
  noted. What still cannot be grounded stays for the executor's L1 ``repair_name``.

Several instances of a class (two lights, two pairs of trousers) are told apart by simple
rules: instances the prompt lists come first; a step that changes an object (``GRAB``,
``SWITCHON``, ``PUTIN``, ...) goes to an instance that step has not been applied to yet, the
one in focus if possible, else the nearest (same room as the previous object); a walk, find
or look goes to the instance the next such step will use.

:class:`RecordedAnswerPlanner` replans (L3) without a language model and without the gold
program: the rest of the recorded plan from the failed node, less the rejected actions and
the actions that cannot run, with the preconditions the failure history shows missing put
first.

Examples
--------
>>> from hecg.envs.virtualhome import VirtualHomeEnv
>>> env = VirtualHomeEnv("27_2")
>>> plan = plan_from_answer('{"WALK": ["washing_machine"], "SWITCHON": ["washing_machine"]}',
...                         env, strict=True)
>>> [a.script() for a in plan.actions]
['[WALK] <washing_machine> (1001)', '[SWITCHON] <washing_machine> (1001)']
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from hecg.core.build import MOTION, near_object
from hecg.core.environment import Action, Condition, Environment, is_room
from hecg.core.events import LLMExchange
from hecg.envs.virtualhome_data import CHARACTER_ID
from hecg.planners.eai_format import (
    PromptInfo,
    load_outputs,
    load_prompts,
    model_name,
    parse_answer,
)
from hecg.planners.grounder import PUTS, Grounder


@dataclass
class RecordedPlan:
    """A recorded answer read and grounded for one task.

    Attributes
    ----------
    actions : the plan, grounded (ids ``-1`` where a name could not be grounded).
    parse_error : why the answer could not be read (``None`` when it could).
    notes : what was repaired or grounded beyond an exact prompt name, for the log.
    raw : the answer as recorded.
    model : the model that gave it (from the outputs file name).

    Examples
    --------
    >>> RecordedPlan(parse_error="empty answer").actions
    []
    """

    actions: list[Action] = field(default_factory=list)
    parse_error: str | None = None
    notes: list[str] = field(default_factory=list)
    raw: str = ""
    model: str = ""


# Files, read once per process
###############################################################################


@lru_cache(maxsize=32)
def _outputs(path: str) -> dict[str, str]:
    return load_outputs(path)


@lru_cache(maxsize=8)
def _prompts(path: str) -> dict[str, PromptInfo]:
    return load_prompts(path)


def default_prompts_path(outputs_path: str | Path) -> Path | None:
    """``helm_prompts.json`` beside the outputs folder (the dataset's layout), if there is one.

    Examples
    --------
    >>> default_prompts_path("/nowhere/outputs/m_outputs.json") is None
    True
    """
    p = Path(outputs_path).resolve().parent.parent / "helm_prompts.json"
    return p if p.is_file() else None


def load_recorded_plan(outputs_path: str | Path, prompts_path: str | Path | None, task_id: str,
                       env: Environment, strict: bool) -> RecordedPlan:
    """Read and ground a model's recorded answer for one task.

    Parameters
    ----------
    outputs_path : a ``<model>_outputs.json`` file.
    prompts_path : the prompts file (object names -> ids); ``None``: ``helm_prompts.json``
        beside the outputs folder if it is there, else ground on the scene alone.
    task_id : the task.
    env : the task's environment (for the scene, rooms and the action vocabulary).
    strict : read and ground as EAI scores (see the module notes).

    Returns
    -------
    RecordedPlan
        With ``parse_error`` set when the answer is missing or unreadable.

    Raises
    ------
    ConfigError, PlanError
        A missing or malformed outputs or prompts file.

    Examples
    --------
    >>> import json, pathlib, tempfile
    >>> from hecg.envs.virtualhome import VirtualHomeEnv
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "some-model_outputs.json"
    >>> answer = '{"WALK": ["floor_lamp"], "SWITCHON": ["floor_lamp"]}'
    >>> _ = path.write_text(json.dumps([{"identifier": "11_1", "llm_output": answer}]))
    >>> plan = load_recorded_plan(path, None, "11_1", VirtualHomeEnv("11_1"), strict=True)
    >>> plan.model, [a.script() for a in plan.actions]
    ('some-model', ['[WALK] <floor_lamp> (1000)', '[SWITCHON] <floor_lamp> (1000)'])
    >>> load_recorded_plan(path, None, "27_2", VirtualHomeEnv("27_2"), True).parse_error[:30]
    'no recorded answer for task 27'
    """
    out_path = str(Path(outputs_path).resolve())
    answers = _outputs(out_path)
    model = model_name(outputs_path)
    raw = answers.get(str(task_id))
    if raw is None:
        return RecordedPlan([], f"no recorded answer for task {task_id} in {outputs_path}",
                            [], "", model)
    if prompts_path is None:
        prompts_path = default_prompts_path(outputs_path)
    prompt = None
    if prompts_path is not None:
        prompt = _prompts(str(Path(prompts_path).resolve())).get(str(task_id))
    plan = plan_from_answer(raw, env, strict=strict, prompt=prompt)
    plan.model = model
    return plan


def plan_from_answer(raw: str, env: Environment, strict: bool,
                     prompt: PromptInfo | None = None) -> RecordedPlan:
    """Read and ground one answer (see :func:`load_recorded_plan`).

    Examples
    --------
    >>> from hecg.envs.virtualhome import VirtualHomeEnv
    >>> env = VirtualHomeEnv("11_1")
    >>> p = plan_from_answer("{'WALK': ['floor lamp'], 'SWITCHON': []}", env, strict=False)
    >>> [a.script() for a in p.actions]
    ['[WALK] <floor_lamp> (1000)', '[SWITCHON] <floor_lamp> (1000)']
    >>> plan_from_answer("{'WALK': ['floor lamp']}", env, strict=True).parse_error[:14]
    'not valid JSON'
    """
    parsed = parse_answer(raw, strict)
    notes = [f"answer read with: {r}" for r in parsed.repairs]
    if parsed.error is not None:
        return RecordedPlan([], parsed.error, notes, raw)
    grounder = Grounder(env, prompt, strict)
    actions = grounder.ground(parsed.steps)
    return RecordedPlan(actions, None, notes + grounder.notes, raw)


# The replanner
###############################################################################

_NODE = r"<([^>]+)>\s*\((\d+)\)"
_NOT_CLOSE = re.compile(_NODE + r" is not close to " + _NODE)
_NOT_HOLDING = re.compile(_NODE + r" is not holding " + _NODE)
_NOT_OPEN = re.compile(_NODE + r" is not open or is not openable")
_NOT_FACING = re.compile(_NODE + r" does not face " + _NODE)
_SITTING = re.compile(_NODE + r" is (sitting|lying)\b")
_OTHER_ROOM = re.compile(r"char room " + _NODE + r" is not node room " + _NODE)
_INSIDE_CLOSED = re.compile(_NODE + r" is inside other closed thing")
_UNPLUGGED = re.compile(_NODE + r" is unplugged")


class RecordedAnswerPlanner:
    """Serves a recorded plan and replans over it at L3 (no LLM, no gold program).

    Parameters
    ----------
    plan : the grounded recorded plan.

    Examples
    --------
    >>> p = RecordedAnswerPlanner(RecordedPlan([Action("WALK", (("sink", 9),))], model="m"))
    >>> p.name, [a.script() for a in p.plan()]
    ('m', ['[WALK] <sink> (9)'])
    """

    def __init__(self, plan: RecordedPlan):
        self.recorded = plan
        self.name = plan.model or "recorded"
        self.program = list(plan.actions)
        self._scene_ids: set[int] | None = None
        self._class_of: dict[int, str] = {}
        self._props_of: dict[int, tuple[str, ...]] = {}

    def plan(self) -> list[Action]:
        return list(self.program)

    # what can run ------------------------------------------------------------------

    def _ids(self, env) -> set[int]:
        if self._scene_ids is None:
            objs = env.objects()
            self._scene_ids = {o.id for o in objs}
            self._class_of = {o.id: o.class_name for o in objs}
            self._props_of = {o.id: tuple(o.properties) for o in objs}
        return self._scene_ids

    def runnable(self, action: Action, env) -> bool:
        """Whether the environment can be asked to run ``action`` at all."""
        vocab = env.action_vocabulary()
        if vocab.get(action.name) != len(action.args):
            return False
        ids = self._ids(env)
        return all(i in ids for i in action.object_ids)

    # L3 ------------------------------------------------------------------------------

    def replan(self, request) -> tuple[list[Action], list[LLMExchange]]:
        """The rest of the recorded plan from the failed node, made runnable.

        Leaves out the actions in ``request.rejected`` and those the environment cannot run
        (unknown names, wrong argument counts, ungrounded objects). In front of the first
        remaining action go the steps its failures show missing (a walk to the object it
        was not close to, a grab of what it was not holding, opening the closed container
        it or its object is in, plugging in, standing up, turning to the object). When none
        is found, an action that failed for the plan's own reasons (a planning error of the
        error matrix) is left out, so the new plan does not repeat a failing step; after a
        failure of the world (a timeout, a collision) the agent re-approaches its object.

        Parameters
        ----------
        request : a :class:`hecg.core.executor.ReplanRequest` (the failed node, the failure
            history, the rejected actions, the environment).

        Returns
        -------
        tuple
            The new plan (``[]`` when nothing is left) and the LLM exchanges (always none).
        """
        env = request.env
        rejected = set(request.rejected)
        rest = [a for a in request.remaining()
                if a.script() not in rejected and self.runnable(a, env)]
        if not rest:
            return [], []
        first = rest[0]
        failures = [h for h in request.history if h.get("action") == first.script()]
        prefix = self._missing(first, failures, env)
        if not prefix and any(_planning(h) for h in failures):
            # nothing shows what it lacks: a step that fails for the plan's own reasons is
            # left out rather than repeated
            rest = rest[1:]
            if not rest:
                return [], []
            prefix = self._missing(rest[0], [], env)
        elif not prefix and failures:
            prefix = self._approach(first, env)
        plan = [a for a in prefix if a.script() not in rejected] + rest
        return plan, []

    def _obj(self, name: str, oid: str, env) -> tuple[str, int] | None:
        i = int(oid)
        if i not in self._ids(env) or i == CHARACTER_ID:
            return None
        return self._class_of.get(i, name), i

    def _missing(self, action: Action, failures: list[dict], env) -> list[Action]:
        """Steps that establish what ``action`` lacks, from its failures and the sensors."""
        stand = False
        room: tuple[str, int] | None = None
        held: tuple[str, int] | None = None
        opened: tuple[str, int] | None = None
        face: tuple[str, int] | None = None
        plug: tuple[str, int] | None = None
        for h in failures:
            msg = h.get("message") or ""
            if _SITTING.search(msg) and action.name not in ("SIT", "LIE", "STANDUP"):
                stand = True
            if (m := _OTHER_ROOM.search(msg)) is not None:
                room = self._obj(m.group(3), m.group(4), env) or room
            if (m := _NOT_HOLDING.search(msg)) is not None:
                held = self._obj(m.group(3), m.group(4), env) or held
            if (m := _NOT_OPEN.search(msg)) is not None:
                obj = self._obj(m.group(1), m.group(2), env)
                if obj is not None and "CAN_OPEN" in self._props(obj[1]):
                    opened = obj
            if (m := _NOT_FACING.search(msg)) is not None:
                face = self._obj(m.group(3), m.group(4), env) or face
            if (m := _INSIDE_CLOSED.search(msg)) is not None:
                obj = self._obj(m.group(1), m.group(2), env)
                opened = (self._closed_container(obj[1], env) if obj else None) or opened
            if (m := _UNPLUGGED.search(msg)) is not None:
                plug = self._obj(m.group(1), m.group(2), env) or plug
        if opened is not None and held is None and action.name in PUTS and \
                len(action.args) == 2 and \
                env.holds(Condition("HOLDS", CHARACTER_ID, action.args[0][1])) is False:
            held = action.args[0]
        steps: list[Action] = []
        at: tuple[str, int] | None = None      # where the last added walk leads

        def walk(obj: tuple[str, int]) -> None:
            nonlocal at
            close = (at == obj) if at is not None else \
                env.holds(Condition("CLOSE", CHARACTER_ID, obj[1])) is True
            if not close:
                steps.append(Action("WALK", (obj,)))
                at = obj

        if stand:
            steps.append(Action("STANDUP"))
        if room is not None:
            steps.append(Action("WALK", (room,)))
            at = room
        if held is not None:
            walk(held)
            steps.append(Action("GRAB", (held,)))
        if opened is not None:
            walk(opened)
            steps.append(Action("OPEN", (opened,)))
        if plug is not None:
            walk(plug)
            steps.append(Action("PLUGIN", (plug,)))
        if face is not None:
            steps.append(Action("TURNTO", (face,)))
        near = near_object(action)
        if near is not None and action.name not in MOTION and not is_room(env, near[1]):
            before = len(steps)
            walk(near)
            if len(steps) > before and at == near and before == 0:
                target = env.room_of(near[1])
                here = env.room_of(CHARACTER_ID)
                if target is not None and (here is None or here.id != target.id):
                    steps.insert(before, Action("WALK", ((target.class_name, target.id),)))
        return [a for a in steps if a != action]

    def _approach(self, action: Action, env) -> list[Action]:
        """Re-approach the object of ``action`` (via its room), as after a control error."""
        near = near_object(action)
        if near is None or action.name in MOTION or is_room(env, near[1]):
            return []
        out = []
        room = env.room_of(near[1])
        if room is not None and room.id != near[1]:
            out.append(Action("WALK", ((room.class_name, room.id),)))
        return out + [Action("WALK", (near,))]

    def _closed_container(self, oid: int, env) -> tuple[str, int] | None:
        """A closed container that object ``oid`` is inside, as the sensors see it."""
        for cid, props in self._props_of.items():
            if cid != oid and "CAN_OPEN" in props and \
                    env.holds(Condition("INSIDE", oid, cid)) is True and \
                    env.holds(Condition("CLOSED", cid)) is True:
                return self._class_of[cid], cid
        return None

    def _props(self, oid: int) -> tuple[str, ...]:
        return self._props_of.get(oid, ())


PLANNING_SOURCES = frozenset({"missing_precondition", "wrong_order", "constraint_violation",
                              "affordance", "unseen_object", "vocabulary", "llm_output"})


def _planning(failure: dict) -> bool:
    """Whether a failure-history entry is the plan's fault (not a fault of the world)."""
    return failure.get("source") in PLANNING_SOURCES or failure.get("type") in (
        "ActionNameMismatch", "ActionExecutionError.unrecoverable", "ScriptParsingError")
