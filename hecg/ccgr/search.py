"""CCGR's retrieval: the indexed search (:class:`CCGR`), the same scoring over every case
without the index (:func:`brute_force_retrieve`), and the aggregation of the best cases per
recovery handler into results."""

from __future__ import annotations

import heapq
from collections import Counter, defaultdict
from typing import Any

import numpy as np

from hecg.ccgr.index import CaseIndex
from hecg.ccgr.model import ExperienceGraph
from hecg.ccgr.schema import NO_ERROR
from hecg.ccgr.scoring import (
    BAND,
    DEFAULT_WEIGHTS,
    POOL,
    MatchWeights,
    PrevTracker,
    Query,
    score,
    score_parts,
)

_TIE = 1 << 32                # rank key = score * _TIE + case id (newer cases first on ties)


def _reason(m: dict[str, Any]) -> list[str]:
    out = []
    if "error" in m:
        out.append(f"same error {m['error']}")
    if "action" in m:
        out.append(f"same action {m['action']}")
    if m["objects"]:
        out.append("objects " + ", ".join(m["objects"]))
    if m["tokens"]:
        out.append("task words " + ", ".join(m["tokens"]))
    if "pattern" in m:
        out.append("same transition " + " -> ".join(m["pattern"]))
    elif "prev_action" in m:
        out.append(f"same preceding action {m['prev_action']}")
    if "prev_error" in m:
        pe = m["prev_error"]
        out.append("after a successful step" if pe == NO_ERROR else f"after {pe}")
    if "attempt" in m:
        out.append(f"failure {m['attempt'] + 1} at the node" if m["attempt"] < 3
                   else "after repeated failures at the node")
    return out


def _results(xg: ExperienceGraph, q: Query, ranked: dict[tuple[str, str], list[tuple[int, int]]],
             k: int, band: float = BAND) -> list[dict[str, Any]]:
    """Aggregate each handler's best cases (``(score, case id)`` best first) into results."""
    total = max(q.max_semantic + q.max_structural, 1)
    permille = round(band * 1000)
    groups = []
    for group, top in ranked.items():
        if not top:
            continue
        best = top[0][0]
        cut, n_in = best * permille, 0      # best first: the band is a prefix of ``top``
        for s, _ in top:
            if s * 1000 < cut:
                break
            n_in += 1
        groups.append((-best, -n_in, group, top[0][1], top))
    groups.sort(key=lambda t: t[:3])
    out = []
    cases = xg.cases
    for neg_best, neg_n, (kind, handler), best_cid, top in groups[:k]:
        members = [cases[cid] for _, cid in top[:-neg_n]]     # the band: its first n_in
        best = cases[best_cid]
        sem, st, matched = score_parts(q, best)
        n = len(members)
        worked = steps = 0
        before, after = [], []
        cand: dict[tuple[str, tuple[str, ...]], list[int]] = {}
        for c in members:
            worked += c.worked
            steps += c.steps
            before.append((c.error, c.action, "before"))
            if c.after_error:
                after.append((c.after_error, c.next_action or "", "after"))
            if c.next_action is not None:
                cand.setdefault((c.next_action, c.next_objects), []).append(int(c.after_error
                                                                                is None))
        modes: Counter = Counter(before)
        modes.update(after)
        nodes, edges = xg.case_subgraph(best)
        rate = worked / n
        steps = steps / n
        reason = _reason(matched) + [f"{kind}/{handler} worked in {worked} of {n} similar "
                                     f"case{'s' if n != 1 else ''}, {steps:.1f} steps on average"]
        out.append({
            "score": round(-neg_best / total, 6),
            "semantic": round(sem / max(q.max_semantic, 1), 6),
            "structural": round(st / max(q.max_structural, 1), 6),
            "reason": "; ".join(reason),
            "case": best.outcome, "task": xg.episodes[best.episode]["task"],
            "nodes": nodes, "edges": edges,
            "recovery": {"kind": kind, "handler": handler, "success_rate": round(rate, 6),
                         "n": n, "mean_steps": round(steps, 6)},
            "failure_modes": [{"error": e, "action": a, "stage": stage, "n": cnt}
                              for (e, a, stage), cnt in modes.most_common()],
            "candidate_actions": [{"action": a, "objects": list(o), "n": len(v),
                                   "success_rate": round(sum(v) / len(v), 6)}
                                  for (a, o), v in sorted(cand.items(),
                                                          key=lambda kv: (-len(kv[1]), kv[0]))],
        })
    return out


class CCGR(PrevTracker):
    """Causal-Context Graph Retrieval over an :class:`ExperienceGraph`.

    Parameters
    ----------
    graph : the experience; episodes added to it later are indexed at the next query.
    pool : best cases kept per recovery handler.
    band : a handler's statistics count its cases scoring at least ``band`` times its best.
    weights : the match weights (:class:`~hecg.ccgr.scoring.MatchWeights`).

    Also an executor observer: registered in ``observers``, it remembers the previous action
    step so the transition pattern can be matched when the context does not name it.

    Examples
    --------
    >>> xg = ExperienceGraph()
    >>> _ = xg.add_episode([{"kind": "action", "node": "n0", "action": "[WALK] <sink> (3)",
    ...     "e": 1.0, "eps": 0.1, "report": {"type": "CollisionDetected"},
    ...     "chosen": "n0>n0.reroute:opt/reroute", "handler": "reroute"},
    ...     {"kind": "action", "node": "n0.reroute", "action": "[WALK] <bathroom> (1)"},
    ...     {"kind": "action", "node": "n0", "action": "[WALK] <sink> (3)"}], "wash hands", True)
    >>> [r["recovery"]["handler"] for r in CCGR(xg).retrieve(
    ...     {"task": "wash face", "action": "[WALK] <sink> (3)", "error": "CollisionDetected"})]
    ['reroute']
    """

    def __init__(self, graph: ExperienceGraph, pool: int = POOL, band: float = BAND,
                 weights: MatchWeights = DEFAULT_WEIGHTS):
        self.graph = graph
        self.index = CaseIndex()
        self.pool = max(int(pool), 1)
        self.band = band
        self.weights = weights
        self._arange = np.arange(0, dtype=np.int64)
        self.index.sync(graph.cases)

    def ranked(self, q: Query) -> dict[tuple[str, str], list[tuple[int, int]]]:
        """Each handler's best ``(score, case id)`` pairs, best first, from the index."""
        self.index.sync(self.graph.cases)
        n = self.index.size
        out: dict[tuple[str, str], list[tuple[int, int]]] = {}
        if n == 0:
            return out
        scores = np.zeros(n, dtype=np.int64)
        for key, w in q.weights():
            ids = self.index.postings(key)
            if ids is not None:
                scores[ids] += w
        ranks = scores * _TIE            # rank keys of every case: a score of 0 gives < _TIE
        ranks += self._ids(n)
        for group in sorted(self.index.groups):
            keys = ranks[self.index.groups[group].view()]
            keys = keys[keys >= _TIE]
            if not len(keys):
                continue
            if len(keys) > self.pool:
                keys = np.partition(keys, len(keys) - self.pool)[-self.pool:]
            keys = np.sort(keys)[::-1]
            score_of, cid = np.divmod(keys, _TIE)
            out[group] = list(zip(score_of.tolist(), cid.tolist(), strict=True))
        return out

    def _ids(self, n: int) -> np.ndarray:
        """``0, 1, ..., n - 1`` (kept between queries)."""
        if len(self._arange) < n:
            self._arange = np.arange(max(n, 2 * len(self._arange)), dtype=np.int64)
        return self._arange[:n]

    def retrieve(self, context: dict[str, Any], k: int = 3) -> list[dict[str, Any]]:
        """The ``k`` best-matching recovery subgraphs for a failure context, best first.

        Each result: ``score`` (0..1), ``semantic`` and ``structural`` (0..1, of the best
        case), ``reason`` (what matched), ``case`` and ``task`` (the best case), ``nodes`` and
        ``edges`` (its subgraph), ``recovery`` (``kind, handler, success_rate, n,
        mean_steps`` over the handler's similar cases), ``failure_modes`` (errors matched
        and errors that followed the recovery) and ``candidate_actions`` (what was executed
        right after the recovery, with how often it then succeeded).
        """
        q = Query.of(context, self._prev, self.weights)
        return _results(self.graph, q, self.ranked(q), k, self.band)


def brute_force_retrieve(graph: ExperienceGraph, context: dict[str, Any], k: int = 3,
                         pool: int = POOL, band: float = BAND,
                         prev: tuple[int, str, str] | None = None) -> list[dict[str, Any]]:
    """CCGR's scoring over every case of ``graph`` in turn, without the index.

    Returns exactly what ``CCGR(graph).retrieve(context, k)`` returns (the latency baseline).
    """
    q = Query.of(context, prev)
    buckets: dict[tuple[str, str], list[tuple[int, int]]] = defaultdict(list)
    for c in graph.cases:
        if c.kind is None:
            continue
        s = score(q, c)
        if s > 0:
            buckets[(c.kind, c.handler or "")].append((s, c.cid))
    ranked = {g: heapq.nlargest(pool, buckets[g]) for g in sorted(buckets)}
    return _results(graph, q, ranked, k, band)
