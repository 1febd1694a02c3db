"""What the bench records of one episode (:class:`EpisodeResult`), the input of every metric
of :mod:`hecg.research.metrics`.

Examples
--------
>>> r = EpisodeResult("27_2", "full", 1, 0.15, {"ratio": 1.0, "success": True}, "DONE")
>>> r.goal_success, EpisodeResult.from_json(r.to_json()) == r
(True, True)
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from enum import Enum
from typing import Any


def label(x: Any) -> str:
    """An enum's value, or ``str(x)``: how error types and categories are written."""
    return str(x.value) if isinstance(x, Enum) else str(x)


@dataclass
class EpisodeResult:
    """What the bench records of one episode.

    Attributes
    ----------
    task_id, variant, seed, fault_rate : which run this was.
    goal : ``GoalReport.to_json()`` of the final state (``node_total``, ``node_met``,
        ``edge_total``, ``edge_met``, ``action_total``, ``action_met``, ``unmet``, ``ratio``,
        ``success``).
    state : the executor's final state, one of ``DONE, FAILED, AWAITING_HUMAN, RUNNING``.
    steps : the episode's steps: every event the executor logged (an action, a replan, an
        escalation, a human's answer, an override), as many as its session's step records
        (numbered ``#0``...; see ``docs/steps.md``).
    executed : scripts of every action attempted in the environment, in order.
    succeeded : those of ``executed`` that ran with no error, in order.
    gold : the reference program's action scripts.
    failures : steps whose error exceeded the node's threshold.
    errors_by_type : EMC-classified error type -> count.
    errors_by_category : ``grounding / precondition / affordance / execution`` -> count.
    corrections : correction level ``"L1"`` .. ``"L4"`` -> count.
    replans, escalations : L3 replans and L4 human escalations.
    recovery_steps : steps spent between a failure and getting back onto a main edge (a
        human's answer, which takes no decision, not counted).
    llm_calls : LLM requests made during the episode (the initial plan's included).
    llm_tokens, llm_s : tokens in and out, and seconds, of those requests (an answer
        from the cache counts what it cost when the model gave it).
    llm_cached : those of ``llm_calls`` the answer cache answered (the rest the model did).
    phi_missing : decisions scored from a recorded-Phi file that holds no rating for their
        context (Phi = 0 there).
    emc_pairs : ``(true type, EMC-predicted type)``, one per step the error matrix judged: a
        failed action step under an injected fault (its type) or a false alarm (truth
        ``"None"``); see :func:`hecg.episodes.episode.emc_truth`.
    wall_s : wall-clock seconds.
    unrecoverable : the episode ended with an unrecoverable failure.
    exec_success : the plan ran to its terminal node.
    session : path of the episode's session file, if one was written.
    transitions : chosen edge kinds (``main, opt, corr, fb``) over the episode's decisions.
    plan_source : ``gold`` or the recorded plans' model name.
    end_reason : why it ended: ``goals_met``, ``plan_done`` (the plan ran out, goals not
        met), ``budget`` (robot time spent), ``irreversible`` (a consequence that cannot be
        undone), ``unrecoverable`` (no admissible edge left), ``aborted`` (by a human),
        ``max_steps`` (the decision budget), ``awaiting_human`` (stopped at an escalation).
    emc_confidence : the confidence the EMC report stated for its predicted type, one per
        ``emc_pairs`` entry: the belief's probability through the likelihood table's
        calibration map where it has one (:mod:`hecg.core.calibration`), 1.0 where it gives
        no belief.
    emc_posterior : the belief's (uncalibrated) probability of the predicted type, one per
        ``emc_pairs`` entry (1.0 where it gives no belief); empty in results written before
        it existed.
    world : the world profile's name (``ideal`` unless ``--world`` said otherwise).
    robot_time : robot seconds the episode took (0 in a world without durations).
    method_error : the error the recovery method raised (the episode ended ``FAILED``,
        ``end_reason`` ``method_error``); ``None`` when it raised none.
    retries : retries of a node that failed under a fault, along its own retry edge:
        ``{"lasting": [tries, successes], "transient": [tries, successes]}``.
    emc_undetected : action steps where an injected fault acted but the step did not fail
        (unseen at its step, so never judged by the error matrix).
    """

    task_id: str
    variant: str
    seed: int
    fault_rate: float
    goal: dict[str, Any]
    state: str
    steps: int = 0
    executed: list[str] = field(default_factory=list)
    succeeded: list[str] = field(default_factory=list)
    gold: list[str] = field(default_factory=list)
    failures: int = 0
    errors_by_type: dict[str, int] = field(default_factory=dict)
    errors_by_category: dict[str, int] = field(default_factory=dict)
    corrections: dict[str, int] = field(default_factory=dict)
    replans: int = 0
    escalations: int = 0
    recovery_steps: int = 0
    llm_calls: int = 0
    llm_tokens: int = 0
    llm_s: float = 0.0
    llm_cached: int = 0
    phi_missing: int = 0
    emc_pairs: list[tuple[str, str]] = field(default_factory=list)
    wall_s: float = 0.0
    unrecoverable: bool = False
    exec_success: bool = False
    session: str | None = None
    transitions: dict[str, int] = field(default_factory=dict)
    plan_source: str = "gold"
    end_reason: str = ""
    emc_confidence: list[float] = field(default_factory=list)
    emc_posterior: list[float] = field(default_factory=list)
    world: str = "ideal"
    robot_time: float = 0.0
    retries: dict[str, list[int]] = field(default_factory=dict)
    emc_undetected: int = 0
    method_error: str | None = None

    # -- derived ------------------------------------------------------------------------------
    @property
    def goal_total(self) -> int:
        return sum(int(self.goal.get(k, 0)) for k in ("node_total", "edge_total", "action_total"))

    @property
    def goal_met(self) -> int:
        return sum(int(self.goal.get(k, 0)) for k in ("node_met", "edge_met", "action_met"))

    @property
    def goal_ratio(self) -> float:
        """``goal["ratio"]``, or met / total (1.0 with no goals) when it is absent."""
        if "ratio" in self.goal:
            return float(self.goal["ratio"])
        return 1.0 if self.goal_total == 0 else self.goal_met / self.goal_total

    @property
    def goal_success(self) -> bool:
        if "success" in self.goal:
            return bool(self.goal["success"])
        return self.goal_met == self.goal_total

    @property
    def had_failure(self) -> bool:
        return self.failures > 0

    # -- json ---------------------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["emc_pairs"] = [[label(t), label(p)] for t, p in self.emc_pairs]
        if d["method_error"] is None:
            del d["method_error"]       # (the rows of a method that did not raise stay as they were)
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> EpisodeResult:
        """Build from :meth:`to_json` output; unknown keys are ignored, missing optional
        fields take their defaults. Raises ``ValueError`` for a missing required field."""
        known = {f.name for f in fields(cls)}
        kw = {k: v for k, v in d.items() if k in known}
        missing = [k for k in ("task_id", "variant", "seed", "fault_rate", "goal", "state")
                   if k not in kw]
        if missing:
            raise ValueError(f"episode result without {', '.join(missing)}")
        kw["emc_pairs"] = [(label(t), label(p)) for t, p in kw.get("emc_pairs", [])]
        for k in ("executed", "succeeded", "gold"):
            if k in kw:
                kw[k] = [str(a) for a in kw[k]]
        return cls(**kw)
