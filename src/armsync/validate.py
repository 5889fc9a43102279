"""One set of input checks. Every check names the field, shows the value and says what was
expected, and raises the error class its caller passes (``ScenarioError`` in the scenario
loader, ``RobotError`` in a robot model, ...), so a message reads the same wherever it comes
from: "robots.arm.link_masses[2] = -1.0: expected a finite number > 0"."""

from __future__ import annotations

import difflib
import math
import numbers
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from armsync.errors import ArmsyncError

__all__ = ["FAILED", "Problems", "bounded_count", "is_integral", "is_real", "no_unknown",
           "raise_listing", "range_length", "real", "required", "shown", "unknown_keys",
           "vector"]

# How close a misspelt key must be to an allowed one for "did you mean" (difflib's ratio:
# 0.6 is its default; "lamda" -> "lambda" scores 0.91, "colour" -> "solver" 0.5).
SUGGESTION_CUTOFF = 0.6


def is_real(value) -> bool:
    """A real number that is not a bool (TOML and JSON booleans are not numbers here)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def is_integral(value) -> bool:
    """An integer (agent number, count): an int (not bool), a NumPy integer or an integral
    float."""
    if isinstance(value, bool | np.bool_):
        return False
    if isinstance(value, numbers.Integral):
        return True
    return isinstance(value, numbers.Real) and float(value).is_integer()


def shown(value) -> str:
    """repr of a user value for a message, NumPy scalars and arrays as plain Python values."""
    if isinstance(value, np.ndarray | np.generic):
        value = value.tolist()
    elif isinstance(value, Sequence) and not isinstance(value, str | bytes):
        value = [v.item() if isinstance(v, np.generic) else v for v in value]
    return repr(value)


def real(value, field: str, *, error: type[Exception] = ValueError, gt=None, ge=None,
         le=None, finite: bool = True) -> float:
    """``value`` as a float, checked: a real number, finite unless ``finite=False``,
    > ``gt``, >= ``ge`` and <= ``le`` where given."""
    if not is_real(value) or (finite and not math.isfinite(value)):
        kind = "a finite number" if finite else "a number"
        raise error(f"{field} = {value!r}: expected {kind}")
    if gt is not None and not value > gt:
        raise error(f"{field} = {value!r}: expected a number > {gt:g}")
    if ge is not None and not value >= ge:
        raise error(f"{field} = {value!r}: expected a number >= {ge:g}")
    if le is not None and not value <= le:
        raise error(f"{field} = {value!r}: expected a number <= {le:g}")
    return float(value)


def vector(value, field: str, n: int | None = None, *, error: type[Exception] = ValueError,
           gt=None, ge=None, what: str = "") -> np.ndarray:
    """A non-empty list (or 1-D array) of finite reals as a float array, with ``n`` entries
    where given (``what`` says what one entry is, e.g. "one per link"); each entry > ``gt``
    and >= ``ge`` where given (its position 1-based in the message)."""
    entries = list(value) if isinstance(value, (list, tuple, np.ndarray)) else None
    if entries is None or not entries or np.ndim(value) != 1 \
            or not all(is_real(v) for v in entries):
        raise error(f"{field} = {value!r}: expected a non-empty list of numbers")
    if n is not None and len(entries) != n:
        tail = f" ({what})" if what else ""
        raise error(f"{field} has {len(entries)} entries; expected {n}{tail}")
    for k, v in enumerate(entries):
        real(float(v), f"{field}[{k + 1}]", error=error, gt=gt, ge=ge)
    return np.asarray(entries, dtype=float)


def unknown_keys(table: Mapping, field: str, allowed) -> list[str]:
    """One message per key of ``table`` outside ``allowed`` (alphabetical), each with a
    "did you mean" where an allowed key is close (difflib, ``SUGGESTION_CUTOFF``)."""
    allowed = sorted(str(key) for key in allowed)
    messages = []
    for key in sorted(set(map(str, table)) - set(allowed)):
        close = difflib.get_close_matches(key, allowed, n=1, cutoff=SUGGESTION_CUTOFF)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        messages.append(f"{field}.{key}: unknown field{hint}; allowed: {', '.join(allowed)}")
    return messages


def no_unknown(table: Mapping, field: str, allowed, *, error: type[Exception] = ValueError):
    """Refuse keys of ``table`` outside ``allowed``: one error that lists every unknown key
    (:func:`unknown_keys`)."""
    raise_listing(unknown_keys(table, field, allowed), error=error)


def raise_listing(problems: Sequence[str], *, error: type[Exception] = ValueError,
                  where: str = ""):
    """Raise one ``error`` for ``problems`` if there are any (a single one reads as its own
    message; see :meth:`armsync.errors.ArmsyncError.listing`)."""
    if not problems:
        return
    if issubclass(error, ArmsyncError):
        raise error.listing(problems, where=where)
    raise error(problems[0] if len(problems) == 1 else "\n".join(problems))


class Failed:
    """The type of :data:`FAILED`, what :meth:`Problems.attempt` returns for a failed check
    (compare with ``is FAILED``: a check may return None or a falsy value)."""

    def __repr__(self):
        return "FAILED"


FAILED = Failed()


class Problems:
    """Collects the problems of independent checks, so that one error reports them all.

    ``attempt(check, ...)`` returns what the check returns, or :data:`FAILED` after
    recording the messages of the :class:`~armsync.errors.ArmsyncError` it raised (its
    ``errors``); a check that depends on a failed one is skipped by its caller.
    """

    def __init__(self):
        self.messages: list[str] = []

    def add(self, messages: Sequence[str]):
        self.messages.extend(messages)

    def attempt(self, check: Callable, *args, **kwargs):
        try:
            return check(*args, **kwargs)
        except ArmsyncError as exc:
            self.messages.extend(getattr(exc, "errors", None) or [str(exc)])
            return FAILED

    def raise_if_any(self, *, error: type[Exception], where: str = ""):
        raise_listing(self.messages, error=error, where=where)


def required(table: Mapping, keys, field: str, *, error: type[Exception] = ValueError):
    """Refuse a ``table`` that lacks one of ``keys`` (the first missing, in order)."""
    for key in keys:
        if key not in table:
            raise error(f"{field}.{key}: missing; it is required")


def range_length(start: float, stop: float, step: float) -> float:
    """How many values ``numpy.arange(start, stop, step)`` would hold, computed without
    making them: ceil((stop - start) / step), at least 0; ``math.inf`` when that is not
    finite (an infinite bound, a step of 0). Check it (:func:`bounded_count`) before
    allocating: ``range(0, 1e12, 1)`` asks for 7.3 TiB."""
    if step == 0:
        return math.inf
    span = (stop - start) / step
    if not math.isfinite(span):
        return math.inf
    return float(max(0, math.ceil(span)))


def bounded_count(count: float, field: str, *, limit: int,
                  error: type[Exception] = ValueError, what: str = "values",
                  hint: str = "") -> int:
    """``count`` as an int, refused above ``limit`` (or not finite) with a message naming
    ``field``, the count and the limit; ``hint`` (e.g. "use a larger STEP") ends it."""
    if not (math.isfinite(count) and count <= limit):
        shown_count = "infinitely many" if not math.isfinite(count) else f"{count:,.0f}"
        tail = f"; {hint}" if hint else ""
        raise error(f"{field}: {shown_count} {what}; expected at most {limit:,}{tail}")
    return int(count)
