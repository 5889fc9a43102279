"""Minimal pinning for condition (A1) of Theorem 4.1: :func:`minimal_pinning`.

(A1) reads ``lambda_min(c L^S + K) >= target`` (:mod:`armsync.design.eigen`), with
``K = diag(k_1..k_N)`` and ``k_i = 0`` for unpinned agents. ``lambda_min`` is concave in
``(c, k)`` and nondecreasing in each ``k_i``, so for a pinned set P with ``k_i <= k_max``
the best is ``k = k_max P`` and what remains is one concave maximisation over c:

- :func:`minimal_pinning`: the smallest pinned set for which (A1) can hold with
  ``c <= c_max``, ``k_i <= k_max`` (Remark 4.1 order, greedy, or exhaustive).
- :func:`reachable_lambda_min`: ``max_c lambda_min(c L^S + k_max P)`` for one set.

The facts of :mod:`armsync.design.gain_problem` bound the sets before any search:
``lambda_min <= c l_ii + k_i`` (an unpinned agent with zero in-degree, or with
``c_max l_ii < target``, is in every feasible set) and ``lambda_min <= sum(k) / N`` (any
feasible set has at least ``N target / k_max`` agents).

Agents are 1-based in messages and ``to_dict``; arrays are 0-based.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import numbers
import time

import numpy as np

from armsync.design.checks import (
    check_choice,
    check_graph,
    check_mask,
    check_real,
    format_agents,
)
from armsync.design.eigen import LaplacianEigen, submatrix_lambda_min, sym_laplacian
from armsync.design.searches import (
    SEARCH_RTOL,
    SearchLine,
    max_lambda_over_c,
    maximize_concave,
)
from armsync.errors import DesignError
from armsync.graph import Digraph
from armsync.io import json_ready

__all__ = [
    "GREEDY_EXHAUSTIVE_MAX_AGENTS",
    "GREEDY_GAP_RTOL",
    "GREEDY_TOP",
    "PINNING_METHODS",
    "PinningDesign",
    "minimal_pinning",
    "reachable_lambda_min",
]

# Greedy pinning: up to this N every candidate is scored by its reachable lambda_min (one
# maximisation each); above it, by v_i^2 (the supergradient of lambda_min in k_i) at the
# current design, and only the GREEDY_TOP best by that score are evaluated exactly.
GREEDY_EXHAUSTIVE_MAX_AGENTS = 50
GREEDY_TOP = 4
# Candidate ranking needs maxima only to this relative gap (the final set gets SEARCH_RTOL).
GREEDY_GAP_RTOL = 1e-6

PINNING_METHODS = ("exact", "greedy", "remark")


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
        return json_ready(dict(
            status=self.status, reason=self.reason, method=self.method, target=self.target,
            c_max=self.c_max, k_max=self.k_max, size=self.size,
            pinned_agents=self.agents + 1, lambda_min=self.lambda_min, c=self.c,
            forced_agents=self.forced + 1, forced_reasons=list(self.forced_reasons),
            size_lower_bound=self.size_lower_bound, history=[dict(h) for h in self.history],
            n_sets=self.n_sets, n_minimal_sets=self.n_minimal_sets,
            timings=dict(self.timings), n_eigen=self.n_eigen, eigen_solver=self.eigen_solver,
        ))


def reachable_lambda_min(graph: Digraph, pinned, *, k_max: float,
                         c_max: float | None = None) -> tuple[float, float]:
    """The best left side of (A1) a pinned set can reach within the caps, and where.

    ``max over c in [0, c_max] of lambda_min(c L^S + k_max P)`` (``k_i = k_max`` is best:
    lambda_min is nondecreasing in each k_i); a concave 1-D maximisation, certified to
    SEARCH_RTOL. Returns ``(lambda_min, c)``. Without c_max the search doubles c until
    lambda_min falls (it may only approach its supremum, then the largest value seen).
    """
    graph = check_graph(graph)
    mask = check_mask(pinned, graph.n_agents)
    k_max = check_real(k_max, "k_max", minimum=0.0, strict=True)
    c_max = check_real(c_max, "c_max", minimum=0.0, strict=True, allow_none=True)
    eig = LaplacianEigen(sym_laplacian(graph))
    best = max_lambda_over_c(eig, k_max * mask.astype(float), 0.0, c_max, stop=False).best
    return best.lam, best.c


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
    graph = check_graph(graph)
    n = graph.n_agents
    target = check_real(target, "target", minimum=0.0)
    c_max = check_real(c_max, "c_max", minimum=0.0, strict=True)
    k_max = check_real(k_max, "k_max", minimum=0.0, strict=True)
    method = check_choice(method, "method", PINNING_METHODS)
    if not isinstance(max_exact_agents, numbers.Integral) or max_exact_agents < 1:
        raise DesignError(f"max_exact_agents = {max_exact_agents!r}: expected an int >= 1")
    if method == "exact" and n > max_exact_agents:
        raise DesignError(
            f"method='exact' enumerates up to 2^N sets: N = {n} > max_exact_agents = "
            f"{max_exact_agents}; use method='greedy' or 'remark', or raise max_exact_agents")
    LS = sym_laplacian(graph)
    eig = LaplacianEigen(LS)
    d = eig.diag
    zero = graph.zero_in_degree()
    forced_mask = np.zeros(n, dtype=bool)
    reasons = []
    if target > 0:
        forced_mask[zero] = True
        if zero.size:
            reasons.append(f"agents {format_agents(zero)} have zero in-degree (Remark 4.1: "
                           f"lambda_min <= c*l_ii = 0 unless pinned)")
        weak = np.flatnonzero(~forced_mask & (c_max * d < target))
        if weak.size:
            forced_mask[weak] = True
            reasons.append(f"agents {format_agents(weak)} have c_max*l_ii < target "
                           f"(lambda_min <= c*l_ii unless pinned)")
    forced = np.flatnonzero(forced_mask)
    lower = max(forced.size, math.ceil(n * target / k_max * (1 - 1e-12)))
    gap = SEARCH_RTOL * max(1.0, target)
    history: list[dict] = []
    counter = {"sets": 0}

    def reach(mask, *, rtol=SEARCH_RTOL, certify=True, guess=None):
        counter["sets"] += 1
        return max_lambda_over_c(eig, k_max * mask.astype(float), target, c_max,
                                 gap_rtol=rtol, certify_below=certify, guess=guess)

    def full(mask, guess=None):
        line = SearchLine(eig, 0.0, 1.0, k_max * mask.astype(float), 0.0)
        return maximize_concave(line, 0.0, c_max, gap_atol=gap, guess=guess)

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
        origin = SearchLine(eig, 0.0, 1.0, 0.0, 0.0)(0.0)
        return result("ok", "", np.zeros(n, dtype=bool), origin)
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
        eig.count += 1
        mu, w = submatrix_lambda_min(LS, U)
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
