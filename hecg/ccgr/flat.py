"""The flat baseline: bag of words (TF-IDF cosine) over whole episodes."""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from typing import Any

from hecg.ccgr.model import ExperienceGraph, jsonable, parse_script, tokens
from hecg.ccgr.schema import FLR, OUTCOME, RECOVERY
from hecg.ccgr.scoring import PrevTracker


def _episode_words(xg: ExperienceGraph, ep: int) -> Counter:
    g = xg.g
    words: Counter = Counter(tokens(xg.episodes[ep]["task"]))
    for i in range(xg.episodes[ep]["steps"]):
        a = f"ep{ep}/a{i}"
        if not g.has_node(a):
            continue
        d = g.nodes[a]
        words[d["name"].lower()] += 1
        words.update(o.lower() for o in d["objects"])
        o = g.nodes[f"ep{ep}/o{i}"]
        if not o["success"]:
            words[o["error"].lower()] += 1
        r = f"ep{ep}/r{i}"
        if g.has_node(r):
            words[g.nodes[r]["handler"].lower()] += 1
    return words


class FlatRetriever(PrevTracker):
    """The flat baseline: TF-IDF cosine between the context's words and whole episodes.

    Each episode is one document (task words, action names, object classes, error types,
    handlers); the ``k`` most similar episodes that recovered from something are returned,
    each with its most used recovery, in the shape :meth:`CCGR.retrieve` returns
    (``structural`` is always 0).

    Examples
    --------
    >>> xg = ExperienceGraph()
    >>> _ = xg.add_episode([{"kind": "action", "node": "n0", "action": "[GRAB] <cup> (7)",
    ...     "e": 1.0, "eps": 0.1, "report": {"type": "Timeout"}, "chosen": "n0>n0:corr/retry",
    ...     "handler": "retry"}, {"kind": "action", "node": "n0", "action": "[GRAB] <cup> (7)"}],
    ...     "drink coffee", True)
    >>> r = FlatRetriever(xg).retrieve({"task": "drink tea", "action": "[GRAB] <cup> (7)",
    ...                                 "objects": ["cup"], "error": "Timeout"}, k=1)[0]
    >>> r["recovery"]["handler"], r["structural"]
    ('retry', 0.0)
    """

    def __init__(self, graph: ExperienceGraph):
        self.graph = graph
        self.docs: list[Counter] = []
        self.postings: dict[str, list[tuple[int, float]]] = defaultdict(list)
        self.df: Counter = Counter()
        self._norms: list[float] | None = None
        self._sync()

    def _sync(self) -> None:
        for ep in range(len(self.docs), len(self.graph.episodes)):
            words = _episode_words(self.graph, ep)
            self.docs.append(words)
            for w, tf in words.items():
                self.postings[w].append((ep, 1.0 + math.log(tf)))
                self.df[w] += 1
            self._norms = None

    def _idf(self, w: str) -> float:
        return math.log((len(self.docs) + 1) / (self.df.get(w, 0) + 1)) + 1.0

    def retrieve(self, context: dict[str, Any], k: int = 3) -> list[dict[str, Any]]:
        self._sync()
        if self._norms is None:
            self._norms = [math.sqrt(sum(((1.0 + math.log(tf)) * self._idf(w)) ** 2
                                         for w, tf in d.items())) or 1.0 for d in self.docs]
        name, objs = parse_script(context.get("action"))
        qw: Counter = Counter(tokens(context.get("task", "")))
        qw.update(o.lower() for o in (context.get("objects") or objs))
        if name:
            qw[name.lower()] += 1
        if context.get("error"):
            qw[str(context["error"]).lower()] += 1
        qv = {w: (1.0 + math.log(tf)) * self._idf(w) for w, tf in qw.items()}
        qn = math.sqrt(sum(v * v for v in qv.values())) or 1.0
        acc: dict[int, float] = defaultdict(float)
        for w, v in qv.items():
            idf = self._idf(w)
            for ep, tfw in self.postings.get(w, ()):
                acc[ep] += v * tfw * idf
        ranked = sorted(((s / (qn * self._norms[ep]), ep) for ep, s in acc.items()
                         if self.graph.episode_cases[ep]), key=lambda t: (-t[0], -t[1]))
        return [self._result(ep, s, qw) for s, ep in ranked[:k]]

    def _result(self, ep: int, sim: float, qw: Counter) -> dict[str, Any]:
        xg = self.graph
        cases = [xg.cases[i] for i in xg.episode_cases[ep] if xg.cases[i].kind is not None]
        if not cases:
            cases_all = [xg.cases[i] for i in xg.episode_cases[ep]]
            return self._shape(ep, sim, qw, cases_all, None, [])
        counts = Counter(c.group for c in cases)
        group = max(counts, key=lambda g: (counts[g], -next(i for i, c in enumerate(cases)
                                                            if c.group == g)))
        return self._shape(ep, sim, qw, cases, group, [c for c in cases if c.group == group])

    def _shape(self, ep, sim, qw, cases, group, members) -> dict[str, Any]:
        xg = self.graph
        shared = sorted(w for w in qw if w in self.docs[ep])
        nodes: list[dict[str, Any]] = [{"id": f"ep{ep}", **jsonable(xg.g.nodes[f"ep{ep}"])}]
        edges: list[dict[str, Any]] = []
        for c in members:
            cn, ce = xg.case_subgraph(c)
            nodes += [n for n in cn if n["type"] in (OUTCOME, RECOVERY)]
            edges += [e for e in ce if e["type"] == FLR]
        n = len(members)
        kind, handler = group if group else (None, None)
        rate = sum(c.worked for c in members) / n if n else 0.0
        steps = sum(c.steps for c in members) / n if n else 0.0
        modes = Counter((c.error, c.action) for c in cases)
        cand = Counter((c.next_action, c.next_objects) for c in members if c.next_action)
        task = xg.episodes[ep]["task"]
        return {
            "score": round(sim, 6), "semantic": round(sim, 6), "structural": 0.0,
            "reason": f"episode {task!r} shares the words {', '.join(shared) or '-'} "
                      f"(cosine {sim:.2f}); its most used recovery {kind}/{handler} worked in "
                      f"{sum(c.worked for c in members)} of {n}",
            "case": members[0].outcome if members else None, "task": task,
            "nodes": nodes, "edges": edges,
            "recovery": {"kind": kind, "handler": handler, "success_rate": round(rate, 6),
                         "n": n, "mean_steps": round(steps, 6)},
            "failure_modes": [{"error": e, "action": a, "stage": "before", "n": cnt}
                              for (e, a), cnt in modes.most_common()],
            "candidate_actions": [{"action": a, "objects": list(o), "n": cnt, "success_rate": None}
                                  for (a, o), cnt in cand.most_common()],
        }
