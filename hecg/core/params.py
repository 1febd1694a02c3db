"""Policy parameters: every number the transition policy and the error matrix use, as data.

A :class:`PolicyParams` holds the weights of ``alpha Q - beta C - gamma R + lambda Phi``,
the softmax temperature, the execution cost of each handler, the constants of the value
model (``Q``) and of the risk model (``R``), the failure counts at which the error matrix
raises the severity to ``repeated`` and ``persistent``, the executor's attempt / replan /
step budgets, the weights of experience retrieval (CCGR) and the error matrix's table files.
The defaults are the numbers the framework has always used. ``likelihoods`` names the error
matrix's likelihood table (a name in ``hecg/data/likelihoods/``, ``"realistic"``, or a
``.tsv`` file), which gives each step's EMC report a belief over error types; it overrides the
one the world profile names (``[emc] likelihoods``), and ``None`` keeps the world's.

Every session header records the parameters of its episode (``"policy": {...}``) and replay
uses them; ``--policy PATH.json`` sets them on ``hecg run``, ``hecg bench`` and
``hecg-tui``. The file is either the bare parameters object or
``{"format": "hecg-policy", "version": 1, "params": {...}}`` (which may also hold a
``"provenance"`` object, what ``hecg learn`` fitted the parameters from: read and not used); a key left out keeps its
default (``handler_cost`` names only the handlers whose cost changes), an unknown key, a value of the wrong kind or out of its range is a
:class:`~hecg.exceptions.ConfigError` naming the file and the key.

Examples
--------
>>> p = PolicyParams()
>>> p.alpha, p.beta, p.gamma, p.lam, p.temperature
(2.0, 1.0, 1.0, 1.0, 1.0)
>>> p.cost("retry"), p.cost("no such handler")
(0.2, 0.5)
>>> p.for_variant("no_value").alpha, p.for_variant("no_llm").lam
(0.0, 0.0)
>>> list(p.to_json())[:5]
['alpha', 'beta', 'gamma', 'lambda', 'temperature']
>>> PolicyParams.from_json({"temperature": 0.5}).temperature
0.5
>>> PolicyParams.from_json({"temprature": 0.5})
Traceback (most recent call last):
...
hecg.exceptions.ConfigError: policy: unknown key 'temprature'
>>> PolicyParams.from_json({"max_replans": 0})
Traceback (most recent call last):
...
hecg.exceptions.ConfigError: policy: key 'max_replans' must be at least 1, got 0
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from typing import Any

from hecg.exceptions import ConfigError, HECGError
from hecg.vocab import Handler

FORMAT = "hecg-policy"
VERSION = 1

#: execution cost ``C`` of an edge by its handler (a main edge: one nominal step, ``""``)
HANDLER_COST: dict[str, float] = {
    Handler.NOMINAL: 0.1, Handler.RETRY: 0.2, Handler.WAIT_RETRY: 0.25,
    Handler.REINIT_SENSORS: 0.2, Handler.RECALIBRATE: 0.3, Handler.REPOSITION: 0.4,
    Handler.REFIND: 0.4, Handler.REPAIR_PRECONDITION: 0.4, Handler.REROUTE: 0.6,
    Handler.ALTERNATIVE: 0.7, Handler.REPAIR_NAME: 0.2, Handler.REPLAN: 1.5, Handler.HUMAN: 3.0,
}

#: the weight each ablation variant sets to zero
ZEROED_BY_VARIANT = {"no_value": "alpha", "no_cost": "beta", "no_risk": "gamma",
                     "no_llm": "lam"}


@dataclass(frozen=True)
class PolicyParams:
    """The numbers the transition policy, the error matrix and the executor's budgets use.

    Parameters
    ----------
    alpha, beta, gamma, lam : weights of Q, C, R and Phi in the logit (``lam`` is
        ``"lambda"`` in JSON).
    temperature : softmax temperature (0: the argmax).
    handler_cost : execution cost ``C`` per handler (a mapping; the handlers it does not
        name keep their default cost); ``default_cost`` for any other handler.
    q_main, q_fit, q_local_retry, q_other : value of a main edge, of an edge whose handler
        is the error matrix's, of a plain retry of a local (L1) error, of any other
        correction or option edge.
    q_replan_l2, q_replan_l3, q_replan_l4, q_replan_other : value of the replanning
        fallback at each correction level; ``q_human_l3``, ``q_human_l4``,
        ``q_human_other`` the same for the human fallback.
    risk_edge, risk_node, risk_critical : the risk model's ``rho`` (per failure after taking
        this edge here), ``sigma`` (per earlier failure at the node) and the penalty of a
        local edge under a critical error.
    priority_exhausted_after : failures after an edge at which the fixed-priority variant
        ranks it last.
    repeated_after, persistent_after : failures at one node at which the error matrix
        raises the severity to ``repeated`` and to ``persistent``.
    max_node_attempts : failures at one node after which only fallback edges remain.
    max_replans : replans after which L3 turns into L4.
    steps_per_node, steps_extra : the decision budget, ``steps_per_node`` per planned node
        plus ``steps_extra``.
    retrieve_k : subgraphs retrieved at a failure.
    ccgr_w_task ... ccgr_w_attempt : CCGR's match weights (semantic: task words, objects,
        action; structural: error, preceding action, transition pattern, preceding error,
        attempt bucket).
    ccgr_pool, ccgr_band : best cases kept per recovery handler; a handler's statistics
        count its cases scoring at least ``band`` times its best.
    evidence_prior, step_discount, risk_scale : how retrieved experience informs Q and R
        (cases at which evidence gets half the weight, the discount per extra recovery
        step, the weight of the retrieved failure rate in R).
    signatures, error_matrix : the error matrix's table files (``None``: the packaged
        ones).
    likelihoods : the error matrix's likelihood table, a packaged name (``"realistic"``) or
        a ``.tsv`` file, overriding the world profile's (``None``: the world's).
    value_table : values learned from outcomes, rows of
        ``(error type, handler, failures bucket, q)`` (:mod:`hecg.learning.outcomes`): the policy's Q of a correction, option
        or fallback edge whose row it holds (:class:`~hecg.core.policy.TableValue`); empty (the
        default): :class:`~hecg.core.policy.ProgressValue` alone. In JSON a list of
        ``[type, handler, bucket, q]``, left out when empty.

    Examples
    --------
    >>> p = PolicyParams(temperature=0.5)
    >>> p.replace(alpha=1.0).alpha, p.temperature
    (1.0, 0.5)
    >>> PolicyParams.from_json(p.to_json()) == p
    True
    >>> p.step_budget(4)
    44
    """

    alpha: float = 2.0
    beta: float = 1.0
    gamma: float = 1.0
    lam: float = 1.0
    temperature: float = 1.0
    handler_cost: tuple[tuple[str, float], ...] = tuple(HANDLER_COST.items())
    default_cost: float = 0.5
    q_main: float = 1.0
    q_fit: float = 1.0
    q_local_retry: float = 0.6
    q_other: float = 0.3
    q_replan_l2: float = 0.4
    q_replan_l3: float = 1.0
    q_replan_l4: float = 0.0
    q_replan_other: float = 0.3
    q_human_l3: float = 0.3
    q_human_l4: float = 1.0
    q_human_other: float = 0.2
    risk_edge: float = 0.8
    risk_node: float = 0.2
    risk_critical: float = 3.0
    priority_exhausted_after: int = 2
    repeated_after: int = 3
    persistent_after: int = 6
    max_node_attempts: int = 8
    max_replans: int = 3
    steps_per_node: int = 6
    steps_extra: int = 20
    retrieve_k: int = 3
    ccgr_w_task: float = 1.0
    ccgr_w_obj: float = 1.0
    ccgr_w_act: float = 1.0
    ccgr_w_err: float = 2.0
    ccgr_w_prev: float = 0.5
    ccgr_w_pattern: float = 1.0
    ccgr_w_prev_err: float = 0.5
    ccgr_w_attempt: float = 0.5
    ccgr_pool: int = 100
    ccgr_band: float = 0.8
    evidence_prior: float = 5.0
    step_discount: float = 0.8
    risk_scale: float = 1.0
    signatures: str | None = None
    error_matrix: str | None = None
    likelihoods: str | None = None
    value_table: tuple[tuple[str, str, int, float], ...] = ()

    def __post_init__(self):
        object.__setattr__(self, "value_table", _value_rows(self.value_table))
        # the handlers named change their cost, the others keep theirs
        costs = {**HANDLER_COST, **dict(self.handler_cost)}
        object.__setattr__(self, "handler_cost", tuple(
            (str(k), float(v) if _number(v) else v) for k, v in costs.items()))
        for name in _FLOATS:
            if _number(getattr(self, name)):
                object.__setattr__(self, name, float(getattr(self, name)))
        problem = _problem(self)
        if problem is not None:
            key, why = problem
            raise ConfigError(f"policy: key {key!r} {why}")

    # -- use --------------------------------------------------------------------------------
    def cost(self, handler: str) -> float:
        """The execution cost ``C`` of an edge with ``handler``."""
        table = self.__dict__.get("_costs")      # made once: the parameters never change
        if table is None:
            table = self.__dict__["_costs"] = dict(self.handler_cost)
        return table.get(handler, self.default_cost)

    def step_budget(self, planned_nodes: int) -> int:
        """The executor's decision budget for a plan of ``planned_nodes`` nodes."""
        return self.steps_per_node * planned_nodes + self.steps_extra

    def for_variant(self, variant: str) -> PolicyParams:
        """These parameters with the weight an ablation variant drops set to 0."""
        name = ZEROED_BY_VARIANT.get(variant)
        return self.replace(**{name: 0.0}) if name else self

    def replace(self, **changes: Any) -> PolicyParams:
        """A copy with ``changes`` (field names, ``lam`` for lambda)."""
        return dataclasses.replace(self, **changes)

    @property
    def default(self) -> bool:
        """Whether these are the default parameters."""
        return self == _DEFAULT

    # -- JSON -------------------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        """Every parameter by its JSON key (``alpha``, ``beta``, ``gamma``, ``lambda``,
        ``temperature`` first)."""
        out: dict[str, Any] = {}
        for f in _FIELDS:
            value = getattr(self, f.name)
            if f.name == "value_table":
                if value:
                    out["value_table"] = [list(row) for row in value]
                continue
            out[_KEY.get(f.name, f.name)] = dict(value) if f.name == "handler_cost" else value
        return out

    @classmethod
    def from_json(cls, data: Any, where: str = "policy",
                  error: type[HECGError] = ConfigError) -> PolicyParams:
        """Parameters from a JSON object (a key left out keeps its default).

        Raises ``error`` naming ``where`` and the key for an unknown key, a value of the
        wrong kind or out of its range.
        """
        if not isinstance(data, dict):
            raise error(f"{where}: the policy parameters must be a JSON object")
        kwargs: dict[str, Any] = {}
        for key, value in data.items():
            name = _NAME.get(key, key) if isinstance(key, str) else None
            if name not in _BY_NAME or key in _KEY:
                raise error(f"{where}: unknown key {_show(key)!r}")
            why = _kind_problem(name, value)
            if why is not None:
                raise error(f"{where}: key {key!r} {why}")
            kwargs[name] = value
        try:
            return cls(**kwargs)
        except ConfigError as exc:
            raise error(f"{where}: {str(exc).removeprefix('policy: ')}") from None

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> PolicyParams:
        """Read a policy file (see the module notes); :class:`ConfigError` naming the file."""
        from hecg.io import safeio

        data = safeio.load(path, kind="policy", error=ConfigError, what=f"policy file {path}")
        where = f"policy file {path}"
        if isinstance(data, dict) and "format" in data:
            if data.get("format") != FORMAT:
                raise ConfigError(f"{where}: format must be {FORMAT!r}")
            version = data.get("version")
            if type(version) is not int or version != VERSION:    # not true, not 1.0
                raise ConfigError(f"{where}: version must be {VERSION}")
            extra = sorted(set(data) - {"format", "version", "params", "provenance"}, key=str)
            if extra:
                raise ConfigError(f"{where}: unknown key {_show(extra[0])!r}")
            if "params" not in data:
                raise ConfigError(f"{where}: no 'params' object")
            if not isinstance(data.get("provenance", {}), dict):
                raise ConfigError(f"{where}: 'provenance' must be a JSON object")
            data = data["params"]
        return cls.from_json(data, where=where)

    def dump(self, provenance: dict[str, Any] | None = None) -> dict[str, Any]:
        """The policy file content of these parameters (what :meth:`load` reads), with
        ``provenance`` (where learned parameters came from: ``hecg learn``) when given.

        >>> PolicyParams().dump({"from": "human"})["provenance"]
        {'from': 'human'}
        """
        out = {"format": FORMAT, "version": VERSION, "params": self.to_json()}
        if provenance is not None:
            out["provenance"] = provenance
        return out


def resolve(policy: PolicyParams | str | os.PathLike[str] | dict | None) -> PolicyParams:
    """``policy`` as parameters: ``None`` the defaults, a path read with
    :meth:`PolicyParams.load`, a dict read with :meth:`PolicyParams.from_json`.

    >>> resolve(None) == PolicyParams(), resolve({"alpha": 1}).alpha
    (True, 1.0)
    """
    if policy is None:
        return _DEFAULT
    if isinstance(policy, PolicyParams):
        return policy
    if isinstance(policy, dict):
        return PolicyParams.from_json(policy)
    if isinstance(policy, str | os.PathLike):
        return PolicyParams.load(policy)
    raise ConfigError(f"policy must be parameters, a JSON object or a file path, not "
                      f"{type(policy).__name__}")


# -- checks ---------------------------------------------------------------------------------
_FIELDS = [f for f in dataclasses.fields(PolicyParams) if not f.name.startswith("_")]
_BY_NAME = {f.name: f for f in _FIELDS}
_KEY = {"lam": "lambda"}
_NAME = {v: k for k, v in _KEY.items()}
_INTS = frozenset(f.name for f in _FIELDS if f.type == "int")
_FLOATS = frozenset(f.name for f in _FIELDS if f.type == "float")
_PATHS = frozenset({"signatures", "error_matrix", "likelihoods"})

# the least value of each number (``None``: any finite number); unit-interval fields too
_MIN: dict[str, float | None] = {name: 0.0 for name in _FLOATS}
_MIN.update({name: None for name in _FLOATS if name.startswith("q_")})
_MIN.update(max_node_attempts=1, max_replans=1, steps_per_node=1, steps_extra=1,
            retrieve_k=1, ccgr_pool=1, repeated_after=1, persistent_after=1,
            priority_exhausted_after=1)
_UNIT_INTERVAL = frozenset({"ccgr_band", "step_discount"})
#: the handlers ``handler_cost`` may name (``""``: a main edge's nominal step)
_HANDLERS = tuple(h.value for h in Handler)

#: the project's caps on the budgets and counts (whatever file or session header gives
#: them): an episode's decisions are at most ``steps_per_node`` per planned node plus
#: ``steps_extra``, so these bound every episode's length and memory
MAX: dict[str, int] = {"max_node_attempts": 100, "max_replans": 20, "steps_per_node": 100,
                       "steps_extra": 1000, "retrieve_k": 100, "ccgr_pool": 100_000,
                       "repeated_after": 1000, "persistent_after": 1000,
                       "priority_exhausted_after": 1000}


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _kind_problem(name: str, value: Any) -> str | None:
    """Why ``value`` cannot be field ``name`` as read from JSON (``None``: it can)."""
    if name == "handler_cost":
        if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
            return "must be an object of handler names and costs"
        unknown = next((k for k in value if k not in _HANDLERS), None)
        if unknown is not None:
            return (f"names an unknown handler {_show(unknown)!r}; choose from "
                    f"{', '.join(h for h in _HANDLERS if h)}")
        bad = next((k for k, v in value.items() if not _number(v) or not math.isfinite(v)
                    or v < 0), None)
        return None if bad is None else f"holds a cost for {_show(bad)!r} that is not a " \
                                        f"number at least 0"
    if name in _PATHS:
        if value is None:
            return None
        if not isinstance(value, str):
            return "must be a file path (a string) or null"
        from hecg.io.safeio import path_text

        try:
            path_text(value)
        except HECGError as exc:
            return str(exc).removeprefix("path: ")
        return None
    if name == "value_table":
        return _value_table_problem(value)
    if name in _INTS:
        return None if isinstance(value, int) and not isinstance(value, bool) else \
            "must be an integer"
    if not _number(value) or not math.isfinite(value):
        return "must be a finite number"
    return None


def _problem(p: PolicyParams) -> tuple[str, str] | None:
    """The first ``(JSON key, why)`` that makes ``p`` unusable, or ``None``."""
    for f in _FIELDS:
        name, key = f.name, _KEY.get(f.name, f.name)
        value = getattr(p, name)
        if name == "handler_cost":
            if any(not _number(v) or not math.isfinite(v) or v < 0 for _, v in value):
                return key, "holds a cost that is not a number at least 0"
            unknown = next((h for h, _ in value if h not in _HANDLERS), None)
            if unknown is not None:
                return key, f"names an unknown handler {_show(unknown)!r}"
            continue
        if name in _PATHS:
            if value is not None and not isinstance(value, str):
                return key, "must be a file path (a string) or null"
            continue
        if name == "value_table":
            why = _value_table_problem(value)
            if why is not None:
                return key, why
            continue
        if not _number(value) or not math.isfinite(value):
            return key, "must be a finite number"
        if name in MAX and value > MAX[name]:
            return key, f"must be at most {MAX[name]:,} (the project's cap), got {value:,}"
        least = _MIN.get(name)
        if least is not None and value < least:
            return key, f"must be at least {least:g}, got {value:g}"
        if name in _UNIT_INTERVAL and not 0.0 < value <= 1.0:
            return key, f"must be within (0, 1], got {value:g}"
    if p.persistent_after < p.repeated_after:
        return "persistent_after", "must be at least repeated_after"
    return None


def _value_rows(value: Any) -> Any:
    """``value_table`` as a tuple of ``(str, str, int, float)`` rows where it has that
    shape (anything else is left for :func:`_value_table_problem` to name)."""
    if _value_table_problem(value) is not None:
        return value
    return tuple((row[0], row[1], int(row[2]), float(row[3])) for row in value)


def _value_table_problem(value: Any) -> str | None:
    """Why ``value`` cannot be a value table (``None``: it can)."""
    if not isinstance(value, list | tuple):
        return "must be a list of [type, handler, failures bucket, q] rows"
    for row in value:
        if not isinstance(row, list | tuple) or len(row) != 4 \
                or not isinstance(row[0], str) or not isinstance(row[1], str) \
                or not isinstance(row[2], int) or isinstance(row[2], bool) or row[2] < 0 \
                or not _number(row[3]) or not math.isfinite(row[3]):
            return f"holds a row that is not [type, handler, bucket >= 0, q]: {_show(row)}"
    return None


def _show(key: Any, n: int = 40) -> str:
    text = str(key)
    return text if len(text) <= n else text[: n - 3] + "..."


_DEFAULT = PolicyParams()

__all__ = ["PolicyParams", "resolve", "MAX", "HANDLER_COST", "FORMAT", "VERSION"]
