"""``kind = "always"``: continuous control, work all the time (eq. (28))."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import ClassVar

import numpy as np

from armsync.schedules.base import Schedule, register_schedule, table_arguments

__all__ = ["AlwaysOn"]


@register_schedule
@dataclasses.dataclass(frozen=True)
class AlwaysOn(Schedule):
    """Continuous control (eq. (28)): work all the time."""

    kind: ClassVar[str] = "always"

    @classmethod
    def from_table(cls, table: Mapping, field: str) -> AlwaysOn:
        """No keys besides ``kind``."""
        table_arguments(table, field, cls.kind)
        return cls()

    def intervals(self, t0, t1):
        return np.array([[-np.inf, np.inf]])

    def parameters(self) -> dict:
        return {}

    def omega1(self, t0=None, t1=None) -> float:
        return math.inf

    def omega2(self, t0=None, t1=None) -> float:
        return math.inf

    def is_work(self, t) -> np.ndarray:
        return ~np.isnan(np.asarray(t, dtype=np.float64))
