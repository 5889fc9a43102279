"""Exception types.

Every exception armsync raises on purpose derives from :class:`ArmsyncError` and from the
builtin that fits it, so callers may catch either.
"""


class ArmsyncError(Exception):
    """Base class of all armsync errors.

    ``errors`` lists the problems the message reports, one string each: a check that
    collects (the scenario loader, a table with several unknown keys) raises one error for
    all of them; any other error holds its own message alone.
    """

    def __init__(self, *args, errors=None):
        super().__init__(*args)
        self.errors = list(errors) if errors else [str(args[0]) if args else ""]

    @classmethod
    def listing(cls, problems, *, where: str = ""):
        """One error of this class for ``problems`` (a non-empty list of messages): a single
        problem reads as its own message; several read as a first line that counts them
        (naming ``where``, e.g. a scenario file) and one problem a line."""
        problems = list(problems)
        if len(problems) == 1:
            return cls(problems[0], errors=problems)
        place = f" in {where}" if where else ""
        lines = "\n".join(f"  {p}" for p in problems)
        return cls(f"{len(problems)} errors{place}:\n{lines}", errors=problems)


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


class FolderError(ArmsyncError, ValueError):
    """An output folder cannot be written as asked: it holds what armsync did not write (it
    would be lost), a file name made from user text would leave it, or it changed while a
    run was computing."""
