"""One gain-synthesis problem: its validated options and the feasibility checks made first.

:func:`validate_gain_problem` turns the options of
:func:`armsync.design.gains.synthesize_gains` into a :class:`GainProblem`, which the SDP
(:mod:`armsync.design.gain_sdp`) and the eigenvalue searches
(:mod:`armsync.design.gain_bisection`) share; :func:`precheck` raises
:class:`GainInfeasible` with the reason when (A1) ``lambda_min(c L^S + K) >= target`` cannot
hold within the options.

Three facts decide feasibility before any solver runs (``e_i`` the i-th unit vector,
``U`` the unpinned agents):

- ``lambda_min <= e_i^T (c L^S + K) e_i = c l_ii + k_i``: an unpinned agent with zero
  in-degree makes any ``target > 0`` infeasible (Remark 4.1: it must be pinned); an
  unpinned agent needs ``c >= target / l_ii``; a pinned one needs ``k_i + c l_ii >= target``.
- ``lambda_min <= 1^T (c L^S + K) 1 / N = sum(k) / N`` (``1^T L 1 = 0``), so with no pinned
  agent nothing works and any pinned set has at least ``N target / k_max`` agents.
- ``lambda_min(c L^S + K) <= c lambda_min(L^S_UU)`` (interlacing), with equality as the
  pinned gains grow without bound: with uncapped ``k``, (A1) is feasible exactly when
  ``c lambda_min(L^S_UU) > target`` for an admissible ``c``; with capped ``k`` the best is
  ``max_c lambda_min(c L^S + k_max P)``, a one-dimensional concave maximisation.

Agents are 1-based in messages; arrays are 0-based.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from armsync.design.checks import (
    check_choice,
    check_graph,
    check_mask,
    check_real,
    format_agents,
    is_real,
)
from armsync.design.eigen import LaplacianEigen, submatrix_lambda_min, sym_laplacian
from armsync.design.searches import max_lambda_over_c
from armsync.errors import DesignError
from armsync.graph import Digraph

__all__ = [
    "METHODS",
    "OBJECTIVES",
    "SECOND_STAGE_ATOL",
    "SECOND_STAGE_RTOL",
    "SOLVERS",
    "GainInfeasible",
    "GainProblem",
    "precheck",
    "unpinned_bound",
    "validate_gain_problem",
]

# Second stage of a lexicographic objective: the first objective is allowed to grow by this
# factor (plus SECOND_STAGE_ATOL in units of target) so the second stage is feasible despite
# the first stage's solver tolerance; CLARABEL solves to ~1e-8, SCS to ~1e-6 at our settings.
SECOND_STAGE_RTOL = {"CLARABEL": 1e-6, "SCS": 1e-4, None: 1e-6}
SECOND_STAGE_ATOL = 1e-9

OBJECTIVES = ("c", "k", "mix")
METHODS = ("sdp", "bisection")
SOLVERS = ("CLARABEL", "SCS")


@dataclasses.dataclass
class GainProblem:
    """Validated options of one synthesize_gains call, and the pieces every path uses."""

    graph: Digraph
    LS: object
    eig: LaplacianEigen
    pinned: np.ndarray
    target: float
    objective: str
    weights: tuple[float, float]
    uniform_k: bool
    c_max: float | None
    k_max: float | None
    k_fixed: np.ndarray | None
    c_fixed: float | None
    method: str
    solver: str
    solver_options: dict = dataclasses.field(default_factory=dict)

    @property
    def n(self) -> int:
        return self.graph.n_agents

    @property
    def c_free(self) -> bool:
        return self.c_fixed is None

    @property
    def k_free(self) -> bool:
        return self.k_fixed is None

    @property
    def c_cap(self) -> float | None:
        return self.c_fixed if self.c_fixed is not None else self.c_max

    @property
    def k_cap(self) -> np.ndarray | None:
        """(N,) largest admissible k (0 for unpinned), or None when k is uncapped."""
        if self.k_fixed is not None:
            return self.k_fixed
        if self.k_max is not None:
            return self.k_max * self.pinned
        return None

    def objective_value(self, c: float, k: np.ndarray) -> float:
        if self.objective == "c":
            return c
        if self.objective == "k":
            return float(k.sum())
        return self.weights[0] * c + self.weights[1] * float(k.sum())


class GainInfeasible(Exception):
    """(A1) cannot hold within the options: ``reason``, the agent to blame (1-based) and the
    best point found within the caps, ``(c, k, lam)``, when there is one to show."""

    def __init__(self, reason: str, agent: int | None = None, c=None, k=None, lam=None):
        super().__init__(reason)
        self.reason, self.agent, self.c, self.k, self.lam = reason, agent, c, k, lam


def validate_gain_problem(graph, pinned, target, objective, weights, uniform_k, c_max, k_max,
                          k_fixed, c_fixed, method, solver) -> GainProblem:
    """Check the options of synthesize_gains (DesignError) and build the problem."""
    graph = check_graph(graph)
    n = graph.n_agents
    mask = check_mask(pinned, n)
    target = check_real(target, "target", minimum=0.0)
    objective = check_choice(objective, "objective", OBJECTIVES)
    method = check_choice(method, "method", METHODS)
    solver = check_choice(solver, "solver", SOLVERS, upper=True)
    if not isinstance(uniform_k, bool | np.bool_):
        raise DesignError(f"uniform_k = {uniform_k!r}: expected True or False")
    try:
        w = tuple(weights)
    except TypeError:
        w = ()
    if len(w) != 2 or not all(is_real(x) and math.isfinite(x) and x >= 0 for x in w):
        raise DesignError(f"weights = {weights!r}: expected (w_c, w_k), two finite numbers >= 0")
    w = (float(w[0]), float(w[1]))
    if objective == "mix" and not (w[0] > 0 and w[1] > 0):
        raise DesignError(f"weights = {weights!r}: objective='mix' needs w_c > 0 and w_k > 0 "
                          f"(use objective='c' or 'k' for one of them alone)")
    c_max = check_real(c_max, "c_max", minimum=0.0, strict=True, allow_none=True)
    k_max = check_real(k_max, "k_max", minimum=0.0, strict=True, allow_none=True)
    c_fixed = check_real(c_fixed, "c_fixed", minimum=0.0, allow_none=True)
    if c_fixed is not None and k_fixed is not None:
        raise DesignError("c_fixed and k_fixed are both given: expected at most one (nothing "
                          "would be left to design; use lambda_min to check a design)")
    if c_fixed is not None and c_max is not None and c_fixed > c_max:
        raise DesignError(f"c_fixed = {c_fixed!r} exceeds c_max = {c_max!r}: expected "
                          f"c_fixed <= c_max")
    kf = None
    if k_fixed is not None:
        try:
            arr = None if isinstance(k_fixed, str) else np.asarray(k_fixed, dtype=float)
        except (TypeError, ValueError):
            arr = None
        if arr is None or arr.ndim not in (0, 1) or (arr.ndim == 1 and arr.shape != (n,)):
            raise DesignError(f"k_fixed = {k_fixed!r}: expected a number (every pinned agent) "
                              f"or a ({n},) array")
        kf = np.where(mask, float(arr), 0.0) if arr.ndim == 0 else arr.copy()
        bad = np.flatnonzero(~np.isfinite(kf) | (kf < 0))
        if bad.size:
            i = bad[0]
            raise DesignError(f"k_fixed[{i + 1}] = {float(kf[i])!r}: expected a finite gain >= 0")
        bad = np.flatnonzero((kf != 0) & ~mask)
        if bad.size:
            i = bad[0]
            raise DesignError(f"k_fixed[{i + 1}] = {float(kf[i])!r} but agent {i + 1} is not "
                              f"pinned: expected 0 for unpinned agents")
        if k_max is not None and np.any(kf > k_max):
            i = int(np.argmax(kf))
            raise DesignError(f"k_fixed[{i + 1}] = {float(kf[i])!r} exceeds k_max = {k_max!r}")
        if uniform_k and mask.any() and np.ptp(kf[mask]) > 0:
            raise DesignError("uniform_k=True but k_fixed differs between pinned agents")
    unpinned = not mask.all()
    c_free, k_free = c_fixed is None, kf is None
    if objective == "c" and c_free and k_free and k_max is None and unpinned:
        raise DesignError(
            "objective='c' with k free needs k_max: without a cap the smallest c, "
            "target / lambda_min(L^S on the unpinned agents), is only approached as k -> inf"
        )
    if objective == "k" and c_free and k_free and c_max is None:
        raise DesignError(
            "objective='k' with c free needs c_max: the smallest sum(k) may only be "
            "approached as c -> inf (e.g. when L^S is positive semidefinite)"
        )
    if method == "bisection" and k_free and not uniform_k:
        raise DesignError(
            "method='bisection' solves one-dimensional problems: per-agent k needs "
            "method='sdp'; give uniform_k=True or k_fixed for bisection"
        )
    LS = sym_laplacian(graph)
    return GainProblem(graph, LS, LaplacianEigen(LS), mask, target, objective, w,
                       bool(uniform_k), c_max, k_max, kf, c_fixed, method, solver)


def unpinned_bound(prob: GainProblem):
    """(mu, U, v): mu = lambda_min of L^S restricted to the unpinned agents U, with its
    eigenvector v (counted in ``prob.eig.count``)."""
    U = np.flatnonzero(~prob.pinned)
    mu, v = submatrix_lambda_min(prob.LS, U)
    prob.eig.count += 1
    return mu, U, v


def precheck(prob: GainProblem) -> None:
    """Raise GainInfeasible with the reason when (A1) cannot hold (module docstring bounds)."""
    t, P, d = prob.target, prob.pinned, prob.eig.diag
    if t <= 0:
        return  # c = 0, k = 0 meet target 0 when free; fixed sides are handled by the search
    if not P.any():
        raise GainInfeasible(
            f"no agent is pinned: with K = 0, lambda_min(c L^S) <= 1^T (c L^S) 1 / N = 0 < "
            f"target = {t:.6g} for every c"
        )
    zero = np.flatnonzero(~P & (d == 0))
    if zero.size:
        i = zero[0]
        more = f" (so do agents {format_agents(zero[1:])})" if zero.size > 1 else ""
        raise GainInfeasible(
            f"agent {i + 1} has zero in-degree and is not pinned: lambda_min <= c*l_{i + 1}{i + 1}"
            f" = 0 < target = {t:.6g}{more}; pin it (Remark 4.1)", agent=int(i) + 1)
    cc = prob.c_cap
    cname = "c_fixed" if prob.c_fixed is not None else "c_max"
    if cc is not None:
        short = np.flatnonzero(~P & (cc * d < t))
        if short.size:
            i = short[np.argmin(d[short])]
            raise GainInfeasible(
                f"agent {i + 1} is not pinned: lambda_min <= c*l_{i + 1}{i + 1} <= {cname}*"
                f"{d[i]:.6g} = {cc * d[i]:.6g} < target = {t:.6g}; it needs c >= target/l_ii = "
                f"{t / d[i]:.6g} (or pin it)", agent=int(i) + 1)
    kc = prob.k_cap
    if kc is not None:
        kname = "k_fixed" if prob.k_fixed is not None else "k_max"
        bound = kc + (cc * d if cc is not None else np.where(d == 0, 0.0, np.inf))
        short = np.flatnonzero(P & (bound < t))
        if short.size:
            i = short[np.argmin(bound[short])]
            cpart = f" + {cname}*l_ii = {kc[i]:.6g} + {cc:.6g}*{d[i]:.6g}" if cc is not None else \
                " (zero in-degree, l_ii = 0)"
            raise GainInfeasible(
                f"agent {i + 1} is pinned but lambda_min <= k_i + c*l_ii <= {kname}{cpart} = "
                f"{bound[i]:.6g} < target = {t:.6g}", agent=int(i) + 1)
    if kc is None:
        if P.all():
            return  # K = k I with k >= target (and c = 0) works
        mu, U, v = unpinned_bound(prob)
        worst = int(U[np.argmax(np.abs(v))])
        if mu <= 1e-12 * max(1.0, float(np.max(d))):
            support = U[np.abs(v) > 1e-6 * np.abs(v).max()]
            raise GainInfeasible(
                f"lambda_min(c L^S + K) <= c*lambda_min(L^S on the unpinned agents) = c*{mu:.3g}"
                f" <= 0 < target = {t:.6g} for every c, k: the unpinned agents "
                f"{format_agents(support)} hear too little from pinned ones; pin one of them "
                f"(e.g. agent {worst + 1})", agent=worst + 1)
        if cc is not None and cc * mu <= t:
            raise GainInfeasible(
                f"lambda_min(c L^S + K) <= c*lambda_min(L^S on the unpinned agents) <= {cname}*"
                f"{mu:.6g} = {cc * mu:.6g} <= target = {t:.6g} for every k (the bound is only "
                f"approached as k -> inf); it needs c > target/{mu:.6g} = {t / mu:.6g} or more "
                f"pinned agents (the weakest is agent {worst + 1})", agent=worst + 1)
        return
    # k capped: k = k_cap is best for feasibility (lambda_min is nondecreasing in each k_i).
    if prob.c_fixed is not None:
        lam, _ = prob.eig(prob.c_fixed, kc)
        if lam < t:
            raise GainInfeasible(
                f"with c_fixed = {prob.c_fixed:.6g} and the largest admissible k, lambda_min = "
                f"{lam:.6g} < target = {t:.6g}", c=prob.c_fixed, k=kc.copy(), lam=lam)
        return
    res = max_lambda_over_c(prob.eig, kc, t, prob.c_max)
    if not res.feasible:
        # The search stopped at the certificate; the report wants the best point itself.
        b = max_lambda_over_c(prob.eig, kc, t, prob.c_max, stop=False).best
        cap = f"c in [0, {prob.c_max:.6g}]" if prob.c_max is not None else "c >= 0"
        raise GainInfeasible(
            f"the best lambda_min within the caps is {b.lam:.6g} (at c = {b.c:.6g}, k = the "
            f"cap on every pinned agent, over {cap}) < target = {t:.6g}",
            c=b.c, k=b.k.copy(), lam=b.lam)
