"""The exceptions dea-bench raises; every message names what was wrong and its value."""


class DeaBenchError(Exception):
    """Base of every error dea-bench raises on purpose."""


class UsageError(DeaBenchError):
    """A command-line value is wrong (the CLI exits 2 with this one-line message)."""


class ConfigError(DeaBenchError):
    """A protocol, bench or material file is wrong: names the file, field and value."""

    def __init__(self, problems: list[str] | str) -> None:
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        super().__init__("\n".join(self.problems))


class ModelInputError(DeaBenchError, ValueError):
    """A model input is negative, zero, NaN or of the wrong shape."""


class LimitError(DeaBenchError, ValueError):
    """A setpoint is outside the configured limits; nothing was sent."""


class InstrumentError(DeaBenchError):
    """An instrument replied with an error, a garbled reply, or not at all."""


class InstrumentTimeout(InstrumentError):
    """An instrument did not answer in time (after the allowed retries)."""


class RecordLost(DeaBenchError):
    """A run's record file vanished or was replaced while the run wrote it."""


class SafetyAbort(DeaBenchError):
    """The run was stopped by a safety check; `reason` is a short machine-readable name."""

    def __init__(self, reason: str, detail: str = "") -> None:
        self.reason = reason
        self.detail = detail
        super().__init__(f"{reason}: {detail}" if detail else reason)


class ShutdownError(DeaBenchError):
    """One or more instruments could not be made safe at the end of a run."""
