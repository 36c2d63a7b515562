"""The one exception type for mistakes a user can fix (a bad file, field or value).

The command line prints its message, without a traceback, and exits with status 2. Anything
else that escapes is a bug and keeps its traceback.
"""

from __future__ import annotations


class UserError(Exception):
    """A mistake in the user's input: the message names the file, field or value and what was
    expected."""


class ConfigError(UserError):
    """A configuration file that does not validate."""

    def __init__(self, source: str, field: str, problem: str):
        self.source = source
        self.field = field
        self.problem = problem
        where = field if field.startswith(("line ", "(")) else f"field '{field}'"
        super().__init__(f"{source}: {where}: {problem}")
