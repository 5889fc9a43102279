"""Gain synthesis for condition (A1) of Theorem 4.1: :func:`synthesize_gains`.

(A1) asks ``lambda_min(c L^S + K - eps/2 I) >= Mbar xi1 / 2``; with the caller's
``target = Mbar xi1 / 2 + eps / 2`` it reads

    lambda_min(c L^S + K) >= target,   L^S = (L + L^T) / 2,   K = diag(k_1..k_N),

with ``k_i = 0`` for unpinned agents, ``L`` the digraph Laplacian (zero row sums,
``l_ii`` = in-degree, eq. (8)/(11)). ``g(c, k) = lambda_min(c L^S + K)`` is concave in
``(c, k)`` (a minimum of linear functions ``v^T (c L^S + K) v``) and nondecreasing in each
``k_i``, so every problem here is convex:

- :func:`synthesize_gains`: the smallest ``c`` and/or ``k`` for a given pinned set, by an SDP
  (cvxpy, CLARABEL or SCS) or by one-dimensional eigenvalue searches (``"bisection"``, the
  cross-check, for uniform ``k`` or a fixed side, any N).
- :func:`armsync.design.pinning.minimal_pinning`: the smallest pinned set for which (A1) can
  hold with ``c <= c_max``, ``k_i <= k_max`` (Remark 4.1 order, greedy, or exhaustive).

The pieces: the problem, its validation and the feasibility facts checked before any solver
runs in :mod:`armsync.design.gain_problem`; the SDP in :mod:`armsync.design.gain_sdp`; the
eigenvalue searches in :mod:`armsync.design.gain_bisection`; here the driver, the result
and the independent verification of the returned gains.

Agents are 1-based in messages and ``to_dict``; arrays are 0-based.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from armsync.io import json_ready
from armsync.design.eigen import LaplacianEigen
from armsync.design.gain_bisection import solve_bisection
from armsync.design.gain_problem import (
    GainInfeasible,
    GainProblem,
    precheck,
    validate_gain_problem,
)
from armsync.design.gain_sdp import solve_sdp
from armsync.errors import DesignError
from armsync.graph import Digraph

__all__ = [
    "CAP_RTOL",
    "NUDGE_MAX",
    "VERIFY_DENSE_MAX_AGENTS",
    "DesignError",
    "GainDesign",
    "synthesize_gains",
]

# The verification of a design (one eigenvalue) uses LAPACK on a dense copy up to this N:
# independent of the searches' ARPACK, exact to rounding, and one call costs < 1 s here.
VERIFY_DENSE_MAX_AGENTS = 2000

# An SDP solution is verified by an independent eigenvalue computation. When lambda_min
# falls short of target (the LMI holds only to the solver's feasibility tolerance), the free
# gains are multiplied by 1 + s for s = 1e-12, 1e-11, ..., NUDGE_MAX: lambda_min is
# positively homogeneous, so scaling (c, k) by 1 + s raises it by exactly that factor, the
# smallest change that keeps the design's shape; a gap larger than NUDGE_MAX is reported
# as status "inaccurate" instead (the solver did not solve the problem).
NUDGE_MAX = 1e-4
# Cap violations of an SDP answer above this (relative) are reported; the gains are clipped
# to the caps before the verification in any case.
CAP_RTOL = 1e-6


@dataclasses.dataclass(frozen=True, eq=False)
class GainDesign:
    """Gains ``(c, k)`` meeting (A1) ``lambda_min(c L^S + K) >= target`` for a pinned set.

    Attributes:
        status: ``"ok"``; ``"infeasible"`` (no gains within the options meet (A1); ``reason``
            says why, ``agent`` names the agent, 1-based, when one is to blame);
            ``"inaccurate"`` (the solver's answer misses target by more than NUDGE_MAX even
            after the nudge); ``"failed"`` (the solver raised or returned no solution).
        reason: readable explanation ("" when ok; notes on nudges go to ``notes``).
        target: the right side of (A1) as given.
        c: coupling strength; k: ``(N,)`` gains, 0 for unpinned agents; pinned: ``(N,)``
            mask. For an infeasible design with capped gains, (c, k) is the best point
            found within the caps (None/absent when there is none to show).
        lambda_min: ``lambda_min(c L^S + K)`` recomputed independently of the solver.
        objective_value: c, sum(k) or w_c c + w_k sum(k), by ``objective``.
        stages: per solve/search stage: what it minimised, value, status, times.
        nudge: the relative scale-up applied to the free gains after verification (0 if none).
        timings: ``wall_s`` (whole call) and ``solve_s`` (inside the solvers, SDP only).
        n_eigen: eigenvalue computations made (searches, checks and the verification).
    """

    status: str
    reason: str
    target: float
    c: float | None
    k: np.ndarray | None
    pinned: np.ndarray
    lambda_min: float | None
    objective: str
    objective_value: float | None
    weights: tuple[float, float]
    uniform_k: bool
    c_max: float | None
    k_max: float | None
    c_fixed: float | None
    k_fixed: bool
    method: str
    solver: str | None
    solver_status: str | None
    eigen_solver: str
    stages: tuple[dict, ...] = ()
    nudge: float = 0.0
    agent: int | None = None
    notes: tuple[str, ...] = ()
    timings: dict = dataclasses.field(default_factory=dict)
    n_eigen: int = 0

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def margin(self) -> float | None:
        """``lambda_min - target`` (>= 0 when the design meets (A1))."""
        return None if self.lambda_min is None else self.lambda_min - self.target

    def to_dict(self) -> dict:
        """JSON-safe dict; ``pinned_agents`` are 1-based, ``k`` per agent in agent order."""
        return json_ready(dict(
            status=self.status, reason=self.reason, agent=self.agent, target=self.target,
            c=self.c, k=None if self.k is None else self.k,
            pinned_agents=np.flatnonzero(self.pinned) + 1,
            lambda_min=self.lambda_min, margin=self.margin, objective=self.objective,
            objective_value=self.objective_value, weights=list(self.weights),
            uniform_k=self.uniform_k, c_max=self.c_max, k_max=self.k_max,
            c_fixed=self.c_fixed, k_fixed=self.k_fixed, method=self.method,
            solver=self.solver, solver_status=self.solver_status,
            eigen_solver=self.eigen_solver, stages=[dict(s) for s in self.stages],
            nudge=self.nudge, notes=list(self.notes), timings=dict(self.timings),
            n_eigen=self.n_eigen,
        ))


def synthesize_gains(
    graph: Digraph,
    pinned,
    target: float,
    *,
    objective: str = "c",
    weights: tuple[float, float] = (1.0, 1.0),
    uniform_k: bool = False,
    c_max: float | None = None,
    k_max: float | None = None,
    k_fixed=None,
    c_fixed: float | None = None,
    method: str = "sdp",
    solver: str = "CLARABEL",
    solver_options: dict | None = None,
) -> GainDesign:
    """The smallest gains meeting (A1) ``lambda_min(c L^S + K) >= target`` (Theorem 4.1).

    Args:
        graph: the communication digraph; pinned: ``(N,)`` bool mask of pinned agents
            (Remark 4.1: e.g. ``graph.pin(l)``). target: ``Mbar xi1 / 2 + eps / 2`` >= 0.
        objective: ``"c"``: minimise c, then (c held within SECOND_STAGE_RTOL of its
            optimum) sum(k), so the answer is unique; ``"k"``: minimise sum(k), then c;
            ``"mix"``: ``weights[0] c + weights[1] sum(k)``.
        uniform_k: one gain shared by all pinned agents (the paper's style).
        c_max, k_max: caps on c and on each k_i. k_fixed (scalar on the pinned agents, or
            ``(N,)``) or c_fixed: hold one side; the objective then acts on the other.
        method: ``"sdp"`` (cvxpy; per-agent or uniform k) or ``"bisection"`` (eigenvalue
            searches, any N; uniform k or a fixed side only).
        solver: ``"CLARABEL"`` (interior point) or ``"SCS"`` (first order), SDP only.
        solver_options: passed to the solver over CLARABEL_OPTIONS / SCS_OPTIONS (e.g.
            ``{"time_limit_secs": 60}`` for SCS, ``{"time_limit": 60}`` for CLARABEL).

    Infeasible options return ``status="infeasible"`` with the reason, decided from the
    bounds in the :mod:`armsync.design.gain_problem` docstring before any solver runs. The
    returned gains are always checked by an independent eigenvalue computation
    (``lambda_min`` field); an SDP answer a hair short of target is scaled up by at most
    NUDGE_MAX (see the constant).
    """
    t0 = time.perf_counter()
    prob = validate_gain_problem(graph, pinned, target, objective, weights, uniform_k, c_max,
                                 k_max, k_fixed, c_fixed, method, solver)
    if solver_options is not None and not isinstance(solver_options, dict):
        raise DesignError(f"solver_options = {solver_options!r}: expected a dict or None")
    prob.solver_options = dict(solver_options or {})
    solver_name = prob.solver if prob.method == "sdp" else None
    base = dict(target=prob.target, pinned=prob.pinned, objective=prob.objective,
                weights=prob.weights, uniform_k=prob.uniform_k, c_max=prob.c_max,
                k_max=prob.k_max, c_fixed=prob.c_fixed, k_fixed=prob.k_fixed is not None,
                method=prob.method, solver=solver_name, eigen_solver=prob.eig.kind)
    try:
        precheck(prob)
        if prob.method == "sdp":
            c, k, stages, status, notes = solve_sdp(prob)
        else:
            c, k, stages = solve_bisection(prob)
            status, notes = "ok", []
    except GainInfeasible as inf:
        lam = inf.lam
        if lam is None and inf.c is not None:
            lam = prob.eig(inf.c, inf.k)[0]
        return GainDesign(
            status="infeasible", reason=inf.reason, c=inf.c, k=inf.k, lambda_min=lam,
            objective_value=None, solver_status=None, agent=inf.agent,
            timings=dict(wall_s=time.perf_counter() - t0), n_eigen=prob.eig.count, **base,
        )
    solve_s = sum(s.get("solve_s", 0.0) or 0.0 for s in stages)
    if c is None:  # the solver failed
        return GainDesign(
            status=status, reason="; ".join(notes), c=None, k=None, lambda_min=None,
            objective_value=None, solver_status=stages[-1].get("status") if stages else None,
            stages=tuple(stages), timings=dict(wall_s=time.perf_counter() - t0, solve_s=solve_s),
            n_eigen=prob.eig.count, **base,
        )
    c, k, lam, nudge, status, extra = _verify(prob, c, k, status)
    notes = list(notes) + extra
    reason = "; ".join(n for n in notes if status != "ok") if status != "ok" else ""
    return GainDesign(
        status=status, reason=reason, c=c, k=k, lambda_min=lam,
        objective_value=prob.objective_value(c, k),
        solver_status=stages[-1].get("status") if prob.method == "sdp" and stages else None,
        stages=tuple(stages), nudge=nudge, notes=tuple(notes),
        timings=dict(wall_s=time.perf_counter() - t0, solve_s=solve_s) if prob.method == "sdp"
        else dict(wall_s=time.perf_counter() - t0),
        n_eigen=prob.eig.count, **base,
    )


def _verify(prob: GainProblem, c: float, k: np.ndarray, status: str):
    """Recompute lambda_min; nudge the free gains up when it is a hair short (NUDGE_MAX)."""
    t = prob.target
    # The caps are constraints too: a first-order solver can return iterates outside them.
    notes = []
    over = max((c - prob.c_max) / prob.c_max if prob.c_max is not None else 0.0,
               float(np.max(k - prob.k_max)) / prob.k_max if prob.k_max is not None else 0.0)
    if over > CAP_RTOL:
        notes.append(f"the solver's gains exceed a cap by {over:.2e} (relative); clipped")
    if prob.c_max is not None:
        c = min(c, prob.c_max)
    if prob.k_max is not None:
        k = np.minimum(k, prob.k_max)
    check = prob.eig
    if check.sparse and check.n <= VERIFY_DENSE_MAX_AGENTS:
        check = LaplacianEigen(check.LS.toarray())
    lam, _ = check(c, k)
    prob.eig.count += 1
    # Below this, a shortfall is eigenvalue rounding (~1e3 eps ||c L^S + K||), not the solver.
    rounding = 1e-13 * max(1.0, float(np.max(np.abs(c * prob.eig.diag + k)
                                             + c * prob.eig.radius)))
    if lam >= t - rounding or prob.method == "bisection":
        if lam < t:
            notes.append(f"lambda_min = {lam:.12g} is {t - lam:.3g} below target (eigenvalue "
                         f"rounding)")
        return c, k, lam, 0.0, status, notes
    s = 1e-12
    while s <= NUDGE_MAX * (1 + 1e-9):
        c2 = c * (1 + s) if prob.c_free else c
        if prob.c_max is not None:
            c2 = min(c2, prob.c_max)
        k2 = k * (1 + s) if prob.k_free else k
        if prob.k_max is not None:
            k2 = np.minimum(k2, prob.k_max)
        lam2, _ = check(c2, k2)
        prob.eig.count += 1
        if lam2 >= t:
            return c2, k2, lam2, s, status, notes + [
                f"solver's lambda_min = {lam:.12g} was {t - lam:.3g} below target; free gains "
                f"scaled by 1 + {s:.0e}"]
        s *= 10.0
    return c, k, lam, 0.0, "inaccurate", notes + [
        f"lambda_min = {lam:.12g} of the solver's gains is {t - lam:.3g} below target = "
        f"{t:.6g}, more than a {NUDGE_MAX:.0e} scale-up can fix"]
