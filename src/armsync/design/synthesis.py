"""Gain and pinning synthesis for condition (A1) of Theorem 4.1.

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
- :func:`minimal_pinning`: the smallest pinned set for which (A1) can hold with
  ``c <= c_max``, ``k_i <= k_max`` (Remark 4.1 order, greedy, or exhaustive).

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

Its bracket searches use tangents of g as certified bounds (see "1-D searches" below), so
they need far fewer eigenvalue computations than plain bisection but keep its guarantee:
the returned point is an evaluated feasible one.

Agents are 1-based in messages and ``to_dict``; arrays are 0-based.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import numbers
import time
import warnings

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from armsync.errors import DesignError
from armsync.graph import Digraph

__all__ = [
    "DENSE_MAX_AGENTS",
    "DesignError",
    "GainDesign",
    "PinningDesign",
    "lambda_min",
    "minimal_pinning",
    "reachable_lambda_min",
    "sym_laplacian",
    "synthesize_gains",
]

# Largest N for which L^S is dense and lambda_min uses LAPACK (scipy.linalg.eigh, one
# eigenvalue); above it, ARPACK on a sparse L^S. Measured on this project's 2-core machine
# (ms per eigenvalue, warm ARPACK in brackets): single-threaded BLAS, dense 0.3 / 0.9 / 8 /
# 70 at N = 100 / 200 / 500 / 1000 (ARPACK 1.1 / 1.6 / 2.3 / 6); with the default two BLAS
# threads and one core busy elsewhere, dense took 8-40 ms already from N = 64 (threads
# waiting for a scheduler tick) while ARPACK stayed at 1-2 ms. Below N ~ 60 LAPACK does not
# thread and is fastest, so the cut is there: ARPACK is never far from the best and never
# pathological.
DENSE_MAX_AGENTS = 60

# The verification of a design (one eigenvalue) uses LAPACK on a dense copy up to this N:
# independent of the searches' ARPACK, exact to rounding, and one call costs < 1 s here.
VERIFY_DENSE_MAX_AGENTS = 2000

# ARPACK tolerance. eigsh stops when the residual bound of the Ritz value is <= tol times
# the Ritz value; we shift the matrix by twice a Gershgorin bound of its norm so the Ritz
# value is in [sigma, 3 sigma], which makes the error <= 3e-10 ||M|| in absolute terms, the
# same order as the 1e-10 relative accuracy the searches below ask for, and 1e-6 of the
# 1e-4 agreement with the SDP the tests ask for. eigsh (Lanczos) rather than lobpcg: on
# these matrices it was 2-10x faster warm-started, and its stopping rule is a residual bound.
SPARSE_EIG_TOL = 1e-10

# Relative tolerance of the one-dimensional searches on c and k (root brackets) and of the
# certified gap max - best in the concave maximisations (relative to max(1, target)).
SEARCH_RTOL = 1e-10

# Second stage of a lexicographic objective: the first objective is allowed to grow by this
# factor (plus SECOND_STAGE_ATOL in units of target) so the second stage is feasible despite
# the first stage's solver tolerance; CLARABEL solves to ~1e-8, SCS to ~1e-6 at our settings.
SECOND_STAGE_RTOL = {"CLARABEL": 1e-6, "SCS": 1e-4, None: 1e-6}
SECOND_STAGE_ATOL = 1e-9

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

# CLARABEL tolerances tightened from its 1e-8 defaults: the second stage of a lexicographic
# objective is sensitive to the first stage's optimum (dk/dc can reach 1e3-1e4 when c is at
# its bound), and 1e-10 costs one or two interior-point iterations.
CLARABEL_OPTIONS = dict(tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)

# SCS accuracy: eps_abs = eps_rel = 1e-6. On the N = 50 benchmark problem 1e-7 took
# 12-34 s (up to 73k iterations), 1e-6 5-7 s, 1e-5 once hit max_iters with an answer 57 %
# off; at 1e-6 the first stage's optimum is within ~1e-5 of CLARABEL's.
SCS_OPTIONS = dict(eps_abs=1e-6, eps_rel=1e-6, max_iters=100_000)

# Greedy pinning: up to this N every candidate is scored by its reachable lambda_min (one
# maximisation each); above it, by v_i^2 (the supergradient of lambda_min in k_i) at the
# current design, and only the GREEDY_TOP best by that score are evaluated exactly.
GREEDY_EXHAUSTIVE_MAX_AGENTS = 50
GREEDY_TOP = 4
# Candidate ranking needs maxima only to this relative gap (the final set gets SEARCH_RTOL).
GREEDY_GAP_RTOL = 1e-6

# Doubling searches over an unbounded c or k stop after this many doublings (a factor 2^80
# above the starting scale): lambda_min can approach a bound without reaching it.
MAX_DOUBLINGS = 80

OBJECTIVES = ("c", "k", "mix")
METHODS = ("sdp", "bisection")
SOLVERS = ("CLARABEL", "SCS")
PINNING_METHODS = ("exact", "greedy", "remark")


# ============================================================================ validation


def _is_real(x) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool | np.bool_)


def _real(x, name: str, *, minimum: float | None = None, strict: bool = False,
          allow_none: bool = False) -> float | None:
    if x is None and allow_none:
        return None
    if not _is_real(x) or not math.isfinite(float(x)):
        raise DesignError(f"{name} = {x!r}: expected a finite number")
    x = float(x)
    if minimum is not None and (x <= minimum if strict else x < minimum):
        raise DesignError(f"{name} = {x!r}: expected a number {'>' if strict else '>='} {minimum}")
    return x


def _graph(graph) -> Digraph:
    if not isinstance(graph, Digraph):
        raise DesignError(f"graph = {type(graph).__name__}: expected an armsync.graph.Digraph")
    return graph


def _mask(pinned, n: int) -> np.ndarray:
    arr = np.asarray(pinned)
    if arr.shape != (n,):
        raise DesignError(f"pinned has shape {arr.shape}: expected a ({n},) bool mask, one "
                          f"entry per agent")
    if arr.dtype != bool:
        if not (np.issubdtype(arr.dtype, np.number) and np.all((arr == 0) | (arr == 1))):
            raise DesignError(f"pinned = {arr.tolist()!r}: expected a bool mask (or 0/1)")
        arr = arr.astype(bool)
    return arr.copy()


def _choice(value, name: str, allowed: tuple, *, upper: bool = False) -> str:
    v = value.upper() if upper and isinstance(value, str) else value
    if v not in allowed:
        raise DesignError(f"{name} = {value!r}: expected one of {', '.join(map(repr, allowed))}")
    return v


def _agents(idx) -> str:
    idx = [int(i) + 1 for i in idx]
    if len(idx) > 10:
        return ", ".join(map(str, idx[:10])) + f", ... ({len(idx)} agents)"
    return ", ".join(map(str, idx))


def _json(x):
    """A JSON-safe copy: NumPy to Python, non-finite floats to None."""
    if isinstance(x, dict):
        return {str(k): _json(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json(v) for v in x]
    if isinstance(x, np.ndarray):
        return _json(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


# ============================================================================ eigenvalues


def sym_laplacian(graph_or_L, *, sparse: bool | None = None):
    """``L^S = (L + L^T) / 2`` of a digraph's Laplacian (Section 2.1, used in (A1)).

    Args:
        graph_or_L: a :class:`~armsync.graph.Digraph` (built from its edge list, no dense
            N x N for large N), or a Laplacian as a dense array or scipy sparse matrix.
        sparse: ``None`` picks dense for ``N <= DENSE_MAX_AGENTS`` (Digraph input) or keeps
            the input's kind; True/False force it.

    Returns:
        ``(N, N)`` symmetric ``np.ndarray`` or ``scipy.sparse.csr_array``; diagonal
        ``l_ii`` = in-degree, off-diagonal ``-(a_ij + a_ji) / 2``.
    """
    if isinstance(graph_or_L, Digraph):
        g = graph_or_L
        n = g.n_agents
        use_sparse = n > DENSE_MAX_AGENTS if sparse is None else bool(sparse)
        half = -0.5 * g.weights
        diag = np.arange(n)
        rows = np.concatenate([g.receivers, g.senders, diag])
        cols = np.concatenate([g.senders, g.receivers, diag])
        data = np.concatenate([half, half, g.in_degree()])
        if use_sparse:
            return scipy.sparse.csr_array(
                scipy.sparse.coo_array((data, (rows, cols)), shape=(n, n))
            )  # duplicates (edges both ways, the diagonal) are summed
        LS = np.zeros((n, n))
        np.add.at(LS, (rows, cols), data)
        return LS
    if scipy.sparse.issparse(graph_or_L):
        L = scipy.sparse.csr_array(graph_or_L, dtype=float)
        if L.ndim != 2 or L.shape[0] != L.shape[1]:
            raise DesignError(f"laplacian has shape {L.shape}: expected a square (N, N) matrix")
        LS = scipy.sparse.csr_array(0.5 * (L + L.T))
        return LS.toarray() if sparse is False else LS
    L = np.asarray(graph_or_L, dtype=float)
    if L.ndim != 2 or L.shape[0] != L.shape[1] or L.shape[0] < 1:
        raise DesignError(f"laplacian has shape {L.shape}: expected a square (N, N) matrix")
    if not np.all(np.isfinite(L)):
        raise DesignError("laplacian has non-finite entries: expected finite numbers")
    LS = 0.5 * (L + L.T)
    return scipy.sparse.csr_array(LS) if sparse else LS


class _Eig:
    """lambda_min(c L^S + diag(k)) and its eigenvector for one L^S, warm-started (sparse)."""

    def __init__(self, LS):
        self.sparse = scipy.sparse.issparse(LS)
        if self.sparse:
            LS = scipy.sparse.csr_array(LS, dtype=float)
            self.diag = LS.diagonal()
            self.radius = np.asarray(abs(LS).sum(axis=1)).ravel() - np.abs(self.diag)
        else:
            LS = np.asarray(LS, dtype=float)
            self.diag = np.diag(LS).copy()
            self.radius = np.abs(LS).sum(axis=1) - np.abs(self.diag)
        self.LS = LS
        self.n = LS.shape[0]
        self.count = 0
        self._v = None
        self._rng = np.random.default_rng(0)

    @property
    def kind(self) -> str:
        return "sparse" if self.sparse else "dense"

    def __call__(self, c: float, k: np.ndarray, v0=None) -> tuple[float, np.ndarray]:
        self.count += 1
        n = self.n
        if not self.sparse or n < 3:
            LS = self.LS.toarray() if self.sparse else self.LS
            M = c * LS
            M[np.diag_indices(n)] += k
            w, V = scipy.linalg.eigh(M, subset_by_index=[0, 0], driver="evr", check_finite=False)
            return float(w[0]), V[:, 0]
        # Shift so the Ritz value is >= sigma > 0: ARPACK's test is relative to |Ritz value|.
        sigma = 2.0 * float(np.max(np.abs(c * self.diag + k) + abs(c) * self.radius)) + 1e-300
        M = c * self.LS + scipy.sparse.diags_array(k + sigma, format="csr")
        start = v0 if v0 is not None else self._v
        if start is not None:
            # A little noise so a warm start is never blind to the wanted eigenvector.
            noise = self._rng.standard_normal(n)
            start = start / np.linalg.norm(start) + 1e-3 * noise / np.linalg.norm(noise)
        ncv = min(n - 1, 24)
        try:
            w, V = scipy.sparse.linalg.eigsh(M, k=1, which="SA", tol=SPARSE_EIG_TOL, v0=start,
                                             ncv=ncv, maxiter=50 * n)
        except scipy.sparse.linalg.ArpackNoConvergence:
            w, V = scipy.sparse.linalg.eigsh(M, k=1, which="SA", tol=SPARSE_EIG_TOL,
                                             ncv=min(n - 1, 96), maxiter=200 * n)
        v = V[:, 0] / np.linalg.norm(V[:, 0])
        self._v = v
        return float(w[0]) - sigma, v


def lambda_min(LS, c: float, k, *, return_vector: bool = False, v0=None):
    """``lambda_min(c L^S + K)``, the left side of (A1) (without the ``-eps/2``).

    Args:
        LS: ``(N, N)`` symmetric matrix from :func:`sym_laplacian`. Dense: LAPACK
            ``scipy.linalg.eigh`` for the smallest eigenvalue only (exact to rounding).
            scipy sparse: ARPACK ``eigsh(which="SA")`` on the matrix shifted to positive
            definite, absolute accuracy ~``3 SPARSE_EIG_TOL ||M||`` (see the constant).
        c: coupling strength. k: scalar (``K = k I``) or ``(N,)`` diagonal of ``K``.
        return_vector: also return the unit eigenvector ``v``; ``v_i^2`` is the
            supergradient of ``lambda_min`` with respect to ``k_i``, ``v^T L^S v`` with
            respect to ``c``.
        v0: starting vector for the sparse solver (e.g. the vector of a nearby matrix).
    """
    n = LS.shape[0]
    if LS.ndim != 2 or LS.shape != (n, n):
        raise DesignError(f"LS has shape {LS.shape}: expected a square (N, N) matrix")
    c = _real(c, "c")
    k = np.asarray(k, dtype=float)
    if k.ndim == 0:
        k = np.full(n, float(k))
    if k.shape != (n,):
        raise DesignError(f"k has shape {k.shape}: expected a scalar or ({n},)")
    if not np.all(np.isfinite(k)):
        raise DesignError("k has non-finite entries: expected finite gains")
    lam, v = _Eig(LS)(c, k, v0=v0)
    return (lam, v) if return_vector else lam


# ============================================================================ 1-D searches
#
# All searches run along a line (c, k) = (c0 + x dc, k0 + x dk) in gain space, on which
# g(x) = lambda_min is concave. Each evaluation returns g, and the Rayleigh quotient q and
# slope s of its eigenvector v: since g(y) <= v^T M(y) v = q + s (y - x) for every y (any
# unit vector gives an upper bound), tangents are rigorous upper bounds whatever the
# eigensolver's accuracy, and the sign of s shows on which side the maximum lies.


@dataclasses.dataclass(frozen=True)
class _Pt:
    x: float
    lam: float
    q: float
    slope: float
    c: float
    k: np.ndarray
    v: np.ndarray


class _Line:
    def __init__(self, eig: _Eig, c0: float, dc: float, k0, dk):
        n = eig.n
        self.eig, self.c0, self.dc = eig, float(c0), float(dc)
        self.k0 = np.broadcast_to(np.asarray(k0, dtype=float), (n,))
        self.dk = np.broadcast_to(np.asarray(dk, dtype=float), (n,))

    def __call__(self, x: float) -> _Pt:
        c = self.c0 + x * self.dc
        k = self.k0 + x * self.dk
        lam, v = self.eig(c, k)
        LSv = self.eig.LS @ v
        vLv = float(v @ LSv)
        v2 = v * v
        q = c * vLv + float(k @ v2)
        slope = self.dc * vLv + float(self.dk @ v2)
        return _Pt(float(x), lam, q, slope, c, k, v)


@dataclasses.dataclass(frozen=True)
class _Max:
    best: _Pt          # the evaluated point with the largest lambda_min
    upper: float       # certified upper bound of the maximum over the interval
    feasible: bool | None   # vs `stop`, when given: True reached, False certified not
    points: tuple      # all evaluated points


def _maximize(line: _Line, a: float, b: float, *, gap_atol: float, stop: float | None = None,
              certify_below: bool = True, start: float = 1.0, guess: float | None = None,
              max_iter: int = 200) -> _Max:
    """Maximise the concave g on [a, b] (b may be inf) by tangent cuts with bisection.

    Stops when the certified gap ``upper - best <= gap_atol``; with ``stop``, as soon as some
    point reaches it (feasible) or, when ``certify_below``, the upper bound falls below it.
    ``start`` is the first step of the doubling search when ``b`` is inf; ``guess`` an
    interior point near the maximiser (tried first to bracket it tightly).
    """
    pts: list[_Pt] = []

    def ev(x):
        p = line(x)
        pts.append(p)
        return p

    def done(upper, feasible=None):
        best = max(pts, key=lambda p: p.lam)
        if feasible is None and stop is not None:
            feasible = True if best.lam >= stop else (False if upper < stop else None)
        return _Max(best, float(upper), feasible, tuple(pts))

    def reached(p):
        return stop is not None and p.lam >= stop

    pa = pb = None
    if guess is not None and a < guess < b:
        # A tight bracket around a nearby maximiser saves most of the evaluations.
        lo, hi = max(a, 0.75 * guess), min(b, 1.25 * guess)
        pl = ev(lo)
        if reached(pl):
            return done(math.inf, True)
        if pl.slope > 0:
            ph = ev(hi)
            if reached(ph):
                return done(math.inf, True)
            if ph.slope < 0:
                pa, pb = pl, ph
            elif hi >= b:
                return done(ph.q)  # nondecreasing up to b
            else:
                pa = ph  # the maximiser lies right of hi
        elif lo <= a:
            return done(pl.q)  # nonincreasing from a
        else:
            pb = pl  # the maximiser lies left of lo
    if pa is None:
        pa = ev(a)
        if reached(pa):
            return done(math.inf, True)
        if pa.slope <= 0:
            return done(pa.q)
    if pb is None:
        if math.isinf(b):
            step = max(start, abs(pa.x) * 1.0, 1e-300)
            for _ in range(MAX_DOUBLINGS):
                p = ev(pa.x + step)
                if reached(p):
                    return done(math.inf, True)
                if p.slope <= 0:
                    pb = p
                    break
                pa, step = p, 2.0 * step
            else:
                return done(math.inf)  # still rising: no certificate
        else:
            pb = ev(b)
            if reached(pb):
                return done(math.inf, True)
            if pb.slope >= 0:
                return done(pb.q)
    width_prev = math.inf
    for _ in range(max_iter):
        # Tangents at the bracket ends: one rises (slope > 0), one falls (slope < 0).
        xi = (pb.q - pa.q + pa.slope * pa.x - pb.slope * pb.x) / (pa.slope - pb.slope)
        upper = pa.q + pa.slope * (xi - pa.x)
        best = max(pts, key=lambda p: p.lam)
        if stop is not None and certify_below and upper < stop:
            return done(upper, False)
        width = pb.x - pa.x
        if upper - best.lam <= gap_atol or width <= 1e-15 * max(abs(pa.x), abs(pb.x), 1e-300):
            return done(upper)
        if not pa.x < xi < pb.x or width > 0.5 * width_prev:
            xi = 0.5 * (pa.x + pb.x)  # a bisection step whenever the cuts stall
        width_prev = width
        p = ev(xi)
        if reached(p):
            return done(math.inf, True)
        if p.slope > 0:
            pa = p
        elif p.slope < 0:
            pb = p
        else:
            return done(p.q)
    return done(upper)


def _first_feasible(line: _Line, lo: _Pt, hi: _Pt, target: float, *,
                    x_rtol: float = SEARCH_RTOL, x_atol: float = 0.0) -> tuple[_Pt, _Pt]:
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
            trial.append(lo.x + (target - lo.q) / lo.slope)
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


def _reflect(line: _Line) -> _Line:
    """The same line run backwards, x -> -x (to find the right end of a feasible interval)."""
    return _Line(line.eig, line.c0, -line.dc, line.k0, -line.dk)


def _flip(p: _Pt) -> _Pt:
    return dataclasses.replace(p, x=-p.x, slope=-p.slope)


def _last_feasible(line: _Line, hi: _Pt, lo: _Pt, target: float) -> _Pt:
    """The largest x in [hi, lo] (hi feasible, lo > hi infeasible) with g(x) >= target."""
    r = _reflect(line)
    p, _ = _first_feasible(r, _flip(lo), _flip(hi), target)
    return _flip(p)


def _golden_min(f, a: float, b: float, *, x_rtol: float = 1e-9, max_iter: int = 200):
    """Minimise a convex (unimodal) f on [a, b] by golden-section search; f may be inf.

    Returns (x, f(x)) of the best point evaluated (the interior points only)."""
    inv = (math.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = b - inv * (b - a), a + inv * (b - a)
    f1, f2 = f(x1), f(x2)
    best = min(((x1, f1), (x2, f2)), key=lambda t: t[1])
    for _ in range(max_iter):
        if b - a <= x_rtol * max(abs(a), abs(b), 1e-300):
            break
        if f1 <= f2:
            b, x2, f2 = x2, x1, f1
            x1 = b - inv * (b - a)
            f1 = f(x1)
            cand = (x1, f1)
        else:
            a, x1, f1 = x1, x2, f2
            x2 = a + inv * (b - a)
            f2 = f(x2)
            cand = (x2, f2)
        if cand[1] < best[1]:
            best = cand
    return best


# ============================================================================ results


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
        return _json(dict(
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


@dataclasses.dataclass(frozen=True, eq=False)
class PinningDesign:
    """The smallest pinned set found for which (A1) holds with ``c <= c_max``, ``k_i <= k_max``.

    Attributes:
        status: ``"ok"`` or ``"infeasible"`` (no set of up to N agents works; ``reason``).
        pinned: ``(N,)`` mask of the set (all False when infeasible); size: its size.
        lambda_min: ``max_{c in [0, c_max]} lambda_min(c L^S + k_max P)`` for the set,
            reached at ``c``; when infeasible, the best over all agents pinned.
        forced: 0-based agents every feasible set contains (zero in-degree, or
            ``c_max l_ii < target``), with ``forced_reasons``.
        size_lower_bound: ``max(len(forced), ceil(N target / k_max))`` (Rayleigh with 1).
        history: per step (greedy), per size (exact) or per prefix tried (remark).
        n_sets: sets whose feasibility was evaluated; n_minimal_sets (exact): how many sets
            of the minimal size are feasible.
    """

    status: str
    reason: str
    method: str
    target: float
    c_max: float
    k_max: float
    pinned: np.ndarray
    lambda_min: float | None
    c: float | None
    forced: np.ndarray
    forced_reasons: tuple[str, ...]
    size_lower_bound: int
    history: tuple[dict, ...]
    n_sets: int
    n_minimal_sets: int | None
    timings: dict
    n_eigen: int
    eigen_solver: str

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def size(self) -> int:
        return int(self.pinned.sum())

    @property
    def agents(self) -> np.ndarray:
        """0-based pinned agents, ascending."""
        return np.flatnonzero(self.pinned)

    def to_dict(self) -> dict:
        """JSON-safe dict; agents 1-based."""
        return _json(dict(
            status=self.status, reason=self.reason, method=self.method, target=self.target,
            c_max=self.c_max, k_max=self.k_max, size=self.size,
            pinned_agents=self.agents + 1, lambda_min=self.lambda_min, c=self.c,
            forced_agents=self.forced + 1, forced_reasons=list(self.forced_reasons),
            size_lower_bound=self.size_lower_bound, history=[dict(h) for h in self.history],
            n_sets=self.n_sets, n_minimal_sets=self.n_minimal_sets,
            timings=dict(self.timings), n_eigen=self.n_eigen, eigen_solver=self.eigen_solver,
        ))


# ============================================================================ gain synthesis


@dataclasses.dataclass
class _Problem:
    """Validated options of one synthesize_gains call, and the pieces every path uses."""

    graph: Digraph
    LS: object
    eig: _Eig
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


class _Infeasible(Exception):
    def __init__(self, reason: str, agent: int | None = None, c=None, k=None, lam=None):
        super().__init__(reason)
        self.reason, self.agent, self.c, self.k, self.lam = reason, agent, c, k, lam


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
    bounds in the module docstring before any solver runs. The returned gains are always
    checked by an independent eigenvalue computation (``lambda_min`` field); an SDP answer
    a hair short of target is scaled up by at most NUDGE_MAX (see the constant).
    """
    t0 = time.perf_counter()
    prob = _validate(graph, pinned, target, objective, weights, uniform_k, c_max, k_max,
                     k_fixed, c_fixed, method, solver)
    if solver_options is not None and not isinstance(solver_options, dict):
        raise DesignError(f"solver_options = {solver_options!r}: expected a dict or None")
    prob.solver_options = dict(solver_options or {})
    solver_name = prob.solver if prob.method == "sdp" else None
    base = dict(target=prob.target, pinned=prob.pinned, objective=prob.objective,
                weights=prob.weights, uniform_k=prob.uniform_k, c_max=prob.c_max,
                k_max=prob.k_max, c_fixed=prob.c_fixed, k_fixed=prob.k_fixed is not None,
                method=prob.method, solver=solver_name, eigen_solver=prob.eig.kind)
    try:
        _precheck(prob)
        if prob.method == "sdp":
            c, k, stages, status, notes = _solve_sdp(prob)
        else:
            c, k, stages = _solve_bisection(prob)
            status, notes = "ok", []
    except _Infeasible as inf:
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


def _validate(graph, pinned, target, objective, weights, uniform_k, c_max, k_max, k_fixed,
              c_fixed, method, solver) -> _Problem:
    graph = _graph(graph)
    n = graph.n_agents
    mask = _mask(pinned, n)
    target = _real(target, "target", minimum=0.0)
    objective = _choice(objective, "objective", OBJECTIVES)
    method = _choice(method, "method", METHODS)
    solver = _choice(solver, "solver", SOLVERS, upper=True)
    if not isinstance(uniform_k, bool | np.bool_):
        raise DesignError(f"uniform_k = {uniform_k!r}: expected True or False")
    try:
        w = tuple(weights)
    except TypeError:
        w = ()
    if len(w) != 2 or not all(_is_real(x) and math.isfinite(x) and x >= 0 for x in w):
        raise DesignError(f"weights = {weights!r}: expected (w_c, w_k), two finite numbers >= 0")
    w = (float(w[0]), float(w[1]))
    if objective == "mix" and not (w[0] > 0 and w[1] > 0):
        raise DesignError(f"weights = {weights!r}: objective='mix' needs w_c > 0 and w_k > 0 "
                          f"(use objective='c' or 'k' for one of them alone)")
    c_max = _real(c_max, "c_max", minimum=0.0, strict=True, allow_none=True)
    k_max = _real(k_max, "k_max", minimum=0.0, strict=True, allow_none=True)
    c_fixed = _real(c_fixed, "c_fixed", minimum=0.0, allow_none=True)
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
    return _Problem(graph, LS, _Eig(LS), mask, target, objective, w, bool(uniform_k),
                    c_max, k_max, kf, c_fixed, method, solver)


def _unpinned_bound(prob: _Problem):
    """(mu, v) = lambda_min of L^S restricted to the unpinned agents, with its eigenvector."""
    U = np.flatnonzero(~prob.pinned)
    LS = prob.LS
    sub = LS[U][:, U] if scipy.sparse.issparse(LS) else LS[np.ix_(U, U)]
    if scipy.sparse.issparse(sub) and U.size <= DENSE_MAX_AGENTS:
        sub = sub.toarray()
    eig = _Eig(sub)
    mu, v = eig(1.0, np.zeros(U.size))
    prob.eig.count += 1
    return mu, U, v


def _precheck(prob: _Problem) -> None:
    """Raise _Infeasible with the reason when (A1) cannot hold (module docstring bounds)."""
    t, P, d = prob.target, prob.pinned, prob.eig.diag
    if t <= 0:
        return  # c = 0, k = 0 meet target 0 when free; fixed sides are handled by the search
    if not P.any():
        raise _Infeasible(
            f"no agent is pinned: with K = 0, lambda_min(c L^S) <= 1^T (c L^S) 1 / N = 0 < "
            f"target = {t:.6g} for every c"
        )
    zero = np.flatnonzero(~P & (d == 0))
    if zero.size:
        i = zero[0]
        more = f" (so do agents {_agents(zero[1:])})" if zero.size > 1 else ""
        raise _Infeasible(
            f"agent {i + 1} has zero in-degree and is not pinned: lambda_min <= c*l_{i + 1}{i + 1}"
            f" = 0 < target = {t:.6g}{more}; pin it (Remark 4.1)", agent=int(i) + 1)
    cc = prob.c_cap
    cname = "c_fixed" if prob.c_fixed is not None else "c_max"
    if cc is not None:
        short = np.flatnonzero(~P & (cc * d < t))
        if short.size:
            i = short[np.argmin(d[short])]
            raise _Infeasible(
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
            raise _Infeasible(
                f"agent {i + 1} is pinned but lambda_min <= k_i + c*l_ii <= {kname}{cpart} = "
                f"{bound[i]:.6g} < target = {t:.6g}", agent=int(i) + 1)
    if kc is None:
        if P.all():
            return  # K = k I with k >= target (and c = 0) works
        mu, U, v = _unpinned_bound(prob)
        worst = int(U[np.argmax(np.abs(v))])
        if mu <= 1e-12 * max(1.0, float(np.max(d))):
            support = U[np.abs(v) > 1e-6 * np.abs(v).max()]
            raise _Infeasible(
                f"lambda_min(c L^S + K) <= c*lambda_min(L^S on the unpinned agents) = c*{mu:.3g}"
                f" <= 0 < target = {t:.6g} for every c, k: the unpinned agents {_agents(support)}"
                f" hear too little from pinned ones; pin one of them (e.g. agent {worst + 1})",
                agent=worst + 1)
        if cc is not None and cc * mu <= t:
            raise _Infeasible(
                f"lambda_min(c L^S + K) <= c*lambda_min(L^S on the unpinned agents) <= {cname}*"
                f"{mu:.6g} = {cc * mu:.6g} <= target = {t:.6g} for every k (the bound is only "
                f"approached as k -> inf); it needs c > target/{mu:.6g} = {t / mu:.6g} or more "
                f"pinned agents (the weakest is agent {worst + 1})", agent=worst + 1)
        return
    # k capped: k = k_cap is best for feasibility (lambda_min is nondecreasing in each k_i).
    if prob.c_fixed is not None:
        lam, _ = prob.eig(prob.c_fixed, kc)
        if lam < t:
            raise _Infeasible(
                f"with c_fixed = {prob.c_fixed:.6g} and the largest admissible k, lambda_min = "
                f"{lam:.6g} < target = {t:.6g}", c=prob.c_fixed, k=kc.copy(), lam=lam)
        return
    res = _reachable(prob.eig, kc, t, prob.c_max)
    if not res.feasible:
        # The search stopped at the certificate; the report wants the best point itself.
        b = _reachable(prob.eig, kc, t, prob.c_max, stop=False).best
        cap = f"c in [0, {prob.c_max:.6g}]" if prob.c_max is not None else "c >= 0"
        raise _Infeasible(
            f"the best lambda_min within the caps is {b.lam:.6g} (at c = {b.c:.6g}, k = the "
            f"cap on every pinned agent, over {cap}) < target = {t:.6g}",
            c=b.c, k=b.k.copy(), lam=b.lam)


def _scale(eig: _Eig, target: float) -> float:
    """A starting step for searches over c: where c*max(l_ii) reaches target."""
    dmax = float(np.max(eig.diag)) if eig.n else 1.0
    return max(target, 1.0) / max(dmax, 1e-300)


def _reachable(eig: _Eig, k: np.ndarray, target: float, c_max: float | None, *,
               gap_rtol: float = SEARCH_RTOL, certify_below: bool = True,
               guess: float | None = None, stop: bool = True) -> _Max:
    """max over c in [0, c_max] of lambda_min(c L^S + diag(k)); with ``stop``, stopping once
    it reaches target (or, with ``certify_below``, once it is certified not to)."""
    line = _Line(eig, 0.0, 1.0, k, 0.0)
    b = math.inf if c_max is None else c_max
    return _maximize(line, 0.0, b, gap_atol=gap_rtol * max(1.0, target),
                     stop=target if stop else None,
                     certify_below=certify_below, start=_scale(eig, target), guess=guess)


# ---------------------------------------------------------------------------- bisection


def _min_c(eig: _Eig, k: np.ndarray, target: float, c_max: float | None) -> _Pt:
    """(a): the smallest c in [0, c_max] with lambda_min(c L^S + K) >= target, K fixed."""
    line = _Line(eig, 0.0, 1.0, k, 0.0)
    p0 = line(0.0)
    if p0.lam >= target:
        return p0
    res = _maximize(line, 0.0, math.inf if c_max is None else c_max,
                    gap_atol=SEARCH_RTOL * max(1.0, target), stop=target,
                    start=_scale(eig, target))
    if not res.feasible:
        raise _Infeasible(f"with K fixed, max over c of lambda_min = {res.best.lam:.6g} < target"
                          f" = {target:.6g}", c=res.best.c, k=k.copy(), lam=res.best.lam)
    hi = res.best
    lo = max([p for p in res.points if p.x < hi.x and p.lam < target] + [p0],
             key=lambda p: p.x)
    return _first_feasible(line, lo, hi, target)[0]


def _min_uniform_k(eig: _Eig, P: np.ndarray, c: float, target: float, k_cap: float | None,
                   guess: float | None = None) -> _Pt | None:
    """(b): the smallest uniform k with lambda_min(c L^S + k P) >= target (None: none <= cap).

    g(k) is concave and nondecreasing; the bracket comes from the guess (a nearby answer)
    or the tangent at k = 0 and doubling."""
    line = _Line(eig, c, 0.0, 0.0, P.astype(float))
    lo = line(0.0)
    if lo.lam >= target:
        return lo
    hi = None
    if guess is not None and guess > 0:
        for f in (1.0 - 1e-3, 1.0 + 1e-3):
            x = guess * f if k_cap is None else min(guess * f, k_cap)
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
        step = (target - lo.q) / lo.slope if lo.slope > 0 else max(target, 1.0)
        x = lo.x + max(step, 1e-300)
        for _ in range(MAX_DOUBLINGS):
            p = line(x)
            if p.lam >= target:
                hi = p
                break
            lo = p
            newton = p.x + (target - p.q) / p.slope if p.slope > 0 else math.inf
            x = max(2.0 * x, min(newton, 4.0 * x))
        else:
            return None
    return _first_feasible(line, lo, hi, target)[0]


def _c_domain(prob: _Problem) -> tuple[float, float]:
    """The interval of c on which some uniform k within the cap meets target.

    With k_max: where lambda_min(c L^S + k_max P) >= target (a superlevel set of a concave
    function: an interval). Without: c > target / lambda_min(L^S_UU) (module docstring),
    any c when every agent is pinned; the right end is c_max (inf when not given)."""
    t, P, eig = prob.target, prob.pinned.astype(float), prob.eig
    if prob.k_max is None:
        if prob.pinned.all():
            a = 0.0
        else:
            mu, _, _ = _unpinned_bound(prob)
            a = t / mu
        return a, (math.inf if prob.c_max is None else prob.c_max)
    kc = prob.k_max * P
    line = _Line(eig, 0.0, 1.0, kc, 0.0)
    res = _reachable(eig, kc, t, prob.c_max)  # feasible: _precheck made sure
    top = res.best
    p0 = line(0.0)
    if p0.lam >= t:
        a = 0.0
    else:
        left = [p for p in res.points if p.x < top.x and p.lam < t] + [p0]
        a = _first_feasible(line, max(left, key=lambda p: p.x), top, t)[0].x
    if prob.c_max is not None:
        pb = line(prob.c_max)
        b = prob.c_max if pb.lam >= t else _last_feasible(line, top, pb, t).x
        return a, b
    step, p = max(top.x, _scale(eig, t)), top
    for _ in range(MAX_DOUBLINGS):  # walk right until lambda_min falls below target
        q = line(p.x + step)
        if q.lam < t:
            return a, _last_feasible(line, p, q, t).x
        p, step = q, 2.0 * step
    return a, p.x


def _solve_bisection(prob: _Problem):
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
            raise _Infeasible(f"with c_fixed = {prob.c_fixed:.6g} no uniform k <= k_max meets "
                              f"target = {t:.6g}")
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
    l = float(Pf.sum())
    if math.isinf(b):
        c0 = 2.0 * a if a > 0 else _scale(eig, t)
        p0 = _min_uniform_k(eig, Pf, c0, t, prob.k_max)
        b = (w_c * c0 + w_k * l * p0.k.max()) / w_c
    c, k = _min_k_over_c(prob, a, b, w_c=w_c, w_k=w_k * l)
    stage("mix", w_c * c + w_k * float(k.sum()), n0)
    return c, k, stages


def _min_k_over_c(prob: _Problem, a: float, b: float, *, w_c: float = 0.0,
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
        c, _ = _golden_min(lambda c: w_c * c + w_k * kmin(c), a, b, x_rtol=1e-9)
    k = kmin(c)
    if not math.isfinite(k):
        raise _Infeasible(f"no uniform k meets target = {t:.6g} for c in [{a:.6g}, {b:.6g}]")
    return c, k * Pf


# ---------------------------------------------------------------------------- SDP


def _solve_sdp(prob: _Problem):
    """Stage-wise cvxpy solve in units of target (lambda_min is homogeneous); (c, k, ...)."""
    import cvxpy as cp  # the design layer's only cvxpy use; imported when needed

    n, P = prob.n, prob.pinned
    s = prob.target if prob.target > 0 else 1.0
    idx = np.flatnonzero(P)
    l = idx.size
    LS = prob.LS
    if prob.c_free:
        c_var = cp.Variable(nonneg=True, name="c")
        c_expr = c_var
    else:
        c_var, c_expr = None, prob.c_fixed / s
    if prob.k_free:
        if prob.uniform_k:
            k_var = cp.Variable(nonneg=True, name="k")
            k_diag = k_var * P.astype(float)
            sum_k = l * k_var
        else:
            k_var = cp.Variable(l, nonneg=True, name="k")
            S = scipy.sparse.csr_array((np.ones(l), (idx, np.arange(l))), shape=(n, l))
            k_diag = S @ k_var
            sum_k = cp.sum(k_var)
    else:
        k_var, k_diag, sum_k = None, prob.k_fixed / s, float(prob.k_fixed.sum()) / s
    M = c_expr * LS + cp.diag(k_diag)
    cons = [M - (prob.target / s) * scipy.sparse.eye_array(n) >> 0] if scipy.sparse.issparse(LS) \
        else [M - (prob.target / s) * np.eye(n) >> 0]
    if c_var is not None and prob.c_max is not None:
        cons.append(c_var <= prob.c_max / s)
    if k_var is not None and prob.k_max is not None:
        cons.append(k_var <= prob.k_max / s)
    delta = SECOND_STAGE_RTOL[prob.solver]
    opts = {**(SCS_OPTIONS if prob.solver == "SCS" else CLARABEL_OPTIONS), **prob.solver_options}
    stages, notes = [], []

    def solve(what, expr, extra):
        pr = cp.Problem(cp.Minimize(expr), cons + extra)
        t0 = time.perf_counter()
        # CLARABEL: the tightened tolerances first, its defaults if it fails with them (it
        # can stall short of 1e-10 on degenerate second stages). SCS: one attempt.
        attempts = [opts]
        if prob.solver == "CLARABEL" and opts != prob.solver_options:
            attempts.append(prob.solver_options)
        for attempt in attempts:
            try:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    pr.solve(solver=prob.solver, **attempt)
                status = pr.status
                notes.extend(f"stage {len(stages) + 1} ({prob.solver}): {w.message}"
                             for w in caught)
            except cp.error.SolverError as err:
                status = f"solver error: {err}"
            if status in ("optimal", "optimal_inaccurate"):
                break
            if attempt is not attempts[-1]:
                notes.append(f"stage {len(stages) + 1} ({prob.solver}): {status} with "
                             f"{attempt}; retried with the solver's default tolerances")
        wall = time.perf_counter() - t0
        st = pr.solver_stats if status in ("optimal", "optimal_inaccurate") else None
        solve_s = getattr(st, "solve_time", None) if st else None
        stages.append(dict(stage=len(stages) + 1, minimise=what, status=status,
                           value=None if pr.value is None else float(pr.value) * s,
                           solve_s=solve_s, wall_s=wall,
                           iterations=getattr(st, "num_iters", None) if st else None))
        return status in ("optimal", "optimal_inaccurate")

    def values():
        c = float(c_var.value) * s if c_var is not None else prob.c_fixed
        if k_var is None:
            k = prob.k_fixed.copy()
        else:
            kv = np.maximum(np.atleast_1d(np.asarray(k_var.value, dtype=float)) * s, 0.0)
            k = np.zeros(n)
            k[idx] = kv if kv.size == l else kv[0]
        return max(c, 0.0), k

    obj = prob.objective
    if prob.target == 0 and prob.c_free and prob.k_free:
        stages.append(dict(stage=1, minimise="-", status="optimal", value=0.0, solve_s=0.0,
                           wall_s=0.0, iterations=0))
        return 0.0, np.zeros(n), stages, "ok", ["target 0: c = 0, k = 0 (no solve)"]
    if obj == "mix":
        ok = solve("mix", prob.weights[0] * c_expr + prob.weights[1] * sum_k, [])
    else:
        first, second = (c_var, sum_k) if obj == "c" else (sum_k, c_var)
        first_free = (c_var is not None) if obj == "c" else (k_var is not None)
        second_free = (k_var is not None) if obj == "c" else (c_var is not None)
        extra = []
        ok = True
        if first_free:
            ok = solve(obj, first, [])
            if ok and second_free:
                bound = max(float(stages[-1]["value"]) / s, 0.0) * (1 + delta) + SECOND_STAGE_ATOL
                extra = [first <= bound]
        if ok and second_free:
            kept = values() if first_free else None
            ok2 = solve("k" if obj == "c" else "c", second, extra)
            if not ok2 and kept is not None:
                notes.append(f"second stage: {stages[-1]['status']}; the first stage's "
                             f"solution is returned")
                return kept[0], kept[1], stages, "ok", notes
            ok = ok2
    if not ok:
        return None, None, stages, "failed", [f"{prob.solver}: {stages[-1]['status']}"]
    if any(st["status"] == "optimal_inaccurate" for st in stages):
        notes.append(f"{prob.solver} stopped short of its tolerances (optimal_inaccurate): "
                     f"the verified gains meet (A1) but may not be the smallest")
    c, k = values()
    return c, k, stages, "ok", notes


def _verify(prob: _Problem, c: float, k: np.ndarray, status: str):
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
        check = _Eig(check.LS.toarray())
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


def reachable_lambda_min(graph: Digraph, pinned, *, k_max: float,
                         c_max: float | None = None) -> tuple[float, float]:
    """The best left side of (A1) a pinned set can reach within the caps, and where.

    ``max over c in [0, c_max] of lambda_min(c L^S + k_max P)`` (``k_i = k_max`` is best:
    lambda_min is nondecreasing in each k_i); a concave 1-D maximisation, certified to
    SEARCH_RTOL. Returns ``(lambda_min, c)``. Without c_max the search doubles c until
    lambda_min falls (it may only approach its supremum, then the largest value seen).
    """
    graph = _graph(graph)
    mask = _mask(pinned, graph.n_agents)
    k_max = _real(k_max, "k_max", minimum=0.0, strict=True)
    c_max = _real(c_max, "c_max", minimum=0.0, strict=True, allow_none=True)
    eig = _Eig(sym_laplacian(graph))
    best = _reachable(eig, k_max * mask.astype(float), 0.0, c_max, stop=False).best
    return best.lam, best.c


# ============================================================================ pinning


def minimal_pinning(
    graph: Digraph,
    target: float,
    *,
    c_max: float,
    k_max: float,
    method: str = "exact",
    max_exact_agents: int = 14,
) -> PinningDesign:
    """The smallest pinned set for which (A1) can hold with ``c <= c_max``, ``k_i <= k_max``.

    A set S is feasible when ``max_{c in [0, c_max]} lambda_min(c L^S + k_max P_S) >= target``
    (``k_i = k_max`` is best since lambda_min is nondecreasing in each k_i): one concave 1-D
    maximisation, certified by tangent cuts. Agents that every feasible set contains (zero
    in-degree, Remark 4.1, or ``c_max l_ii < target``) are always in S.

    method:
        ``"exact"``: every set by increasing size (N <= max_exact_agents); among the feasible
        sets of the smallest size, the one with the largest reachable lambda_min.
        ``"remark"``: the shortest feasible prefix of ``graph.pinning_order()`` (Remark 4.1),
        found by bisection on the prefix length (feasibility only grows with the set).
        ``"greedy"``: add one agent at a time, the one that most raises the reachable
        lambda_min (for N > GREEDY_EXHAUSTIVE_MAX_AGENTS only the GREEDY_TOP agents with the
        largest v_i^2, the supergradient of lambda_min in k_i, are evaluated). While the
        reachable lambda_min is 0 (reached at c = 0: too few pins for any c > 0 to help),
        ties are broken by ``lambda_min(L^S_UU)``, its slope at c = 0 (screened by that
        eigenvector for large N). Then every agent the set stays feasible without is
        dropped, earliest added first. On random digraphs this beats the Remark 4.1 prefix
        (N = 1000: 85-89 vs 94-100 agents); without the tie-break it was worse.
    """
    t0 = time.perf_counter()
    graph = _graph(graph)
    n = graph.n_agents
    target = _real(target, "target", minimum=0.0)
    c_max = _real(c_max, "c_max", minimum=0.0, strict=True)
    k_max = _real(k_max, "k_max", minimum=0.0, strict=True)
    method = _choice(method, "method", PINNING_METHODS)
    if not isinstance(max_exact_agents, numbers.Integral) or max_exact_agents < 1:
        raise DesignError(f"max_exact_agents = {max_exact_agents!r}: expected an int >= 1")
    if method == "exact" and n > max_exact_agents:
        raise DesignError(
            f"method='exact' enumerates up to 2^N sets: N = {n} > max_exact_agents = "
            f"{max_exact_agents}; use method='greedy' or 'remark', or raise max_exact_agents")
    LS = sym_laplacian(graph)
    eig = _Eig(LS)
    d = eig.diag
    zero = graph.zero_in_degree()
    forced_mask = np.zeros(n, dtype=bool)
    reasons = []
    if target > 0:
        forced_mask[zero] = True
        if zero.size:
            reasons.append(f"agents {_agents(zero)} have zero in-degree (Remark 4.1: "
                           f"lambda_min <= c*l_ii = 0 unless pinned)")
        weak = np.flatnonzero(~forced_mask & (c_max * d < target))
        if weak.size:
            forced_mask[weak] = True
            reasons.append(f"agents {_agents(weak)} have c_max*l_ii < target (lambda_min <= "
                           f"c*l_ii unless pinned)")
    forced = np.flatnonzero(forced_mask)
    lower = max(forced.size, math.ceil(n * target / k_max * (1 - 1e-12)))
    gap = SEARCH_RTOL * max(1.0, target)
    history: list[dict] = []
    counter = {"sets": 0}

    def reach(mask, *, rtol=SEARCH_RTOL, certify=True, guess=None):
        counter["sets"] += 1
        return _reachable(eig, k_max * mask.astype(float), target, c_max,
                          gap_rtol=rtol, certify_below=certify, guess=guess)

    def full(mask, guess=None):
        line = _Line(eig, 0.0, 1.0, k_max * mask.astype(float), 0.0)
        return _maximize(line, 0.0, c_max, gap_atol=gap, guess=guess)

    def result(status, reason, mask, best, n_minimal=None):
        return PinningDesign(
            status=status, reason=reason, method=method, target=target, c_max=c_max,
            k_max=k_max, pinned=mask, lambda_min=None if best is None else best.lam,
            c=None if best is None else best.c, forced=forced, forced_reasons=tuple(reasons),
            size_lower_bound=int(lower), history=tuple(history), n_sets=counter["sets"],
            n_minimal_sets=n_minimal, timings=dict(wall_s=time.perf_counter() - t0),
            n_eigen=eig.count, eigen_solver=eig.kind,
        )

    if target == 0:  # c = 0, K = 0 already give lambda_min = 0
        return result("ok", "", np.zeros(n, dtype=bool), _Line(eig, 0.0, 1.0, 0.0, 0.0)(0.0))
    # No set works when an agent misses target even pinned, or when pinning all fails.
    bound = k_max + c_max * d
    if np.any(bound < target):
        i = int(np.argmin(bound))
        return result("infeasible", f"agent {i + 1}: lambda_min <= k_i + c*l_ii <= k_max + "
                      f"c_max*l_ii = {bound[i]:.6g} < target = {target:.6g} even when pinned",
                      np.zeros(n, dtype=bool), None)
    everyone = full(np.ones(n, dtype=bool))
    counter["sets"] += 1
    if everyone.best.lam < target:
        return result("infeasible", f"even with all {n} agents pinned the best lambda_min is "
                      f"{everyone.best.lam:.6g} (at c = {everyone.best.c:.6g}) < target = "
                      f"{target:.6g}; raise k_max or c_max", np.zeros(n, dtype=bool),
                      everyone.best)

    if method == "remark":
        order = graph.pinning_order()

        def prefix(m):
            mask = np.zeros(n, dtype=bool)
            mask[order[:m]] = True
            return mask

        lo, hi = max(lower, 1) - 1, n  # prefix lo infeasible (or too short), hi feasible
        # The shortest prefix containing every forced agent is a lower end too.
        if forced.size:
            pos = np.empty(n, dtype=np.int64)
            pos[order] = np.arange(n)
            lo = max(lo, int(pos[forced].max()))
        while hi - lo > 1:
            m = (lo + hi) // 2
            r = reach(prefix(m))
            history.append(dict(size=m, lambda_min=r.best.lam, c=r.best.c,
                                feasible=bool(r.feasible)))
            if r.feasible:
                hi = m
            else:
                lo = m
        mask = prefix(hi)
        best = full(mask).best
        return result("ok", "", mask, best)

    if method == "exact":
        free = np.flatnonzero(~forced_mask)
        for size in range(max(lower, 1), n + 1):
            extra = size - forced.size
            if extra < 0:
                continue
            feas = []
            count = 0
            for combo in itertools.combinations(free, extra):
                mask = forced_mask.copy()
                mask[list(combo)] = True
                count += 1
                if reach(mask).feasible:
                    feas.append(mask)
            history.append(dict(size=size, n_sets=count, n_feasible=len(feas)))
            if feas:
                ranked = [(full(m).best, m) for m in feas]
                best, mask = max(ranked, key=lambda bm: bm[0].lam)  # ties: first (lexicographic)
                history[-1]["best_lambda_min"] = best.lam
                return result("ok", "", mask, best, n_minimal=len(feas))
        raise AssertionError("unreachable: the full set is feasible")  # pragma: no cover

    # greedy
    mask = forced_mask.copy()
    exhaustive = n <= GREEDY_EXHAUSTIVE_MAX_AGENTS
    tie = GREEDY_GAP_RTOL * max(1.0, target)
    cur = reach(mask, rtol=GREEDY_GAP_RTOL, certify=False) if mask.any() else None
    c_guess = cur.best.c if cur is not None and cur.best.c > 0 else None
    if cur is not None and cur.feasible:
        best = full(mask, guess=c_guess).best
        return result("ok", "", mask, best)

    def unpinned_mu(m):
        """lambda_min(L^S_UU) and its eigenvector on U: the slope of the reachable
        lambda_min at c = 0, which ranks sets on the plateau where that is 0 at c = 0."""
        U = np.flatnonzero(~m)
        if U.size == 0:
            return math.inf, U, np.zeros(0)
        sub = LS[U][:, U] if scipy.sparse.issparse(LS) else LS[np.ix_(U, U)]
        if scipy.sparse.issparse(sub) and U.size <= DENSE_MAX_AGENTS:
            sub = sub.toarray()
        eig.count += 1
        mu, w = _Eig(sub)(1.0, np.zeros(U.size))
        return mu, U, w

    while True:
        cand = np.flatnonzero(~mask)
        plateau = cur is None or cur.best.lam <= tie
        if not exhaustive:
            # Screen by the supergradient v_i^2 of lambda_min in k_i at the current design; on
            # the plateau (best at c = 0, lambda_min = 0) by the eigenvector of L^S_UU instead.
            if plateau:
                _, U, w = unpinned_mu(mask)
                score = np.zeros(n)
                score[U] = w**2
            else:
                score = cur.best.v**2
            cand = cand[np.lexsort((cand, -score[cand]))[:GREEDY_TOP]]
        pick, pick_key = None, None
        for j in cand:
            trial = mask.copy()
            trial[j] = True
            r = reach(trial, rtol=GREEDY_GAP_RTOL, certify=False, guess=c_guess)
            if r.feasible:
                pick = (j, r)
                break
            # Ties in lambda_min (the plateau) are broken by lambda_min(L^S_UU).
            key = (r.best.lam if r.best.lam > tie else 0.0,
                   unpinned_mu(trial)[0] if r.best.lam <= tie else 0.0)
            if pick is None or key > pick_key:
                pick, pick_key = (j, r), key
        j, cur = pick
        mask[j] = True
        c_guess = cur.best.c if cur.best.c > 0 else c_guess
        history.append(dict(step=len(history) + 1, added=int(j) + 1, size=int(mask.sum()),
                            lambda_min=cur.best.lam, c=cur.best.c, feasible=bool(cur.feasible)))
        if cur.feasible:
            break
    # Greedy additions are myopic (lambda_min sees only the weakest part of the network), so
    # a second pass drops every agent the set stays feasible without, earliest added first.
    order = [h["added"] - 1 for h in history]
    dropped = []
    for j in order:
        trial = mask.copy()
        trial[j] = False
        if reach(trial, guess=c_guess).feasible:
            mask = trial
            dropped.append(int(j) + 1)
    if dropped:
        history.append(dict(step=len(history) + 1, dropped=dropped, size=int(mask.sum())))
    best = full(mask, guess=c_guess).best
    return result("ok", "", mask, best)
