"""World profiles: how the world an episode runs in behaves (``--world``).

A profile is a TOML file of sections, every number a probability, a duration in robot
seconds or a factor:

- ``[faults]``: natural fault rates per applicable action, by fault kind
  (:data:`hecg.envs.faults.FAULT_KINDS`); added to the ``--fault-rate`` / ``--faults`` of a
  run;
- ``[observability]``: how often a fault is seen at its step (``detect_<kind>``), which
  signatures look alike (``timeout_looks_blocked``, ``blocked_looks_timeout``), how often a
  sensor dropout returns a stale reading instead of none (``stale_reading``), and the false
  negative / false positive rates of post-condition checks;
- ``[lasting]``: latent causes that persist (a door that sticks, an object that is
  elsewhere, a path that stays blocked, a broken appliance) and what clears them;
- ``[consequences]``: recoveries that make things worse (a fragile object broken by
  re-grasping, a stuck door forced into a hardware fault, a replan that undoes a goal);
- ``[budget]``: each episode's time budget in robot seconds (``fixed_s`` plus ``slack``
  times the reference program's nominal duration; ``slack = 0``: no budget), and what a
  replan and a human answer cost;
- ``[durations]``: robot seconds per action name (``default`` for the others);
- ``[emc]``: the likelihood table the error matrix gives its belief from (a name in
  ``hecg/data/likelihoods/`` or a file; ``""``: none, a one-type belief).

``ideal`` is every mechanism off: the world of the first round, bit for bit. ``realistic``
is ``hecg/data/worlds/realistic.toml``, each number explained and sourced in its comments.
A key a profile leaves out keeps its ideal value; an unknown section or key, a value of
the wrong kind or out of its range is a :class:`~hecg.exceptions.ConfigError` naming the
file, the key and what was expected.

Examples
--------
>>> w = resolve_world("realistic")
>>> w.name, w.ideal, 0 < w.lasting.stuck < 1
('realistic', False, True)
>>> IDEAL.ideal, IDEAL.budget_s([]) is None
(True, True)
>>> WorldProfile.from_json({"lasting": {"stukc": 0.1}}, where="w.toml")
Traceback (most recent call last):
...
hecg.exceptions.ConfigError: world profile w.toml: unknown key 'lasting.stukc' (did you mean 'lasting.stuck'?)
>>> WorldProfile.from_json({"budget": {"slack": -1}}, where="w.toml")
Traceback (most recent call last):
...
hecg.exceptions.ConfigError: world profile w.toml: key 'budget.slack' must be a number at least 0, got -1
"""

from __future__ import annotations

import difflib
import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from hecg.exceptions import ConfigError

#: the fault kinds of :mod:`hecg.envs.faults` (kept here so that profiles need no simulator)
FAULT_KINDS = ("grasp_slip", "perception_mismatch", "sensor_dropout", "timeout",
               "positioning_error", "collision", "state_reverted", "hardware_fault")

P, SECONDS, NAMES, TEXT = "p", "seconds", "names", "text"

#: section -> key -> (kind, ideal value)
SCHEMA: dict[str, dict[str, tuple[str, Any]]] = {
    "world": {"name": (TEXT, "ideal"), "description": (TEXT, "")},
    "faults": {k: (P, 0.0) for k in FAULT_KINDS},
    "observability": {
        "detect_grasp_slip": (P, 1.0), "detect_positioning_error": (P, 1.0),
        "detect_state_reverted": (P, 1.0), "timeout_looks_blocked": (P, 0.0),
        "blocked_looks_timeout": (P, 0.0), "stale_reading": (P, 0.0),
        "check_false_negative": (P, 0.0), "check_false_positive": (P, 0.0)},
    "lasting": {
        "stuck": (P, 0.0), "stuck_retry_frees": (P, 1.0), "stuck_approach_frees": (P, 1.0),
        "misplaced": (P, 0.0), "misplaced_search_finds": (P, 1.0),
        "blocked_lasts": (P, 0.0), "blocked_clears": (P, 1.0), "reroute_clears": (P, 1.0),
        "broken_appliance": (P, 0.0)},
    "consequences": {
        "fragile": (NAMES, ()), "grasp_actions": (NAMES, ("GRAB", "GRASP")),
        "regrasp_break": (P, 0.0), "force_damage": (P, 0.0), "replan_undo": (P, 0.0)},
    "budget": {"fixed_s": (SECONDS, 0.0), "slack": (SECONDS, 0.0), "replan_s": (SECONDS, 0.0),
               "human_s": (SECONDS, 0.0), "timeout_s": (SECONDS, 5.0)},
    "durations": {"default": (SECONDS, 1.0)},   # and any ACTION name
    "emc": {"likelihoods": (TEXT, "")},
}

#: sections whose keys are open: any upper-case action name (with the listed ones)
OPEN_SECTIONS = frozenset({"durations"})


class Section:
    """One section of a profile, its keys as attributes (``w.lasting.stuck``)."""

    def __init__(self, name: str, values: dict[str, Any]):
        self._name = name
        self._values = dict(values)

    def __getattr__(self, key: str) -> Any:
        try:
            return self.__dict__["_values"][key]
        except KeyError:
            raise AttributeError(f"section {self.__dict__.get('_name')!r} has no key {key!r}") \
                from None

    def get(self, key: str, default: Any = None) -> Any:
        return self._values.get(key, default)

    def items(self):
        return self._values.items()

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Section) and self._values == other._values

    def __hash__(self) -> int:
        return hash(tuple(sorted(self._values.items(), key=lambda kv: kv[0])))


@dataclass(frozen=True, eq=False)
class WorldProfile:
    """A world profile's values, every section complete (see the module notes)."""

    values: dict[str, dict[str, Any]]
    source: str = ""     # where it was read from (a file, a packaged name), for messages

    def __getattr__(self, name: str) -> Section:
        values = self.__dict__.get("values", {})
        if name in values:
            return Section(name, values[name])
        raise AttributeError(name)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, WorldProfile) and self.to_json() == other.to_json()

    def __hash__(self) -> int:
        return hash(repr(sorted(self.to_json().items())))

    @property
    def name(self) -> str:
        return self.values["world"]["name"]

    @property
    def ideal(self) -> bool:
        """Whether every mechanism is off (the world of the first round); found once (only
        the ``world`` section, which it leaves out, changes after a profile is read)."""
        known = self.__dict__.get("_ideal")
        if known is None:
            mine = {k: v for k, v in self.values.items() if k != "world"}
            known = mine == {k: v for k, v in _IDEAL_VALUES.items() if k != "world"}
            self.__dict__["_ideal"] = known
        return known

    # -- use --------------------------------------------------------------------------------
    def duration(self, action_name: str) -> float:
        """Robot seconds an action takes (``durations.default`` for one not listed)."""
        d = self.values["durations"]
        return d.get(action_name, d["default"])

    def budget_s(self, reference: list) -> float | None:
        """The time budget of an episode whose reference program is ``reference`` (actions
        with a ``name``): ``fixed_s + slack * nominal duration``; ``None`` without one."""
        b = self.values["budget"]
        if b["slack"] <= 0:
            return None
        return b["fixed_s"] + b["slack"] * math.fsum(self.duration(a.name) for a in reference)

    def fault_rates(self) -> dict[str, float]:
        """The natural fault rates that are not 0."""
        return {k: v for k, v in self.values["faults"].items() if v > 0}

    # -- JSON -------------------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        return {s: {k: list(v) if isinstance(v, tuple) else v for k, v in sec.items()}
                for s, sec in self.values.items()}

    @classmethod
    def from_json(cls, data: Any, where: str = "world profile",
                  source: str = "") -> WorldProfile:
        """A profile from its sections (a key left out keeps its ideal value)."""
        def bad(why: str) -> ConfigError:
            return ConfigError(f"world profile {where}: {why}")

        if not isinstance(data, dict):
            raise bad("must be a table of sections")
        values = {s: {k: v for k, (_, v) in keys.items()} for s, keys in SCHEMA.items()}
        for section, table in data.items():
            if section not in SCHEMA:
                raise bad(f"unknown section {section!r}{_hint(section, SCHEMA)}")
            if not isinstance(table, dict):
                raise bad(f"{section!r} must be a table of keys")
            for key, value in table.items():
                name = f"{section}.{key}"
                if key in SCHEMA[section]:
                    kind = SCHEMA[section][key][0]
                elif section in OPEN_SECTIONS and isinstance(key, str) and key.isupper():
                    kind = SECONDS
                else:
                    known = {f"{section}.{k}": 0 for k in SCHEMA[section]}
                    hint, extra = _hint(name, known), ""
                    if section in OPEN_SECTIONS:
                        extra = " (action names are upper case)"
                        upper = str(key).upper()
                        if upper.isidentifier() and upper.isupper() and \
                                str(key).lower() not in SCHEMA[section]:
                            hint = f" (did you mean '{section}.{upper}'?)"
                    raise bad(f"unknown key {name!r}{hint}{extra}")
                values[section][key] = _checked(value, kind, name, bad)
                if name == "emc.likelihoods" and value:
                    _check_likelihoods(value, bad)
        return cls(values, source or where)

    def dump_toml(self) -> str:
        """The profile as TOML (what :func:`load_world` reads back)."""
        out = []
        for section, table in self.to_json().items():
            out.append(f"[{section}]")
            for key, value in table.items():
                out.append(f"{key} = {_toml_value(value)}")
            out.append("")
        return "\n".join(out)


def _hint(name: str, known) -> str:
    close = difflib.get_close_matches(str(name), list(known), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


#: the largest number of seconds (or slack) a profile may give: a billion robot seconds,
#: beyond any episode, and far from where sums of them overflow a float
MAX_SECONDS = 1e9


def _checked(value: Any, kind: str, name: str, bad) -> Any:
    number = isinstance(value, float) or (isinstance(value, int) and not isinstance(value, bool)
                                          and abs(value) <= 2**1023)
    if kind == P:
        if not number or not 0.0 <= value <= 1.0:
            raise bad(f"key {name!r} must be a probability in [0, 1], got {_show(value)}")
        return float(value)
    if kind == SECONDS:
        if not number or not math.isfinite(value) or value < 0:
            raise bad(f"key {name!r} must be a number at least 0, got {_show(value)}")
        if value > MAX_SECONDS:
            raise bad(f"key {name!r} must be at most {MAX_SECONDS:g}, got {_show(value)}")
        return float(value)
    if kind == NAMES:
        if not isinstance(value, list | tuple) or not all(isinstance(v, str) for v in value):
            raise bad(f"key {name!r} must be a list of names (strings), got {_show(value)}")
        return tuple(value)
    if not isinstance(value, str):
        raise bad(f"key {name!r} must be a string, got {_show(value)}")
    return value


def _check_likelihoods(value: str, bad) -> None:
    """``emc.likelihoods`` names a table of ``hecg/data/likelihoods`` or a file (whose
    columns the error matrix checks when it reads it)."""
    folder = resources.files("hecg") / "data" / "likelihoods"
    names = sorted(p.name.removesuffix(".tsv") for p in folder.iterdir()
                   if p.name.endswith(".tsv")) if folder.is_dir() else []
    from hecg.io import safeio

    if value in names:
        return
    safeio.path_text(value, error=ConfigError, what="world profile: key 'emc.likelihoods'")
    if safeio.is_regular(value):
        return
    missing = " (no such file)" if value.endswith(".tsv") else ""
    if Path(value).exists():
        missing = " (not a regular file)"
    raise bad(f"key 'emc.likelihoods' must be a likelihood table ({', '.join(names or ['none'])}"
              f" or a .tsv file), got {_show(value)}{missing}")


def _show(value: Any) -> str:
    text = repr(value) if isinstance(value, str) else str(value)
    if isinstance(value, bool):
        text = str(value).lower()
    return text if len(text) <= 40 else text[:37] + "..."


def _toml_value(value: Any) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value)


_IDEAL_VALUES = {s: {k: v for k, (_, v) in keys.items()} for s, keys in SCHEMA.items()}
IDEAL = WorldProfile(_IDEAL_VALUES, "ideal")

def packaged_worlds() -> list[str]:
    """The profiles shipped in ``hecg/data/worlds`` (besides ``ideal``, which has no file)."""
    folder = resources.files("hecg") / "data" / "worlds"
    return sorted(p.name.removesuffix(".toml") for p in folder.iterdir()
                  if p.name.endswith(".toml"))


def load_world(path: str | os.PathLike[str]) -> WorldProfile:
    """Read a profile file; every way it can fail is a one-line :class:`ConfigError`."""
    from hecg.io import safeio

    text = safeio.read_text(path, kind="profile", error=ConfigError,
                            what=f"world profile {path}")
    data = safeio.loads_toml(text, error=ConfigError, what=f"world profile {path}")
    profile = WorldProfile.from_json(data, where=str(path), source=str(path))
    if "name" not in data.get("world", {}) and not profile.ideal:
        # a profile without a name of its own is named after its file, never ``ideal``
        profile.values["world"]["name"] = Path(path).stem
    return profile


def resolve_world(world: WorldProfile | str | os.PathLike[str] | dict | None) -> WorldProfile:
    """``world`` as a profile: ``None`` or ``"ideal"`` the ideal world, a packaged name
    (``"realistic"``), a TOML file's path, or a profile's JSON (a session header's).

    >>> resolve_world(None) is IDEAL, resolve_world("ideal") is IDEAL
    (True, True)
    >>> resolve_world("no-such-world")
    Traceback (most recent call last):
    ...
    hecg.exceptions.ConfigError: unknown world 'no-such-world': choose ideal, realistic or a .toml file
    """
    if world is None or world == "ideal":
        return IDEAL
    if isinstance(world, WorldProfile):
        return world
    if isinstance(world, dict):
        return WorldProfile.from_json(world, where="(session header)")
    if isinstance(world, str | os.PathLike):
        text = str(world)
        names = packaged_worlds()
        if text in names:
            packaged = resources.files("hecg") / "data" / "worlds" / f"{text}.toml"
            with resources.as_file(packaged) as p:
                profile = load_world(p)
            return WorldProfile(profile.values, text)
        if text.endswith(".toml") or Path(text).is_file():
            return load_world(text)
        raise ConfigError(f"unknown world {text!r}: choose {', '.join(['ideal', *names])} "
                          f"or a .toml file")
    raise ConfigError(f"world must be a name, a .toml file or a profile, not {type(world).__name__}")


__all__ = ["WorldProfile", "IDEAL", "resolve_world", "load_world", "packaged_worlds", "SCHEMA",
           "FAULT_KINDS"]
