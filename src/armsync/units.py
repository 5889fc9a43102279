"""Units of a run's signals, per component.

A joint coordinate is an angle [rad] (revolute) or a length [m] (prismatic); its speed is
then rad/s or m/s, and the torque of the law on it N m or a force N. A task coordinate is a
position [m] or an angle [rad] (the orientation of a "pose" task). The robot model says
which (:meth:`armsync.robots.base.AbstractArm.joint_units`, ``task_units``); the engine
records them in the result's metadata (``joint_units``: N lists of n, ``task_units``: m),
and :mod:`armsync.result` and :mod:`armsync.result_io` label every variable and column
with them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["JOINT_SIGNAL_UNITS", "MIXED", "common_unit", "joint_signal_units",
           "result_units", "split_error"]

# The unit of each joint signal by the unit of its coordinate.
JOINT_SIGNAL_UNITS = {
    "rad": {"q": "rad", "dq": "rad/s", "u": "N m", "coupling": "N m"},
    "m": {"q": "m", "dq": "m/s", "u": "N", "coupling": "N"},
}
# The ``units`` attribute of a variable whose components do not share one unit; its
# ``component_units`` attribute then names the variable that lists them.
MIXED = "mixed"


def common_unit(units) -> str:
    """The one unit of ``units`` (any nesting of lists of strings), or :data:`MIXED`."""
    values = set(np.asarray(units, dtype=str).reshape(-1).tolist())
    return values.pop() if len(values) == 1 else MIXED


def joint_signal_units(joint_units, name: str) -> list:
    """The unit of joint signal ``name`` (q, dq, u or coupling) for every component of
    ``joint_units`` ("rad"/"m", nested lists: per agent, per joint)."""
    table = np.vectorize(lambda unit: JOINT_SIGNAL_UNITS[unit][name], otypes=[object])
    return table(np.asarray(joint_units, dtype=str)).tolist()


def result_units(metadata: dict, n_agents: int, n_dof: int | None,
                 task_dim: int | None) -> tuple[list | None, list | None]:
    """(joint units (N, n) as lists, task units (m,)) of a run from its metadata; a run
    whose metadata lack them (written by armsync before units were per component, or a
    Result built by hand) gets revolute joints and position coordinates, what the files
    of those versions said."""
    joint = metadata.get("joint_units")
    if n_dof is not None and (joint is None or np.shape(joint) != (n_agents, n_dof)):
        joint = [["rad"] * n_dof for _ in range(n_agents)]
    task = metadata.get("task_units")
    if task_dim is not None and (task is None or len(task) != task_dim):
        task = ["m"] * task_dim
    return (None if n_dof is None else [list(map(str, row)) for row in joint],
            None if task_dim is None else [str(u) for u in task])


def split_error(x: np.ndarray, xd: np.ndarray, task_units: Sequence[str]):
    """(position error, orientation error) norms (T, N) of a task with both kinds of
    coordinate: ||x_p - x_d,p|| [m] over the position coordinates and ||x_o - x_d,o||
    [rad] over the angles (the plain difference, as the law's e = x - x_d); None when the
    task has only positions."""
    units = np.asarray(task_units, dtype=str)
    angle = units == "rad"
    if not angle.any():
        return None
    diff = np.asarray(x) - np.asarray(xd)[:, None, :]
    return (np.linalg.norm(diff[..., ~angle], axis=-1),
            np.linalg.norm(diff[..., angle], axis=-1))
