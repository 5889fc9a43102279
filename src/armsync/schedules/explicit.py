"""``kind = "explicit"``: an aperiodic list of work intervals, given one by one."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping
from typing import ClassVar

import numpy as np

from armsync.schedules.base import (Schedule, check_intervals, merge_intervals,
                                    register_schedule, table_arguments)

__all__ = ["Explicit"]


@register_schedule
@dataclasses.dataclass(frozen=True)
class Explicit(Schedule):
    """An explicit, aperiodic list of closed work intervals ``[start, end]``, sorted and not
    overlapping (touching ones are merged). Rest before the first and after the last; an
    empty list means rest all the time."""

    work: tuple
    field: str = dataclasses.field(default="schedule", kw_only=True, repr=False, compare=False)
    kind: ClassVar[str] = "explicit"

    def __post_init__(self):
        object.__setattr__(self, "work", check_intervals(self.work, f"{self.field}.work"))

    @classmethod
    def from_table(cls, table: Mapping, field: str) -> Explicit:
        """Keys: ``work`` (list of ``[start, end]``)."""
        return cls(**table_arguments(table, field, cls.kind, ("work",)), field=field)

    def parameters(self) -> dict:
        return {"work": [list(p) for p in self.work]}

    @functools.cached_property
    def _merged(self) -> np.ndarray:
        return merge_intervals(np.array(self.work, dtype=np.float64).reshape(-1, 2))

    def intervals(self, t0, t1):
        iv = self._merged
        lo = np.searchsorted(iv[:, 1], t0, side="left")
        hi = np.searchsorted(iv[:, 0], t1, side="right")
        return iv[lo:hi]
