"""Certified one-dimensional searches on ``g = lambda_min(c L^S + K)`` (used by the synthesis).

All searches run along a line (c, k) = (c0 + x dc, k0 + x dk) in gain space, on which
g(x) = lambda_min is concave. Each evaluation returns g, and the Rayleigh quotient q and
slope s of its eigenvector v: since g(y) <= v^T M(y) v = q + s (y - x) for every y (any
unit vector gives an upper bound), tangents are rigorous upper bounds whatever the
eigensolver's accuracy, and the sign of s shows on which side the maximum lies.

The bracket searches use these tangents as certified bounds, so they need far fewer
eigenvalue computations than plain bisection but keep its guarantee: the returned point is
an evaluated feasible one.

- :func:`maximize_concave`: the maximum of g on an interval, by tangent cuts with bisection,
  with a certified upper bound (and an early stop once a level is reached or excluded);
  :func:`max_lambda_over_c` applies it to ``max_c lambda_min(c L^S + K)``.
- :func:`first_feasible` / :func:`last_feasible`: the ends of the superlevel set
  ``g >= target`` (an interval, g being concave).
- :func:`golden_section_min`: a convex function of one variable (the least uniform k as a
  function of c, in :mod:`armsync.design.gain_bisection`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from armsync.design.eigen import LaplacianEigen

__all__ = [
    "MAX_DOUBLINGS",
    "SEARCH_RTOL",
    "LineMaximum",
    "SearchLine",
    "SearchPoint",
    "c_search_step",
    "first_feasible",
    "golden_section_min",
    "last_feasible",
    "max_lambda_over_c",
    "maximize_concave",
]

# Relative tolerance of the one-dimensional searches on c and k (root brackets) and of the
# certified gap max - best in the concave maximisations (relative to max(1, target)).
SEARCH_RTOL = 1e-10

# Doubling searches over an unbounded c or k stop after this many doublings (a factor 2^80
# above the starting scale): lambda_min can approach a bound without reaching it.
MAX_DOUBLINGS = 80


@dataclasses.dataclass(frozen=True)
class SearchPoint:
    """One evaluation at ``x`` on a :class:`SearchLine`: ``lam = g(x)``, the eigenvector's
    Rayleigh quotient ``quotient`` and ``slope`` (the tangent ``quotient + slope (y - x)``
    bounds g from above), the gains ``(c, k)`` there and the unit eigenvector ``v``."""

    x: float
    lam: float
    quotient: float
    slope: float
    c: float
    k: np.ndarray
    v: np.ndarray


class SearchLine:
    """The line ``(c, k) = (c0 + x dc, k0 + x dk)``; calling it at x evaluates g there."""

    def __init__(self, eig: LaplacianEigen, c0: float, dc: float, k0, dk):
        n = eig.n
        self.eig, self.c0, self.dc = eig, float(c0), float(dc)
        self.k0 = np.broadcast_to(np.asarray(k0, dtype=float), (n,))
        self.dk = np.broadcast_to(np.asarray(dk, dtype=float), (n,))

    def __call__(self, x: float) -> SearchPoint:
        c = self.c0 + x * self.dc
        k = self.k0 + x * self.dk
        lam, v = self.eig(c, k)
        LSv = self.eig.LS @ v
        vLv = float(v @ LSv)
        v2 = v * v
        quotient = c * vLv + float(k @ v2)
        slope = self.dc * vLv + float(self.dk @ v2)
        return SearchPoint(float(x), lam, quotient, slope, c, k, v)


@dataclasses.dataclass(frozen=True)
class LineMaximum:
    """The result of :func:`maximize_concave`."""

    best: SearchPoint  # the evaluated point with the largest lambda_min
    upper: float       # certified upper bound of the maximum over the interval
    feasible: bool | None   # vs `stop`, when given: True reached, False certified not
    points: tuple      # all evaluated points


def maximize_concave(line: SearchLine, a: float, b: float, *, gap_atol: float,
                     stop: float | None = None, certify_below: bool = True, start: float = 1.0,
                     guess: float | None = None, max_iter: int = 200) -> LineMaximum:
    """Maximise the concave g on [a, b] (b may be inf) by tangent cuts with bisection.

    Stops when the certified gap ``upper - best <= gap_atol``; with ``stop``, as soon as some
    point reaches it (feasible) or, when ``certify_below``, the upper bound falls below it.
    ``start`` is the first step of the doubling search when ``b`` is inf; ``guess`` an
    interior point near the maximiser (tried first to bracket it tightly).
    """
    pts: list[SearchPoint] = []

    def evaluate(x):
        p = line(x)
        pts.append(p)
        return p

    def done(upper, feasible=None):
        best = max(pts, key=lambda p: p.lam)
        if feasible is None and stop is not None:
            feasible = True if best.lam >= stop else (False if upper < stop else None)
        return LineMaximum(best, float(upper), feasible, tuple(pts))

    def reached(p):
        return stop is not None and p.lam >= stop

    pa = pb = None
    if guess is not None and a < guess < b:
        # A tight bracket around a nearby maximiser saves most of the evaluations.
        lo, hi = max(a, 0.75 * guess), min(b, 1.25 * guess)
        pl = evaluate(lo)
        if reached(pl):
            return done(math.inf, True)
        if pl.slope > 0:
            ph = evaluate(hi)
            if reached(ph):
                return done(math.inf, True)
            if ph.slope < 0:
                pa, pb = pl, ph
            elif hi >= b:
                return done(ph.quotient)  # nondecreasing up to b
            else:
                pa = ph  # the maximiser lies right of hi
        elif lo <= a:
            return done(pl.quotient)  # nonincreasing from a
        else:
            pb = pl  # the maximiser lies left of lo
    if pa is None:
        pa = evaluate(a)
        if reached(pa):
            return done(math.inf, True)
        if pa.slope <= 0:
            return done(pa.quotient)
    if pb is None:
        if math.isinf(b):
            step = max(start, abs(pa.x) * 1.0, 1e-300)
            for _ in range(MAX_DOUBLINGS):
                p = evaluate(pa.x + step)
                if reached(p):
                    return done(math.inf, True)
                if p.slope <= 0:
                    pb = p
                    break
                pa, step = p, 2.0 * step
            else:
                return done(math.inf)  # still rising: no certificate
        else:
            pb = evaluate(b)
            if reached(pb):
                return done(math.inf, True)
            if pb.slope >= 0:
                return done(pb.quotient)
    width_prev = math.inf
    for _ in range(max_iter):
        # Tangents at the bracket ends: one rises (slope > 0), one falls (slope < 0).
        xi = ((pb.quotient - pa.quotient + pa.slope * pa.x - pb.slope * pb.x)
              / (pa.slope - pb.slope))
        upper = pa.quotient + pa.slope * (xi - pa.x)
        best = max(pts, key=lambda p: p.lam)
        if stop is not None and certify_below and upper < stop:
            return done(upper, False)
        width = pb.x - pa.x
        if upper - best.lam <= gap_atol or width <= 1e-15 * max(abs(pa.x), abs(pb.x), 1e-300):
            return done(upper)
        if not pa.x < xi < pb.x or width > 0.5 * width_prev:
            xi = 0.5 * (pa.x + pb.x)  # a bisection step whenever the cuts stall
        width_prev = width
        p = evaluate(xi)
        if reached(p):
            return done(math.inf, True)
        if p.slope > 0:
            pa = p
        elif p.slope < 0:
            pb = p
        else:
            return done(p.quotient)
    return done(upper)


def first_feasible(line: SearchLine, lo: SearchPoint, hi: SearchPoint, target: float, *,
                   x_rtol: float = SEARCH_RTOL,
                   x_atol: float = 0.0) -> tuple[SearchPoint, SearchPoint]:
    """The smallest x in [lo, hi] with g(x) >= target; g concave, g(lo) < target <= g(hi).

    Bisection, accelerated by the tangent at lo (its root x_t: everything left of x_t is
    certified infeasible) and the chord lo-hi (its root is feasible, g lying above chords).
    Returns the final (hi, lo): hi feasible, within x_rtol |hi| + x_atol of the answer.
    """
    for _ in range(300):
        width = hi.x - lo.x
        if width <= x_rtol * max(abs(hi.x), abs(lo.x)) + x_atol or width <= 1e-300:
            break
        trial = []
        if lo.slope > 0:
            trial.append(lo.x + (target - lo.quotient) / lo.slope)
        if hi.lam > lo.lam:
            trial.append(lo.x + (target - lo.lam) * width / (hi.lam - lo.lam))
        for x in trial:
            if lo.x < x < hi.x:
                p = line(x)
                if p.lam >= target:
                    hi = p
                else:
                    lo = p
        if hi.x - lo.x > 0.5 * width:
            p = line(0.5 * (lo.x + hi.x))
            if p.lam >= target:
                hi = p
            else:
                lo = p
    return hi, lo


def _reversed_line(line: SearchLine) -> SearchLine:
    """The same line run backwards, x -> -x (to find the right end of a feasible interval)."""
    return SearchLine(line.eig, line.c0, -line.dc, line.k0, -line.dk)


def _reversed_point(p: SearchPoint) -> SearchPoint:
    """``p`` as a point of :func:`_reversed_line` (x and slope change sign)."""
    return dataclasses.replace(p, x=-p.x, slope=-p.slope)


def last_feasible(line: SearchLine, hi: SearchPoint, lo: SearchPoint,
                  target: float) -> SearchPoint:
    """The largest x in [hi, lo] (hi feasible, lo > hi infeasible) with g(x) >= target."""
    backwards = _reversed_line(line)
    p, _ = first_feasible(backwards, _reversed_point(lo), _reversed_point(hi), target)
    return _reversed_point(p)


def golden_section_min(func, a: float, b: float, *, x_rtol: float = 1e-9,
                       max_iter: int = 200):
    """Minimise a convex (unimodal) func on [a, b] by golden-section search; func may be inf.

    Returns (x, func(x)) of the best point evaluated (the interior points only)."""
    inv = (math.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = b - inv * (b - a), a + inv * (b - a)
    f1, f2 = func(x1), func(x2)
    best = min(((x1, f1), (x2, f2)), key=lambda t: t[1])
    for _ in range(max_iter):
        if b - a <= x_rtol * max(abs(a), abs(b), 1e-300):
            break
        if f1 <= f2:
            b, x2, f2 = x2, x1, f1
            x1 = b - inv * (b - a)
            f1 = func(x1)
            cand = (x1, f1)
        else:
            a, x1, f1 = x1, x2, f2
            x2 = a + inv * (b - a)
            f2 = func(x2)
            cand = (x2, f2)
        if cand[1] < best[1]:
            best = cand
    return best


def c_search_step(eig: LaplacianEigen, target: float) -> float:
    """A starting step for searches over c: where c*max(l_ii) reaches target."""
    dmax = float(np.max(eig.diag)) if eig.n else 1.0
    return max(target, 1.0) / max(dmax, 1e-300)


def max_lambda_over_c(eig: LaplacianEigen, k: np.ndarray, target: float, c_max: float | None,
                      *, gap_rtol: float = SEARCH_RTOL, certify_below: bool = True,
                      guess: float | None = None, stop: bool = True) -> LineMaximum:
    """max over c in [0, c_max] of lambda_min(c L^S + diag(k)); with ``stop``, stopping once
    it reaches target (or, with ``certify_below``, once it is certified not to)."""
    line = SearchLine(eig, 0.0, 1.0, k, 0.0)
    b = math.inf if c_max is None else c_max
    return maximize_concave(line, 0.0, b, gap_atol=gap_rtol * max(1.0, target),
                            stop=target if stop else None, certify_below=certify_below,
                            start=c_search_step(eig, target), guess=guess)
