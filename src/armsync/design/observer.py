"""Convergence of the distributed observer (``[control] law = "observer"``).

Each agent i keeps an estimate w_i of the leader's exosystem state w (w' = S w, x_d = C w):

    w_i' = S w_i + mu ( sum_j a_ij (w^_ij - w_i) + b_i (w^_0i - w_i) )

(the law of :mod:`armsync.control.observer`). With H = L + diag(b) (L the in-degree
Laplacian, :meth:`Digraph.laplacian`), the stacked estimate error w~ = (w_i - w)_i obeys

    w~' = (I_N kron S - mu H kron I_k) w~ + mu (sum_j a_ij e_ij + b_i e_0i)_i

where e_ij = w^_ij - w_j is what receiver i's copy of w_j is off by (e_0i the same for the
leader). The two terms of the matrix commute, so the unforced solution is
(expm(-mu H t) kron expm(S t)) w~(0) (:func:`unforced_estimate_error`).

- Condition: every eigenvalue of H has Re > 0 exactly when every agent is reachable (j -> i)
  from an agent with a leader channel (:meth:`Digraph.unreached_from`); the error then
  decays at the rate alpha = mu min Re eig(H) - max Re eig(S), times sup_t ||expm(S t)||
  (kappa_S) and polynomial factors where H has Jordan blocks.
- Ultimate bound under a static event rule: -H is Metzler, so expm(-mu H s) >= 0 entrywise
  and int_0^inf mu expm(-mu H s) ds = H^{-1} >= 0. With ||e_ij|| <= delta_j and
  ||e_0i|| <= delta_0, limsup ||w~_i|| <= kappa_S (H^{-1} (A delta + b delta_0))_i, which
  does not depend on mu; ||C w_i - x_d|| <= ||C||_2 times it (:class:`ObserverBound`).

Pure NumPy/SciPy, on model objects: :func:`analyse_observer`; :func:`observer_analysis_of`
reads what it needs of a loaded scenario (attributes only, no scenario import). A run set
beside the bound, and the report's text: :mod:`armsync.design.observer_run`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np
import scipy.linalg

from armsync.errors import DesignError
from armsync.graph import Digraph

__all__ = [
    "DECAY_LEVEL",
    "ObserverAnalysis",
    "ObserverBound",
    "analyse_observer",
    "observer_analysis_of",
    "observer_matrix",
    "unforced_estimate_error",
]

# ||expm(-mu H t)|| falls below this at the reported decay time.
DECAY_LEVEL = 1e-3
# Eigenvalues of H closer than this (relative to max(1, |eig|)) count as one repeated
# eigenvalue: a Jordan block of size p splits by about eps^(1/p) in floating point (6e-6
# for p = 3), well inside it.
REPEAT_RTOL = 1e-4
# Singular values of H - lambda I below this (relative to max(1, ||H||)) count as zero
# when counting independent eigenvectors; above the splitting of REPEAT_RTOL's clusters.
RANK_RTOL = 1e-3
# S + S^T (or S S^T - S^T S) below this, relative to max(1, ||S||^2), counts as zero.
SKEW_RTOL = 1e-12
# An eigenvector matrix of S worse conditioned than this gives no bound on ||expm(S t)||
# (the threshold armsync.exosystem uses to call S defective).
MAX_CONDITION = 1e8
# Grid of the decay-time search (then a bisection on the crossing it brackets).
DECAY_GRID = 201
# Instants at which sup ||w(t)|| is sampled over the horizon.
W_SUP_SAMPLES = 4001
ASSUMPTIONS = ("each neighbour j's messages keep every receiver's prediction error "
               "||w^_j - w_j|| <= delta_j = threshold + relative sup||w_j|| (a static event "
               "rule checked continuously, no send held back by min_interval, no loss, "
               "delay or quantisation), and the leader's <= delta_0")


@dataclasses.dataclass(frozen=True)
class ObserverBound:
    """The event-triggered ultimate bound of the estimate errors, per agent (0-based arrays).

    ``delta`` (N,): the bound on each sender's prediction error used; ``delta0`` the
    leader's. ``w_error`` (N,): limsup ||w_i - w||; ``x_error`` (N,): ||C||_2 times it, the
    bound on limsup ||C w_i - x_d||. ``relative`` > 0 makes delta depend on the bound itself
    (delta_j = threshold_j + relative (sup||w|| + w_error_j)): the fixed point
    (I - relative kappa_S H^{-1} A) w_error = kappa_S H^{-1} (A (threshold + relative
    sup||w||) + b delta0), solved when the spectral radius of relative kappa_S H^{-1} A
    (``spectral_radius``) is below 1.
    """

    delta: np.ndarray
    delta0: float
    threshold: np.ndarray
    relative: float
    leader_relative: float
    w_sup: float | None
    spectral_radius: float | None
    w_error: np.ndarray
    x_error: np.ndarray
    C_norm: float
    assumptions: str = ASSUMPTIONS

    def to_dict(self) -> dict:
        return dict(delta=self.delta.tolist(), delta0=self.delta0,
                    threshold=self.threshold.tolist(), relative=self.relative,
                    leader_relative=self.leader_relative, w_sup=self.w_sup, spectral_radius=self.spectral_radius,
                    w_error=self.w_error.tolist(), x_error=self.x_error.tolist(),
                    C_norm=self.C_norm, assumptions=self.assumptions)


@dataclasses.dataclass(frozen=True)
class ObserverAnalysis:
    """The observer's convergence analysis (agents 1-based in the tuples, arrays 0-based).

    ``converges``: every agent is reachable from a leader-connected agent (``unreached``
    lists those that are not) and alpha = ``rate`` > 0. ``eigenvalues`` of H;
    ``repeated``: (eigenvalue, algebraic, geometric multiplicity) of each repeated one, so
    ``diagonalizable`` is False where a geometric multiplicity falls short (t^p e^{-alpha t}
    terms). ``decay_time``: the time after which ||expm(-mu H t)||_2 stays below
    ``decay_level`` (None when it does not decay). ``kappa_S``: sup_t ||expm(S t)|| or a
    bound on it (``kappa_S_label`` says which; None: no bound). ``bound``: the
    event-triggered ultimate bound, or None with ``bound_reason``. ``measured``: what a run
    showed (:func:`armsync.design.observer_run.measured_estimation_error`), when one was
    set beside the bound.
    """

    n_agents: int
    mu: float
    leader_agents: tuple[int, ...]
    leader_weight: np.ndarray
    converges: bool
    unreached: tuple[int, ...]
    eigenvalues: np.ndarray
    min_re_eig_H: float
    max_re_eig_S: float
    rate: float
    kappa_S: float | None
    kappa_S_label: str
    diagonalizable: bool
    repeated: tuple[tuple[complex, int, int], ...]
    decay_time: float | None
    decay_level: float
    H_inv_A_row_sums: np.ndarray | None
    bound: ObserverBound | None
    bound_reason: str | None
    reason: str | None = None
    measured: Mapping | None = None

    def to_dict(self) -> dict:
        """The JSON-ready dict ``armsync design`` saves under ``observer``."""
        out = dict(
            law="observer", n_agents=self.n_agents, mu=self.mu,
            leader_agents=list(self.leader_agents), leader_weight=self.leader_weight.tolist(),
            condition=dict(
                holds=self.converges, unreached=list(self.unreached),
                statement="every eigenvalue of H = L + diag(b) has Re > 0 <=> every agent "
                          "is reachable (j -> i) from an agent with a leader channel"),
            eigenvalues_re=self.eigenvalues.real.tolist(),
            eigenvalues_im=self.eigenvalues.imag.tolist(),
            min_re_eig_H=self.min_re_eig_H, max_re_eig_S=self.max_re_eig_S,
            rate=self.rate, rate_formula="alpha = mu min Re eig(H) - max Re eig(S)",
            kappa_S=self.kappa_S, kappa_S_label=self.kappa_S_label,
            diagonalizable=self.diagonalizable,
            repeated=[dict(re=float(v.real), im=float(v.imag), algebraic=a, geometric=g)
                      for v, a, g in self.repeated],
            decay_time=self.decay_time, decay_level=self.decay_level,
            H_inv_A_row_sums=(None if self.H_inv_A_row_sums is None
                              else self.H_inv_A_row_sums.tolist()))
        if self.reason is not None:
            out["reason"] = self.reason
        out["bound"] = None if self.bound is None else self.bound.to_dict()
        if self.bound_reason is not None:
            out["bound_reason"] = self.bound_reason
        if self.measured is not None:
            out["measured"] = dict(self.measured)
        return out


# --- the matrices ------------------------------------------------------------------------
def observer_matrix(graph: Digraph, leader_weight) -> np.ndarray:
    """H = L + diag(b), (N, N): L the in-degree Laplacian, b (N,) the leader weights (0 for
    agents without a leader channel)."""
    b = np.asarray(leader_weight, dtype=float).reshape(-1)
    if b.shape != (graph.n_agents,):
        raise DesignError(f"leader_weight has {b.size} entries: expected one per agent "
                          f"({graph.n_agents})")
    return graph.laplacian() + np.diag(b)


def unforced_estimate_error(graph: Digraph, leader_weight, mu: float, S, error0, t
                            ) -> np.ndarray:
    """(N, k): w~(t) = (expm(-mu H t) kron expm(S t)) w~(0) of the unforced observer error
    (exact messages), ``error0`` (N, k) the errors w_i(0) - w(0)."""
    H = observer_matrix(graph, leader_weight)
    S = np.asarray(S, dtype=float)
    E0 = np.asarray(error0, dtype=float)
    # (A kron B) vec_row(X) = vec_row(A X B^T): agent-by-agent rows of X
    return scipy.linalg.expm(-mu * H * t) @ E0 @ scipy.linalg.expm(S * t).T


def exosystem_gain(S) -> tuple[float | None, str]:
    """kappa_S = sup_{t >= 0} ||expm(S t)||_2, or a bound on it, and what it is."""
    S = np.asarray(S, dtype=float)
    scale = max(1.0, float(np.linalg.norm(S, 2)) ** 2)
    if np.linalg.norm(S + S.T, 2) <= SKEW_RTOL * scale:
        return 1.0, "exact: S is skew-symmetric, so expm(S t) is orthogonal"
    eig, V = np.linalg.eig(S)
    if np.max(eig.real) <= 0 and np.linalg.norm(S @ S.T - S.T @ S, 2) <= SKEW_RTOL * scale:
        return 1.0, "exact: S is normal with max Re eig(S) <= 0"
    cond = float(np.linalg.cond(V))
    if not math.isfinite(cond) or cond > MAX_CONDITION:
        return None, (f"none: S's eigenvector matrix has condition number {cond:.3g} "
                      f"(> {MAX_CONDITION:g}, S is defective)")
    return cond, ("bound: the condition number of S's eigenvector matrix (unit columns), "
                  "which ||expm(S t)|| <= cond(V) max|e^(lambda t)| gives")


def repeated_eigenvalues(H: np.ndarray, eigenvalues: np.ndarray
                         ) -> tuple[tuple[complex, int, int], ...]:
    """(eigenvalue, algebraic, geometric multiplicity) of each repeated eigenvalue of H."""
    n = H.shape[0]
    scale = max(1.0, float(np.linalg.norm(H, 2)))
    left = list(range(n))
    out = []
    while left:
        v = eigenvalues[left[0]]
        near = [i for i in left if abs(eigenvalues[i] - v) <= REPEAT_RTOL * max(1.0, abs(v))]
        left = [i for i in left if i not in near]
        if len(near) < 2:
            continue
        mean = complex(np.mean(eigenvalues[near]))
        sv = np.linalg.svd(H - mean * np.eye(n), compute_uv=False)
        geometric = int(np.sum(sv <= RANK_RTOL * scale))
        out.append((mean, len(near), max(1, min(geometric, len(near)))))
    return tuple(out)


def decay_time(H: np.ndarray, mu: float, level: float = DECAY_LEVEL) -> float | None:
    """The time after which ||expm(-mu H t)||_2 stays below ``level`` (None when
    min Re eig(H) <= 0). Found on a grid up to four times the first doubling time below
    the level, then by bisection on the bracketed crossing (the norm of a non-normal H may
    rise before it falls, so the last crossing on the grid is the one taken)."""
    lam = float(np.min(np.linalg.eigvals(H).real))
    if not lam > 0:
        return None

    def norm(t):
        return float(np.linalg.norm(scipy.linalg.expm(-mu * H * t), 2))

    t_hi = 1.0 / (mu * lam)
    for _ in range(200):
        if norm(t_hi) < level:
            break
        t_hi *= 2.0
    grid = np.linspace(0.0, 4.0 * t_hi, DECAY_GRID)
    step = scipy.linalg.expm(-mu * H * grid[1])
    P, values = np.eye(H.shape[0]), []
    for _ in grid:
        values.append(float(np.linalg.norm(P, 2)))
        P = P @ step
    above = np.flatnonzero(np.asarray(values) >= level)
    lo, hi = grid[above[-1]], grid[above[-1] + 1]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if norm(mid) >= level else (lo, mid)
    return float(hi)


# --- the analysis ------------------------------------------------------------------------
def analyse_observer(graph: Digraph, leader_agents, leader_weight, mu: float, S, C, *,
                     neighbour_threshold=None, neighbour_relative: float = 0.0,
                     leader_threshold: float = 0.0, leader_relative: float = 0.0,
                     w_sup: float | None = None) -> ObserverAnalysis:
    """The observer's convergence analysis for a digraph.

    ``leader_agents``: 0-based agents with a leader channel; ``leader_weight``: b_i, a
    scalar or one per leader agent (in the order given) or one per agent. ``S`` (k, k),
    ``C`` (m, k) the exosystem. ``neighbour_threshold`` (scalar or (N,) per sender) and
    ``neighbour_relative``: the neighbours' static event rule (None: no bound computed);
    ``leader_threshold``/``leader_relative`` the leader's (0: exact, e.g. predictor
    "model"). ``w_sup``: sup ||w(t)|| over the horizon, needed when a relative term is > 0.
    """
    n = graph.n_agents
    if not (isinstance(mu, (int, float)) and math.isfinite(mu) and mu > 0):
        raise DesignError(f"mu = {mu!r}: expected a finite number > 0")
    leaders = np.asarray(leader_agents, dtype=np.int64).reshape(-1)
    if leaders.size == 0 or np.any((leaders < 0) | (leaders >= n)):
        raise DesignError(f"leader_agents = {leaders.tolist()}: expected 0-based agents in "
                          f"0..{n - 1}, at least one")
    b = leader_weights(leader_weight, leaders, n)
    S = np.atleast_2d(np.asarray(S, dtype=float))
    C = np.atleast_2d(np.asarray(C, dtype=float))
    if S.shape[0] != S.shape[1] or C.shape[1] != S.shape[0]:
        raise DesignError(f"S {S.shape} and C {C.shape}: expected S (k, k) and C (m, k)")

    H = observer_matrix(graph, b)
    eig = np.linalg.eigvals(H)
    eig = eig[np.lexsort((eig.imag, eig.real))]
    min_re = float(np.min(eig.real))
    max_re_S = float(np.max(np.linalg.eigvals(S).real))
    rate = mu * min_re - max_re_S
    unreached = tuple(int(i) + 1 for i in graph.unreached_from(leaders))
    kappa, kappa_label = exosystem_gain(S)
    repeated = repeated_eigenvalues(H, eig)
    diagonalizable = all(a == g for _, a, g in repeated)
    common = dict(n_agents=n, mu=float(mu), leader_agents=tuple(int(i) + 1 for i in leaders),
                  leader_weight=b, eigenvalues=eig, min_re_eig_H=min_re,
                  max_re_eig_S=max_re_S, rate=rate, kappa_S=kappa, kappa_S_label=kappa_label,
                  diagonalizable=diagonalizable, repeated=repeated, decay_level=DECAY_LEVEL)
    if unreached:
        reason = (f"agents {', '.join(map(str, unreached))} are not reachable (j -> i) from "
                  f"an agent with a leader channel ({', '.join(map(str, common['leader_agents']))}"
                  "): H = L + diag(b) has an eigenvalue 0 and their estimates never learn w")
        return ObserverAnalysis(**common, converges=False, unreached=unreached,
                                decay_time=None, H_inv_A_row_sums=None, bound=None,
                                bound_reason=reason, reason=reason)
    H_inv_A = np.linalg.solve(H, graph.adjacency())
    converges = rate > 0
    reason = None if converges else (
        f"alpha = mu min Re eig(H) - max Re eig(S) = {rate:.6g} <= 0")
    bound, bound_reason = None, None
    if neighbour_threshold is None:
        bound_reason = "no static event rule on the neighbours' channels was given"
    elif kappa is None:
        bound_reason = f"no bound on sup ||expm(S t)|| ({kappa_label})"
    else:
        bound, bound_reason = event_bound(
            H, graph.adjacency(), b, C, kappa, neighbour_threshold, neighbour_relative,
            leader_threshold, leader_relative, w_sup)
    return ObserverAnalysis(**common, converges=converges, unreached=(),
                            decay_time=decay_time(H, mu), H_inv_A_row_sums=H_inv_A.sum(axis=1),
                            bound=bound, bound_reason=bound_reason, reason=reason)


def leader_weights(leader_weight, leaders: np.ndarray, n: int) -> np.ndarray:
    """b (N,): ``leader_weight`` (scalar, one per leader agent or one per agent) on the
    leader agents, 0 elsewhere."""
    w = np.asarray(leader_weight, dtype=float).reshape(-1)
    b = np.zeros(n)
    if w.size == 1:
        b[leaders] = w[0]
    elif w.size == leaders.size:
        b[leaders] = w
    elif w.size == n:
        b[leaders] = w[leaders]
    else:
        raise DesignError(f"leader_weight has {w.size} entries: expected 1, one per leader "
                          f"agent ({leaders.size}) or one per agent ({n})")
    if not np.all(np.isfinite(b[leaders])) or np.any(b[leaders] <= 0):
        raise DesignError(f"leader_weight = {w.tolist()}: expected finite numbers > 0")
    return b


def event_bound(H, A, b, C, kappa, threshold, relative, leader_threshold, leader_relative,
                w_sup) -> tuple[ObserverBound | None, str | None]:
    """The ultimate bound kappa_S H^{-1} (A delta + b delta0) per agent (see
    :class:`ObserverBound`), or None and why not."""
    n = H.shape[0]
    theta = np.broadcast_to(np.asarray(threshold, dtype=float), (n,)).copy()
    r, r0 = float(relative), float(leader_relative)
    if np.any(theta < 0) or r < 0 or leader_threshold < 0 or r0 < 0:
        raise DesignError("event thresholds and relative terms: expected numbers >= 0")
    if (r > 0 or r0 > 0) and w_sup is None:
        return None, "a relative event term needs sup ||w|| over the horizon (w_sup)"
    W = 0.0 if w_sup is None else float(w_sup)
    delta0 = float(leader_threshold) + r0 * W
    H_inv_A = np.linalg.solve(H, A)
    rhs = kappa * (H_inv_A @ (theta + r * W) + np.linalg.solve(H, b) * delta0)
    M = r * kappa * H_inv_A
    radius = float(np.max(np.abs(np.linalg.eigvals(M)))) if r > 0 else 0.0
    if not radius < 1.0:
        return None, (f"relative = {r:g}: the bound's fixed point needs the spectral radius "
                      f"of relative kappa_S H^-1 A below 1, it is {radius:.6g}")
    w_error = np.linalg.solve(np.eye(n) - M, rhs) if r > 0 else rhs
    C_norm = float(np.linalg.norm(C, 2))
    return ObserverBound(delta=theta + r * (W + w_error), delta0=delta0, threshold=theta,
                         relative=r, leader_relative=r0, w_sup=None if w_sup is None else W,
                         spectral_radius=radius if r > 0 else None, w_error=w_error,
                         x_error=C_norm * w_error, C_norm=C_norm), None


# --- from a scenario ---------------------------------------------------------------------
def observer_analysis_of(scenario) -> ObserverAnalysis:
    """The analysis of a loaded scenario with ``control.law = "observer"``: mu and
    leader_weight from ``control.options["observer"]``, the leader agents from
    ``control.pinned``, the event rules from ``control.options["neighbours"]`` and
    ``["leader"]``, S and C from ``scenario.desired`` (an Exosystem), sup ||w|| sampled at
    :data:`W_SUP_SAMPLES` instants over the horizon (for relative event terms)."""
    ctl = scenario.control
    if ctl.law != "observer":
        raise DesignError(f"control.law = {ctl.law!r}: the observer analysis needs "
                          "law = 'observer'")
    desired = scenario.desired
    if not all(hasattr(desired, a) for a in ("S", "C", "w0")):
        raise DesignError("desired: the observer law needs kind = 'exosystem' (S, C, w0)")
    S, C = np.asarray(desired.S, dtype=float), np.asarray(desired.C, dtype=float)
    options = ctl.options or {}
    table = _table(options.get("observer"), "control.observer")
    mu = table.get("mu")
    if isinstance(mu, bool) or not isinstance(mu, (int, float)):
        raise DesignError(f"control.observer.mu = {mu!r}: expected a number > 0")
    leaders = np.flatnonzero(np.asarray(ctl.pinned, dtype=bool))
    weight = table.get("leader_weight", 1.0)
    neighbours = _table(options.get("neighbours"), "control.neighbours")
    leader = _table(options.get("leader"), "control.leader")
    theta, rel, why_not = _neighbour_rule(neighbours)
    delta0, rel0, why_not_leader = _leader_rule(leader)
    w_sup = None
    if rel > 0 or rel0 > 0:
        t0, t1 = scenario.t_span
        w_sup = exosystem_sup(S, np.asarray(desired.w0, dtype=float),
                              float(np.asarray(desired.t0)), t0, t1)
    analysis = analyse_observer(
        scenario.graph, leaders, weight, float(mu), S, C,
        neighbour_threshold=None if why_not or why_not_leader else theta,
        neighbour_relative=rel, leader_threshold=delta0, leader_relative=rel0, w_sup=w_sup)
    if (why_not or why_not_leader) and analysis.converges:
        analysis = dataclasses.replace(analysis, bound_reason="; ".join(
            r for r in (why_not, why_not_leader) if r))
    return analysis


def _table(value, field: str) -> Mapping:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise DesignError(f"{field} = {value!r}: expected a table")
    return value


def _messages_exact(table: Mapping) -> str | None:
    """Why messages on this link are not delivered whole and at once (None: they are)."""
    for key in ("loss", "delay", "delay_max", "quantum"):
        if float(table.get(key, 0.0) or 0.0) > 0:
            return f"{key} = {table[key]!r}"
    if table.get("drop"):
        return "drop is set"
    if table.get("burst"):
        return "a burst loss is set"
    return None


def _neighbour_rule(table: Mapping) -> tuple[float, float, str | None]:
    """(threshold, relative, why no bound) of the neighbours' channels."""
    send = table.get("send", "continuous")
    if send == "continuous":
        return 0.0, 0.0, None
    if send != "event":
        return 0.0, 0.0, (f"control.neighbours.send = {send!r}: only a static event rule "
                          "(or a stream) bounds the prediction error between messages")
    inexact = _messages_exact(table)
    if inexact:
        return 0.0, 0.0, f"control.neighbours: {inexact}; the bound assumes exact messages"
    return (float(table.get("threshold", 0.0)), float(table.get("relative", 0.0)), None)


def _leader_rule(table: Mapping) -> tuple[float, float, str | None]:
    """(threshold, relative, why no bound) of the leader's channels; (0, 0) when exact."""
    send, predictor = table.get("send", "continuous"), table.get("predictor", "model")
    if send == "continuous":
        return 0.0, 0.0, None
    if predictor == "model" and not float(table.get("quantum", 0.0) or 0.0) > 0:
        return 0.0, 0.0, None  # expm(S tau) w(t_s) is w(t): exact after message 0
    if send != "event":
        return 0.0, 0.0, (f"control.leader.send = {send!r} with predictor = {predictor!r}: "
                          "only a static event rule bounds the prediction error")
    inexact = _messages_exact(table)
    if inexact:
        return 0.0, 0.0, f"control.leader: {inexact}; the bound assumes exact messages"
    return float(table.get("threshold", 0.0)), float(table.get("relative", 0.0)), None


def exosystem_sup(S, w0, t_ref: float, t0: float, t1: float,
                  samples: int = W_SUP_SAMPLES) -> float:
    """max ||w(t)||, w(t) = expm(S (t - t_ref)) w0, over ``samples`` instants of [t0, t1]."""
    ts = np.linspace(t0, t1, samples)
    w = scipy.linalg.expm(S * (t0 - t_ref)) @ w0
    step = scipy.linalg.expm(S * (ts[1] - ts[0])) if samples > 1 else np.eye(len(w0))
    best = 0.0
    for _ in ts:
        best = max(best, float(np.linalg.norm(w)))
        w = step @ w
    return best
