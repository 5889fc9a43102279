"""Model bounds that Theorem 4.1 needs, estimated along a simulated run.

Along a run's saved states: the smallest singular value of each J_i, and a sampled ESTIMATE
of delta, the bound on ||Delta_i|| with Delta_i = M_i r_i' + C_i r_i (eq. (10), r_i from
eq. (5)). The theorem needs delta valid for all time; the estimate is a maximum over sampled
instants and is labelled as such. The estimate on the ideal motion x_i = x_d is in
:mod:`armsync.design.trajectory_bounds`.

Redundant arms (m < n) are handled by both: sigma_min is the smallest of the m singular
values, and Delta_i uses the right pseudo-inverse J^+ in the "reference" form of eq. (6)
(:func:`delta_from_result`).

Bad arguments raise :class:`~armsync.errors.DesignError`; an arm that is not one
:class:`AbstractArm` raises :class:`~armsync.errors.RobotError`. Both are ``ValueError``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from armsync.design.bound_checks import (
    CHUNK,
    agent_arms,
    check_desired,
    in_chunks,
)
from armsync.design.joint_bounds import Extremum
from armsync.desired import Trajectory
from armsync.errors import DesignError
from armsync.robots import AbstractArm, stack_arms

# delta_from_result skips saved instants where |det J_i| is below this (m^2 for the 2-link
# position task): J_i^{-1} in eq. (5) is not defined there. For a redundant arm the same
# threshold applies to sqrt(det(J_i J_i^T)), the product of its m singular values.
DET_THRESHOLD = 1e-9


# --- result types -----------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class ResultConditioning:
    """Per agent, min over the saved instants of a run of sigma_min(J_i(q_i(t)))."""

    agents: tuple[Extremum | None, ...]
    n_samples: int

    @property
    def overall(self) -> Extremum | None:
        """The smallest over agents."""
        found = [e for e in self.agents if e is not None]
        return min(found, key=lambda e: e.value) if found else None

    def to_dict(self) -> dict:
        return dict(quantity="min_t sigma_min(J_i(q_i(t)))", n_samples=self.n_samples,
                    agents=[None if e is None else e.to_dict() for e in self.agents],
                    overall=None if self.overall is None else self.overall.to_dict())


@dataclasses.dataclass(frozen=True)
class ResultDelta:
    """ESTIMATE of delta from a run: per agent, the max over saved instants of ||Delta_i|| with
    Delta_i = M_i r_i' + C_i(q_i, q_i') r_i (eq. (10)), r_i = J_i^{-1}(x_d' - lam e_i) (eq. (5))
    and r_i' = -J_i^{-1}[lam (x_i' - x_d') - x_d'' + J_i' r_i] (below eq. (10)), exact J^{-1}.
    Only valid along that run and at the saved instants. ``n_skipped[i]`` instants of agent i
    were skipped because |det J_i| < ``det_threshold`` or the state was not finite."""

    agents: tuple[Extremum | None, ...]
    n_skipped: tuple[int, ...]
    n_samples: int
    lam: float
    det_threshold: float = DET_THRESHOLD
    kind: str = "estimate"
    label: str = "delta estimate: max_t ||Delta_i|| along a simulated run (saved instants)"

    @property
    def delta(self) -> Extremum | None:
        """max over agents (the network's delta estimate)."""
        found = [e for e in self.agents if e is not None]
        return max(found, key=lambda e: e.value) if found else None

    def to_dict(self) -> dict:
        return dict(kind=self.kind, label=self.label, lam=self.lam, n_samples=self.n_samples,
                    det_threshold=self.det_threshold, n_skipped=list(self.n_skipped),
                    agents=[None if e is None else e.to_dict() for e in self.agents],
                    delta=None if self.delta is None else self.delta.to_dict())


# --- along a simulated run ----------------------------------------------------------------
@jax.jit
def _sigma_min_series(arms, q):
    """(T, N) sigma_min(J_i(q_i(t))) for a stacked arm and q of shape (T, N, n)."""

    def agent(arm, q_i):
        return jnp.linalg.svd(arm.jacobian(q_i), compute_uv=False)[-1]

    return jax.vmap(lambda q_t: jax.vmap(agent)(arms, q_t))(q)


def conditioning_from_result(result, arms: Sequence[AbstractArm] | AbstractArm
                             ) -> ResultConditioning:
    """Per agent, min over the saved instants of sigma_min(J_i(q_i(t))), with the time and q.

    ``result``: a :class:`armsync.result.Result` (or anything with ``t`` (T,) and ``q``
    (T, N, n)); ``arms``: one arm per agent or one stacked arm. Works for redundant arms too
    (sigma_min of the task_dim x n Jacobian). Non-finite states are ignored.
    """
    agents = agent_arms(arms, "arms")
    t, q, _ = _result_arrays(result, agents, need_dq=False)
    sigma = in_chunks(_sigma_min_series, (stack_arms(agents),), (q,),
                       size=max(1, CHUNK // len(agents)))
    sigma = np.where(np.isfinite(sigma), sigma, np.nan)
    out = []
    for i in range(len(agents)):
        if np.all(np.isnan(sigma[:, i])):
            out.append(None)
            continue
        k = int(np.nanargmin(sigma[:, i]))
        out.append(Extremum(float(sigma[k, i]), tuple(map(float, q[k, i])), t=float(t[k]),
                            agent=i + 1))
    return ResultConditioning(tuple(out), len(t))


@jax.jit
def _desired_positions(desired, t):
    return jax.vmap(desired.position)(t)


def _pinv_solve(jac, v):
    """J^+ v = J^T (J J^T)^{-1} v (the exact inverse of the law for a redundant arm)."""
    return jac.T @ jnp.linalg.solve(jac @ jac.T, v)


def _redundant_delta(arm, q_i, dq_i, x_d, x_d_dot, x_d_ddot, lam):
    """Delta_i and sqrt(det(J J^T)) of a redundant arm in the reference form of eq. (6):
    r_i = J^+ (x_d' - lam e_i), r_i' = d/dt r_i along the state (a jvp of J^+ along dq_i, plus
    J^+ (x_d'' - lam (x_i' - x_d'))), Delta_i = M r_i' + C(q_i, dq_i) r_i."""
    jac = arm.jacobian(q_i)
    v = x_d_dot - lam * (arm.position(q_i) - x_d)
    r, pinv_dot_v = jax.jvp(lambda qq: _pinv_solve(arm.jacobian(qq), v), (q_i,), (dq_i,))
    r_dot = pinv_dot_v + _pinv_solve(jac, x_d_ddot - lam * (jac @ dq_i - x_d_dot))
    delta = arm.mass_matrix(q_i) @ r_dot + arm.coriolis(q_i, dq_i) @ r
    return delta, jnp.sqrt(jnp.abs(jnp.linalg.det(jac @ jac.T)))


@jax.jit
def _delta_series(arms, desired, lam, t, q, dq):
    """(T, N, n) Delta_i and (T, N) det J_i along saved states (eqs. (5), (10)); for a
    redundant arm (m < n) :func:`_redundant_delta` and sqrt(det(J J^T))."""

    def agent(arm, q_i, dq_i, x_d, x_d_dot, x_d_ddot):
        if arm.task_dim < arm.n_dof:
            return _redundant_delta(arm, q_i, dq_i, x_d, x_d_dot, x_d_ddot, lam)
        jac = arm.jacobian(q_i)
        e = arm.position(q_i) - x_d
        x_dot = jac @ dq_i
        r = jnp.linalg.solve(jac, x_d_dot - lam * e)  # eq. (5)
        jac_dot = jax.jvp(arm.jacobian, (q_i,), (dq_i,))[1]
        r_dot = -jnp.linalg.solve(jac, lam * (x_dot - x_d_dot) - x_d_ddot + jac_dot @ r)
        delta = arm.mass_matrix(q_i) @ r_dot + arm.coriolis(q_i, dq_i) @ r
        return delta, jnp.linalg.det(jac)

    def at(t_k, q_k, dq_k):
        x_d, x_d_dot, x_d_ddot = desired.evaluate(t_k)
        return jax.vmap(lambda a, qi, dqi: agent(a, qi, dqi, x_d, x_d_dot, x_d_ddot))(
            arms, q_k, dq_k)

    return jax.vmap(at)(t, q, dq)


def delta_from_result(result, arms: Sequence[AbstractArm] | AbstractArm, desired: Trajectory,
                      lam: float) -> ResultDelta:
    """ESTIMATE of delta from a run: per agent, max over saved instants of ||Delta_i(t)||
    (eq. (10) with r_i of eq. (5) and r_i' as written under eq. (10), exact J_i^{-1}), with
    the time and q. Instants with |det J_i| < ``DET_THRESHOLD`` are skipped and counted.

    ``result``: a :class:`armsync.result.Result` (or anything with ``t``, ``q``, ``dq``;
    a ``xd`` (T, m) attribute, if present, is checked against ``desired``); ``arms``: one arm
    per agent or one stacked arm; ``lam``: the lambda of the run.

    Redundant arms (m < n): r_i = J_i^+ (x_d' - lam e_i) with the right pseudo-inverse, the
    "reference" form of eq. (6) (s_i = dq_i - r_i), in which M s' + C s = tau - Delta_i
    holds with Delta_i = M r_i' + C r_i exactly as for a square arm; the "error" form
    s_i = J^+ (de_i + lam e_i) differs from dq_i - r_i by (I - J^+ J) dq_i and has no such
    Delta. Instants with sqrt(det(J_i J_i^T)) < ``DET_THRESHOLD`` are skipped.
    """
    agents = agent_arms(arms, "arms")
    check_desired(desired, agents[0])
    if isinstance(lam, bool) or not isinstance(lam, (int, float, np.floating, np.integer)) \
            or not (math.isfinite(lam) and lam > 0):
        raise DesignError(f"lam = {lam!r}: expected a finite number > 0 (the lambda of eq. (5))")
    t, q, dq = _result_arrays(result, agents, need_dq=True)
    xd = getattr(result, "xd", None)
    if xd is not None:
        expected = in_chunks(_desired_positions, (desired,), (t,))
        xd = np.asarray(xd, dtype=float)
        # result.xd was computed from the same expression in float64; 1e-9 m only tolerates
        # a different evaluation order, not a different trajectory.
        if xd.shape != expected.shape:
            raise DesignError(f"result.xd has shape {xd.shape}: expected {expected.shape} "
                              "from desired at result.t")
        gap = float(np.nanmax(np.abs(xd - expected)))
        if gap > 1e-9:
            raise DesignError(f"desired differs from result.xd by up to {gap:.3g} m: expected "
                              "the trajectory the run tracked")
    delta, det = in_chunks(_delta_series, (stack_arms(agents), desired, float(lam)),
                            (t, q, dq), size=max(1, CHUNK // len(agents)))
    norms = np.linalg.norm(delta, axis=-1)
    usable = (np.abs(det) >= DET_THRESHOLD) & np.isfinite(norms)
    out, skipped = [], []
    for i in range(len(agents)):
        skipped.append(int(np.sum(~usable[:, i])))
        if not usable[:, i].any():
            out.append(None)
            continue
        k = int(np.argmax(np.where(usable[:, i], norms[:, i], -np.inf)))
        out.append(Extremum(float(norms[k, i]), tuple(map(float, q[k, i])), t=float(t[k]),
                            agent=i + 1))
    return ResultDelta(tuple(out), tuple(skipped), len(t), float(lam))


def _result_arrays(result, agents, *, need_dq: bool):
    try:
        t = np.asarray(result.t, dtype=float)
        q = np.asarray(result.q, dtype=float)
        dq = np.asarray(result.dq, dtype=float) if need_dq else None
    except AttributeError as error:
        raise DesignError(f"result: {error}; expected a Result (t, q, dq)") from None
    n_agents, n_dof = len(agents), agents[0].n_dof
    if t.ndim != 1 or t.size == 0:
        raise DesignError(f"result.t has shape {t.shape}: expected (T,) with T >= 1")
    expected = (t.size, n_agents, n_dof)
    for name, a in (("q", q), ("dq", dq)):
        if a is not None and a.shape != expected:
            raise DesignError(f"result.{name} has shape {a.shape}: expected (T, N, n) = "
                              f"{expected} for {n_agents} arm(s) of {n_dof} joints")
    return t, q, dq

