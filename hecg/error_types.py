"""The error types of the paper's Algorithm 1, and the vocabularies beside them.

Kept apart from :mod:`hecg.core.emc` so that fault injection and metrics can name a type without
pulling in the classifier.
"""

from enum import StrEnum


class ErrorType(StrEnum):
    """The ten error types of Algorithm 1 (plus ``NONE``)."""

    NONE = "None"
    ACTION_NAME_MISMATCH = "ActionNameMismatch"
    SCRIPT_PARSING = "ScriptParsingError"
    EXECUTION_RECOVERABLE = "ActionExecutionError.recoverable"
    EXECUTION_UNRECOVERABLE = "ActionExecutionError.unrecoverable"
    SENSOR_FAILURE = "SensorFailure"
    COLLISION = "CollisionDetected"
    TIMEOUT = "Timeout"
    HARDWARE_FAULT = "HardwareFault"
    PERCEPTION_MISMATCH = "PerceptionMismatch"
    POSITIONING = "PositioningError"


class EvalCategory(StrEnum):
    """The paper's evaluation categories of errors (section 4, Error Rate)."""

    GROUNDING = "grounding"
    PRECONDITION = "precondition"
    AFFORDANCE = "affordance"
    EXECUTION = "execution"


class RuntimeClass(StrEnum):
    """EAI's runtime error classes of the evolving-graph simulator."""

    WRONG_TEMPORAL_ORDER = "wrong_temporal_order"
    MISSING_STEP = "missing_step"
    AFFORDANCE = "affordance"
    UNSEEN_OBJECT = "unseen_object"
    ADDITIONAL_STEP = "additional_step"
