"""The local error of paper section 3.4: ``e_i = delta(o_t, o_hat_i)``.

Examples
--------
>>> from hecg.core.environment import Action, Observation
>>> obs = Observation(Action("WALK", (("kitchen", 11),)), status="timeout")
>>> measure(obs, [], env=None)
(1.0, None, True)
"""

from __future__ import annotations

import math

from hecg.core.environment import (
    FAULT,
    OK,
    REFUSED,
    Condition,
    Environment,
    MeasuresError,
    Observation,
)

#: the observation status of a node whose action could not be parsed from the plan
PARSE_ERROR_STATUS = "parse_error"


def measure(obs: Observation, o_hat: list[Condition], env: Environment,
            measures_error: bool | None = None) -> tuple[float, list[Condition] | None, bool]:
    """The local error ``e_i = delta(o_t, o_hat_i)``.

    Returns ``(e, unmet, sensors_ok)``: ``e`` is the fraction of expected post-conditions
    that do not hold (0 when all hold); 1 when the action did not run (refused, timed out,
    blocked, unknown) or when the sensors could not tell; infinity on a hardware fault. A
    perception mismatch (the action reached another instance) adds 0.5. An environment that is
    :class:`~hecg.core.environment.MeasuresError` measures ``e`` itself for executed actions
    (``measures_error``: whether it is, when the caller knows already; ``None``: ask).
    """
    status = obs.status
    if status != OK:
        if status in (FAULT, PARSE_ERROR_STATUS):
            return math.inf, None, True
        if status != REFUSED or obs.sim_error != "additional_step":
            return 1.0, None, True      # it did not run (timed out, blocked, unknown, refused)
    if obs.diff is None:
        return 1.0, None, False
    if measures_error is None:
        measures_error = isinstance(env, MeasuresError)
    if measures_error and status == OK:
        return env.measure_error(obs, o_hat)  # continuous deviations (robots/)
    held = [env.holds(c) for c in o_hat]
    if None in held:
        return 1.0, None, False
    unmet = [c for c, h in zip(o_hat, held, strict=True) if not h]
    e = len(unmet) / len(o_hat) if o_hat else 0.0
    if obs.misperceived:
        e = min(1.0, e + 0.5)
    return e, unmet, True


__all__ = ["measure", "PARSE_ERROR_STATUS"]
