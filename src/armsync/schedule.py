"""Work/rest schedules of the intermittent control (paper Section 3.2, eq. (9)).

The control works on closed intervals ``[t_2m, t_2m+1]`` and rests on the open intervals
``(t_2m+1, t_2m+2)`` between them. The paper's constants are

- ``omega1 = inf_m (t_2m+1 - t_2m)``, the shortest work interval, and
- ``omega2 = sup_m (t_2m+2 - t_2m)``, the longest work interval plus the rest after it.

Every schedule answers the same questions (:class:`Schedule`): the work intervals and the
switching instants on a horizon ``[t0, t1]`` (the instants become the ODE solver's jump
times), ``omega1``/``omega2``, the work fraction and ``is_work(t)``. On the JAX side,
:func:`work_indicator` evaluates the indicator of the intervals returned by
:meth:`Schedule.as_arrays` inside a jitted right-hand side.

Positions in lists in messages are 1-based, as in scenarios and the paper: ``schedule.work[1]``
is the first work interval and ``schedule.work[1][2]`` its end.
"""

from __future__ import annotations

import abc
import dataclasses
import functools
import math
import numbers
from collections.abc import Mapping, Sequence
from decimal import Decimal
from typing import ClassVar

import numpy as np

from armsync import _jax  # noqa: F401  (float64 before any jax array exists)
import jax.numpy as jnp

from armsync.errors import ScheduleError

# Periodic boundaries are computed exactly when every parameter has at most this many decimal
# places (see `Periodic`): 10**15 and the scaled boundaries are then exact in float64.
_MAX_EXACT_DECIMALS = 15
_EXACT_INT_LIMIT = 2**53

# A horizon needing more intervals than this is refused rather than filling memory.
_MAX_INTERVALS = 10_000_000

# Number of first intervals listed by `summary`.
_SUMMARY_INTERVALS = 5


def _real(value, where: str) -> float:
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise ScheduleError(f"{where} = {value!r}: expected a number")
    value = float(value)
    if not math.isfinite(value):
        raise ScheduleError(f"{where} = {value!r}: expected a finite number")
    return value


def _fmt(a: float, b: float) -> str:
    return f"[{a!r}, {b!r}]"


def _intervals_arg(work, where: str) -> tuple[tuple[float, float], ...]:
    """Check a list of ``[start, end]`` pairs: finite, ``start < end``, sorted, disjoint.

    Touching intervals (``end_k == start_k+1``) are allowed; they are merged in use.
    """
    if isinstance(work, str | bytes | Mapping) or not isinstance(work, Sequence | np.ndarray):
        raise ScheduleError(f"{where} = {work!r}: expected a list of [start, end] pairs")
    out = []
    for k, pair in enumerate(work):
        w = f"{where}[{k + 1}]"
        if (isinstance(pair, str | bytes | Mapping) or not isinstance(pair, Sequence | np.ndarray)
                or len(pair) != 2):
            raise ScheduleError(f"{w} = {pair!r}: expected a pair [start, end]")
        a, b = _real(pair[0], f"{w}[1]"), _real(pair[1], f"{w}[2]")
        if b < a:
            raise ScheduleError(f"{w} = {_fmt(a, b)}: ends before it starts")
        if b == a:
            raise ScheduleError(f"{w} = {_fmt(a, b)}: has zero length (start < end required)")
        if out and a < out[-1][1]:
            raise ScheduleError(
                f"{w} starts at {a!r}, before {where}[{k}] ends at {out[-1][1]!r} "
                f"(intervals must be sorted and not overlap)"
            )
        out.append((a, b))
    return tuple(out)


def _merge(iv: np.ndarray) -> np.ndarray:
    """Merge touching intervals of a sorted, non-overlapping ``(m, 2)`` array."""
    if iv.shape[0] < 2:
        return iv
    new = np.concatenate([[True], iv[1:, 0] > iv[:-1, 1]])
    starts = iv[new, 0]
    last = np.concatenate([np.flatnonzero(new)[1:] - 1, [iv.shape[0] - 1]])
    return np.stack([starts, iv[last, 1]], axis=1)


def _horizon(t0, t1) -> tuple[float, float]:
    t0, t1 = _real(t0, "t0"), _real(t1, "t1")
    if not t1 > t0:
        raise ScheduleError(f"horizon [t0, t1] = {_fmt(t0, t1)}: t1 must be > t0")
    return t0, t1


class Schedule(abc.ABC):
    """A work/rest schedule. Subclasses implement :meth:`_intervals`; the rest are defaults.

    Work intervals are closed: at a switching instant the control is on.
    """

    kind: ClassVar[str]

    @abc.abstractmethod
    def _intervals(self, t0: float, t1: float) -> np.ndarray:
        """``(m, 2)`` work intervals meeting the closed range ``[t0, t1]`` (``t0 <= t1``),
        unclipped, sorted, disjoint and not touching (touching ones merged)."""

    @abc.abstractmethod
    def parameters(self) -> dict:
        """The constructor's parameters as a plain dict."""

    def work_intervals(self, t0: float, t1: float) -> np.ndarray:
        """``(m, 2)`` float64 work intervals intersected with ``[t0, t1]``, touching ones
        merged and zero-length pieces dropped."""
        t0, t1 = _horizon(t0, t1)
        iv = np.array(self._intervals(t0, t1), dtype=np.float64).reshape(-1, 2)
        iv = np.clip(iv, t0, t1)
        return iv[iv[:, 1] > iv[:, 0]]

    def switch_times(self, t0: float, t1: float) -> np.ndarray:
        """Sorted instants strictly inside ``(t0, t1)`` where work and rest change."""
        b = self.work_intervals(t0, t1).ravel()
        return b[(b > t0) & (b < t1)]

    def omega1(self, t0: float, t1: float) -> float:
        """``inf_m (t_2m+1 - t_2m)`` over the work intervals in ``[t0, t1]``.

        The intervals are those of :meth:`work_intervals`, so one cut by ``t0`` or ``t1``
        counts with its length inside the horizon (conservative). No work at all gives 0.
        """
        iv = self.work_intervals(t0, t1)
        return float(np.min(iv[:, 1] - iv[:, 0])) if iv.shape[0] else 0.0

    def omega2(self, t0: float, t1: float) -> float:
        """``sup_m (t_2m+2 - t_2m)`` over the work intervals in ``[t0, t1]``.

        ``t_2m`` are the starts of :meth:`work_intervals`; the last rest extends to ``t1``
        (so the last term is ``t1 - t_2M``). A rest before the first work interval is not
        counted: the paper's sequence starts with work at ``t_0``. No work at all gives inf.
        """
        t0, t1 = _horizon(t0, t1)
        iv = self.work_intervals(t0, t1)
        if not iv.shape[0]:
            return math.inf
        nexts = np.append(iv[1:, 0], t1)
        return float(np.max(nexts - iv[:, 0]))

    def work_fraction(self, t0: float, t1: float) -> float:
        """Measure of the work time in ``[t0, t1]`` divided by ``t1 - t0``: the fraction of
        time the desired trajectory is transmitted."""
        t0, t1 = _horizon(t0, t1)
        iv = self.work_intervals(t0, t1)
        return math.fsum((iv[:, 1] - iv[:, 0]).tolist()) / (t1 - t0)

    def is_work(self, t) -> np.ndarray:
        """Vectorised indicator of the closed work intervals; same shape as ``t``, bool.
        NaN and infinite times are rest."""
        t = np.asarray(t, dtype=np.float64)
        out = np.zeros(t.shape, dtype=bool)
        fin = np.isfinite(t)
        if not fin.any():
            return out
        tf = t[fin]
        iv = np.asarray(self._intervals(float(tf.min()), float(tf.max())), dtype=np.float64)
        iv = iv.reshape(-1, 2)
        k = np.searchsorted(iv[:, 0], tf, side="right") - 1
        kc = np.clip(k, 0, max(iv.shape[0] - 1, 0))
        out[fin] = (k >= 0) & (tf <= iv[kc, 1]) if iv.shape[0] else False
        return out

    def as_arrays(self, t0: float, t1: float, *, size: int | None = None):
        """``(starts, ends)``: the :meth:`work_intervals` on ``[t0, t1]`` as jnp float64,
        for :func:`work_indicator`.

        With ``size``, both are padded to that length with ``start = +inf, end = -inf``
        (intervals that contain no time), so schedules with different numbers of intervals
        share one compiled shape.
        """
        iv = self.work_intervals(t0, t1)
        starts, ends = iv[:, 0], iv[:, 1]
        if size is not None:
            if not isinstance(size, numbers.Integral) or size < iv.shape[0]:
                raise ScheduleError(
                    f"size = {size!r}: must be an integer >= the {iv.shape[0]} work intervals "
                    f"in [{t0!r}, {t1!r}]"
                )
            pad = int(size) - iv.shape[0]
            starts = np.concatenate([starts, np.full(pad, np.inf)])
            ends = np.concatenate([ends, np.full(pad, -np.inf)])
        return jnp.asarray(starts, dtype=jnp.float64), jnp.asarray(ends, dtype=jnp.float64)

    def summary(self, t0: float, t1: float) -> dict:
        """A plain dict for printing: kind, parameters, omega1, omega2, work fraction,
        number of switches and the first few work intervals on ``[t0, t1]``."""
        iv = self.work_intervals(t0, t1)
        return {
            "kind": self.kind,
            "parameters": self.parameters(),
            "t_span": [float(t0), float(t1)],
            "omega1": self.omega1(t0, t1),
            "omega2": self.omega2(t0, t1),
            "work_fraction": self.work_fraction(t0, t1),
            "n_switches": int(self.switch_times(t0, t1).size),
            "n_work_intervals": int(iv.shape[0]),
            "first_intervals": iv[:_SUMMARY_INTERVALS].tolist(),
        }


_DIRECT_INTERVALS = 64


def work_indicator(t, starts, ends):
    """JAX indicator of closed work intervals: True iff ``starts[k] <= t <= ends[k]`` for
    some ``k``. Pure and jit-able; ``t`` may be a scalar or an array. O(log m) per time.

    ``starts``/``ends``: ``(m,)`` float64, sorted, disjoint (as from
    :meth:`Schedule.as_arrays`); padding with ``start = +inf, end = -inf`` is allowed. With
    ``m = 0`` (a static shape) the answer is False without indexing an empty array.
    """
    t = jnp.asarray(t, dtype=jnp.float64)
    starts = jnp.asarray(starts, dtype=jnp.float64)
    ends = jnp.asarray(ends, dtype=jnp.float64)
    if starts.shape[0] == 0:
        return jnp.zeros(t.shape, dtype=bool)
    if starts.shape[0] <= _DIRECT_INTERVALS:
        # A few intervals: compare with all of them (one fused kernel; the binary search
        # is a while loop, several kernels, on the solver's hot path).
        tt = t[..., None]
        return jnp.any((starts <= tt) & (tt <= ends), axis=-1)
    # The last interval starting at or before t is the only one that can contain t.
    k = jnp.searchsorted(starts, t, side="right") - 1
    inside = t <= ends[jnp.clip(k, 0, starts.shape[0] - 1)]
    return (k >= 0) & inside


# ------------------------------------------------------------------------------ schedules


@dataclasses.dataclass(frozen=True)
class AlwaysOn(Schedule):
    """Continuous control (eq. (28)): work all the time."""

    kind: ClassVar[str] = "always"

    def _intervals(self, t0, t1):
        return np.array([[-np.inf, np.inf]])

    def parameters(self) -> dict:
        return {}

    def omega1(self, t0=None, t1=None) -> float:
        return math.inf

    def omega2(self, t0=None, t1=None) -> float:
        return math.inf

    def is_work(self, t) -> np.ndarray:
        return ~np.isnan(np.asarray(t, dtype=np.float64))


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
        period = _real(self.period, f"{f}.period")
        if period <= 0:
            raise ScheduleError(f"{f}.period = {period!r}: must be > 0")
        offset = _real(self.offset, f"{f}.offset")
        work = _intervals_arg(self.work, f"{f}.work")
        if not work:
            raise ScheduleError(f"{f}.work = []: a periodic pattern needs at least one work interval")
        for k, (a, b) in enumerate(work):
            if a < 0 or b > period:
                raise ScheduleError(
                    f"{f}.work[{k + 1}] = {_fmt(a, b)}: lies outside [0, period] = "
                    f"{_fmt(0.0, period)} (pattern intervals are relative to the period start)"
                )
        object.__setattr__(self, "period", period)
        object.__setattr__(self, "offset", offset)
        object.__setattr__(self, "work", work)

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
        if (kmax - kmin + 1) * len(self.work) > _MAX_INTERVALS:
            raise ScheduleError(
                f"{self.field}: the horizon [{t0!r}, {t1!r}] spans {kmax - kmin + 1} periods; "
                f"more than {_MAX_INTERVALS} work intervals"
            )
        return kmin, kmax

    def _intervals(self, t0, t1):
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


@dataclasses.dataclass(frozen=True)
class Explicit(Schedule):
    """An explicit, aperiodic list of closed work intervals ``[start, end]``, sorted and not
    overlapping (touching ones are merged). Rest before the first and after the last; an
    empty list means rest all the time."""

    work: tuple
    field: str = dataclasses.field(default="schedule", kw_only=True, repr=False, compare=False)
    kind: ClassVar[str] = "explicit"

    def __post_init__(self):
        object.__setattr__(self, "work", _intervals_arg(self.work, f"{self.field}.work"))

    def parameters(self) -> dict:
        return {"work": [list(p) for p in self.work]}

    @functools.cached_property
    def _merged(self) -> np.ndarray:
        return _merge(np.array(self.work, dtype=np.float64).reshape(-1, 2))

    def _intervals(self, t0, t1):
        iv = self._merged
        lo = np.searchsorted(iv[:, 1], t0, side="left")
        hi = np.searchsorted(iv[:, 0], t1, side="right")
        return iv[lo:hi]


@dataclasses.dataclass(frozen=True)
class RandomAperiodic(Schedule):
    """Work of length ``U[work_min, work_max]`` and rest of length ``U[rest_min, rest_max]``
    alternately, starting with work at ``t = 0`` (rest before), drawn from
    ``numpy.random.default_rng(seed)``.

    Deterministic for a seed: boundaries are drawn as needed from one generator stream and
    summed sequentially, so any horizon, asked in any order, sees a prefix of the same
    sequence. :meth:`omega_bounds` gives the bounds that hold for every
    seed and horizon.
    """

    work_min: float
    work_max: float
    rest_min: float
    rest_max: float
    seed: int
    field: str = dataclasses.field(default="schedule", kw_only=True, repr=False, compare=False)
    kind: ClassVar[str] = "random"

    _BLOCK: ClassVar[int] = 1024  # fewest (work, rest) pairs drawn at a time

    def __post_init__(self):
        f = self.field
        for lo, hi in (("work_min", "work_max"), ("rest_min", "rest_max")):
            a = _real(getattr(self, lo), f"{f}.{lo}")
            b = _real(getattr(self, hi), f"{f}.{hi}")
            if a <= 0:
                raise ScheduleError(f"{f}.{lo} = {a!r}: must be > 0")
            if b < a:
                raise ScheduleError(f"{f}.{hi} = {b!r}: must be >= {f}.{lo} = {a!r}")
            object.__setattr__(self, lo, a)
            object.__setattr__(self, hi, b)
        seed = self.seed
        if isinstance(seed, bool | np.bool_) or not isinstance(seed, numbers.Integral) or seed < 0:
            raise ScheduleError(f"{f}.seed = {seed!r}: expected an integer >= 0")
        object.__setattr__(self, "seed", int(seed))
        # Boundaries t_0 = 0, t_1, t_2, ... drawn so far, and the generator that continues them.
        object.__setattr__(self, "_state", {"rng": np.random.default_rng(self.seed),
                                            "t": np.zeros(1)})

    def parameters(self) -> dict:
        return {"work_min": self.work_min, "work_max": self.work_max,
                "rest_min": self.rest_min, "rest_max": self.rest_max, "seed": self.seed}

    def omega_bounds(self) -> tuple[float, float]:
        """``(omega1_lower, omega2_upper) = (work_min, work_max + rest_max)``: bounds on
        ``omega1`` and ``omega2`` valid for every seed and horizon."""
        return self.work_min, self.work_max + self.rest_max

    def _boundaries(self, t1: float) -> np.ndarray:
        st = self._state
        need = (t1 / (self.work_min + self.rest_min)) * 2 + 2
        if need > 2 * _MAX_INTERVALS:
            raise ScheduleError(
                f"{self.field}: the horizon up to {t1!r} needs about {int(need / 2)} work "
                f"intervals; more than {_MAX_INTERVALS}"
            )
        if st["t"][-1] <= t1:
            # Enough pairs for the rest of the horizon at the mean cycle length, plus a margin;
            # the stream of draws and the sequential running sum do not depend on how they
            # are chunked, so any horizon sees a prefix of the same sequence.
            mean_cycle = (self.work_min + self.work_max + self.rest_min + self.rest_max) / 2
            chunks = [st["t"]]
            last = st["t"][-1]
            while last <= t1:
                n = self._BLOCK + int(1.1 * (t1 - last) / mean_cycle)
                u = st["rng"].random((n, 2))
                d = np.empty(2 * n + 1)
                d[0] = last
                d[1::2] = self.work_min + (self.work_max - self.work_min) * u[:, 0]
                d[2::2] = self.rest_min + (self.rest_max - self.rest_min) * u[:, 1]
                chunk = np.cumsum(d)[1:]
                chunks.append(chunk)
                last = chunk[-1]
            st["t"] = np.concatenate(chunks)
        return st["t"]

    def _intervals(self, t0, t1):
        if t1 < 0:
            return np.zeros((0, 2))
        b = self._boundaries(t1)
        m = (b.size - 1) // 2
        iv = np.stack([b[0:2 * m:2], b[1:2 * m + 1:2]], axis=1)
        lo = np.searchsorted(iv[:, 1], t0, side="left")
        hi = np.searchsorted(iv[:, 0], t1, side="right")
        return iv[lo:hi]


def paper_schedule() -> Periodic:
    """The paper's work time ``[0, 0.6] U [1.15, 1.8] U [2.2, 2.8] U ...`` (Section 5):
    ``Periodic(2.2, [[0, 0.6], [1.15, 1.8]])``, ``omega1 = 0.6``, ``omega2 = 1.15``."""
    return Periodic(2.2, [[0.0, 0.6], [1.15, 1.8]], field="paper_schedule")


# ------------------------------------------------------------------------------ loader

_LOADER = {
    "always": (AlwaysOn, (), ()),
    "periodic": (Periodic, ("period", "work"), ("offset",)),
    "explicit": (Explicit, ("work",), ()),
    "random": (RandomAperiodic, ("work_min", "work_max", "rest_min", "rest_max", "seed"), ()),
}


def schedule_from_dict(d: Mapping, *, field: str = "schedule") -> Schedule:
    """Build a schedule from a TOML-like table ``{kind = "always"|"periodic"|"explicit"|
    "random", ...}``.

    Keys: periodic: ``period``, ``work`` (list of ``[a, b]``), optional ``offset``;
    explicit: ``work``; random: ``work_min``, ``work_max``, ``rest_min``, ``rest_max``,
    ``seed``; always: none. Errors name ``field`` and the offending key.
    """
    if not isinstance(d, Mapping):
        raise ScheduleError(f"{field} = {d!r}: expected a table with a 'kind' key")
    if "kind" not in d:
        raise ScheduleError(f"{field}: missing 'kind'; one of {sorted(_LOADER)}")
    kind = d["kind"]
    if kind not in _LOADER:
        raise ScheduleError(f"{field}.kind = {kind!r}: unknown; expected one of {sorted(_LOADER)}")
    cls, required, optional = _LOADER[kind]
    allowed = ("kind",) + required + optional
    unknown = [str(k) for k in d if k not in allowed]
    if unknown:
        raise ScheduleError(
            f"{field}: unknown key(s) {unknown} for kind = {kind!r}; allowed: {list(allowed)}"
        )
    missing = [k for k in required if k not in d]
    if missing:
        raise ScheduleError(f"{field}: missing key(s) {missing} for kind = {kind!r}")
    kwargs = {k: d[k] for k in required + optional if k in d}
    if cls is AlwaysOn:
        return AlwaysOn()
    return cls(**kwargs, field=field)
