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

__all__ = ["FAILED", "MAX_INSTANTS", "MAX_JOINT_VALUE", "MAX_NESTING", "MAX_TIME",
           "TIME_SPACINGS", "Problems", "bounded_count", "check_nesting", "is_integral",
           "is_real", "nesting_depth", "no_unknown", "raise_listing", "range_length", "real",
           "required", "shown", "time_resolution", "time_value", "unknown_keys", "vector"]

# How close a misspelt key must be to an allowed one for "did you mean" (difflib's ratio:
# 0.6 is its default; "lamda" -> "lambda" scores 0.91, "colour" -> "solver" 0.5).
SUGGESTION_CUTOFF = 0.6
# Times are float64: near |t| = T adjacent doubles are numpy.spacing(T) apart (2.2e-16 T),
# and the solver's root finder brackets an event instant to rtol = 1e-10 of |t| (optimistix
# Bisection, engine/solve.py), 1e-10 / 2.2e-16 = 4.5e5 spacings. A time value (a period, an
# interval, a delay) shorter than that bracket cannot tell its two ends apart: it must span
# TIME_SPACINGS = 2**20 (1.05e6) spacings, the power of two above 4.5e5. (Measured on
# [1e6, 1e6 + 2e-3] s, spacing 1.16e-10 s: a sampling period of 1e-7 s, 862 spacings, took
# 4 samples and then none, its next instant at or before the one just located; 2e-7 s kept
# time.)
TIME_SPACINGS = 2**20
# The most instants one time value may imply on the horizon (periodic sends, control
# samples, impulses). Each instant restarts the solve, about 1 ms on this project's runs
# (net-lossy: 1.1e4 instants in 9.5 s), and takes at least one step: 1e7 instants are hours
# of solving and five times the default step budget (solver.max_steps = 2e6), and stay far
# below the int32 counters of events and message numbers (2**31 = 2.1e9).
MAX_INSTANTS = 10**7


# The deepest nesting of tables and arrays a scenario may have (the file itself is 1). The
# deepest a valid one needs is 5 (control.model.NAME.link_lengths, control.leader.drop's
# entries); Python's recursion limit (1000) ends a traversal of a value nested ~1000 deep in a
# RecursionError (a TOML array nested 5,000 deep gave a traceback).
MAX_NESTING = 32


def nesting_depth(value, *, limit: int = MAX_NESTING) -> int:
    """How deep dicts and lists nest in ``value`` (a number or string: 0, ``[1]``: 1),
    counted without recursion and stopping once past ``limit`` (then ``limit + 1``)."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, Mapping):
            children = item.values()
        elif isinstance(item, list | tuple):
            children = item
        else:
            continue
        deepest = max(deepest, depth + 1)
        if deepest > limit:
            return limit + 1
        stack.extend((child, depth + 1) for child in children)
    return deepest


def check_nesting(value, field: str, *, error: type[Exception] = ValueError):
    """Refuse a ``value`` (a scenario's table) whose tables and arrays nest more than
    ``MAX_NESTING`` levels (:func:`nesting_depth`)."""
    if nesting_depth(value) > MAX_NESTING:
        raise error(f"{field}: tables and arrays nested more than {MAX_NESTING} levels deep; "
                    "expected a scenario (its deepest keys, such as "
                    "control.model.NAME.link_lengths, nest 5 levels)")


# The horizon's times are at most MAX_TIME [s] from 0 (about 32 years): there float64 times
# are 1.2e-7 s apart, and the shortest time value a horizon resolves (TIME_SPACINGS
# spacings, time_resolution) is already 0.125 s; t1 = 1e300 made every period, interval and
# observer gain of the file fail, each in its own words, rather than the horizon.
MAX_TIME = 1e9
# The largest |q0| of a joint [rad or m]: the size of solver.desired_limit (1e6), far beyond
# any arm's reach or angle (a revolute angle of 1e6 rad is known to 2.2e-10 rad in float64;
# q0 = 1e308 was accepted and the arm's sin(q) meant nothing).
MAX_JOINT_VALUE = 1e6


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


def time_resolution(t_span=None, floor: float = 0.0) -> float:
    """The shortest time value [s] the horizon ``t_span`` = (t0, t1) resolves: the larger of
    ``floor`` (the caller's tolerance for one instant: instants closer than it are one) and
    ``TIME_SPACINGS`` float64 spacings at max(|t0|, |t1|). ``t_span`` None: ``floor``."""
    if t_span is None:
        return float(floor)
    top = max(abs(float(t_span[0])), abs(float(t_span[1])))
    return max(float(floor), TIME_SPACINGS * float(np.spacing(top)))


def time_value(value, field: str, *, t_span=None, floor: float = 0.0,
               error: type[Exception] = ValueError, zero: bool = False, instants: str = "",
               interval: float | None = None, hint: str = "") -> float:
    """``value`` (a time [s]: a period, an interval, a delay) as a float, checked: a finite
    number > 0 (>= 0 with ``zero``, 0 then meaning none) and not below
    :func:`time_resolution` of ``t_span`` and ``floor``. With ``instants`` (what one instant
    is, e.g. "control samples"), the number of instants it implies on the horizon,
    (t1 - t0) / ``interval`` (``value`` unless given), is at most ``MAX_INSTANTS``; ``hint``
    says what to do instead (default: a longer value or a shorter horizon)."""
    value = real(value, field, error=error, **({"ge": 0} if zero else {"gt": 0}))
    if zero and value == 0:
        return value
    least = time_resolution(t_span, floor)
    if value < least:
        either = "0 or " if zero else ""
        if t_span is None:
            why = f"instants closer than {floor:g} s are one event"
        else:
            t0, t1 = (float(t) for t in t_span)
            top = max(abs(t0), abs(t1))
            why = (f"the time resolution of the horizon [{t0:g}, {t1:g}] s: instants closer "
                   f"than {floor:g} s are one event, and {TIME_SPACINGS:,} float64 spacings "
                   f"at |t| = {top:g} s are {TIME_SPACINGS * float(np.spacing(top)):.3g} s")
        raise error(f"{field} = {value!r} s: shorter than {least:.3g} s, {why}; expected "
                    f"{either}>= {least:.3g} s")
    if instants and t_span is not None:
        t0, t1 = (float(t) for t in t_span)
        count = (t1 - t0) / (value if interval is None else interval)
        bounded_count(count, f"{field} = {value:g} s", limit=MAX_INSTANTS, error=error,
                      what=f"{instants} on the horizon [{t0:g}, {t1:g}] s",
                      hint=hint or "use a longer one or a shorter horizon")
    return value
