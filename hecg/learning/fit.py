"""Maximum likelihood of the transition policy's softmax over labelled decisions.

A decision (:class:`~hecg.learning.decisions.Decision`) is a choice among admissible edges
with logged terms ``(Q, C, R, Phi)``. Under parameters
``theta = (alpha, beta, gamma, lambda, log T)`` the policy gives edge ``j`` the probability
``softmax((alpha Q - beta C - gamma R + lambda Phi) / T)_j``; with per-handler costs (the
``costs`` option) an offset ``d_h`` is added to the logged ``C`` of every edge of handler
``h``. :func:`fit` minimises the negative log likelihood of the labels plus a Gaussian prior
toward the base parameters (default :class:`~hecg.core.params.PolicyParams`: 2, 1, 1, 1, T 1;
scale ``prior`` on each weight and cost offset, ``prior / 2`` on ``log T``) with
``scipy.optimize.minimize`` (L-BFGS-B, analytic gradient, vectorised over all decisions).

The weights and the temperature are identified only jointly through the prior: the
likelihood depends on ``(alpha, beta, gamma, lambda) / T`` alone, so scaling all four
weights and ``T`` together leaves it unchanged, and the prior picks among those
equivalent points the one nearest the defaults. Read the fitted numbers as ratios
(``beta / alpha`` is what the choices say), not one by one. A term that never varies
among a decision's edges (``Phi`` without a language model) is not identified at all and
stays at its prior.

Agreement is whether the argmax of the softmax is the label, ties broken as
:meth:`~hecg.core.policy.TransitionPolicy.decide` breaks them (the higher probability, then the
lower :data:`~hecg.core.policy.FIXED_PRIORITY` of the edge kind, then the first logged).

Examples
--------
>>> from hecg.learning.decisions import Decision
>>> d = [Decision("s", "t", 0, 0, "n", "override", 1, ("a", "b"), ("corr", "corr"),
...               ("retry", "refind"), ((1.0, 0.2, 0.0, 0.0), (0.3, 0.1, 0.0, 0.0)))] * 20
>>> data = pack(d)
>>> evaluate(data, PolicyParams())["agreement"]
0.0
>>> res = fit(data)
>>> res.params.beta > 1.0, evaluate(data, res.params)["agreement"]
(True, 1.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hecg.core.params import PolicyParams
from hecg.core.policy import FIXED_PRIORITY
from hecg.exceptions import ConfigError
from hecg.learning.decisions import Decision

#: names of the fitted numbers, in the order of theta
WEIGHTS = ("alpha", "beta", "gamma", "lambda")
_LOG_T_BOUNDS = (math.log(1e-3), math.log(1e3))


@dataclass
class Packed:
    """Decisions as flat arrays: the candidates of decision ``i`` are rows
    ``starts[i]:starts[i+1]`` of ``terms`` (``Q, C, R, Phi``)."""

    terms: np.ndarray          # (M, 4) float
    group: np.ndarray          # (M,) decision of each candidate
    starts: np.ndarray         # (N + 1,) first row of each decision
    label: np.ndarray          # (N,) row of the chosen edge
    priority: np.ndarray       # (M,) FIXED_PRIORITY of the edge kind
    handler: np.ndarray        # (M,) index into handlers
    handlers: tuple[str, ...]

    @property
    def cols(self) -> np.ndarray:
        """``terms`` as four contiguous rows (``Q``, ``C``, ``R``, ``Phi``)."""
        if getattr(self, "_cols", None) is None or self._cols.shape[1] != len(self.terms):
            self._cols = np.ascontiguousarray(self.terms.T)
        return self._cols

    @property
    def n(self) -> int:
        return len(self.label)


def pack(decisions: list[Decision]) -> Packed:
    """:class:`Packed` arrays of ``decisions`` (each with two or more candidates)."""
    sizes = np.array([len(d.keys) for d in decisions], dtype=np.int64)
    starts = np.zeros(len(decisions) + 1, dtype=np.int64)
    np.cumsum(sizes, out=starts[1:])
    terms = np.array([t for d in decisions for t in d.terms], dtype=float).reshape(-1, 4)
    handlers = tuple(sorted({h for d in decisions for h in d.handlers}))
    index = {h: i for i, h in enumerate(handlers)}
    return Packed(
        terms=terms, group=np.repeat(np.arange(len(decisions)), sizes), starts=starts,
        label=starts[:-1] + np.array([d.label for d in decisions], dtype=np.int64),
        priority=np.array([FIXED_PRIORITY.get(k, 9) for d in decisions for k in d.kinds],
                          dtype=np.int64),
        handler=np.array([index[h] for d in decisions for h in d.handlers], dtype=np.int64),
        handlers=handlers)


def packed_arrays(terms: np.ndarray, sizes: np.ndarray, label: np.ndarray,
                  priority: np.ndarray | None = None) -> Packed:
    """:class:`Packed` straight from arrays (synthetic decisions: ``label`` is each
    decision's chosen index within its own candidates); every handler is ``""``."""
    sizes = np.asarray(sizes, dtype=np.int64)
    starts = np.zeros(len(sizes) + 1, dtype=np.int64)
    np.cumsum(sizes, out=starts[1:])
    m = int(starts[-1])
    return Packed(np.asarray(terms, dtype=float).reshape(m, 4),
                  np.repeat(np.arange(len(sizes)), sizes), starts,
                  starts[:-1] + np.asarray(label, dtype=np.int64),
                  np.zeros(m, dtype=np.int64) if priority is None else np.asarray(priority),
                  np.zeros(m, dtype=np.int64), ("",))


# -- the likelihood -------------------------------------------------------------------------
def _logits(data: Packed, w: np.ndarray, offsets: np.ndarray | None) -> np.ndarray:
    q, c, r, phi = data.cols
    if offsets is not None:
        c = c + offsets[data.handler]
    return w[0] * q - w[1] * c - w[2] * r + w[3] * phi


def _log_softmax(data: Packed, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Log probability of every candidate within its decision, and the probabilities."""
    starts = data.starts[:-1]
    m = np.maximum.reduceat(z, starts)[data.group]
    ez = np.exp(z - m)
    s = np.add.reduceat(ez, starts)[data.group]
    return z - m - np.log(s), ez / s


def nll(theta: np.ndarray, data: Packed, n_off: int) -> tuple[float, np.ndarray]:
    """Negative log likelihood of the labels at ``theta`` and its gradient (no prior)."""
    w, log_t = theta[:4], theta[4]
    offsets = theta[5:5 + n_off] if n_off else None
    t = math.exp(log_t)
    u = _logits(data, w, offsets)
    z = u / t
    logp, p = _log_softmax(data, z)
    r = p.copy()
    r[data.label] -= 1.0                 # d nll / d z
    grad = np.zeros_like(theta)
    g = data.cols @ r                    # sum over the edges of r times Q, C, R, Phi
    if n_off:
        per_handler = np.bincount(data.handler, weights=r, minlength=n_off)
        g[1] += offsets @ per_handler    # the offsets are part of C
        grad[5:5 + n_off] = -w[1] / t * per_handler
    grad[:4] = g * np.array([1.0, -1.0, -1.0, 1.0]) / t
    grad[4] = -float(np.sum(r * z))
    return float(-logp[data.label].sum()), grad


@dataclass
class FitResult:
    """What :func:`fit` found."""

    params: PolicyParams
    theta: list[float]
    nll: float
    iterations: int
    converged: bool
    message: str


def _theta0(base: PolicyParams, handlers: tuple[str, ...], costs: bool) -> np.ndarray:
    t = max(base.temperature, 1e-3)
    head = [base.alpha, base.beta, base.gamma, base.lam, math.log(t)]
    return np.array(head + ([0.0] * len(handlers) if costs else []), dtype=float)


def fit(data: Packed, base: PolicyParams | None = None, prior: float = 1.0,
        costs: bool = False, max_iter: int = 500) -> FitResult:
    """Fit alpha, beta, gamma, lambda and the temperature (with ``costs``, per-handler cost
    offsets too) to the labels of ``data`` by maximum likelihood with a Gaussian prior of
    scale ``prior`` toward ``base`` (default :class:`PolicyParams`).

    The fields not fitted are ``base``'s; fitted handler costs are ``base``'s cost of each
    handler plus its offset (at least 0).
    """
    from scipy.optimize import minimize

    if data.n == 0:
        raise ConfigError("no decisions to learn from")
    if not (prior > 0 and math.isfinite(prior)):
        raise ConfigError(f"--prior must be a positive number, got {prior}")
    base = base or PolicyParams()
    theta0 = _theta0(base, data.handlers, costs)
    n_off = len(data.handlers) if costs else 0
    scale = np.array([prior] * 4 + [prior / 2] + [prior] * n_off)
    if base.temperature <= 0:   # an argmax base: the prior centres on T = 1e-3
        theta0[4] = _LOG_T_BOUNDS[0]

    def objective(theta):
        f, g = nll(theta, data, n_off)
        dev = (theta - theta0) / scale
        return f + 0.5 * float(dev @ dev), g + dev / scale

    bounds = [(0.0, None)] * 4 + [_LOG_T_BOUNDS] + \
        [(-base.cost(h), None) for h in data.handlers[:n_off]]
    start = theta0.copy()
    start[:4] = np.maximum(start[:4], 0.0)
    res = minimize(objective, start, jac=True, method="L-BFGS-B", bounds=bounds,
                   options={"maxiter": max_iter})
    theta = res.x
    changes: dict[str, Any] = dict(zip(("alpha", "beta", "gamma", "lam"),
                                       (_round(max(x, 0.0)) for x in theta[:4]), strict=True))
    changes["temperature"] = _round(math.exp(theta[4]))
    if n_off:
        changes["handler_cost"] = tuple(
            (h, _round(max(base.cost(h) + theta[5 + i], 0.0)))
            for i, h in enumerate(data.handlers))
    return FitResult(base.replace(**changes), [float(x) for x in theta], float(res.fun),
                     int(res.nit), bool(res.success), str(res.message))


def _round(x: float) -> float:
    return float(f"{x:.6g}")


# -- judging parameters ---------------------------------------------------------------------
def evaluate(data: Packed, params: PolicyParams, costs: PolicyParams | None = None
             ) -> dict[str, Any]:
    """Agreement (share of decisions whose argmax is the label) and log likelihood (sum of
    ``log p(label)``) of ``params`` on ``data``; ``None`` for both when ``data`` is empty.

    ``costs``: the parameters whose handler costs replaced the logged ``C`` at fitting
    (the logged ``C`` is shifted by ``params.cost(h) - costs.cost(h)``); without it the
    logged ``C`` is used as it is.
    """
    if data.n == 0:
        return {"agreement": None, "loglik": None, "decisions": 0}
    w = np.array([params.alpha, params.beta, params.gamma, params.lam])
    offsets = None
    if costs is not None:
        offsets = np.array([params.cost(h) - costs.cost(h) for h in data.handlers])
    u = _logits(data, w, offsets)
    t = params.temperature
    if t <= 0:   # the argmax policy: likelihood of the label 1 or 0
        z = u / 1e-9
    else:
        z = u / t
    logp, _ = _log_softmax(data, z)
    pick = argmax_rows(data, logp)
    return {"agreement": float(np.mean(pick == data.label)),
            "loglik": float(logp[data.label].sum()), "decisions": data.n}


def argmax_rows(data: Packed, score: np.ndarray) -> np.ndarray:
    """The row each decision takes under ``score`` (log probabilities): the highest, ties
    to the lower fixed priority of the edge kind, then the first logged."""
    starts = data.starts[:-1]
    top = np.maximum.reduceat(score, starts)[data.group]
    m = len(score)
    rows = np.arange(m, dtype=np.int64)
    key = np.where(score >= top, data.priority * m + rows, np.iinfo(np.int64).max)
    best = np.minimum.reduceat(key, starts)
    return best % m


# -- choosing the prior's scale by cross-validation over tasks -------------------------------
#: the prior scales tried
PRIORS = (0.1, 0.3, 1.0, 3.0, 10.0)
#: folds of the cross-validation over tasks
FOLDS = 3
#: at most this many training decisions per fold's fit (every n-th one, in order)
CV_CAP = 1000


def choose_prior(decisions: list[Decision], base: PolicyParams | None = None,
                 priors: tuple[float, ...] = PRIORS, folds: int = FOLDS,
                 costs: bool | None = False, cap: int = CV_CAP) -> dict[str, Any]:
    """The prior scale of :func:`fit` chosen by a group k-fold over the decisions' tasks
    (:func:`~hecg.learning.decisions.task_folds`): each fold's tasks are predicted by a fit
    on the other folds' (thinned to ``cap`` decisions, every n-th in order: with more the
    prior barely moves the fit), and the scale with the highest held-out agreement wins
    (ties: the higher held-out log likelihood, then the larger scale, the weaker prior).

    ``costs=None`` tries every scale with and without per-handler cost offsets and
    chooses that too (``"costs"`` in the result).

    Returns ``{"prior": chosen or None, "costs", "folds", "by_prior": [...], "why"}``;
    ``None`` with fewer than two tasks (nothing to cross-validate over).
    """
    from hecg.learning.decisions import task_folds

    fold = task_folds([d.task_id for d in decisions], folds)
    n = len(set(fold.values()))
    choices = (False, True) if costs is None else (bool(costs),)
    if n < 2:
        return {"prior": None, "costs": bool(costs), "folds": n, "by_prior": [],
                "why": "fewer than two tasks: nothing to cross-validate over"}
    grid = [(c, p) for c in choices for p in priors]
    score = {g: [0, 0.0] for g in grid}
    for f in range(n):
        tr = [d for d in decisions if fold[d.task_id] != f]
        te = [d for d in decisions if fold[d.task_id] == f]
        if len(tr) > cap:
            tr = tr[::math.ceil(len(tr) / cap)]
        ptr, pte = pack(tr), pack(te)
        for c, p in grid:
            r = fit(ptr, base, prior=p, costs=c)
            e = evaluate(pte, r.params, (base or PolicyParams()) if c else None)
            score[(c, p)][0] += round(e["agreement"] * pte.n)
            score[(c, p)][1] += e["loglik"]
    # ties: the higher log likelihood, then without cost offsets, then the weaker prior
    best = max(grid, key=lambda g: (score[g][0], score[g][1], not g[0], g[1]))
    total = len(decisions)
    return {"prior": best[1], "costs": best[0], "folds": n,
            "by_prior": [{"prior": p, "costs": c, "agreement": round(score[(c, p)][0] / total, 4),
                          "loglik": round(score[(c, p)][1], 3)} for c, p in grid],
            "why": f"highest held-out agreement over {n} folds of tasks"}


# -- what the decisions say, piece by piece ---------------------------------------------------
def breakdown(decisions: list[Decision], data: Packed, params: PolicyParams,
              costs: PolicyParams | None = None) -> dict[str, dict[str, dict[str, Any]]]:
    """Agreement of ``params`` per error type (the report's at the decision) and per
    handler (of the chosen edge): ``{"by_type": {type: {"n", "agreement"}}, "by_handler":
    ...}``."""
    if data.n == 0:
        return {"by_type": {}, "by_handler": {}}
    ok = agreed(data, params, costs)
    out: dict[str, dict[str, dict[str, Any]]] = {"by_type": {}, "by_handler": {}}
    for d, hit in zip(decisions, ok, strict=True):
        for part, key in (("by_type", d.error_type or "-"),
                          ("by_handler", d.handlers[d.label] or "-")):
            row = out[part].setdefault(key, {"n": 0, "agreed": 0})
            row["n"] += 1
            row["agreed"] += int(hit)
    for part in out.values():
        for row in part.values():
            row["agreement"] = round(row.pop("agreed") / row["n"], 4)
    return {k: dict(sorted(v.items())) for k, v in out.items()}


def agreed(data: Packed, params: PolicyParams, costs: PolicyParams | None = None) -> np.ndarray:
    """Whether each decision's argmax under ``params`` is its label."""
    w = np.array([params.alpha, params.beta, params.gamma, params.lam])
    offsets = None
    if costs is not None:
        offsets = np.array([params.cost(h) - costs.cost(h) for h in data.handlers])
    t = params.temperature if params.temperature > 0 else 1e-9
    logp, _ = _log_softmax(data, _logits(data, w, offsets) / t)
    return argmax_rows(data, logp) == data.label


def reproducible(terms: np.ndarray, label: int, priority: np.ndarray | None = None) -> bool:
    """Whether some setting of the four weights (each at least 0, summing to 1) makes the
    chosen edge the policy's pick: the linear programme that maximises the chosen edge's
    smallest margin over the others has an optimum above 0, or of 0 with the chosen edge
    first in the tie-break (lower fixed priority of the kind, then the first logged).

    >>> reproducible(np.array([[1.0, 0.5, 0.0, 0.0], [0.5, 0.1, 0.0, 0.0]]), 0)
    True
    >>> reproducible(np.array([[0.5, 0.5, 0.2, -0.1], [1.0, 0.1, 0.0, 0.0]]), 0)
    False
    """
    from scipy.optimize import linprog

    sign = np.array([1.0, -1.0, -1.0, 1.0])
    diff = (terms[label] - np.delete(terms, label, axis=0)) * sign     # margins per weight
    if len(diff) == 0:
        return True
    # variables: w (4, >= 0, summing to 1) and the margin m; maximise m, m <= diff @ w
    a_ub = np.hstack([-diff, np.ones((len(diff), 1))])
    res = linprog(np.array([0, 0, 0, 0, -1.0]), A_ub=a_ub, b_ub=np.zeros(len(diff)),
                  A_eq=np.array([[1.0, 1, 1, 1, 0]]), b_eq=np.array([1.0]),
                  bounds=[(0, None)] * 4 + [(None, None)], method="highs")
    if not res.success or -res.fun < -1e-9:
        return False
    if -res.fun > 1e-9:
        return True
    pr = np.zeros(len(terms)) if priority is None else np.asarray(priority)
    return all((pr[label], label) <= (pr[j], j) for j in range(len(terms)))


def ceiling(decisions: list[Decision], data: Packed, params: PolicyParams,
            costs: PolicyParams | None = None, limit: int = 20) -> dict[str, Any]:
    """The decisions no setting of the softmax's weights can reproduce (of those ``params``
    gets wrong, each checked by :func:`reproducible`), the ceiling they put on agreement
    (``1 -`` their share: no single setting does better, and it may do worse, as one
    setting must serve every decision at once), and the first ``limit`` of them named."""
    if data.n == 0:
        return {"ceiling": None, "unreproducible": 0, "examples": []}
    ok = agreed(data, params, costs)
    bad = []
    for i in np.flatnonzero(~ok):
        a, b = data.starts[i], data.starts[i + 1]
        if not reproducible(data.terms[a:b], int(data.label[i] - a), data.priority[a:b]):
            bad.append(int(i))
    return {"ceiling": round(1 - len(bad) / data.n, 4), "unreproducible": len(bad),
            "examples": [{"session": decisions[i].session, "step": decisions[i].step,
                          "node": decisions[i].node, "type": decisions[i].error_type,
                          "chosen": decisions[i].chosen,
                          "handler": decisions[i].handlers[decisions[i].label]}
                         for i in bad[:limit]]}


__all__ = ["Packed", "FitResult", "pack", "packed_arrays", "fit", "evaluate", "nll",
           "argmax_rows", "choose_prior", "breakdown", "agreed", "reproducible", "ceiling",
           "WEIGHTS", "PRIORS", "FOLDS", "CV_CAP"]
