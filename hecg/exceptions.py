"""One exception hierarchy for hecg.

Every error a user can cause (bad option, unknown task, malformed plan file, broken session)
derives from :class:`HECGError`. The CLI turns any of them into a one-line message and a
non-zero exit status; anything else is a bug.
"""


class HECGError(Exception):
    """Base class of every error hecg raises on purpose."""

    exit_code = 2


class ConfigError(HECGError):
    """A bad option or configuration value."""


class UnknownTaskError(HECGError):
    """A task id that the environment's dataset does not have."""


class PlanError(HECGError):
    """A plan file or plan graph that cannot be used."""


class PlanValidationError(PlanError):
    """A plan graph with structural problems; ``problems`` lists every one of them."""

    def __init__(self, problems):
        self.problems = list(problems)
        super().__init__("invalid plan graph: " + "; ".join(self.problems))


class SessionError(HECGError):
    """A session file that cannot be read, or a replay that diverged."""


class SessionCorruptError(SessionError):
    """A session file whose content is damaged (not only a torn last line)."""


class AnnotationError(HECGError):
    """An annotation that cannot be recorded, or an annotation file that cannot be read."""


class AnnotationCorruptError(AnnotationError):
    """An annotation file whose content is damaged (not only a torn last line)."""


class CampaignError(HECGError):
    """A rating campaign, an item or a ratings file that cannot be made or read."""


class ReplayMismatchError(SessionError):
    """Replay re-executed a step and reached another world state than the log records."""

    def __init__(self, step, expected, got, what="state hash"):
        self.step, self.expected, self.got = step, expected, got
        super().__init__(f"{what} mismatch at step {step}: log {expected}, replay {got}")


class ExecutorStateError(HECGError):
    """An executor call that its current state does not allow (e.g. step while awaiting a human)."""


class EnvSetupError(HECGError):
    """The environment could not be set up (missing dataset, bad scene)."""


class LLMError(HECGError):
    """A language model could not be used: no server, model missing, timeout, server error."""


class LLMUnavailableError(LLMError):
    """No server answers at the configured address (or the embedded model is not installed)."""


class LLMModelMissingError(LLMError):
    """The server answers but does not have the model (Ollama: not pulled)."""


class LLMTimeoutError(LLMError):
    """The model did not answer within the timeout."""
