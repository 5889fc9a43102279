"""``method="bisection"`` of :func:`armsync.design.gains.synthesize_gains`: eigenvalue searches.

``method="bisection"`` solves the one-dimensional problems exactly, with any N (sparse
eigensolver above DENSE_MAX_AGENTS):

(a) least c with K fixed (``k_fixed``): ``g(c)`` is concave; a maximisation finds a feasible
    c (or certifies there is none), then a bracket search the smallest feasible c;
(b) least uniform k with c fixed (``c_fixed``): ``g(k)`` is concave and nondecreasing;
    a doubling bracket, then the bracket search;
(c) objective "c", uniform k, k_max: ``k = k_max`` is optimal for c (lambda_min is
    nondecreasing in each k_i), so (a); then the least k with c within SECOND_STAGE_RTOL;
(d) objective "k" (or "mix"), uniform k, c in [0, c_max]: ``k_min(c)`` from (b) is convex
    in c (the projection of a convex set), minimised by golden section; then (a).

Its bracket searches use tangents of g as certified bounds (see
:mod:`armsync.design.searches`), so they need far fewer eigenvalue computations than plain
bisection but keep its guarantee: the returned point is an evaluated feasible one.
"""

from __future__ import annotations

import math

import numpy as np

from armsync.design.eigen import LaplacianEigen
from armsync.design.gain_problem import (
    SECOND_STAGE_RTOL,
    GainInfeasible,
    GainProblem,
    unpinned_bound,
)
from armsync.design.searches import (
    MAX_DOUBLINGS,
    SEARCH_RTOL,
    SearchLine,
    SearchPoint,
    c_search_step,
    first_feasible,
    golden_section_min,
    last_feasible,
    max_lambda_over_c,
    maximize_concave,
)

__all__ = ["solve_bisection"]


def _min_c(eig: LaplacianEigen, k: np.ndarray, target: float,
           c_max: float | None) -> SearchPoint:
    """(a): the smallest c in [0, c_max] with lambda_min(c L^S + K) >= target, K fixed."""
    line = SearchLine(eig, 0.0, 1.0, k, 0.0)
    p0 = line(0.0)
    if p0.lam >= target:
        return p0
    res = maximize_concave(line, 0.0, math.inf if c_max is None else c_max,
                           gap_atol=SEARCH_RTOL * max(1.0, target), stop=target,
                           start=c_search_step(eig, target))
    if not res.feasible:
        raise GainInfeasible(f"with K fixed, max over c of lambda_min = {res.best.lam:.6g} < "
                             f"target = {target:.6g}", c=res.best.c, k=k.copy(),
                             lam=res.best.lam)
    hi = res.best
    lo = max([p for p in res.points if p.x < hi.x and p.lam < target] + [p0],
             key=lambda p: p.x)
    return first_feasible(line, lo, hi, target)[0]


def _min_uniform_k(eig: LaplacianEigen, P: np.ndarray, c: float, target: float,
                   k_cap: float | None, guess: float | None = None) -> SearchPoint | None:
    """(b): the smallest uniform k with lambda_min(c L^S + k P) >= target (None: none <= cap).

    g(k) is concave and nondecreasing; the bracket comes from the guess (a nearby answer)
    or the tangent at k = 0 and doubling."""
    line = SearchLine(eig, c, 0.0, 0.0, P.astype(float))
    lo = line(0.0)
    if lo.lam >= target:
        return lo
    hi = None
    if guess is not None and guess > 0:
        for factor in (1.0 - 1e-3, 1.0 + 1e-3):
            x = guess * factor if k_cap is None else min(guess * factor, k_cap)
            p = line(x)
            if p.lam >= target:
                hi = p
                break
            lo = p
    if hi is None and k_cap is not None:
        p = line(k_cap)
        if p.lam < target:
            return None
        hi = p
    if hi is None:
        step = (target - lo.quotient) / lo.slope if lo.slope > 0 else max(target, 1.0)
        x = lo.x + max(step, 1e-300)
        for _ in range(MAX_DOUBLINGS):
            p = line(x)
            if p.lam >= target:
                hi = p
                break
            lo = p
            newton = p.x + (target - p.quotient) / p.slope if p.slope > 0 else math.inf
            x = max(2.0 * x, min(newton, 4.0 * x))
        else:
            return None
    return first_feasible(line, lo, hi, target)[0]


def _c_domain(prob: GainProblem) -> tuple[float, float]:
    """The interval of c on which some uniform k within the cap meets target.

    With k_max: where lambda_min(c L^S + k_max P) >= target (a superlevel set of a concave
    function: an interval). Without: c > target / lambda_min(L^S_UU) (the interlacing bound
    of :mod:`armsync.design.gain_problem`), any c when every agent is pinned; the right end
    is c_max (inf when not given)."""
    t, P, eig = prob.target, prob.pinned.astype(float), prob.eig
    if prob.k_max is None:
        if prob.pinned.all():
            a = 0.0
        else:
            mu, _, _ = unpinned_bound(prob)
            a = t / mu
        return a, (math.inf if prob.c_max is None else prob.c_max)
    kc = prob.k_max * P
    line = SearchLine(eig, 0.0, 1.0, kc, 0.0)
    res = max_lambda_over_c(eig, kc, t, prob.c_max)  # feasible: precheck made sure
    top = res.best
    p0 = line(0.0)
    if p0.lam >= t:
        a = 0.0
    else:
        left = [p for p in res.points if p.x < top.x and p.lam < t] + [p0]
        a = first_feasible(line, max(left, key=lambda p: p.x), top, t)[0].x
    if prob.c_max is not None:
        pb = line(prob.c_max)
        b = prob.c_max if pb.lam >= t else last_feasible(line, top, pb, t).x
        return a, b
    step, p = max(top.x, c_search_step(eig, t)), top
    for _ in range(MAX_DOUBLINGS):  # walk right until lambda_min falls below target
        q = line(p.x + step)
        if q.lam < t:
            return a, last_feasible(line, p, q, t).x
        p, step = q, 2.0 * step
    return a, p.x


def solve_bisection(prob: GainProblem):
    """Cases (a)-(d) of the module docstring (and "mix"); returns (c, k, stages)."""
    eig, t, P = prob.eig, prob.target, prob.pinned
    Pf = P.astype(float)
    delta = SECOND_STAGE_RTOL[None]
    stages = []

    def stage(what, value, n0):
        stages.append(dict(stage=len(stages) + 1, minimise=what, value=value,
                           n_eigen=eig.count - n0, status="ok"))

    n0 = eig.count
    if t == 0 and prob.c_free and prob.k_free:
        return 0.0, np.zeros(prob.n), [dict(stage=1, minimise="-", value=0.0, n_eigen=0,
                                           status="ok (target 0: c = 0, k = 0)")]
    if prob.k_fixed is not None:  # (a)
        p = _min_c(eig, prob.k_fixed, t, prob.c_max)
        stage("c", p.c, n0)
        return p.c, prob.k_fixed.copy(), stages
    if prob.c_fixed is not None:  # (b)
        p = _min_uniform_k(eig, Pf, prob.c_fixed, t, prob.k_max)
        if p is None:
            raise GainInfeasible(f"with c_fixed = {prob.c_fixed:.6g} no uniform k <= k_max "
                                 f"meets target = {t:.6g}")
        stage("k", p.k.max(), n0)
        return prob.c_fixed, p.k * Pf, stages
    # uniform k, c free
    if prob.objective == "c":  # (c): k = k_max is optimal for c; then the least k at that c
        if prob.k_max is None:  # only reached when every agent is pinned: c = 0, k = target
            c1 = 0.0
        else:
            c1 = _min_c(eig, prob.k_max * Pf, t, prob.c_max).c
        stage("c", c1, n0)
        n0 = eig.count
        c_hi = c1 * (1.0 + delta) if c1 > 0 else 0.0
        if prob.c_max is not None:
            c_hi = min(c_hi, prob.c_max)
        c, k = _min_k_over_c(prob, c1, c_hi)
        stage("k", float(k.sum()), n0)
        return c, k, stages
    a, b = _c_domain(prob)
    if prob.objective == "k":  # (d): k_min(c) is convex; then the least c at k*(1 + delta)
        c_k, k = _min_k_over_c(prob, a, b)
        stage("k", float(k.sum()), n0)
        n0 = eig.count
        k2 = np.minimum(k * (1.0 + delta), prob.k_max if prob.k_max is not None else np.inf)
        p = _min_c(eig, k2 * Pf, t, prob.c_max)
        stage("c", p.c, n0)
        return p.c, k2 * Pf, stages
    # mix: w_c c + w_k l k_min(c) is convex in c as well
    w_c, w_k = prob.weights
    n_pinned = float(Pf.sum())
    if math.isinf(b):
        c0 = 2.0 * a if a > 0 else c_search_step(eig, t)
        p0 = _min_uniform_k(eig, Pf, c0, t, prob.k_max)
        b = (w_c * c0 + w_k * n_pinned * p0.k.max()) / w_c
    c, k = _min_k_over_c(prob, a, b, w_c=w_c, w_k=w_k * n_pinned)
    stage("mix", w_c * c + w_k * float(k.sum()), n0)
    return c, k, stages


def _min_k_over_c(prob: GainProblem, a: float, b: float, *, w_c: float = 0.0,
                  w_k: float = 1.0) -> tuple[float, np.ndarray]:
    """min over c in [a, b] of w_c c + w_k k_min(c) (convex), k_min from (b)."""
    eig, t, Pf = prob.eig, prob.target, prob.pinned.astype(float)
    memo = {}
    last = [None]

    def kmin(c):
        if c not in memo:
            p = _min_uniform_k(eig, Pf, c, t, prob.k_max, guess=last[0])
            memo[c] = math.inf if p is None else float(p.k.max())
            if p is not None:
                last[0] = memo[c]
        return memo[c]

    if b <= a:
        c = a
    else:
        c, _ = golden_section_min(lambda c: w_c * c + w_k * kmin(c), a, b, x_rtol=1e-9)
    k = kmin(c)
    if not math.isfinite(k):
        raise GainInfeasible(f"no uniform k meets target = {t:.6g} for c in [{a:.6g}, {b:.6g}]")
    return c, k * Pf
