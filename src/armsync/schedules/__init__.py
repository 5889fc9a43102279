"""Work/rest schedules of the intermittent control (paper Section 3.2, eq. (9)), one module
per kind behind one interface (:class:`armsync.schedules.base.Schedule`), registered under
their TOML ``kind`` (:data:`SCHEDULE_KINDS`). Built in: ``"always"`` (:class:`AlwaysOn`),
``"periodic"`` (:class:`Periodic`, the paper's schedule), ``"explicit"`` (:class:`Explicit`)
and ``"random"`` (:class:`RandomAperiodic`).

A new kind subclasses :class:`Schedule` (``kind``, ``intervals``, ``parameters``,
``from_table``) and is decorated with :func:`register_schedule`; scenarios then accept
``[schedule] kind = "<its kind>"``.
"""

from armsync.schedules.base import (MAX_INTERVALS, SCHEDULE_KINDS, Schedule, check_horizon,
                                    check_intervals, check_real, format_interval,
                                    merge_intervals, register_schedule, schedule_from_dict,
                                    schedule_from_table, table_arguments, work_indicator)
from armsync.schedules.always import AlwaysOn
from armsync.schedules.explicit import Explicit
from armsync.schedules.periodic import Periodic, paper_schedule
from armsync.schedules.random_aperiodic import RandomAperiodic

__all__ = ["MAX_INTERVALS", "SCHEDULE_KINDS", "AlwaysOn", "Explicit", "Periodic",
           "RandomAperiodic", "Schedule", "check_horizon", "check_intervals", "check_real",
           "format_interval", "merge_intervals", "paper_schedule", "register_schedule",
           "schedule_from_dict", "schedule_from_table", "table_arguments", "work_indicator"]
