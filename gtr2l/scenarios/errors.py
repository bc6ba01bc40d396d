"""The scenario package's one exception type, below the registry and every backend so all of them can raise it."""

from gtr2l.errors import UserError


class ScenarioError(UserError, ValueError):
    """Bad scenario name or option; the message names the valid choices."""
