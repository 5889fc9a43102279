"""Exception types.

Every exception armsync raises on purpose derives from :class:`ArmsyncError` and from the
builtin that fits it, so callers may catch either.
"""


class ArmsyncError(Exception):
    """Base class of all armsync errors."""


class ScenarioError(ArmsyncError, ValueError):
    """A scenario (TOML file or dict) is invalid. The message starts with the field path."""


class GraphError(ArmsyncError, ValueError):
    """A communication graph is malformed (bad edge, negative weight, wrong shape...)."""


class ScheduleError(ArmsyncError, ValueError):
    """A work/rest schedule is malformed (overlapping or unsorted intervals, bad bounds...)."""


class ExpressionError(ArmsyncError, ValueError):
    """A desired-trajectory expression uses something outside the whitelist or is malformed."""


class RobotError(ArmsyncError, ValueError):
    """Robot parameters are invalid (non-positive length or mass, wrong shapes...)."""


class SimulationError(ArmsyncError, RuntimeError):
    """A simulation could not be set up or run. Runtime failures (singular Jacobian,
    divergence) are reported in ``Result.status`` instead of raised."""


class DesignError(ArmsyncError, ValueError):
    """Bad input to a design computation (bounds, Theorem 4.1 check, synthesis)."""
