"""The exception hierarchy: every error the autopilot raises on purpose is one of these."""


class AutopilotError(Exception):
    """Base of every error this project raises deliberately."""


class ConfigError(AutopilotError):
    """A configuration file is unreadable or invalid; names the file, the key and the reason."""

    def __init__(self, file: str, key: str, reason: str, line: int | None = None) -> None:
        self.file = file
        self.key = key
        self.reason = reason
        self.line = line
        where = f"{file}:{line}" if line is not None else file
        super().__init__(f"{where}: {key or '<top level>'}: {reason}")


class ModelError(AutopilotError):
    """A model or controller was built with inconsistent shapes or out-of-range values."""


class SolverError(AutopilotError):
    """The QP solver could not be set up."""


class LinkError(AutopilotError):
    """A MAVLink link could not be opened or is misconfigured."""


class MissionError(AutopilotError):
    """A mission file or mission item is invalid."""
