"""Causal-Context Graph Retrieval (paper section 3.2): experience as a graph, recovered by
subgraph matching at failure decision points.

The **model** is an :class:`ExperienceGraph`, a networkx ``MultiDiGraph`` of typed nodes

=============  ==========================================================================
node type      what it holds
=============  ==========================================================================
``task``       one episode: its task name, whether it reached the goal, its length
``state``      the situation of one decision: action name, object classes, the preceding
               action and the outcome before it, the error observed, the attempt count
``action``     the action executed (name, object classes, script, plan node)
``outcome``    success or failure, with the EMC type, level and suggested handler
``recovery``   the edge taken after a failure (kind + handler), whether it worked, what it
               cost in steps
=============  ==========================================================================

joined by typed edges: ``causes`` (action -> outcome), ``enables`` (state -> action, and a
successful outcome -> the next action), ``failure_leads_to_recovery`` (failure outcome ->
recovery -> the outcome after it) and ``next`` (task -> first state, state -> next state).
Every failure outcome is a *case*: the failure with its context and its recovery chain.

The **index** (:class:`CaseIndex`) is separate from the model: inverted lists from keys
(action name, object class, EMC type, task-name token, preceding action, the transition
pattern ``(prev_action, action, error)``, the preceding outcome, the attempt count) to
cases, grown incrementally as episodes are added.

:class:`CCGR` scores cases against a failure context: a *semantic* match (task tokens,
objects, action) plus a *structural* match (same error type, same preceding action, same
transition pattern, same preceding outcome, same attempt), and aggregates the best cases
per recovery handler, so that the policy gets statistics (success rate, evidence, steps)
rather than one anecdote. :class:`FlatRetriever` is the bag-of-words baseline over whole
episodes; :func:`brute_force_retrieve` is CCGR's scoring over every case without the index.
:class:`ExperienceValue` and :class:`ExperienceRisk` turn retrieved statistics into the
policy's ``Q`` and ``R``.

Examples
--------
>>> from hecg.episodes.episode import EpisodeConfig, start_episode
>>> ep = start_episode(EpisodeConfig("27_2", "full", 1, faults={"timeout": 0.4}), record=False)
>>> _ = ep.run()
>>> xg = ExperienceGraph()
>>> xg.add_episode(ep.executor.events, "27_2 Wash clothes", success=True)
0
>>> len(xg.cases), sorted(xg.node_types())
(4, ['action', 'outcome', 'recovery', 'state', 'task'])
>>> hit = CCGR(xg).retrieve({"task": "Wash clothes", "action": "[FIND] <washing_machine> (1)",
...                          "objects": ["washing_machine"], "error": "Timeout"}, k=1)[0]
>>> hit["recovery"]["handler"], hit["recovery"]["n"], hit["recovery"]["success_rate"]
('retry', 3, 0.333333)
>>> hit["reason"].split(";")[0]
'same error Timeout'
"""

from __future__ import annotations

import os

from hecg.ccgr.flat import FlatRetriever
from hecg.ccgr.hooks import ExperienceRisk, ExperienceValue, handler_evidence, handler_steps
from hecg.ccgr.index import CaseIndex, case_keys
from hecg.ccgr.model import Case, ExperienceGraph, attempt_bucket, jsonable, parse_script, tokens
from hecg.ccgr.schema import (
    ACTION,
    CAUSES,
    EDGE_TYPES,
    ENABLES,
    FLR,
    FORMAT,
    MAX_EPISODE_STEPS,
    MAX_INT,
    NEXT,
    NO_ERROR,
    NODE_TYPES,
    OUTCOME,
    RECOVERY,
    START,
    STATE,
    TASK,
    VERSION,
)
from hecg.ccgr.scoring import (
    BAND,
    EVIDENCE_PRIOR,
    POOL,
    STEP_DISCOUNT,
    UNIT,
    W_ACT,
    W_ATTEMPT,
    W_ERR,
    W_OBJ,
    W_PATTERN,
    W_PREV,
    W_PREV_ERR,
    W_TASK,
    PrevTracker,
    Query,
    score,
    score_parts,
)
from hecg.ccgr.search import CCGR, brute_force_retrieve
from hecg.ccgr.store import ExperienceStore, is_store, open_experience, updating
from hecg.exceptions import ConfigError


def make_retriever(kind: str, experience: str | os.PathLike[str] | None
                   ) -> tuple[CCGR | FlatRetriever | None,
                              ExperienceGraph | ExperienceStore | None]:
    """The retriever of ``--retrieval ccgr|flat|none`` over ``--experience PATH``.

    A missing experience file starts an empty graph (to be filled and saved); a corrupt one
    is a :class:`~hecg.exceptions.ConfigError`. A store (``.sqlite``/``.db``) is opened for
    reading (:func:`~hecg.ccgr.store.open_experience`); the flat baseline reads every
    episode, so it gets the store as an in-memory graph.

    >>> make_retriever("none", None)
    (None, None)
    """
    if kind == "none":
        return None, None
    if kind not in ("ccgr", "flat"):
        raise ConfigError(f"unknown retrieval {kind!r}; choose from none, ccgr, flat")
    xg = open_experience(experience)
    if kind == "flat" and isinstance(xg, ExperienceStore):
        xg = xg.to_graph()
    return (CCGR(xg) if kind == "ccgr" else FlatRetriever(xg)), xg


__all__ = ["ExperienceGraph", "ExperienceStore", "open_experience", "updating", "is_store", "CaseIndex", "Case", "Query", "CCGR", "FlatRetriever",
           "brute_force_retrieve", "ExperienceValue", "ExperienceRisk", "handler_evidence",
           "handler_steps", "make_retriever", "tokens", "parse_script", "attempt_bucket",
           "jsonable", "case_keys", "score", "score_parts", "PrevTracker",
           "NODE_TYPES", "EDGE_TYPES", "TASK", "STATE", "ACTION", "OUTCOME", "RECOVERY",
           "CAUSES", "ENABLES", "FLR", "NEXT", "START", "NO_ERROR", "FORMAT", "VERSION",
           "MAX_INT", "MAX_EPISODE_STEPS", "UNIT", "POOL", "BAND", "EVIDENCE_PRIOR",
           "STEP_DISCOUNT", "W_TASK", "W_OBJ", "W_ACT", "W_ERR", "W_PREV", "W_PATTERN",
           "W_PREV_ERR", "W_ATTEMPT"]
