"""One set of input checks. Every check names the field, shows the value and says what was
expected, and raises the error class its caller passes (``ScenarioError`` in the scenario
loader, ``RobotError`` in a robot model, ...), so a message reads the same wherever it comes
from: "robots.arm.link_masses[2] = -1.0: expected a finite number > 0"."""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence

import numpy as np

__all__ = ["is_integral", "is_real", "no_unknown", "real", "required", "shown", "vector"]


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


def no_unknown(table: Mapping, field: str, allowed, *, error: type[Exception] = ValueError):
    """Refuse keys of ``table`` outside ``allowed`` (the first, alphabetically)."""
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise error(f"{field}.{unknown[0]}: unknown field; allowed: "
                    f"{', '.join(sorted(allowed))}")


def required(table: Mapping, keys, field: str, *, error: type[Exception] = ValueError):
    """Refuse a ``table`` that lacks one of ``keys`` (the first missing, in order)."""
    for key in keys:
        if key not in table:
            raise error(f"{field}.{key}: missing; it is required")
