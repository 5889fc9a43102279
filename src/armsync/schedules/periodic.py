"""``kind = "periodic"``: a work pattern repeated every period, as in the paper (Section 5)."""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from decimal import Decimal
from typing import ClassVar

import numpy as np

from armsync.errors import ScheduleError
from armsync.schedules.base import (MAX_INTERVALS, Schedule, check_intervals, check_real,
                                    format_interval, register_schedule, table_arguments)

__all__ = ["Periodic", "paper_schedule"]

# Periodic boundaries are computed exactly when every parameter has at most this many decimal
# places (see `Periodic`): 10**15 and the scaled boundaries are then exact in float64.
_MAX_EXACT_DECIMALS = 15
_EXACT_INT_LIMIT = 2**53


def _decimals(x: float) -> int:
    """Decimal places of the shortest repr of x (``1.15`` -> 2, ``2.0`` -> 0)."""
    return max(0, -Decimal(repr(float(x))).as_tuple().exponent)


@dataclasses.dataclass(frozen=True)
class _Pattern:
    """A periodic pattern in units of ``1/scale``: ints when exact, floats otherwise.

    ``steady`` holds the work intervals of every period ``k >= 0`` relative to
    ``offset + k*period`` (an interval wrapping into the next period ends beyond ``period``);
    ``first`` the extra ones of period 0 only.
    """

    exact: bool
    scale: float
    offset: object
    period: object
    steady: tuple
    first: tuple
    always: bool

    @property
    def starts(self) -> np.ndarray:
        return np.array([a for a, _ in self.steady], dtype=np.int64 if self.exact else np.float64)

    @property
    def ends(self) -> np.ndarray:
        return np.array([b for _, b in self.steady], dtype=np.int64 if self.exact else np.float64)

    def values(self, k: np.ndarray, b) -> np.ndarray:
        """Boundaries ``offset + k*period + b`` as float64 for int64 ``k`` and units ``b``."""
        k = np.asarray(k, dtype=np.int64)
        if self.exact:
            k_big = int(np.max(np.abs(k))) if k.size else 0
            if abs(self.offset) + (k_big + 2) * self.period < _EXACT_INT_LIMIT:
                v = self.offset + k * self.period + np.asarray(b, dtype=np.int64)
                return v.astype(np.float64) / self.scale
            # Beyond 2**53 units (t ~ 1e13 s for 2 decimals) fall back to float arithmetic.
            return ((self.offset + k.astype(np.float64) * self.period)
                    + np.asarray(b, dtype=np.float64)) / self.scale
        return (self.offset + k * self.period) + np.asarray(b, dtype=np.float64)


@register_schedule
@dataclasses.dataclass(frozen=True)
class Periodic(Schedule):
    """The pattern ``work`` (``[start, end]`` pairs within ``[0, period]``) repeated every
    ``period`` from ``t = offset``; rest before ``offset``.

    The paper's schedule is ``Periodic(2.2, [[0, 0.6], [1.15, 1.8]])``. A pattern that
    works at both ends of the period (``[0, a]`` and ``[b, period]``) gives merged work
    intervals ``[b, period + a]`` from the second period on.

    Boundaries are ``offset + k*period + a``. Naive float arithmetic drifts
    (``3 * 2.2 = 6.6000000000000005``), which would move switching instants off the values
    a reader expects and make closed-interval tests at the boundary flip. When every
    parameter has at most 15 decimal places (as when written in decimal in a scenario), the
    boundaries are computed in exact integer arithmetic and rounded once, so each is the
    float nearest the exact decimal value (``6.6``, ``3.35``); otherwise float arithmetic.
    """

    period: float
    work: tuple
    offset: float = 0.0
    field: str = dataclasses.field(default="schedule", kw_only=True, repr=False, compare=False)
    kind: ClassVar[str] = "periodic"

    def __post_init__(self):
        f = self.field
        period = check_real(self.period, f"{f}.period")
        if period <= 0:
            raise ScheduleError(f"{f}.period = {period!r}: must be > 0")
        offset = check_real(self.offset, f"{f}.offset")
        work = check_intervals(self.work, f"{f}.work")
        if not work:
            raise ScheduleError(f"{f}.work = []: a periodic pattern needs at least one work interval")
        for k, (a, b) in enumerate(work):
            if a < 0 or b > period:
                raise ScheduleError(
                    f"{f}.work[{k + 1}] = {format_interval(a, b)}: lies outside [0, period] = "
                    f"{format_interval(0.0, period)} (pattern intervals are relative to the "
                    "period start)"
                )
        object.__setattr__(self, "period", period)
        object.__setattr__(self, "offset", offset)
        object.__setattr__(self, "work", work)

    @classmethod
    def from_table(cls, table: Mapping, field: str) -> Periodic:
        """Keys: ``period``, ``work`` (list of ``[a, b]``), optional ``offset``."""
        return cls(**table_arguments(table, field, cls.kind, ("period", "work"), ("offset",)),
                   field=field)

    def parameters(self) -> dict:
        return {"period": self.period, "work": [list(p) for p in self.work], "offset": self.offset}

    @functools.cached_property
    def _pattern(self) -> _Pattern:
        values = [self.period, self.offset] + [x for p in self.work for x in p]
        d = max(_decimals(x) for x in values)
        if d <= _MAX_EXACT_DECIMALS:
            scale = 10**d

            def units(x):
                return int(Decimal(repr(float(x))).scaleb(d))

            P, off = units(self.period), units(self.offset)
            exact = abs(off) + 3 * P < _EXACT_INT_LIMIT
        else:
            exact = False
        if not exact:
            scale, P, off = 1, self.period, self.offset

            def units(x):
                return float(x)

        iv = [(units(a), units(b)) for a, b in self.work]
        merged = []
        for a, b in iv:
            if merged and a == merged[-1][1]:
                merged[-1] = (merged[-1][0], b)
            else:
                merged.append((a, b))
        always = len(merged) == 1 and merged[0] == (units(0.0), P)
        first = ()
        steady = tuple(merged)
        if len(merged) >= 2 and merged[0][0] == 0 and merged[-1][1] == P:
            first = (merged[0],)
            steady = tuple(merged[1:-1]) + ((merged[-1][0], P + merged[0][1]),)
        return _Pattern(exact, float(scale), off, P, steady, first, always)

    def _k_range(self, t0: float, t1: float) -> tuple[int, int]:
        kmin = max(0, math.floor((t0 - self.offset) / self.period) - 1)
        kmax = math.floor((t1 - self.offset) / self.period) + 1
        if (kmax - kmin + 1) * len(self.work) > MAX_INTERVALS:
            raise ScheduleError(
                f"{self.field}: the horizon [{t0!r}, {t1!r}] spans {kmax - kmin + 1} periods; "
                f"more than {MAX_INTERVALS} work intervals"
            )
        return kmin, kmax

    def intervals(self, t0, t1):
        pat = self._pattern
        if t1 < self.offset:
            return np.zeros((0, 2))
        if pat.always:
            return np.array([[self.offset, np.inf]])
        kmin, kmax = self._k_range(t0, t1)
        k = np.arange(kmin, kmax + 1, dtype=np.int64)[:, None]
        starts = pat.values(k, pat.starts).ravel()
        ends = pat.values(k, pat.ends).ravel()
        if kmin == 0 and pat.first:
            (a, b), = pat.first
            zero = np.zeros(1, dtype=np.int64)
            starts = np.concatenate([pat.values(zero, [a]), starts])
            ends = np.concatenate([pat.values(zero, [b]), ends])
        keep = (ends >= t0) & (starts <= t1)
        return np.stack([starts[keep], ends[keep]], axis=1)

    def is_work(self, t) -> np.ndarray:
        """Vectorised closed-interval indicator, O(len(t) * len(work)) whatever the times."""
        pat = self._pattern
        t = np.asarray(t, dtype=np.float64)
        out = np.zeros(t.shape, dtype=bool)
        sel = np.isfinite(t) & (t >= self.offset)
        if pat.always or not sel.any():
            out[sel] = True
            return out
        tf = t[sel]
        k = np.floor((tf - self.offset) / self.period).astype(np.int64)
        hit = np.zeros(tf.shape, dtype=bool)
        s, e = pat.starts, pat.ends
        # The float k may be off by one at a period boundary; its neighbours cover that.
        for dk in (-1, 0, 1):
            kk = (k + dk)[:, None]
            inside = (pat.values(kk, s) <= tf[:, None]) & (tf[:, None] <= pat.values(kk, e))
            hit |= (kk[:, 0] >= 0) & inside.any(axis=1)
        if pat.first:
            (a, b), = pat.first
            zero = np.zeros(1, dtype=np.int64)
            hit |= (pat.values(zero, [a])[0] <= tf) & (tf <= pat.values(zero, [b])[0])
        out[sel] = hit
        return out

    def _omegas(self) -> tuple[float, float]:
        pat = self._pattern
        if pat.always:
            return math.inf, math.inf
        pieces = pat.first + pat.steady
        omega1 = min(b - a for a, b in pieces)
        starts = [a for a, _ in pat.steady]
        gaps = [b - a for a, b in zip(starts, starts[1:])] + [pat.period + starts[0] - starts[-1]]
        if pat.first:
            gaps.append(starts[0] - pat.first[0][0])
        omega2 = max(gaps)
        # One rounding of the exact difference: 0.6 and 1.15 for the paper's schedule.
        return omega1 / pat.scale, omega2 / pat.scale

    def omega1(self, t0=None, t1=None) -> float:
        """Shortest work interval, from the pattern (exact; the horizon is ignored)."""
        return self._omegas()[0]

    def omega2(self, t0=None, t1=None) -> float:
        """Longest work interval plus the following rest, from the pattern (exact; the
        horizon is ignored)."""
        return self._omegas()[1]


def paper_schedule() -> Periodic:
    """The paper's work time ``[0, 0.6] U [1.15, 1.8] U [2.2, 2.8] U ...`` (Section 5):
    ``Periodic(2.2, [[0, 0.6], [1.15, 1.8]])``, ``omega1 = 0.6``, ``omega2 = 1.15``."""
    return Periodic(2.2, [[0.0, 0.6], [1.15, 1.8]], field="paper_schedule")
