"""Work/rest schedules of the intermittent control (paper Section 3.2, eq. (9)): the
interface, its shared helpers and the registry of kinds.

The control works on closed intervals ``[t_2m, t_2m+1]`` and rests on the open intervals
``(t_2m+1, t_2m+2)`` between them. The paper's constants are

- ``omega1 = inf_m (t_2m+1 - t_2m)``, the shortest work interval, and
- ``omega2 = sup_m (t_2m+2 - t_2m)``, the longest work interval plus the rest after it.

Every schedule answers the same questions (:class:`Schedule`): the work intervals and the
switching instants on a horizon ``[t0, t1]`` (the instants become the ODE solver's jump
times), ``omega1``/``omega2``, the work fraction and ``is_work(t)``. On the JAX side,
:func:`work_indicator` evaluates the indicator of the intervals returned by
:meth:`Schedule.as_arrays` inside a jitted right-hand side.

A schedule kind is a subclass of :class:`Schedule` registered under its TOML
``[schedule] kind`` with :func:`register_schedule`; :func:`schedule_from_table` builds one
from its table.

Positions in lists in messages are 1-based, as in scenarios and the paper: ``schedule.work[1]``
is the first work interval and ``schedule.work[1][2]`` its end.
"""

from __future__ import annotations

import abc
import math
import numbers
from collections.abc import Mapping, Sequence
from typing import ClassVar

import jax.numpy as jnp  # float64: set when the armsync package is imported (armsync.config)
import numpy as np

from armsync.errors import ScheduleError
from armsync.registry import register_kind

__all__ = ["MAX_INTERVALS", "SCHEDULE_KINDS", "Schedule", "check_horizon", "check_intervals",
           "check_real", "format_interval", "merge_intervals", "register_schedule",
           "schedule_from_dict", "schedule_from_table", "table_arguments", "work_indicator"]

# A horizon needing more intervals than this is refused rather than filling memory.
MAX_INTERVALS = 10_000_000

# Number of first intervals listed by `summary`.
_SUMMARY_INTERVALS = 5


# ------------------------------------------------------------------------------ helpers


def check_real(value, where: str) -> float:
    """``value`` as a float: a finite real number that is not a bool, else a
    :class:`ScheduleError` naming ``where``."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise ScheduleError(f"{where} = {value!r}: expected a number")
    value = float(value)
    if not math.isfinite(value):
        raise ScheduleError(f"{where} = {value!r}: expected a finite number")
    return value


def format_interval(a: float, b: float) -> str:
    """``[a, b]`` with the reprs of the floats, for messages."""
    return f"[{a!r}, {b!r}]"


def check_intervals(work, where: str) -> tuple[tuple[float, float], ...]:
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
        a, b = check_real(pair[0], f"{w}[1]"), check_real(pair[1], f"{w}[2]")
        if b < a:
            raise ScheduleError(f"{w} = {format_interval(a, b)}: ends before it starts")
        if b == a:
            raise ScheduleError(
                f"{w} = {format_interval(a, b)}: has zero length (start < end required)")
        if out and a < out[-1][1]:
            raise ScheduleError(
                f"{w} starts at {a!r}, before {where}[{k}] ends at {out[-1][1]!r} "
                f"(intervals must be sorted and not overlap)"
            )
        out.append((a, b))
    return tuple(out)


def merge_intervals(iv: np.ndarray) -> np.ndarray:
    """Merge touching intervals of a sorted, non-overlapping ``(m, 2)`` array."""
    if iv.shape[0] < 2:
        return iv
    new = np.concatenate([[True], iv[1:, 0] > iv[:-1, 1]])
    starts = iv[new, 0]
    last = np.concatenate([np.flatnonzero(new)[1:] - 1, [iv.shape[0] - 1]])
    return np.stack([starts, iv[last, 1]], axis=1)


def check_horizon(t0, t1) -> tuple[float, float]:
    """``(t0, t1)`` as floats, finite with ``t1 > t0``."""
    t0, t1 = check_real(t0, "t0"), check_real(t1, "t1")
    if not t1 > t0:
        raise ScheduleError(f"horizon [t0, t1] = {format_interval(t0, t1)}: t1 must be > t0")
    return t0, t1


def table_arguments(table: Mapping, field: str, kind: str, required: Sequence[str] = (),
                    optional: Sequence[str] = ()) -> dict:
    """The keys of a kind's table (without ``kind``) as keyword arguments, after refusing
    unknown and missing keys; ``required`` and ``optional`` are listed in messages in their
    order, after ``kind``."""
    allowed = ("kind", *required, *optional)
    unknown = [str(k) for k in table if k not in allowed]
    if unknown:
        raise ScheduleError(
            f"{field}: unknown key(s) {unknown} for kind = {kind!r}; allowed: {list(allowed)}"
        )
    missing = [k for k in required if k not in table]
    if missing:
        raise ScheduleError(f"{field}: missing key(s) {missing} for kind = {kind!r}")
    return {k: table[k] for k in (*required, *optional) if k in table}


# ------------------------------------------------------------------------------ interface


class Schedule(abc.ABC):
    """A work/rest schedule. Subclasses implement :meth:`intervals`; the rest are defaults.

    Work intervals are closed: at a switching instant the control is on.

    A kind sets the class attribute ``kind`` (its TOML ``[schedule] kind``), implements
    :meth:`intervals`, :meth:`parameters` and :meth:`from_table`, and is registered with
    :func:`register_schedule`. It may override the defaults with closed forms (as
    ``Periodic`` does for ``omega1``/``omega2`` and ``is_work``).
    """

    kind: ClassVar[str]

    @abc.abstractmethod
    def intervals(self, t0: float, t1: float) -> np.ndarray:
        """``(m, 2)`` work intervals meeting the closed range ``[t0, t1]`` (``t0 <= t1``),
        unclipped, sorted, disjoint and not touching (touching ones merged)."""

    @abc.abstractmethod
    def parameters(self) -> dict:
        """The constructor's parameters as a plain dict."""

    @classmethod
    @abc.abstractmethod
    def from_table(cls, table: Mapping, field: str) -> Schedule:
        """Build and validate the schedule from its TOML table (without ``kind``); errors
        are :class:`armsync.errors.ScheduleError` naming ``field`` and the key (e.g.
        "schedule.work[2] = [0.6, 0.4]: ends before it starts")."""

    def work_intervals(self, t0: float, t1: float) -> np.ndarray:
        """``(m, 2)`` float64 work intervals intersected with ``[t0, t1]``, touching ones
        merged and zero-length pieces dropped."""
        t0, t1 = check_horizon(t0, t1)
        iv = np.array(self.intervals(t0, t1), dtype=np.float64).reshape(-1, 2)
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
        t0, t1 = check_horizon(t0, t1)
        iv = self.work_intervals(t0, t1)
        if not iv.shape[0]:
            return math.inf
        nexts = np.append(iv[1:, 0], t1)
        return float(np.max(nexts - iv[:, 0]))

    def work_fraction(self, t0: float, t1: float) -> float:
        """Measure of the work time in ``[t0, t1]`` divided by ``t1 - t0``: the fraction of
        time the desired trajectory is transmitted."""
        t0, t1 = check_horizon(t0, t1)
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
        iv = np.asarray(self.intervals(float(tf.min()), float(tf.max())), dtype=np.float64)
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


# ------------------------------------------------------------------------------ registry

# Registered schedule kinds by TOML kind. Add one with @register_schedule on its class.
SCHEDULE_KINDS: dict[str, type[Schedule]] = {}


def register_schedule(cls: type[Schedule]) -> type[Schedule]:
    """Class decorator: make ``cls`` the schedule of ``[schedule] kind = cls.kind``."""
    return register_kind(SCHEDULE_KINDS, cls, Schedule)


def schedule_from_table(table: Mapping, field: str = "schedule") -> Schedule:
    """The schedule described by one TOML-like table ``{kind = ..., ...}``: ``kind`` picks
    the registered class (:data:`SCHEDULE_KINDS`), whose ``from_table`` checks the other
    keys. Errors name ``field`` and the offending key."""
    if not isinstance(table, Mapping):
        raise ScheduleError(f"{field} = {table!r}: expected a table with a 'kind' key")
    if "kind" not in table:
        raise ScheduleError(f"{field}: missing 'kind'; one of {sorted(SCHEDULE_KINDS)}")
    kind = table["kind"]
    if not isinstance(kind, str) or kind not in SCHEDULE_KINDS:
        raise ScheduleError(
            f"{field}.kind = {kind!r}: unknown; expected one of {sorted(SCHEDULE_KINDS)}")
    return SCHEDULE_KINDS[kind].from_table({k: v for k, v in table.items() if k != "kind"},
                                           field)


def schedule_from_dict(d: Mapping, *, field: str = "schedule") -> Schedule:
    """:func:`schedule_from_table` under its former name.

    Keys of the built-in kinds: periodic: ``period``, ``work`` (list of ``[a, b]``), optional
    ``offset``; explicit: ``work``; random: ``work_min``, ``work_max``, ``rest_min``,
    ``rest_max``, ``seed``; always: none.
    """
    return schedule_from_table(d, field)
