"""Model bounds that Theorem 4.1 needs along the desired trajectory x_d.

Along the desired trajectory: the smallest singular value of J on the inverse kinematics of
x_d (per branch), and a sampled ESTIMATE of delta, the bound on ||Delta_i|| with
Delta_i = M_i r_i' + C_i r_i (eq. (10), r_i from eq. (5)), on the ideal motion x_i = x_d. The
theorem needs delta valid for all time; the estimate is a maximum over sampled instants and
is labelled as such. The other estimate, along a simulated run, is in
:mod:`armsync.design.run_bounds`; joint-space bounds are in :mod:`armsync.design.joint_bounds`.

Inverse-kinematics branches. For the planar family every non-redundant case (2 links with
task "position", 3 links with "pose") has det J = l1 l2 sin q2 and, at each reachable x, one
solution (mod 2 pi) on each side of det J = 0. Branches are therefore named by the sign of
det J: ``"det J > 0"`` is q2 in (0, pi), the "elbow" branch of the paper scenarios' q0.

Redundant arms (m < n, e.g. a 7-joint arm with a 3-D position task): x_d(t) has a whole
(n - m)-dimensional family of inverse kinematics solutions, so there are no branches and no
single ideal motion. What is computed instead, given a start configuration per agent
(``q_start``), is the **nominal motion** (:func:`nominal_motion`): the motion on x = x_d with
the least-norm joint velocity q' = J^+ x_d' (J^+ = J^T (J J^T)^{-1}, the exact inverse of
the law for a redundant arm, so this is the motion with s_i = 0 and e_i = 0 in the
"reference" form of eq. (6)), from the solution of x_d(t0) that Gauss-Newton least-norm
steps reach from q_start. It is one motion among the possible ones; its sigma_min(J) and
Delta are labelled as on it. Without ``q_start`` a redundant arm raises
:class:`~armsync.errors.RobotError`.

Bad arguments raise :class:`~armsync.errors.DesignError`; an arm that is not one
:class:`AbstractArm`, or is redundant where a square Jacobian is needed, raises
:class:`~armsync.errors.RobotError`. Both are ``ValueError``.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from scipy.stats import qmc

from armsync.design.bound_checks import (
    CHUNK,
    check_arm,
    check_desired,
    check_int,
    check_square,
    in_chunks,
)
from armsync.design.joint_bounds import Extremum
from armsync.design.trajectory_types import (BranchExtremum, IdealMotion, IdealMotionDelta,
                                             TrajectoryConditioning)
from armsync.desired import Trajectory
from armsync.errors import DesignError
from armsync.robots import AbstractArm

BRANCHES = ("det J > 0", "det J < 0")
_BRANCH_SIGNS = (1.0, -1.0)

# Numerical IK: multi-start Gauss-Newton (tiny Levenberg damping, clipped steps) from
# 2 * IK_SEED_PAIRS seeds, IK_ITERATIONS fixed iterations; a seed has converged when its
# residual is below IK_TOL (m, or rad for the orientation). Quadratic convergence from within
# ~0.5 rad takes < 10 iterations; the rest is for seeds that start far or near a singularity.
IK_SEED_PAIRS = 8
IK_ITERATIONS = 60
IK_DAMPING = 1e-10
IK_MAX_STEP = 0.5  # rad
IK_TOL = 1e-9

# Nominal motion of a redundant arm: q' = J^+ (x_d' - NOMINAL_GAIN e) integrated by classical
# Runge-Kutta with NOMINAL_SUBSTEPS steps between samples. e stays at the integration error
# (~1e-12 m for a 5 ms sample step on the paper-scale trajectories), the feedback keeps it
# there; a sample counts as on x_d while |e| < NOMINAL_TOL [m].
NOMINAL_GAIN = 10.0  # 1/s
NOMINAL_SUBSTEPS = 2
NOMINAL_TOL = 1e-6


# --- the desired trajectory: inverse kinematics and the ideal motion ----------------------
def _ik_residual(arm: AbstractArm, q, x):
    return arm.task_difference(arm.position(q), x)


def _ik_seeds(n):
    """Seeds in pairs mirrored in q2..qn (q -> (q1, -q2, ..., -qn)), so both signs of
    det J = l1 l2 sin q2 start somewhere."""
    sobol = qmc.Sobol(n, scramble=True, rng=np.random.default_rng(0))
    half = -np.pi + 2 * np.pi * sobol.random(IK_SEED_PAIRS)
    mirror = half.copy()
    mirror[:, 1:] *= -1
    return jnp.asarray(np.concatenate([half, mirror]))


def _ik_numeric(arm: AbstractArm, x, seeds):
    """Multi-start Gauss-Newton IK: per branch, one converged seed with that sign of det J."""
    eye = jnp.eye(arm.n_dof)

    def solve(q0):
        def step(_, q):
            jac = arm.jacobian(q)
            dq = -jnp.linalg.solve(jac.T @ jac + IK_DAMPING * eye,
                                   jac.T @ _ik_residual(arm, q, x))
            norm = jnp.linalg.norm(dq)
            return q + dq * jnp.minimum(1.0, IK_MAX_STEP / jnp.maximum(norm, 1e-300))

        q = lax.fori_loop(0, IK_ITERATIONS, step, q0)
        return q, jnp.linalg.norm(_ik_residual(arm, q, x)), jnp.linalg.det(arm.jacobian(q))

    qs, residual, det = jax.vmap(solve)(seeds)
    converged = residual < IK_TOL
    picked, solved = [], []
    for sign in _BRANCH_SIGNS:
        ok = converged & (sign * det > 0)
        picked.append(qs[jnp.argmax(ok)])
        solved.append(jnp.any(ok))
    return jnp.stack(picked), jnp.stack(solved), jnp.any(converged)


def _wrap_revolute(arm: AbstractArm, qs):
    """Revolute joint angles into [-pi, pi); prismatic coordinates (a model's ``prismatic``
    (n,) field, as :class:`~armsync.robots.UrdfArm` has) as they are."""
    wrapped = jnp.mod(qs + jnp.pi, 2 * jnp.pi) - jnp.pi
    prismatic = getattr(arm, "prismatic", None)
    return wrapped if prismatic is None else jnp.where(prismatic > 0, qs, wrapped)


def _motion_at(arm: AbstractArm, q, x_dot, x_ddot):
    """q_d', q_d'', sigma_min(J), Delta at one configuration of the ideal motion."""
    jac = arm.jacobian(q)
    dq = jnp.linalg.solve(jac, x_dot)
    jac_dot = jax.jvp(arm.jacobian, (q,), (dq,))[1]
    ddq = jnp.linalg.solve(jac, x_ddot - jac_dot @ dq)
    delta = arm.mass_matrix(q) @ ddq + arm.coriolis(q, dq) @ dq
    sigma = jnp.linalg.svd(jac, compute_uv=False)[-1]
    return dq, ddq, sigma, delta


@jax.jit
def _ideal_motion_arrays(arm, desired, ts):
    seeds = _ik_seeds(arm.n_dof)

    def at(t):
        x, x_dot, x_ddot = desired.evaluate(t)
        closed = arm.inverse_kinematics(x)
        qs, solved, reachable = closed if closed is not None else _ik_numeric(arm, x, seeds)
        qs = _wrap_revolute(arm, qs)  # report revolute q_d in [-pi, pi)
        dq, ddq, sigma, delta = jax.vmap(lambda q: _motion_at(arm, q, x_dot, x_ddot))(qs)
        return qs, dq, ddq, sigma, delta, solved, reachable

    return jax.vmap(at)(ts)


def ideal_motion(arm: AbstractArm, desired: Trajectory, ts) -> IdealMotion:
    """The perfectly tracking motion q_d(t) (x_i = x_d) at the times ``ts`` [s], per IK
    branch, with q_d', q_d'', sigma_min(J(q_d)) and Delta (eq. (10) with r = q_d').

    Non-redundant arms only (n_dof == task_dim). The 2-link position task uses the law of
    cosines (both elbow branches); other cases multi-start Gauss-Newton at every sample
    (vectorised over time), one solution per sign of det J. Derivatives are exact:
    q_d' = J^{-1} x_d', q_d'' = J^{-1}(x_d'' - J' q_d') with J' by a jvp of ``arm.jacobian``.
    """
    check_arm(arm, "arm")
    check_square(arm, "ideal_motion")
    check_desired(desired, arm)
    ts = np.asarray(ts, dtype=float)
    if ts.ndim != 1 or ts.size == 0 or not np.all(np.isfinite(ts)):
        raise DesignError(f"ts has shape {ts.shape}: expected a non-empty 1-D array of finite "
                          "times [s]")
    closed = arm.inverse_kinematics(jnp.zeros(arm.task_dim)) is not None
    problems = len(BRANCHES) if closed else 2 * IK_SEED_PAIRS  # IK problems per time
    out = in_chunks(_ideal_motion_arrays, (arm, desired), (ts,), size=CHUNK // problems)
    qs, dq, ddq, sigma, delta, solved, reachable = out
    solved = np.swapaxes(solved, 0, 1)  # (B, T)

    def branch_major(a):
        a = np.moveaxis(a, 1, 0).copy()
        a[~solved] = np.nan
        return a

    return IdealMotion(
        ts=ts, branches=BRANCHES, reachable=reachable, solved=solved,
        q=branch_major(qs), dq=branch_major(dq), ddq=branch_major(ddq),
        sigma_min=branch_major(sigma), delta=branch_major(delta),
        ik_method=f"closed form ({type(arm).__name__}.inverse_kinematics)" if closed
        else f"Gauss-Newton, {2 * IK_SEED_PAIRS} seeds, tol {IK_TOL:g}",
    )


# --- the nominal motion of a redundant arm --------------------------------------------------
def _pinv_solve(jac, v):
    """J^+ v = J^T (J J^T)^{-1} v for a full-row-rank m x n J (NaN/inf where rank drops)."""
    return jac.T @ jnp.linalg.solve(jac @ jac.T, v)


def _ik_from(arm: AbstractArm, x, q0):
    """Gauss-Newton least-norm steps q <- q - J^+ (h(q) - x) from q0 (clipped to IK_MAX_STEP
    rad): the solution of h(q) = x that the resolved-rate flow reaches from q0."""
    def step(_, q):
        dq = -_pinv_solve(arm.jacobian(q), _ik_residual(arm, q, x))
        norm = jnp.linalg.norm(dq)
        return q + dq * jnp.minimum(1.0, IK_MAX_STEP / jnp.maximum(norm, 1e-300))

    return lax.fori_loop(0, IK_ITERATIONS, step, q0)


def _nominal_rate(arm, desired, t, q):
    x, x_dot, _ = desired.evaluate(t)
    return _pinv_solve(arm.jacobian(q), x_dot - NOMINAL_GAIN * (arm.position(q) - x))


@jax.jit
def _nominal_path(arm, desired, ts, q_start):
    """(T, n) q of the nominal motion from the IK solution of x_d(ts[0]) reached from q_start;
    classical RK4 with NOMINAL_SUBSTEPS steps between samples."""
    q0 = _ik_from(arm, desired.position(ts[0]), q_start)

    def between(q, span):
        ta, tb = span
        h = (tb - ta) / NOMINAL_SUBSTEPS
        for k in range(NOMINAL_SUBSTEPS):
            t = ta + k * h
            k1 = _nominal_rate(arm, desired, t, q)
            k2 = _nominal_rate(arm, desired, t + h / 2, q + h / 2 * k1)
            k3 = _nominal_rate(arm, desired, t + h / 2, q + h / 2 * k2)
            k4 = _nominal_rate(arm, desired, t + h, q + h * k3)
            q = q + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return q, q

    _, rest = lax.scan(between, q0, (ts[:-1], ts[1:]))
    return jnp.concatenate([q0[None], rest])


@jax.jit
def _nominal_terms(arm, desired, ts, qs):
    """Per sample of a nominal path: q' = J^+ x_d', q'' = d/dt (J^+ x_d') (a jvp of J^+ along
    q', plus J^+ x_d''), sigma_min(J), Delta = M q'' + C(q, q') q' and |h(q) - x_d|."""

    def at(t, q):
        x, x_dot, x_ddot = desired.evaluate(t)
        dq, jdot_term = jax.jvp(lambda qq: _pinv_solve(arm.jacobian(qq), x_dot), (q,),
                                (_pinv_solve(arm.jacobian(q), x_dot),))
        ddq = jdot_term + _pinv_solve(arm.jacobian(q), x_ddot)
        delta = arm.mass_matrix(q) @ ddq + arm.coriolis(q, dq) @ dq
        sigma = jnp.linalg.svd(arm.jacobian(q), compute_uv=False)[-1]
        error = jnp.linalg.norm(_ik_residual(arm, q, x))
        return dq, ddq, sigma, delta, error

    return jax.vmap(at)(ts, qs)


def nominal_motion(arm: AbstractArm, desired: Trajectory, ts, q_start, *,
                   labels=None) -> IdealMotion:
    """The nominal motion of a redundant arm at the times ``ts`` [s] from each start
    configuration (``q_start`` (n,) or (B, n)): q' = J^+ x_d' on x = x_d (the motion with
    s_i = 0 and e_i = 0 of the "reference" form of eq. (6) with the exact inverse J^+), from
    the solution of x_d(ts[0]) that least-norm Gauss-Newton steps reach from the start.
    Integrated by RK4 with a weak task-space feedback (NOMINAL_GAIN) that holds e at the
    integration error; q_d' = J^+ x_d' and q_d'' = d/dt (J^+ x_d') exactly on the path, and
    Delta = M q_d'' + C q_d' as for :func:`ideal_motion` (r_i = q_d' there). Samples where
    |e| >= NOMINAL_TOL or the terms are not finite (J loses rank) are not solved; the path
    stops being meaningful after them. ``labels``: the name of each start (default
    "nominal from start k"). Works for square arms too (q' = J^{-1} x_d', the IK branch the
    start lies on), though :func:`ideal_motion` is the way for them.
    """
    check_arm(arm, "arm")
    check_desired(desired, arm)
    ts = np.asarray(ts, dtype=float)
    if ts.ndim != 1 or ts.size < 2 or not np.all(np.isfinite(ts)) or np.any(np.diff(ts) <= 0):
        raise DesignError(f"ts has shape {ts.shape}: expected an increasing 1-D array of at "
                          "least 2 finite times [s]")
    starts = np.asarray(q_start, dtype=float)
    if starts.ndim == 1:
        starts = starts[None]
    if starts.ndim != 2 or starts.shape[1] != arm.n_dof or not np.all(np.isfinite(starts)):
        raise DesignError(f"q_start has shape {np.shape(q_start)}: expected (n,) or (B, n) "
                          f"finite joint coordinates with n = {arm.n_dof}")
    if labels is None:
        labels = tuple(f"nominal from start {k + 1}" for k in range(len(starts)))
    labels = tuple(str(v) for v in labels)
    if len(labels) != len(starts):
        raise DesignError(f"labels has {len(labels)} names: expected {len(starts)}, one per "
                          "start")
    paths = np.stack([np.asarray(_nominal_path(arm, desired, jnp.asarray(ts), jnp.asarray(q)))
                      for q in starts])  # (B, T, n)
    terms = [in_chunks(_nominal_terms, (arm, desired), (ts, path), size=CHUNK // 4)
             for path in paths]
    dq, ddq, sigma, delta, error = (np.stack([t[k] for t in terms]) for k in range(5))
    finite = (np.all(np.isfinite(paths), axis=-1) & np.all(np.isfinite(delta), axis=-1)
              & np.isfinite(sigma) & np.isfinite(error))
    solved = finite & (error < NOMINAL_TOL)
    # once off x_d (or through a rank loss) the path does not come back to the nominal one
    solved = np.cumprod(solved, axis=1).astype(bool)
    lower, upper = (np.asarray(v, dtype=float) for v in arm.joint_box())
    outside = np.sum(solved & np.any((paths < lower - 1e-9) | (paths > upper + 1e-9), axis=-1),
                     axis=1)

    def masked(a):
        a = np.array(a, dtype=float)
        a[~solved] = np.nan
        return a

    return IdealMotion(
        ts=ts, branches=labels, reachable=np.ones(ts.size, dtype=bool), solved=solved,
        q=masked(paths), dq=masked(dq), ddq=masked(ddq), sigma_min=masked(sigma),
        delta=masked(delta),
        ik_method=(f"nominal motion q' = J^+ (x_d' - {NOMINAL_GAIN:g} e) (RK4, "
                   f"{NOMINAL_SUBSTEPS} steps per sample) from the least-norm Gauss-Newton "
                   "solution of x_d(t0) nearest each start"),
        nominal=True, task_error=masked(error), outside_box=outside)


def trajectory_conditioning(arm: AbstractArm, desired: Trajectory, t0: float, t1: float, *,
                            n_times: int = 2001, q_start=None,
                            start_labels=None) -> TrajectoryConditioning:
    """min over ``n_times`` evenly spaced t in [t0, t1] of sigma_min(J(q_d(t))), per IK
    branch, with the time and q_d where attained; unreachable samples are reported, not
    folded in. This is how far from singular the exact J^{-1} of eqs. (5), (6), (9) is when
    tracking is perfect. A redundant arm has no branches: with ``q_start`` ((n,) or (B, n)
    start configurations) the minimum is taken on the :func:`nominal_motion` from each, one
    "branch" per start (named by ``start_labels``); without, it raises :class:`RobotError`
    (the IK is not unique: use :func:`conditioning_from_result` on a run)."""
    motion = _sampled_motion(arm, desired, t0, t1, n_times, "trajectory_conditioning",
                             q_start, start_labels)
    return conditioning_of_motion(motion)


def conditioning_of_motion(motion: IdealMotion) -> TrajectoryConditioning:
    """:func:`trajectory_conditioning` of a motion already computed (:func:`ideal_motion`,
    :func:`nominal_motion`), on its samples."""
    branches = tuple(
        _branch_extremum(motion, b, motion.sigma_min[b], np.nanargmin)
        for b in range(len(motion.branches))
    )
    return TrajectoryConditioning(branches, float(motion.ts[0]), float(motion.ts[-1]),
                                  len(motion.ts), motion.ik_method, *_unreachable_runs(motion))


def delta_ideal_motion(arm: AbstractArm, desired: Trajectory, t0: float, t1: float, *,
                       n_times: int = 2001, q_start=None,
                       start_labels=None) -> IdealMotionDelta:
    """ESTIMATE of delta (eq. (10)) on the perfectly tracking motion, per IK branch: the max
    over ``n_times`` evenly spaced t in [t0, t1] of ||M(q_d) q_d'' + C(q_d, q_d') q_d'|| [N m]
    with the time. Independent of lambda; a lower estimate of the smallest admissible delta
    (the theorem needs a bound for all t and all motions, not sampled values). A redundant
    arm: on the :func:`nominal_motion` from each of ``q_start`` (as in
    :func:`trajectory_conditioning`); without ``q_start`` it raises :class:`RobotError`."""
    motion = _sampled_motion(arm, desired, t0, t1, n_times, "delta_ideal_motion",
                             q_start, start_labels)
    return delta_of_motion(motion)


def delta_of_motion(motion: IdealMotion) -> IdealMotionDelta:
    """:func:`delta_ideal_motion` of a motion already computed, on its samples."""
    norms = np.linalg.norm(motion.delta, axis=-1)
    branches = tuple(
        _branch_extremum(motion, b, norms[b], np.nanargmax) for b in range(len(motion.branches))
    )
    out = IdealMotionDelta(branches, float(motion.ts[0]), float(motion.ts[-1]),
                           len(motion.ts), motion.ik_method, *_unreachable_runs(motion))
    if motion.nominal:
        out = dataclasses.replace(out, label="delta estimate: max_t ||Delta|| on the nominal "
                                  "motion q' = J^+ x_d' on x_i = x_d (sampled; redundant arm)")
    return out


def sampled_motion(arm: AbstractArm, desired: Trajectory, t0: float, t1: float, *,
                   n_times: int = 2001, q_start=None, start_labels=None) -> IdealMotion:
    """The motion the two functions above sample, at ``n_times`` evenly spaced t in [t0, t1]:
    :func:`ideal_motion` for a square arm, :func:`nominal_motion` from ``q_start`` for a
    redundant one (``q_start`` required then, and not accepted for a square arm)."""
    return _sampled_motion(arm, desired, t0, t1, n_times, "sampled_motion", q_start,
                           start_labels)


def _sampled_motion(arm, desired, t0, t1, n_times, caller, q_start=None, start_labels=None):
    check_arm(arm, "arm")
    redundant = arm.n_dof > arm.task_dim
    if not redundant and q_start is not None:
        raise DesignError(f"q_start = {q_start!r}: only for a redundant arm; {arm.describe()} "
                          "has a square Jacobian and exact inverse-kinematics branches")
    if q_start is None:
        check_square(arm, caller)
    for name, value in (("t0", t0), ("t1", t1)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating,
                                                             np.integer)) \
                or not math.isfinite(value):
            raise DesignError(f"{name} = {value!r}: expected a finite time [s]")
    if not t1 > t0:
        raise DesignError(f"t1 = {t1!r} is not after t0 = {t0!r}: expected t1 > t0")
    n_times = check_int(n_times, "n_times", minimum=2)
    ts = np.linspace(float(t0), float(t1), n_times)
    if redundant:
        return nominal_motion(arm, desired, ts, q_start, labels=start_labels)
    return ideal_motion(arm, desired, ts)


def _branch_extremum(motion: IdealMotion, b: int, values, arg) -> BranchExtremum:
    usable = motion.solved[b] & np.isfinite(values)  # not finite: J exactly singular there
    n_unsolved = int(np.sum(motion.reachable & ~usable))
    if not usable.any():
        return BranchExtremum(motion.branches[b], None, n_unsolved)
    i = int(arg(np.where(usable, values, np.nan)))
    extremum = Extremum(float(values[i]), tuple(map(float, motion.q[b, i])),
                        t=float(motion.ts[i]))
    return BranchExtremum(motion.branches[b], extremum, n_unsolved)


def _unreachable_runs(motion: IdealMotion):
    """((first, last) sample time of each run of unreachable samples, their count)."""
    bad = ~motion.reachable
    edges = np.diff(np.concatenate([[0], bad.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    runs = tuple((float(motion.ts[a]), float(motion.ts[b])) for a, b in zip(starts, stops))
    return runs, int(bad.sum())
