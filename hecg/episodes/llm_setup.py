"""How an episode's configuration turns into an LLM plan and a Phi scorer (used by
:mod:`hecg.episodes.episode` and the VirtualHome family, so ``hecg run``, ``hecg bench``, the TUI
and notebooks agree).

- ``planner``: ``gold`` (the dataset's program), ``recorded`` (``--plans PATH``) or ``llm``;
  unset, it is ``recorded`` when ``--plans`` names a file and ``gold`` otherwise.
- ``llm``: the backend spec (:mod:`hecg.llm.select`); unset, it is auto with the LLM planner
  and ``none`` otherwise, so gold and recorded runs never call a model unless asked to.
- Phi is scored by the model for the softmax variants (``full`` and the three term
  ablations ``no_value``, ``no_cost``, ``no_risk``); ``no_llm``, ``no_transition`` and
  ``flat`` never ask it.

Examples
--------
>>> planner_of("gold", None), planner_of("x_outputs.json", None), planner_of("gold", "llm")
('gold', 'recorded', 'llm')
>>> llm_spec_of("gold", None), llm_spec_of("llm", None), llm_spec_of("gold", "embedded")
('none', None, 'embedded')
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any, Protocol, runtime_checkable

from hecg.ccgr.retrieval import make_retriever
from hecg.core.graph import PlanGraph
from hecg.exceptions import ConfigError

PLANNERS = ("gold", "recorded", "llm")
PHI_VARIANTS = frozenset({"full", "no_value", "no_cost", "no_risk"})


def planner_of(plans: str, planner: str | None) -> str:
    if planner is None or planner == "":
        return "gold" if plans == "gold" else "recorded"
    return planner


def llm_spec_of(planner: str, llm: str | None) -> str | None:
    """The backend spec an episode uses (``None``: auto)."""
    if llm is None or llm == "":
        return None if planner == "llm" else "none"
    return llm


_CHECKED: set[tuple] = set()     # option sets found sound (a batch checks the same one often)


def check_config(cfg) -> None:
    """Option errors, found before anything runs (no server is asked here)."""
    key = (cfg.plans, cfg.planner, cfg.llm, cfg.llm_timeout, getattr(cfg, "llm_cache", None),
           getattr(cfg, "phi", None))
    if key in _CHECKED:
        return
    from hecg.llm.select import parse_spec

    planner = planner_of(cfg.plans, cfg.planner)
    if planner not in PLANNERS:
        raise ConfigError(f"unknown planner {planner!r}; choose from {', '.join(PLANNERS)}")
    if planner == "recorded" and cfg.plans == "gold":
        raise ConfigError("--planner recorded needs --plans PATH (a recorded outputs file)")
    if planner == "llm" and cfg.plans != "gold":
        raise ConfigError("--planner llm plans with a model; leave out --plans")
    kind, _ = parse_spec(llm_spec_of(planner, cfg.llm))
    if planner == "llm" and kind == "none":
        raise ConfigError("--planner llm needs a model; --llm none plans nothing (use "
                          "--planner gold for the w/o-LLM runs)")
    if cfg.llm_timeout is not None and not cfg.llm_timeout > 0:
        raise ConfigError("--llm-timeout must be positive")
    if getattr(cfg, "llm_cache", None) not in (None, "", "off"):
        from hecg.llm.cache import check_spec

        check_spec(cfg.llm_cache)           # a foreign or damaged file: one line, now
    if getattr(cfg, "phi", None):
        from hecg.llm.phi_record import read_phi_file

        read_phi_file(cfg.phi)
    _CHECKED.add(key)


def backend_of(cfg):
    """The episode's backend (``None`` when it uses none), behind the answer cache
    ``cfg.llm_cache`` names (:mod:`hecg.llm.cache`)."""
    from hecg.llm.cache import with_cache
    from hecg.llm.select import select_backend

    spec = llm_spec_of(planner_of(cfg.plans, cfg.planner), cfg.llm)
    backend = select_backend(spec, cfg.model, cfg.ollama_host, cfg.llm_timeout)
    return with_cache(backend, getattr(cfg, "llm_cache", None))


def llm_plan(cfg, env, task: str) -> tuple[PlanGraph, Any]:
    """Ask the model for the plan: ``(graph, planner)``, or ``(None, planner)`` when its
    answer is still unreadable after the re-asks (the family then makes the parse-error node,
    a ScriptParsingError when executed, then L3).
    """
    from hecg.planners.llm import LLMPlanner, task_prompt

    backend = backend_of(cfg)
    retriever, _ = make_retriever(cfg)
    planner = LLMPlanner(backend, env, task, task_prompt(cfg.task_id, cfg.prompts),
                         retriever=retriever)
    reading = planner.generate()
    if not reading.actions:
        return None, planner
    return planner.graph(), planner


def make_phi(cfg, graph: PlanGraph, task: str):
    """The Phi scorer of an episode, or ``None`` (no model, or a variant without Phi);
    with ``cfg.phi`` the ratings of that recorded-Phi file, and no model."""
    if cfg.variant not in PHI_VARIANTS:
        return None
    if getattr(cfg, "phi", None):
        from hecg.llm.phi_record import PhiFromFile, read_phi_file

        return PhiFromFile(read_phi_file(cfg.phi), task, graph)
    backend = backend_of(cfg)
    if backend is None:
        return None
    from hecg.llm.phi import LLMPhi

    return LLMPhi(backend, task, graph)


@runtime_checkable
class RecordsInitialCalls(Protocol):
    """A planner that asked a model for the initial plan (:class:`hecg.planners.llm.LLMPlanner`).

    Attributes
    ----------
    initial_calls : the exchanges (:class:`~hecg.core.events.LLMExchange`) that made the plan.
    """

    initial_calls: list


def initial_calls(planner) -> list:
    """The exchanges that made the initial plan (they go into the session header): those of
    a :class:`RecordsInitialCalls` planner, none for any other."""
    if hasattr(planner, "initial_calls") and isinstance(planner, RecordsInitialCalls):
        return list(planner.initial_calls or [])    # (asked first: a protocol check is slow)
    return []


def llm_options(args, resolve: bool = False) -> dict[str, Any]:
    """The episode fields of the CLI's LLM options (``--planner --llm --model --ollama-host
    --llm-timeout --llm-cache --phi``), for :class:`~hecg.episodes.episode.EpisodeConfig`.

    ``resolve``: choose and check the backend now, once (``hecg bench``, ``hecg-tui``): a
    missing server or model fails here, in one line, and an automatic choice is pinned, so
    every episode uses the same model.

    >>> from argparse import Namespace
    >>> llm_options(Namespace(planner=None, llm="none"), resolve=True)["llm"]
    'none'
    """
    opts = {"planner": getattr(args, "planner", None), "llm": getattr(args, "llm", None),
            "model": getattr(args, "model", None),
            "ollama_host": getattr(args, "ollama_host", None),
            "llm_timeout": getattr(args, "llm_timeout", None),
            "llm_cache": getattr(args, "llm_cache", None), "phi": getattr(args, "phi", None)}
    if resolve:
        probe = SimpleNamespace(plans=getattr(args, "plans", "gold"), **opts)
        check_config(probe)
        backend = backend_of(probe)
        if backend is not None and opts["llm"] is None:
            opts["llm"] = backend.name
    return opts


__all__ = ["PLANNERS", "planner_of", "llm_spec_of", "check_config", "llm_plan", "make_phi",
           "initial_calls", "backend_of", "llm_options", "RecordsInitialCalls"]
