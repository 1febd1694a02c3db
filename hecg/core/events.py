"""What one executor step produces: the :class:`StepEvent`, and the human's answers."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Protocol, runtime_checkable

from hecg.core.emc import ErrorReport
from hecg.core.policy import EdgeScore
from hecg.exceptions import ConfigError
from hecg.io.jsonvalues import decode_float
from hecg.vocab import AnswerKind, Status, StepKind

RUNNING, AWAITING_HUMAN, DONE, FAILED = (Status.RUNNING, Status.AWAITING_HUMAN, Status.DONE,
                                         Status.FAILED)
HUMAN_ANSWERS = tuple(AnswerKind)


@dataclass
class LLMExchange:
    """One call to a language model: enough to replay it without the model."""

    purpose: str
    prompt: Any
    response: Any
    model: str = ""
    latency_s: float = 0.0
    tokens_in: int = 0
    tokens_out: int = 0
    source: str = "model"   # who answered: the model, or the answer cache ("cache")
    context: Any = None     # what the caller keys the answer by (Phi: its decision context)

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        if d["context"] is None:
            del d["context"]
        return d


@dataclass
class HumanAnswer:
    """An answer to an L4 escalation.

    ``kind``: ``retry`` (after the human fixed the situation), ``skip`` the node, take an
    ``alternative`` edge (``edge`` = its key), ``replan`` (``hint`` goes to the replanner),
    ``abort``.
    """

    kind: str
    edge: str | None = None
    hint: str | None = None
    by: str = "human"

    def __post_init__(self):
        if self.kind not in HUMAN_ANSWERS:
            raise ConfigError(f"unknown answer {self.kind!r}; choose from {', '.join(HUMAN_ANSWERS)}")
        if self.kind == AnswerKind.ALTERNATIVE and not self.edge:
            raise ConfigError("an 'alternative' answer needs the edge to take")

    def to_json(self) -> dict[str, Any]:
        return {k: v for k, v in asdict(self).items() if v is not None}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> HumanAnswer:
        return cls(**d)


@dataclass
class Escalation:
    """Why the executor asks a human: the failed node, its EMC report and history."""

    node: str
    action: str | None
    report: ErrorReport
    reason: str
    history: list[dict[str, Any]]
    options: list[str]

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["report"] = self.report.to_json()
        return d


@dataclass
class StepEvent:
    """Everything about one decision of the executor.

    ``kind`` is ``action`` (a node's action was executed and an edge chosen), ``replan``
    (L3: a new plan was spliced in), ``escalate`` (L4: waiting for a human), ``human``
    (the answer to an escalation), ``override`` (a human chose another edge) or ``assert``
    (an assertion-style method found a precondition failing before the action: its
    recovery actions were put in front of it). ``rule`` is the recovery method's rule that
    chose the edge; ``explanation`` a method's explanation of a failure.

    ``observation`` is the step's observation as JSON. The executor hands over the
    :class:`~hecg.core.environment.Observation` itself (anything with a ``to_json``); it is
    written out when first read, so a step nobody looks at (a batch run without sessions)
    never makes it. Copied or pickled, an event carries the JSON.

    Examples
    --------
    >>> from hecg.core.environment import Action, Observation
    >>> ev = StepEvent(0, "action", "n0", observation=Observation(Action("STANDUP", ())))
    >>> ev.observation["status"], ev.observation["diff"]
    ('ok', {'added': [], 'removed': []})
    """

    index: int
    kind: str
    node: str
    action: str | None = None
    observation: dict[str, Any] | None = None
    e: float = 0.0
    eps: float = 0.0
    eps_max: float = 0.0
    report: ErrorReport = field(default_factory=ErrorReport)
    scores: list[EdgeScore] = field(default_factory=list)
    chosen: str | None = None
    chosen_by: str = "policy"
    correction: str | None = None      # level of the correction applied: L1..L4
    handler: str | None = None
    retrieved: list[dict[str, Any]] = field(default_factory=list)
    llm_calls: list[LLMExchange] = field(default_factory=list)
    injected: str | None = None        # ground truth of an injected fault (scoring only)
    answer: HumanAnswer | None = None
    escalation: Escalation | None = None
    new_nodes: list[str] = field(default_factory=list)
    new_plan: list[str] = field(default_factory=list)
    state: str = RUNNING
    next_node: str | None = None
    state_hash: str | None = None
    goal: dict[str, Any] | None = None
    note: str = ""
    wall_s: float = 0.0
    rule: str = ""                     # the recovery method's rule that chose the edge
    explanation: dict[str, Any] | None = None  # the method's explanation of a failure

    @property
    def failed(self) -> bool:
        return self.kind == StepKind.ACTION and self.e > self.eps

    def __getstate__(self) -> dict[str, Any]:
        self.observation        # noqa: B018 (written out before the event is copied)
        return self.__dict__

    def to_json(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["report"] = self.report.to_json()
        d["scores"] = [s.to_json() for s in self.scores]
        d["llm_calls"] = [c.to_json() for c in self.llm_calls]
        d["answer"] = self.answer.to_json() if self.answer else None
        d["escalation"] = self.escalation.to_json() if self.escalation else None
        if not self.rule:
            del d["rule"]
        if self.explanation is None:
            del d["explanation"]
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> StepEvent:
        d = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        d["report"] = ErrorReport.from_json(d.get("report") or {})
        d["scores"] = [EdgeScore.from_json(_floats(s)) for s in d.get("scores", [])]
        d["llm_calls"] = [LLMExchange(**c) for c in d.get("llm_calls", [])]
        if d.get("answer"):
            d["answer"] = HumanAnswer.from_json(d["answer"])
        if d.get("escalation"):
            esc = dict(d["escalation"])
            esc["report"] = ErrorReport.from_json(esc["report"])
            d["escalation"] = Escalation(**esc)
        for k in ("e", "eps", "eps_max"):
            d[k] = _float(d.get(k, 0.0))
        return cls(**d)


def _observation(self: StepEvent) -> dict[str, Any] | None:
    value = self.__dict__["_observation"]
    if value is not None and not isinstance(value, dict):
        value = self.__dict__["_observation"] = value.to_json()
    return value


def _set_observation(self: StepEvent, value: Any) -> None:
    self.__dict__["_observation"] = value


# a field of the dataclass (its default and place in ``__init__``) read through a property
StepEvent.observation = property(_observation, _set_observation,  # type: ignore[assignment]
                                 doc="The step's observation as JSON (``None``: none).")


@runtime_checkable
class Observer(Protocol):
    """What the executor calls after every step (its ``observers``)."""

    def on_step(self, event: StepEvent, executor: Any = None) -> None:
        """Called with each step's event, once the step is complete."""


@runtime_checkable
class HashingObserver(Protocol):
    """An observer that needs every step's world-state hash (a session recorder): with
    ``wants_hashes`` true, the executor hashes the world after each step."""

    wants_hashes: bool


def _float(x):
    return decode_float(x) if isinstance(x, str) else x


def _floats(d: dict[str, Any]) -> dict[str, Any]:
    return {k: _float(v) if k in ("Q", "C", "R", "Phi", "logit", "p") else v for k, v in d.items()}
