"""Environments by name: ``virtualhome`` built in, others from ``hecg.envs`` entry points.

A family owns its episodes' setup: ``get_env(cfg.env).make(cfg)`` is the environment of an
episode and ``.build_plan(cfg, env)`` its plan graph and planner, so the episode setup
(:mod:`hecg.episodes.episode`) knows no environment by name. A package adds an environment family
without hecg importing it: it declares

.. code-block:: toml

    [project.entry-points."hecg.envs"]
    tabletop = "robots.family:FAMILY"

and the object named there answers :class:`EnvFamily`. ``hecg run --env tabletop``,
``hecg bench --env tabletop`` and ``hecg tasks --env tabletop`` find it here; the built-in
family is :mod:`hecg.episodes.virtualhome_family`.

Examples
--------
>>> "virtualhome" in env_names()
True
>>> get_env("virtualhome").task_name("11_1")
'Turn on light'
>>> get_env("nowhere")  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
hecg.exceptions.ConfigError: unknown environment 'nowhere'; choose from ...
>>> check_tasks("virtualhome", ["11_1", "11_x"])
Traceback (most recent call last):
...
hecg.exceptions.UnknownTaskError: unknown task id '11_x' (virtualhome); did you mean 11_1, 911_1, 511_1?
"""

from __future__ import annotations

import difflib
from functools import cache
from importlib.metadata import entry_points
from typing import Any, Protocol

from hecg.exceptions import ConfigError, UnknownTaskError

BUILTIN = "virtualhome"
GROUP = "hecg.envs"


class EnvFamily(Protocol):
    """What hecg needs of an environment family: its tasks, an environment, a plan graph."""

    name: str

    def task_ids(self) -> list[str]: ...

    def task_name(self, task_id: str) -> str: ...

    def make(self, cfg) -> Any:
        """The environment of an episode configuration (seeded by ``cfg.seed``)."""

    def build_plan(self, cfg, env) -> tuple[Any, Any]:
        """``(plan graph, planner)`` of the episode; the planner has ``replan``."""

    def reference(self, cfg, planner) -> list[Any]:
        """The program the metrics (AA, efficiency) compare the episode's actions with."""


@cache
def _plugins() -> dict[str, Any]:
    return {ep.name: ep for ep in entry_points(group=GROUP) if ep.name != BUILTIN}


def env_names() -> list[str]:
    """The environment names one can pass to ``--env`` (built-in first)."""
    return [BUILTIN, *sorted(_plugins())]


@cache
def get_env(name: str) -> EnvFamily:
    """The family registered under ``name``; :class:`ConfigError` if there is none."""
    if name == BUILTIN:
        from hecg.episodes.virtualhome_family import FAMILY

        return FAMILY
    ep = _plugins().get(name)
    if ep is None:
        close = difflib.get_close_matches(name, env_names(), n=1)
        hint = f" (did you mean {close[0]}?)" if close else ""
        raise ConfigError(f"unknown environment {name!r}; choose from "
                          f"{', '.join(env_names())}{hint}")
    try:
        return ep.load()
    except ImportError as exc:
        raise ConfigError(f"environment {name!r} cannot be loaded: {exc}") from None


def check_task(env: str, task_id: str) -> None:
    """Raise :class:`UnknownTaskError` unless ``task_id`` is a task of ``env``."""
    check_tasks(env, [task_id])


def check_tasks(env: str, task_ids: list[str]) -> list[str]:
    """``task_ids`` when each is a task of ``env``; else :class:`UnknownTaskError` naming
    the unknown ones (the first five), with the closest ids when there is one."""
    ids = get_env(env).task_ids()
    known = set(ids)
    bad = [t for t in task_ids if t not in known]
    if not bad:
        return list(task_ids)
    if len(bad) == 1:
        close = difflib.get_close_matches(bad[0], ids, n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else \
            f"; see `hecg tasks --env {env}`"
        raise UnknownTaskError(f"unknown task id {bad[0]!r} ({env}){hint}")
    more = f" and {len(bad) - 5} more" if len(bad) > 5 else ""
    raise UnknownTaskError(f"unknown task ids ({env}): {', '.join(map(repr, bad[:5]))}{more}; "
                           f"see `hecg tasks --env {env}`")
