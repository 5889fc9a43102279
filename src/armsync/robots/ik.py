"""Inverse kinematics of one arm at one task point: q with h(q) = x (eq. (3)), for a start
given in the task space (``[[agents]] x0``, ``armsync ik``).

Damped least squares (Levenberg-Marquardt) on the arm's own h(q) and J(q)
(:meth:`~armsync.robots.base.AbstractArm.position`, :meth:`~armsync.robots.base.AbstractArm.
jacobian`, one jitted evaluation of both per step):

    r = h(q) - x                      (``task_difference``: an angle of the task wrapped)
    dq = -J^T (J J^T + mu^2 I)^{-1} r  (the least-norm step: for a redundant arm, m < n, the
                                        solution nearest the guess along the way)
    q <- clip(q + dq) to the joint box of the joints with limits (URDF limits)

mu^2 starts at ``MU0`` and is divided by 10 after a step that lowers |r| (accepted), multiplied
by 10 after one that does not (rejected). It stops when |r| <= ``IK_TOL`` (converged), after
``IK_MAX_STEPS`` steps, or when mu^2 exceeds ``MU_MAX`` (no step lowers |r|: a minimum of |r|
that is not a solution, e.g. a point beyond the reach). Revolute joints without limits are
then wrapped into [-pi, pi) (which leaves h(q) as it is). Deterministic: the same arm, x and
guess give the same q bit for bit, so a saved scenario's ``x0`` rebuilds the q0 it ran.

The default guess is the middle of each joint's limits, and ``FREE_ANGLE`` = 0.5 rad for a
revolute joint without limits; where it does not converge, ``SEEDS`` further guesses drawn
in the joint box from a fixed seed are tried in turn. A guess given instead (``q0_guess``) is
the only start: it chooses the branch (the elbow up or down of a 2-link arm) and, for a
redundant arm, which of the solutions is reached.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from armsync.errors import RobotError
from armsync.robots.base import AbstractArm

__all__ = ["IK_MAX_STEPS", "IK_TOL", "IkSolution", "beyond_reach", "check_point",
           "default_guess", "solve_ik", "unreached"]

# |h(q) - x| [m, or rad for an orientation coordinate] at which q is a solution. Newton's
# steps converge quadratically near a regular solution, so reaching it costs one or two
# steps more than 1e-6 would; it is a million times below the 4-decimal rounding of the
# shipped scenarios' q0 (~1e-4 m at 1 m of reach) and far above float64's round-off in h
# (~1e-15 m per joint).
IK_TOL = 1e-9
# Steps allowed: from the middle of the box a Panda or UR5 point converges in 10-30 steps;
# a start at a singular guess (a stretched planar arm) needs a few more for mu to drop.
IK_MAX_STEPS = 500
# Initial damping mu^2 [m^2]: small against J J^T of a 1-m arm (~1 m^2), so the first steps are
# nearly Gauss-Newton, yet it bounds the first step from a singular guess.
MU0 = 1e-3
# Above this mu^2 no step lowers |r| (they are ~1e-12 of the gradient step): a minimum.
MU_MAX = 1e12
# The default guess of a revolute joint without limits [rad]: 0 would be the stretched arm,
# a singular configuration of every planar chain (J loses a row there and the first steps
# go nowhere); 0.5 rad bends each joint the same way, so a 2-link arm starts on the branch
# det J > 0 (the elbow q_2 in (0, pi) of the paper's scenarios).
FREE_ANGLE = 0.5
# Further guesses when the default one does not converge (none when a guess is given).
SEEDS = 16


@dataclasses.dataclass(frozen=True)
class IkSolution:
    """q (n,) [rad or m], x the task point asked for, tool = h(q), residual = |h(q) - x|
    (task difference), steps taken, guess the start, converged = residual <= IK_TOL."""

    q: np.ndarray
    x: np.ndarray
    tool: np.ndarray
    residual: float
    steps: int
    guess: np.ndarray
    converged: bool


def default_guess(arm: AbstractArm) -> np.ndarray:
    """The middle of each joint's limits; ``FREE_ANGLE`` for a revolute joint without any
    (every joint of a planar arm)."""
    lower, upper = _limits(arm)
    bounded = np.isfinite(lower) & np.isfinite(upper)
    middle = np.where(bounded, 0.5 * (np.where(bounded, lower, 0) + np.where(bounded, upper, 0)),
                      FREE_ANGLE)
    # A prismatic joint has both limits (urdf_chain refuses one without).
    return middle


def seeds(arm: AbstractArm) -> np.ndarray:
    """(SEEDS, n) further guesses, tried in order when the default guess does not converge:
    uniform in the joint box (:meth:`AbstractArm.joint_box`), from a fixed random seed, so
    that the same scenario always gives the same q0."""
    lower, upper = (np.asarray(b, float) for b in arm.joint_box())
    return np.random.default_rng(0).uniform(lower, upper, (SEEDS, arm.n_dof))


@jax.jit
def _evaluate(arm, q, x):
    """(r, J) at q: r = task_difference(h(q), x), one compiled call per arm structure."""
    return arm.task_difference(arm.position(q), x), arm.jacobian(q)


def _limits(arm: AbstractArm):
    """(lower, upper) of the joints that have limits (-inf, inf for the others)."""
    lower = np.asarray(getattr(arm, "lower", np.full(arm.n_dof, -np.inf)), float)
    upper = np.asarray(getattr(arm, "upper", np.full(arm.n_dof, np.inf)), float)
    return lower, upper


def solve_ik(arm: AbstractArm, x, guess=None) -> IkSolution:
    """The joint angles q of one arm with h(q) = x (module docstring). ``x`` has
    ``arm.task_dim`` entries, ``guess`` ``arm.n_dof``; both are checked by the caller.
    Without ``guess``: from :func:`default_guess`, then, if that does not converge, from
    each of :func:`seeds` in turn until one does (if none does, the try with the smallest
    residual). Does not raise when it does not converge: see ``converged`` and
    ``residual``."""
    if guess is not None:
        return _solve_from(arm, x, guess)
    best = _solve_from(arm, x, default_guess(arm))
    for seed in seeds(arm):
        if best.converged:
            break
        solution = _solve_from(arm, x, seed)
        if solution.residual < best.residual or not np.isfinite(best.residual):
            best = solution
    return best


def _free_revolute(arm: AbstractArm, lower, upper) -> np.ndarray:
    """(n,) True for the revolute joints without limits (continuous ones included)."""
    revolute = np.asarray(arm.prismatic_joints(), float) == 0
    return revolute & ~np.isfinite(lower) & ~np.isfinite(upper)


def _wrap(q, free):
    return np.where(free, np.mod(q + np.pi, 2 * np.pi) - np.pi, q)


@np.errstate(all="ignore")  # a step that overflows is rejected, not reported by NumPy
def _solve_from(arm: AbstractArm, x, guess) -> IkSolution:
    """Damped least squares from ``guess`` (module docstring)."""
    x = np.asarray(x, float)
    q = np.array(guess, dtype=float)
    start = q.copy()
    lower, upper = _limits(arm)
    free = _free_revolute(arm, lower, upper)
    # A guess of many turns is the same guess wrapped, without its float64 round-off.
    q = np.clip(_wrap(q, free), lower, upper)
    r, jac = (np.asarray(a) for a in _evaluate(arm, q, x))
    norm = float(np.linalg.norm(r))
    mu2, steps = MU0, 0
    eye = np.eye(arm.task_dim)
    while norm > IK_TOL and steps < IK_MAX_STEPS and mu2 <= MU_MAX:
        steps += 1
        try:
            dq = -jac.T @ np.linalg.solve(jac @ jac.T + mu2 * eye, r)
        except np.linalg.LinAlgError:  # J J^T + mu^2 I singular only through overflow
            mu2 *= 10.0
            continue
        trial = np.clip(q + dq, lower, upper)
        r_new, jac_new = (np.asarray(a) for a in _evaluate(arm, trial, x))
        norm_new = float(np.linalg.norm(r_new))
        if np.isfinite(norm_new) and norm_new < norm:
            q, r, jac, norm = trial, r_new, jac_new, norm_new
            mu2 = max(mu2 / 10.0, 1e-300)
        else:
            mu2 *= 10.0
    q = _wrap(q, free)
    tool = np.asarray(arm.position(q))
    residual = float(np.linalg.norm(np.asarray(arm.task_difference(tool, x))))
    return IkSolution(q=q, x=x, tool=tool, residual=residual, steps=steps, guess=start,
                      converged=residual <= IK_TOL)


def beyond_reach(arm: AbstractArm, x) -> str | None:
    """Where the task point ``x`` is farther from the arm's base than its reach
    (:meth:`AbstractArm.reach`, an upper bound), that in words; else None (also for a model
    that does not know its reach)."""
    reach = arm.reach()
    if reach is None:
        return None
    # The point's coordinates are the task's lengths (a pose's angles left out).
    point = np.asarray(x, float)[np.asarray(arm.task_units()) == "m"]
    base = np.asarray(getattr(arm, "base_translation", np.zeros(3)), float)[:point.size]
    offset = point - base
    scale = float(np.max(np.abs(offset), initial=0.0))
    # Scaled first: the norm of [1e200, 1e200] overflows.
    distance = 0.0 if scale == 0 else scale * float(np.linalg.norm(offset / scale))
    if distance <= float(reach):
        return None
    return f"it is {distance:.4g} m from the base, beyond the arm's reach ({float(reach):.4g} m)"


def unreached(arm: AbstractArm, solution: IkSolution) -> str:
    """Why ``solution`` did not converge, in words, for a message: the point beyond the
    arm's reach where the model knows its reach, else that no solution was found."""
    far = beyond_reach(arm, solution.x)
    if far is not None:
        return far
    return ("no joint angles within the joint limits were found that reach it (a point out "
            "of reach, or one that another q0_guess reaches)")


def check_point(value, arm: AbstractArm, field: str, error=RobotError) -> np.ndarray:
    """``value`` as a task point of ``arm``: a list of ``arm.task_dim`` finite numbers."""
    if not isinstance(value, (list, tuple, np.ndarray)) or any(
            isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer))
            for v in value):
        raise error(f"{field} = {value!r}: expected a list of {arm.task_dim} numbers (a point "
                    f"of the task {arm.task_name!r})")
    point = np.asarray(value, float)
    if point.size != arm.task_dim:
        raise error(f"{field} has {point.size} entries; expected {arm.task_dim}, one per "
                    f"coordinate of the task {arm.task_name!r}")
    if not np.all(np.isfinite(point)):
        raise error(f"{field} = {value!r}: entries must be finite")
    return point
