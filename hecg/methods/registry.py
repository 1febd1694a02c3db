"""Recovery methods by name: HECG's variants and the peers built in, others from the
``hecg.methods`` entry point group.

``--variant`` / ``--variants`` (``hecg run``, ``hecg bench``, ``hecg-tui``,
``Stepper.for_task``) take any name of :func:`method_names`. A package adds a method without
hecg importing it: it declares

.. code-block:: toml

    [project.entry-points."hecg.methods"]
    retry_once = "mypkg.methods:RetryOnce"

and the object named there is called with a :class:`~hecg.core.method.MethodSpec` and
returns a :class:`~hecg.core.method.RecoveryMethod` (a subclass of
:class:`~hecg.core.method.Method` is such a callable). A plugin cannot take a built-in name.

Examples
--------
>>> method_names()[:7]
['flat', 'no_transition', 'no_value', 'no_cost', 'no_risk', 'no_llm', 'full']
>>> PEERS
('retry_replan', 'replan_always', 'assert_recover', 'reflect')
>>> make_method(MethodSpec("retry_replan", options={"k": 3})).to_json()
{'k': 3}
>>> check_method("retry_replann")  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
hecg.exceptions.ConfigError: unknown method 'retry_replann'; choose from flat, ..., reflect (did you mean retry_replan?)
"""

from __future__ import annotations

import difflib
from functools import cache
from importlib import import_module
from importlib.metadata import entry_points
from typing import Any

from hecg.core.method import MethodSpec, RecoveryMethod
from hecg.core.policy import VARIANTS, TransitionPolicy
from hecg.exceptions import ConfigError

GROUP = "hecg.methods"
#: the peers built in, each in its module of this package
PEERS = ("retry_replan", "replan_always", "assert_recover", "reflect")
_PEER_CLASS = {"retry_replan": "RetryReplan", "replan_always": "ReplanAlways",
               "assert_recover": "AssertRecover", "reflect": "Reflect"}
BUILTIN = (*VARIANTS, *PEERS)


#: methods registered in this process (:func:`register`), beside the entry points
_REGISTERED: dict[str, Any] = {}


@cache
def _entry_points() -> dict[str, Any]:
    return {ep.name: ep for ep in entry_points(group=GROUP) if ep.name not in BUILTIN}


def _plugins() -> dict[str, Any]:
    return {**_entry_points(), **_REGISTERED}


def register(name: str, make: Any) -> None:
    """Register method ``name`` in this process (a notebook, a test): ``make`` is called
    with a :class:`MethodSpec`, as an entry point's object is. Worker processes of a sweep
    and the command line see only entry points. A built-in name is a :class:`ConfigError`.

    >>> from hecg.core.method import Method
    >>> class Nothing(Method):
    ...     name = "nothing"
    >>> register("nothing", Nothing); "nothing" in method_names()
    True
    >>> unregister("nothing"); "nothing" in method_names()
    False
    """
    if name in BUILTIN:
        raise ConfigError(f"{name!r} is a built-in method; choose another name")
    _REGISTERED[name] = make
    factory.cache_clear()


def unregister(name: str) -> None:
    """Forget a method :func:`register` added."""
    _REGISTERED.pop(name, None)
    factory.cache_clear()


def method_names() -> list[str]:
    """Every method one can name: HECG's variants, the peers, then the plugins."""
    return [*BUILTIN, *sorted(_plugins())]


def is_peer(name: str) -> bool:
    """Whether ``name`` is a method other than HECG's variants (a peer or a plugin)."""
    return name not in VARIANTS


def check_method(name: str) -> None:
    """A :class:`ConfigError` in one line (the methods, a did-you-mean) unless ``name`` is
    a method."""
    if name in BUILTIN or name in _plugins():
        return
    names = method_names()
    close = difflib.get_close_matches(str(name), names, n=1)
    hint = f" (did you mean {close[0]}?)" if close else ""
    raise ConfigError(f"unknown method {name!r}; choose from {', '.join(names)}{hint}")


@cache
def factory(name: str) -> Any:
    """The callable that makes method ``name`` from a :class:`MethodSpec`."""
    check_method(name)
    if name in VARIANTS:
        return _softmax_variant
    if name in PEERS:
        return getattr(import_module(f"hecg.methods.{name}"), _PEER_CLASS[name])
    if name in _REGISTERED:
        return _REGISTERED[name]
    try:
        return _entry_points()[name].load()
    except Exception as exc:    # a plugin that cannot be imported: one line
        raise ConfigError(f"method {name!r} cannot be loaded: {type(exc).__name__}: "
                          f"{exc}") from None


def _softmax_variant(spec: MethodSpec) -> TransitionPolicy:
    if spec.options:
        raise ConfigError(f"method {spec.name!r} takes no parameters (its numbers are the "
                          f"policy's: --policy)")
    return TransitionPolicy(spec.name, spec.params, value=spec.value, risk=spec.risk,
                            threshold_scale=spec.threshold_scale, sample=spec.sample,
                            phi=spec.phi, rng_seed=spec.rng_seed)


def make_method(spec: MethodSpec) -> RecoveryMethod:
    """The method ``spec.name`` made from ``spec``."""
    method = factory(spec.name)(spec)
    if not getattr(method, "name", None):
        method.name = spec.name
    return method


__all__ = ["GROUP", "PEERS", "BUILTIN", "method_names", "check_method", "make_method",
           "factory", "is_peer", "register", "unregister", "MethodSpec"]
