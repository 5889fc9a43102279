"""``kind = "random"``: work and rest of uniformly random lengths, reproducible by seed."""

from __future__ import annotations

import dataclasses
import numbers
from collections.abc import Mapping
from typing import ClassVar

import numpy as np

from armsync.errors import ScheduleError
from armsync.schedules.base import (MAX_INTERVALS, Schedule, check_real, register_schedule,
                                    table_arguments)

__all__ = ["RandomAperiodic"]


@register_schedule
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
            a = check_real(getattr(self, lo), f"{f}.{lo}")
            b = check_real(getattr(self, hi), f"{f}.{hi}")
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

    @classmethod
    def from_table(cls, table: Mapping, field: str) -> RandomAperiodic:
        """Keys: ``work_min``, ``work_max``, ``rest_min``, ``rest_max``, ``seed``."""
        keys = ("work_min", "work_max", "rest_min", "rest_max", "seed")
        return cls(**table_arguments(table, field, cls.kind, keys), field=field)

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
        if need > 2 * MAX_INTERVALS:
            raise ScheduleError(
                f"{self.field}: the horizon up to {t1!r} needs about {int(need / 2)} work "
                f"intervals; more than {MAX_INTERVALS}"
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

    def intervals(self, t0, t1):
        if t1 < 0:
            return np.zeros((0, 2))
        b = self._boundaries(t1)
        m = (b.size - 1) // 2
        iv = np.stack([b[0:2 * m:2], b[1:2 * m + 1:2]], axis=1)
        lo = np.searchsorted(iv[:, 1], t0, side="left")
        hi = np.searchsorted(iv[:, 0], t1, side="right")
        return iv[lo:hi]
