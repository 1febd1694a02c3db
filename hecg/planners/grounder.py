"""Grounding the ``(action, object names)`` steps of an LLM answer into actions on one scene.

An answer names objects, not ids. :class:`Grounder` grounds every name through the objects
the prompt listed first, then through the scene; with ``strict=False`` it also corrects
action names, fixes argument counts where the intent is clear and grounds names loosely
(spelling, plural, the simulator's name equivalences), noting each repair. Several
instances of a class are told apart by the rules in :mod:`hecg.planners.recorded`.

Examples
--------
>>> id_hint("cup_(7)")
('cup', 7)
"""

from __future__ import annotations

import difflib
import re
from functools import lru_cache

from hecg.core.build import MOTION, PERCEPTION
from hecg.core.environment import Action, Environment, SceneObject
from hecg.core.grounding import correct_action_name
from hecg.envs.virtualhome_data import CHARACTER_ID
from hecg.planners.eai_format import MAX_NAME_CHARS, PromptInfo

UNKNOWN_ID = -1
"""The id of an object name that could not be grounded (the environment refuses it)."""

# Relation and state names that models write as action keys -> the action that makes them hold.
RELATION_ACTIONS = {
    "NEAR": "WALK", "CLOSE_TO": "WALK", "GOTO": "WALK", "FACING": "TURNTO", "FACE": "TURNTO",
    "HOLD": "GRAB", "HOLDS": "GRAB", "HOLDS_RH": "GRAB", "HOLDS_LH": "GRAB", "GET": "GRAB",
    "PLUG": "PLUGIN", "PLUG_IN": "PLUGIN", "PLUGON": "PLUGIN", "PLUGGED_IN": "PLUGIN",
    "UNPLUG": "PLUGOUT", "PLUG_OUT": "PLUGOUT", "PLUGGED_OUT": "PLUGOUT",
    "SITTING": "SIT", "LYING": "LIE", "TURN_ON": "SWITCHON", "TURN_OFF": "SWITCHOFF",
}

# Object properties each argument of an action needs (EAI's action definitions, any of).
ARG_PROPERTIES: dict[str, tuple[tuple[str, ...], ...]] = {
    "CLOSE": (("CAN_OPEN",),), "OPEN": (("CAN_OPEN",),), "DRINK": (("DRINKABLE", "RECIPIENT"),),
    "GRAB": (("GRABBABLE",),), "PUTBACK": (("GRABBABLE",), ()),
    "PUTIN": (("GRABBABLE",), ("CAN_OPEN", "CONTAINERS", "RECIPIENT")),
    "SIT": (("SITTABLE",),), "SWITCHOFF": (("HAS_SWITCH",),), "SWITCHON": (("HAS_SWITCH",),),
    "PUTON": (("CLOTHES",),), "PUTOFF": (("CLOTHES",),), "GREET": (("PERSON",),),
    "READ": (("READABLE",),), "LIE": (("LIEABLE",),),
    "POUR": (("POURABLE", "DRINKABLE"), ("RECIPIENT",)), "PUSH": (("MOVABLE",),),
    "PULL": (("MOVABLE",),), "MOVE": (("MOVABLE",),), "SQUEEZE": (("CLOTHES",),),
    "PLUGIN": (("HAS_PLUG",),), "PLUGOUT": (("HAS_PLUG",),), "CUT": (("EATABLE", "CUTABLE"),),
    "EAT": (("EATABLE",),), "TYPE": (("HAS_SWITCH",),),
}

# Steps that change the object they act on: a repeated one goes to another instance.
CHANGING = frozenset({"GRAB", "PUTBACK", "PUTIN", "PUTOBJBACK", "POUR", "OPEN", "CLOSE",
                      "SWITCHON", "SWITCHOFF", "PLUGIN", "PLUGOUT", "PUTON", "PUTOFF", "WASH",
                      "RINSE", "SCRUB", "WIPE", "CUT", "EAT", "DRINK"})
LOOKING = MOTION | PERCEPTION
PUTS = frozenset({"PUTBACK", "PUTIN", "POUR"})


def _norm_name(name: str) -> str:
    s = name.strip().strip("<>").strip().lower()
    s = re.sub(r"[\s\-]+", "_", s)
    return s


def id_hint(key: str) -> tuple[str, int] | None:
    """A name with an id after it (``cup_(7)``, ``cup [7]``, ``cup#7``, ``cup7``): name and id.

    One backward scan (linear time, where a backtracking regular expression is quadratic on
    runs of underscores): an optional ``)`` or ``]``, blanks, the digits, blanks, an optional
    ``(``, ``[`` or ``#``, then blanks and underscores; the name is what comes before.

    Examples
    --------
    >>> id_hint("cup_(7)"), id_hint("cup #12"), id_hint("cup"), id_hint("42")
    (('cup', 7), ('cup', 12), None, None)
    """
    i = len(key)
    if i and key[i - 1] in ")]":
        i -= 1
    while i and key[i - 1].isspace():
        i -= 1
    end = i
    while i and key[i - 1].isdecimal():
        i -= 1
    if i == end or end - i > 18:      # no id, or more digits than any object id has
        return None
    digits = key[i:end]
    while i and key[i - 1].isspace():
        i -= 1
    if i and key[i - 1] in "([#":
        i -= 1
    while i and (key[i - 1] == "_" or key[i - 1].isspace()):
        i -= 1
    return (key[:i], int(digits)) if i else None


@lru_cache(maxsize=1)
def _equivalents() -> dict[str, tuple[str, ...]]:
    """Simulator name equivalences, both ways: name -> names of the same thing."""
    from virtualhome_eval.simulation.evolving_graph import utils as vh_utils

    out: dict[str, set[str]] = {}
    for a, bs in vh_utils.load_name_equivalence().items():
        for b in bs:
            out.setdefault(a, set()).add(b)
            out.setdefault(b, set()).add(a)
    return {k: tuple(sorted(v)) for k, v in out.items()}


class Grounder:
    """Grounds ``(action, object names)`` steps into :class:`Action` s for one task.

    Parameters
    ----------
    env : the task's environment.
    prompt : the prompt the answer was given to (its objects come first); ``None``: the
        scene's objects only.
    strict : exact names only, no repair (see the module notes).

    Examples
    --------
    >>> from hecg.envs.virtualhome import VirtualHomeEnv
    >>> g = Grounder(VirtualHomeEnv("11_1"), None, strict=False)
    >>> [a.script() for a in g.ground([("TURN_ON", ["floor_lamps"])])]
    ['[SWITCHON] <floor_lamp> (1000)']
    >>> g.notes
    ['action TURN_ON -> SWITCHON', "'floor_lamps' -> floor_lamp (plural, from the scene)"]
    """

    def __init__(self, env: Environment, prompt: PromptInfo | None, strict: bool):
        self.env = env
        self.strict = strict
        self.vocab = env.action_vocabulary()
        self.notes: list[str] = []
        self.prompt_ids: dict[str, list[int]] = {}
        self.props: dict[int, tuple[str, ...]] = {}
        if prompt is not None:
            for name, oid, props in prompt.objects:
                self.prompt_ids.setdefault(name, []).append(oid)
                self.props[oid] = tuple(props)
        self._scene: dict[str, list[SceneObject]] | None = None
        self._rooms: dict[int, int | None] = {}
        self._resolved: dict[str, tuple[str, list[int]] | None] = {}

    # the scene ---------------------------------------------------------------

    def scene(self) -> dict[str, list[SceneObject]]:
        if self._scene is None:
            by_class: dict[str, list[SceneObject]] = {}
            for o in self.env.objects():
                by_class.setdefault(o.class_name, []).append(o)
                self.props.setdefault(o.id, tuple(o.properties))
            for objs in by_class.values():
                objs.sort(key=lambda o: o.id)
            self._scene = by_class
        return self._scene

    def room(self, oid: int) -> int | None:
        if oid not in self._rooms:
            r = self.env.room_of(oid) if oid >= 0 else None
            self._rooms[oid] = None if r is None else r.id
        return self._rooms[oid]

    def properties(self, oid: int) -> tuple[str, ...]:
        if oid not in self.props:
            self.scene()
        return self.props.get(oid, ())

    # names -> candidate ids ----------------------------------------------------

    def candidates(self, name: str) -> tuple[str, list[int]] | None:
        """The class name and candidate ids a name stands for (``None``: nothing)."""
        if name not in self._resolved:
            self._resolved[name] = self._candidates(name)
        found = self._resolved[name]
        return None if found is None else (found[0], list(found[1]))

    def _candidates(self, name: str) -> tuple[str, list[int]] | None:
        if name in self.prompt_ids:
            return name, list(self.prompt_ids[name])
        if self.strict:
            if not self.prompt_ids:
                objs = self.scene().get(name)
                if objs:
                    return name, [o.id for o in objs]
            return None
        return self._loose(name)

    def _loose(self, name: str) -> tuple[str, list[int]] | None:
        if len(name) > MAX_NAME_CHARS:   # no object is called that (and fuzzy matching a
            return None                  # long name is quadratic)
        key = _norm_name(name)
        hinted = None
        found = id_hint(key)
        if found is not None:
            key, hinted = _norm_name(found[0]), found[1]
        tried = [(key, "spelling")]
        for suffix in ("es", "s"):
            if key.endswith(suffix) and len(key) > len(suffix) + 2:
                tried.append((key[: -len(suffix)], "plural"))
        for alt in _equivalents().get(key, ()):
            tried.append((alt, "equivalent name"))
        scene = self.scene()
        for source, pool in (("prompt", self.prompt_ids), ("scene", None)):
            names = list(self.prompt_ids) if pool is not None else list(scene)
            for k, why in tried:
                if k in names:
                    return self._found(name, k, why, source, hinted)
            close = difflib.get_close_matches(key, names, n=1, cutoff=0.8)
            if close:
                return self._found(name, close[0], "spelling", source, hinted)
            for k, _ in tried:
                for alt in _equivalents().get(k, ()):
                    if alt in names:
                        return self._found(name, alt, "equivalent name", source, hinted)
        return None

    def _found(self, name: str, cls: str, why: str, source: str, hinted: int | None):
        ids = list(self.prompt_ids.get(cls, ())) if source == "prompt" else \
            [o.id for o in self.scene().get(cls, ())]
        if hinted is not None and hinted in ids:
            ids = [hinted]
        if cls != name:
            where = "" if source == "prompt" else ", from the scene"
            self.notes.append(f"{name!r} -> {cls} ({why}{where})")
        elif source == "scene":
            self.notes.append(f"{name!r} -> {cls} (from the scene, not in the prompt)")
        return cls, ids

    # steps -----------------------------------------------------------------------

    def _action_name(self, name: str) -> str:
        if self.strict or name in self.vocab or len(name) > MAX_NAME_CHARS:
            return name
        key = re.sub(r"[\s\-]+", "_", name.strip().upper())
        fixed = RELATION_ACTIONS.get(key)
        if fixed is None or fixed not in self.vocab:
            fixed = correct_action_name(name, self.vocab)
        if fixed is None:
            return name
        if fixed != name:
            self.notes.append(f"action {name} -> {fixed}")
        return fixed

    def _fits(self, action: str, pos: int, name: str) -> bool:
        """Whether a named object has the properties argument ``pos`` of ``action`` needs."""
        needs = ARG_PROPERTIES.get(action, ())
        want = needs[pos] if pos < len(needs) else ()
        if not want:
            return True
        found = self.candidates(name)
        if found is None:
            return False
        return any(set(want) & set(self.properties(i)) for i in found[1])

    def _arity(self, steps: list[tuple[str, list[str]]]) -> list[tuple[str, list[str]]]:
        """Argument counts fixed where the intent is clear (lenient reading only)."""
        out: list[tuple[str, list[str]]] = []
        # object names, the latest last; a step's object comes after its destination, as
        # the object is what is in focus
        recent: list[str] = []
        for action, args in steps:
            n = self.vocab.get(action)
            if n is None or len(args) == n:
                out.append((action, args))
                recent += args[::-1]
                continue
            if action == "PUTON" and len(args) == 2 and "PUTBACK" in self.vocab:
                self.notes.append(f"PUTON {args} -> PUTBACK (two objects: put one on the other)")
                out.append(("PUTBACK", args))
                recent += args[::-1]
                continue
            if n == 0:
                self.notes.append(f"{action}: arguments {args} dropped (it takes none)")
                out.append((action, []))
                continue
            if not args:
                fill = next((x for x in reversed(recent) if self._fits(action, 0, x)), None)
                if fill is None and n == 1:
                    fill = next((name for name in self.prompt_ids
                                 if ARG_PROPERTIES.get(action) and self._fits(action, 0, name)),
                                None)
                if fill is not None and n == 1:
                    self.notes.append(f"{action}: no object given; {fill} (the last fitting one)")
                    out.append((action, [fill]))
                    recent.append(fill)
                else:
                    out.append((action, args))
                continue
            if n == 1:
                fitting = [x for x in args if self._fits(action, 0, x)]
                if ARG_PROPERTIES.get(action) and len(fitting) > 1:
                    self.notes.append(f"{action} {args}: one step per object")
                    out += [(action, [x]) for x in fitting]
                else:
                    keep = fitting[0] if fitting else args[0]
                    self.notes.append(f"{action} {args}: kept {keep}")
                    out.append((action, [keep]))
                recent += args[::-1]
                continue
            if n == 2 and len(args) > 2 and len(args) % 2 == 0:
                self.notes.append(f"{action} {args}: one step per pair")
                out += [(action, args[k:k + 2]) for k in range(0, len(args), 2)]
            elif n == 2 and len(args) > 2:
                self.notes.append(f"{action} {args}: each object into {args[-1]}")
                out += [(action, [x, args[-1]]) for x in args[:-1]]
            else:
                out.append((action, args))
            recent += args[::-1]
        return out

    def ground(self, steps: list[tuple[str, list[str]]]) -> list[Action]:
        """The grounded actions of ``steps`` (in order, one per step)."""
        if not self.strict:
            steps = [(self._action_name(a), list(args)) for a, args in steps]
            steps = self._arity(steps)
        resolved: list[list[tuple[str, list[int]] | None]] = []
        missing: set[str] = set()
        for _, args in steps:
            row = []
            for name in args:
                found = self.candidates(name)
                if found is None and not self.strict and name not in missing:
                    missing.add(name)
                    self.notes.append(f"{name!r}: not grounded (left to the executor)")
                row.append(found)
            resolved.append(row)
        return self._instances(steps, resolved)

    # instances ---------------------------------------------------------------------

    def _order(self, ids: list[int], prev: int) -> list[int]:
        room = self.room(prev)
        return sorted(ids, key=lambda i: 0 if room is not None and self.room(i) == room else 1)

    def _pick(self, action: str, pos: int, cls: str, ids: list[int], state) -> int:
        focus, used, prev = state
        if len(ids) == 1:
            return ids[0]
        cur = focus.get(cls)
        ordered = self._order(ids, prev)
        if action in CHANGING and not (action in PUTS and pos == 1):
            if cur in ids and (action, cur) not in used:
                return cur
            fresh = [i for i in ordered if (action, i) not in used]
            if fresh:
                return fresh[0]
        if cur in ids:
            return cur
        return ordered[0]

    def _instances(self, steps, resolved) -> list[Action]:
        focus: dict[str, int] = {}
        used: set[tuple[str, int]] = set()
        prev = CHARACTER_ID
        out: list[Action] = []
        for k, (action, names) in enumerate(steps):
            args = []
            for pos, (name, found) in enumerate(zip(names, resolved[k], strict=True)):
                if found is None:
                    args.append((name, UNKNOWN_ID))
                    continue
                cls, ids = found
                if action in LOOKING and len(ids) > 1:
                    oid = self._look_ahead(steps, resolved, k, cls, ids, (focus, used, prev))
                else:
                    oid = self._pick(action, pos, cls, ids, (focus, used, prev))
                if len(ids) > 1:
                    self.notes.append(f"{action} {cls}: instance {oid} of {sorted(ids)}")
                if action in CHANGING:
                    used.add((action, oid))
                focus[cls] = oid
                prev = oid
                args.append((cls, oid))
            out.append(Action(action, tuple(args)))
        return out

    def _look_ahead(self, steps, resolved, k, cls, ids, state) -> int:
        for j in range(k + 1, len(steps)):
            action, _ = steps[j]
            if action in LOOKING:
                continue
            for pos, found in enumerate(resolved[j]):
                if found is not None and found[0] == cls:
                    return self._pick(action, pos, cls, ids, state)
        return self._pick(steps[k][0], 0, cls, ids, state)
