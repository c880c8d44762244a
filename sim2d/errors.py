"""Errors of sim2d: bad world files and bad configuration.

Every message is one line per problem, `file:line:col: what is wrong`, so a command line tool
can print it as it is (never a traceback).
"""


class Sim2dError(Exception):
    """Base class of every error sim2d raises on purpose."""


class WorldError(Sim2dError):
    """A world file (YAML or .map) that cannot be loaded; the message names file, line and problem."""

    def __init__(self, message: str, problems: list[str] | None = None):
        self.problems = problems or [message]
        super().__init__(message)


class ConfigError(Sim2dError):
    """A simulator or robot parameter out of range or of the wrong type."""
