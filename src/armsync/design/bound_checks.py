"""Argument checks and batched evaluation shared by the model-bound modules.

Used by :mod:`armsync.design.joint_bounds`, :mod:`armsync.design.trajectory_bounds` and
:mod:`armsync.design.run_bounds`. Bad arguments raise :class:`~armsync.errors.DesignError`;
an arm that is not one :class:`AbstractArm`, or is redundant where a square Jacobian is
needed, raises :class:`~armsync.errors.RobotError`. Both are ``ValueError``.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from armsync.desired import Trajectory
from armsync.exosystem import Exosystem
from armsync.errors import DesignError, RobotError
from armsync.robots import AbstractArm, unstack_arm

__all__ = [
    "CHUNK",
    "agent_arms",
    "check_arm",
    "check_desired",
    "check_int",
    "check_square",
    "in_chunks",
]

# Batched evaluations run in blocks of at most CHUNK items (the last block padded), so that
# any sample count reuses one compilation and because XLA:CPU (jaxlib 0.10.2) was seen to
# hang intermittently, all workers idle, executing these vmapped programs on batches of
# >= 16384 items (never on <= 12001 in hundreds of calls).
CHUNK = 4096


def in_chunks(fn, fixed, batched, size=CHUNK):
    """``fn(*fixed, *batched)`` as NumPy, evaluated on blocks of ``size`` along the leading
    axis of the ``batched`` arrays (see CHUNK). Inputs are padded to whole blocks by repeating
    a row, so every call has one shape and compiles once whatever the sample count."""
    n = len(batched[0])
    pad = -n % size
    batched = [np.concatenate([a, np.repeat(a[:1], pad, axis=0)]) for a in batched]
    parts = [fn(*fixed, *(jnp.asarray(a[i:i + size]) for a in batched))
             for i in range(0, n + pad, size)]
    return jax.tree_util.tree_map(lambda *p: np.concatenate(p)[:n], *parts)


def check_arm(arm, field: str):
    """Raise :class:`RobotError` unless ``arm`` is one (not stacked) :class:`AbstractArm`."""
    if not isinstance(arm, AbstractArm):
        raise RobotError(f"{field} = {type(arm).__name__}: expected a robot model "
                         "(an armsync.robots.AbstractArm)")
    if arm.batch_shape:
        raise RobotError(f"{field} holds {arm.batch_shape[0]} stacked arms: expected one "
                         "arm, not a stacked one; use armsync.robots.unstack_arm")


def check_square(arm: AbstractArm, caller: str, field: str = "arm"):
    """Raise :class:`RobotError` when ``arm`` is redundant (n_dof > task_dim): ``caller``
    needs a square Jacobian."""
    if arm.n_dof != arm.task_dim:
        raise RobotError(
            f"{field}: {arm.describe()} is redundant (n_dof "
            f"{arm.n_dof} > task_dim {arm.task_dim}); {caller} needs a square Jacobian: the "
            "inverse kinematics of x_d is not unique and J^{-1} does not exist. Use "
            "conditioning_from_result on a simulated run instead."
        )


def check_desired(desired, arm: AbstractArm):
    """Raise :class:`DesignError` unless ``desired`` is a Trajectory (or the leader's
    exosystem, which has its interface) in the task space of ``arm``."""
    if not isinstance(desired, (Trajectory, Exosystem)):
        raise DesignError(f"desired = {type(desired).__name__}: expected an "
                          "armsync.desired.Trajectory or an armsync.exosystem.Exosystem")
    if desired.dim != arm.task_dim:
        raise DesignError(f"desired.dim = {desired.dim}: expected {arm.task_dim}, the task "
                          f"dimension of the arm (task {arm.task_name!r})")


def check_int(value, field: str, *, minimum: int) -> int:
    """``value`` as an int when it is an integer (not a bool) >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise DesignError(f"{field} = {value!r}: expected an int >= {minimum}")
    return int(value)


def agent_arms(arms, field: str) -> tuple[AbstractArm, ...]:
    """One arm per agent, from a sequence of arms or one stacked arm."""
    if isinstance(arms, AbstractArm):
        if arms.batch_shape:
            return tuple(unstack_arm(arms, i) for i in range(arms.batch_shape[0]))
        return (arms,)
    if isinstance(arms, (str, bytes)) or not isinstance(arms, Sequence) or not arms:
        raise RobotError(f"{field} = {arms!r}: expected a non-empty sequence of AbstractArm "
                         "(one per agent) or one stacked AbstractArm")
    for i, arm in enumerate(arms):
        check_arm(arm, f"{field}[{i + 1}]")
    return tuple(arms)

