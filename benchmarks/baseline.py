"""The performance baseline: the closed loop in plain NumPy, integrated with solve_ivp.

Written the way a careful researcher writes it, and no further: the paper's closed-form
2-link model (Section 5: theta_1..3 form of M and C, h, J) as per-agent parameter arrays,
every quantity a batched 2x2 formula over agents (no Python loop over agents), the coupling
a scipy.sparse matrix-vector product (no dense N x N), and scipy's ``solve_ivp`` called once
per work/rest interval with the mode fixed on it and the state carried over.

    s_i = J_i^{-1} (dx_i - dx_d + lambda e_i),   e_i = x_i - x_d          eq. (6)
    coupling_i = c(t) sum_j a_ij (s_j - s_i)                               eqs. (7)-(8)
    u_i = -k_i s_i - lambda J_i^T e_i  (pinned i, work time), else 0       eq. (9) / (28)
    M_i(q_i) ddq_i = coupling_i + u_i - C_i(q_i, dq_i) dq_i  (gravity compensated)
    effort_i' = |u_i|^2

State layout, as armsync's engine flattens it: y = (q (N, 2) row-major, dq (N, 2), effort (N,)).
J^{-1} is the exact inverse or the damped one, J^T (J J^T + mu^2 I)^{-1}. There is no
singular-Jacobian watch: with the exact inverse a run that nears a singular arm just takes
ever smaller steps (benchmark the damped inverse).

    python benchmarks/baseline.py      # RHS cost vs N, and 5 s of paper-fig4 (damped)
"""

from __future__ import annotations

import dataclasses
import math
import platform
import time
from collections.abc import Callable

import numpy as np
import scipy.sparse
from scipy.integrate import solve_ivp

PAPER_EXPRESSIONS = ("2*sin(3*t + 1)", "cos(2*t + 6)")


def paper_desired(t: float) -> tuple[np.ndarray, np.ndarray]:
    """The paper's x_d(t) = (2 sin(3t + 1), cos(2t + 6)) [m] and its derivative [m/s]."""
    return (
        np.array([2.0 * math.sin(3.0 * t + 1.0), math.cos(2.0 * t + 6.0)]),
        np.array([6.0 * math.cos(3.0 * t + 1.0), -2.0 * math.sin(2.0 * t + 6.0)]),
    )


def _jax_desired(trajectory) -> Callable[[float], tuple[np.ndarray, np.ndarray]]:
    """Fallback for a scenario whose x_d is not the paper's: armsync's Trajectory, jitted.

    Costs a JAX dispatch (tens of microseconds) per call, more than the whole RHS for six
    agents, so benchmarks should use a hand-written function like :func:`paper_desired`.
    """
    import jax

    both = jax.jit(lambda t: (trajectory.position(t), trajectory.velocity(t)))

    def desired(t):
        x, dx = both(t)
        return np.asarray(x), np.asarray(dx)

    return desired


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class BaselineProblem:
    """N two-link arms, the digraph and the gains; build with :meth:`build` or
    :meth:`from_scenario`.

    Attributes:
        lengths: (N, 2) link lengths l_1, l_2 [m].
        theta: (N, 3) the paper's theta_1, theta_2, theta_3 [kg m^2].
        adjacency: (N, N) sparse CSR, row i holds a_ij (information j -> i).
        in_degree: (N,) sum_j a_ij.
        k: (N,) feedback gains, zero for agents that are not pinned.
        lam_pinned: (N,) lambda for pinned agents, zero otherwise.
        lam, c: lambda and the work-time coupling strength.
        inverse: "exact" or "damped"; damping: mu [m] of the damped inverse.
        desired: t -> (x_d (2,), dx_d (2,)), NumPy.
        work_intervals: (m, 2) closed work intervals; the rest of the time is rest.
        q0, dq0: (N, 2) initial joint angles [rad] and speeds [rad/s]; t0: initial time [s].
    """

    lengths: np.ndarray
    theta: np.ndarray
    adjacency: scipy.sparse.csr_array
    in_degree: np.ndarray
    k: np.ndarray
    lam_pinned: np.ndarray
    lam: float
    c: float
    inverse: str
    damping: float
    desired: Callable[[float], tuple[np.ndarray, np.ndarray]]
    work_intervals: np.ndarray
    q0: np.ndarray
    dq0: np.ndarray
    t0: float = 0.0

    @property
    def n_agents(self) -> int:
        return self.lengths.shape[0]

    # --- construction ------------------------------------------------------------------
    @classmethod
    def build(cls, *, link_lengths, link_masses, com_distances, inertias=None,
              senders, receivers, weights=None, k, pinned, lam, c, inverse="exact",
              damping=0.0, desired=paper_desired, work_intervals=((-np.inf, np.inf),),
              q0, dq0, t0=0.0) -> BaselineProblem:
        """From plain arrays: (N, 2) link parameters (inertias default to m lc^2 / 3, the
        paper's choice), an edge list j -> i with weights (default 1), (N,) gains ``k`` and
        a bool ``pinned`` mask, and (m, 2) work intervals (default: always work)."""
        lengths = np.asarray(link_lengths, dtype=float)
        masses = np.asarray(link_masses, dtype=float)
        lc = np.asarray(com_distances, dtype=float)
        n = lengths.shape[0]
        for name, v in (("link_lengths", lengths), ("link_masses", masses),
                        ("com_distances", lc)):
            if v.shape != (n, 2):
                raise ValueError(f"{name} has shape {v.shape}; expected ({n}, 2): the baseline "
                                 "is the paper's 2-link model")
        inert = masses * lc**2 / 3.0 if inertias is None else np.asarray(inertias, dtype=float)
        (l1, _), (m1, m2), (lc1, lc2), (i1, i2) = lengths.T, masses.T, lc.T, inert.T
        theta = np.stack([i1 + i2 + m1 * lc1**2 + m2 * (l1**2 + lc2**2), m2 * l1 * lc2,
                          i2 + m2 * lc2**2], axis=1)
        senders = np.asarray(senders, dtype=np.int64)
        receivers = np.asarray(receivers, dtype=np.int64)
        weights = np.ones(senders.size) if weights is None else np.asarray(weights, dtype=float)
        # Duplicate edges are summed, as a segment sum over the edge list would.
        adjacency = scipy.sparse.csr_array((weights, (receivers, senders)), shape=(n, n))
        in_degree = np.bincount(receivers, weights, minlength=n).astype(float)
        pinned = np.asarray(pinned, dtype=bool)
        k = np.broadcast_to(np.asarray(k, dtype=float), (n,))
        if inverse not in ("exact", "damped"):
            raise ValueError(f"inverse = {inverse!r}: expected 'exact' or 'damped'")
        if inverse == "damped" and not damping > 0:
            raise ValueError(f"damping = {damping!r}: the damped inverse needs damping > 0")
        q0, dq0 = np.asarray(q0, dtype=float), np.asarray(dq0, dtype=float)
        for name, v in (("q0", q0), ("dq0", dq0)):
            if v.shape != (n, 2):
                raise ValueError(f"{name} has shape {v.shape}; expected ({n}, 2)")
        return cls(
            lengths=lengths, theta=theta, adjacency=adjacency, in_degree=in_degree,
            k=np.where(pinned, k, 0.0), lam_pinned=np.where(pinned, float(lam), 0.0),
            lam=float(lam), c=float(c), inverse=inverse, damping=float(damping),
            desired=desired, work_intervals=np.asarray(work_intervals, dtype=float).reshape(-1, 2),
            q0=q0, dq0=dq0, t0=float(t0),
        )

    @classmethod
    def from_scenario(cls, scenario, *, desired=None) -> BaselineProblem:
        """From an armsync Scenario (2-link arms, task "position"). ``desired`` defaults to
        :func:`paper_desired` when the scenario's x_d is the paper's, else to a jitted
        evaluation of the scenario's trajectory."""
        for i, arm in enumerate(scenario.arms):
            if arm.n_dof != 2 or arm.task != "position":
                raise ValueError(f"agents[{i + 1}] is a {arm.n_dof}-link arm with task "
                                 f"{arm.task!r}; the baseline covers 2-link position tasks")
        if desired is None:
            traj = scenario.desired
            if traj.expressions == PAPER_EXPRESSIONS and not traj.param_names:
                desired = paper_desired
            else:
                desired = _jax_desired(traj)
        arms = scenario.arms
        spec = scenario.control
        t0, t1 = scenario.t_span
        graph = scenario.graph
        return cls.build(
            link_lengths=[np.asarray(a.link_lengths) for a in arms],
            link_masses=[np.asarray(a.link_masses) for a in arms],
            com_distances=[np.asarray(a.com_distances) for a in arms],
            inertias=[np.asarray(a.inertias) for a in arms],
            senders=graph.senders, receivers=graph.receivers, weights=graph.weights,
            k=spec.k, pinned=spec.pinned, lam=spec.lam, c=spec.c, inverse=spec.inverse,
            damping=spec.damping, desired=desired,
            # Intervals on a horizon far past t1, so longer t_eval grids still see them.
            work_intervals=scenario.schedule.work_intervals(t0, t0 + 100.0 * (t1 - t0)),
            q0=scenario.q0, dq0=scenario.dq0, t0=t0,
        )

    # --- the closed loop ---------------------------------------------------------------
    def y0(self) -> np.ndarray:
        return np.concatenate([self.q0.ravel(), self.dq0.ravel(), np.zeros(self.n_agents)])

    def kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """x (..., N, 2) and J (..., N, 2, 2) from q (..., N, 2); eq. (3)."""
        l1, l2 = self.lengths[:, 0], self.lengths[:, 1]
        q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
        a, b = l1 * np.cos(q1), l2 * np.cos(q12)
        c, d = l1 * np.sin(q1), l2 * np.sin(q12)
        x = np.stack([a + b, c + d], axis=-1)
        jac = np.stack([np.stack([-c - d, -d], -1), np.stack([a + b, b], -1)], -2)
        return x, jac

    def positions(self, q: np.ndarray) -> np.ndarray:
        """End-effector positions (..., N, 2) [m] of joint angles (..., N, 2)."""
        return self.kinematics(q)[0]

    def rhs(self, t: float, y: np.ndarray, work: bool) -> np.ndarray:
        """dy/dt of the flat state y (5N,) at time t in work (True) or rest (False) time."""
        n = self.n_agents
        q = y[: 2 * n].reshape(n, 2)
        dq = y[2 * n: 4 * n].reshape(n, 2)
        q1, q2, w1, w2 = q[:, 0], q[:, 1], dq[:, 0], dq[:, 1]
        th1, th2, th3 = self.theta[:, 0], self.theta[:, 1], self.theta[:, 2]
        cos2, sin2 = np.cos(q2), np.sin(q2)

        # tau = coupling + u - C dq, with Section 5's C.
        h = th2 * sin2
        tau1 = h * w2 * (2.0 * w1 + w2)
        tau2 = -h * w1 * w1
        dy = np.empty_like(y)
        if work:  # in rest time neither the coupling nor u is on: x, J and s are not needed
            l1, l2 = self.lengths[:, 0], self.lengths[:, 1]
            q12 = q1 + q2
            a, b = l1 * np.cos(q1), l2 * np.cos(q12)
            c, d = l1 * np.sin(q1), l2 * np.sin(q12)
            j11, j12, j21, j22 = -c - d, -d, a + b, b  # J; x = (a + b, c + d)
            xd, dxd = self.desired(t)
            e1, e2 = a + b - xd[0], c + d - xd[1]
            v1 = j11 * w1 + j12 * w2 - dxd[0] + self.lam * e1
            v2 = j21 * w1 + j22 * w2 - dxd[1] + self.lam * e2
            # s = J^{-1} v, eq. (6).
            if self.inverse == "exact":
                det = j11 * j22 - j12 * j21
                s1 = (j22 * v1 - j12 * v2) / det
                s2 = (j11 * v2 - j21 * v1) / det
            else:  # J^T (J J^T + mu^2 I)^{-1} v
                mu2 = self.damping**2
                p11 = j11 * j11 + j12 * j12 + mu2
                p12 = j11 * j21 + j12 * j22
                p22 = j21 * j21 + j22 * j22 + mu2
                det = p11 * p22 - p12 * p12
                r1 = (p22 * v1 - p12 * v2) / det
                r2 = (p11 * v2 - p12 * v1) / det
                s1 = j11 * r1 + j21 * r2
                s2 = j12 * r1 + j22 * r2
            # c sum_j a_ij (s_j - s_i) = c (A s - D s), eqs. (7)-(8); u of eq. (9).
            s = np.stack([s1, s2], axis=1)
            coupling = self.c * (self.adjacency @ s - self.in_degree[:, None] * s)
            u1 = -self.k * s1 - self.lam_pinned * (j11 * e1 + j21 * e2)
            u2 = -self.k * s2 - self.lam_pinned * (j12 * e1 + j22 * e2)
            tau1 += coupling[:, 0] + u1
            tau2 += coupling[:, 1] + u2
            dy[4 * n:] = u1 * u1 + u2 * u2
        else:
            dy[4 * n:] = 0.0

        # ddq = M^{-1} tau, M = [[th1 + 2 th2 cos q2, th3 + th2 cos q2], [., th3]].
        m11 = th1 + 2.0 * th2 * cos2
        m12 = th3 + th2 * cos2
        det_m = m11 * th3 - m12 * m12
        dy[: 2 * n] = y[2 * n: 4 * n]
        ddq = dy[2 * n: 4 * n].reshape(n, 2)
        ddq[:, 0] = (th3 * tau1 - m12 * tau2) / det_m
        ddq[:, 1] = (m11 * tau2 - m12 * tau1) / det_m
        return dy

    def pieces(self, t0: float, t1: float) -> list[tuple[float, float, bool]]:
        """(a, b, work) for the intervals of [t0, t1] between switching instants."""
        iv = self.work_intervals
        inside = iv[(iv > t0) & (iv < t1)]
        cuts = np.unique(np.concatenate([[t0, t1], inside]))
        out = []
        for a, b in zip(cuts[:-1], cuts[1:]):
            mid = 0.5 * (a + b)
            out.append((float(a), float(b), bool(np.any((iv[:, 0] <= mid) & (mid <= iv[:, 1])))))
        return out


def simulate_baseline(problem: BaselineProblem, t_eval, *, method: str = "DOP853",
                      rtol: float = 1e-10, atol: float = 1e-12):
    """Integrate from ``problem.t0`` to ``t_eval[-1]``, one ``solve_ivp`` call per
    work/rest interval.

    Returns (t, q, dq, effort, stats): t = t_eval (T,), q and dq (T, N, 2), effort (T, N),
    stats = dict(nfev, wall_s, n_pieces, success, message). nfev counts every call of the
    right-hand side (for implicit methods that includes the finite-difference Jacobians).
    A failed piece stops the run: its message is kept and the unreached rows are NaN.

    No ``max_step``: the right-hand side is smooth on each piece (the switches are piece
    ends), so the step-size controller needs no cap to see them.
    """
    t_eval = np.asarray(t_eval, dtype=float)
    if t_eval.ndim != 1 or t_eval.size == 0:
        raise ValueError(f"`t_eval` must be 1-dimensional and non-empty, got shape {t_eval.shape}")
    if np.any(np.diff(t_eval) < 0) or t_eval[0] < problem.t0:
        raise ValueError(f"`t_eval` must be sorted and start at or after t0 = {problem.t0}")
    n = problem.n_agents
    y = problem.y0()
    out = np.full((t_eval.size, y.size), np.nan)
    out[t_eval == problem.t0] = y
    calls = [0]

    def fun(t, y, work):
        calls[0] += 1
        return problem.rhs(t, y, work)

    pieces = problem.pieces(problem.t0, float(t_eval[-1])) if t_eval[-1] > problem.t0 else []
    success, message = True, "completed"
    start = time.perf_counter()
    for a, b, work in pieces:
        inside = (t_eval > a) & (t_eval <= b)
        te = np.unique(np.append(t_eval[inside], b))  # b: the state carried over
        sol = solve_ivp(fun, (a, b), y, method=method, t_eval=te, args=(work,), rtol=rtol,
                        atol=atol)
        if not sol.success:
            success, message = False, f"piece [{a:g}, {b:g}]: {sol.message}"
            break
        out[inside] = sol.y[:, np.searchsorted(te, t_eval[inside])].T
        y = sol.y[:, -1]
    wall_s = time.perf_counter() - start
    stats = dict(nfev=calls[0], wall_s=wall_s, n_pieces=len(pieces), success=success,
                 message=message)
    return (t_eval, out[:, : 2 * n].reshape(-1, n, 2), out[:, 2 * n: 4 * n].reshape(-1, n, 2),
            out[:, 4 * n:], stats)


def reference_solution(problem: BaselineProblem, t_eval, *, rtol: float = 1e-12,
                       atol: float = 1e-14):
    """:func:`simulate_baseline` with DOP853 at tight tolerances (for error measurements)."""
    return simulate_baseline(problem, t_eval, method="DOP853", rtol=rtol, atol=atol)


# --- large random networks ---------------------------------------------------------------
def elbow_angles(lengths: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """(N, 2) joint angles reaching ``targets`` (N, 2) with the elbow at q2 in (0, pi)."""
    l1, l2 = lengths[:, 0], lengths[:, 1]
    r2 = np.sum(targets**2, axis=1)
    q2 = np.arccos(np.clip((r2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0))
    q1 = np.arctan2(targets[:, 1], targets[:, 0]) - np.arctan2(l2 * np.sin(q2),
                                                               l1 + l2 * np.cos(q2))
    return np.stack([q1, q2], axis=1)


def random_network_arrays(n_agents: int, *, seed: int = 0, mean_degree: float = 3.0,
                          offset: float = 0.3, c: float = 8.0) -> dict:
    """Plain arrays of an N-agent paper-like network: the two paper arms alternating, a
    random spanning digraph (armsync's), the Fig. 4 gains pinning ~N/6 agents (coupling
    ``c``, 8 in Fig. 4), and each arm at rest with its end-effector ``offset`` m from x_d(0)
    in a random direction (elbow branch). Keyword arguments of
    :meth:`BaselineProblem.build`, plus ``graph``."""
    from armsync.graph import random_spanning_digraph
    from armsync.robots.planar import paper_arms

    graph = random_spanning_digraph(n_agents, mean_degree, seed=seed)
    pair = paper_arms()
    arms = [pair[i % 2] for i in range(n_agents)]
    lengths = np.array([np.asarray(a.link_lengths) for a in arms])
    rng = np.random.default_rng(seed)
    angle = rng.uniform(0.0, 2 * np.pi, n_agents)
    targets = paper_desired(0.0)[0] + offset * np.stack([np.cos(angle), np.sin(angle)], 1)
    return dict(
        graph=graph,
        link_lengths=lengths,
        link_masses=np.array([np.asarray(a.link_masses) for a in arms]),
        com_distances=np.array([np.asarray(a.com_distances) for a in arms]),
        inertias=np.array([np.asarray(a.inertias) for a in arms]),
        senders=graph.senders, receivers=graph.receivers, weights=graph.weights,
        k=335.0, pinned=graph.pin(max(1, n_agents // 6, graph.zero_in_degree().size)),
        lam=37.0, c=float(c), q0=elbow_angles(lengths, targets), dq0=np.zeros((n_agents, 2)),
    )


def random_problem(n_agents: int, *, seed: int = 0, inverse: str = "damped",
                   damping: float = 0.05, work_intervals=((-np.inf, np.inf),), c: float = 8.0):
    """A :class:`BaselineProblem` on :func:`random_network_arrays`."""
    arrays = random_network_arrays(n_agents, seed=seed, c=c)
    arrays.pop("graph")
    return BaselineProblem.build(**arrays, inverse=inverse, damping=damping,
                                 work_intervals=work_intervals)


# --- timings -----------------------------------------------------------------------------
def _rhs_cost(problem: BaselineProblem, work: bool, min_time: float = 0.5) -> float:
    """Seconds per RHS call (best of 5 batches of calls lasting ~min_time / 5 each)."""
    y = problem.y0()
    problem.rhs(0.1, y, work)
    start = time.perf_counter()
    reps = 0
    while time.perf_counter() - start < min_time / 5:
        problem.rhs(0.1, y, work)
        reps += 1
    best = math.inf
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(reps):
            problem.rhs(0.1, y, work)
        best = min(best, (time.perf_counter() - start) / reps)
    return best


def main():
    from armsync.scenario import load_scenario
    from armsync.versions import versions

    print(f"machine: {platform.machine()} {platform.processor() or ''}, versions: {versions()}")
    print("RHS cost per call (damped inverse, best of 5):")
    print("| N | work [us] | rest [us] | work per agent [us] |")
    print("|---|---|---|---|")
    for n in (6, 100, 1000, 10000):
        problem = random_problem(n)
        tw, tr = _rhs_cost(problem, True), _rhs_cost(problem, False)
        print(f"| {n} | {tw * 1e6:.1f} | {tr * 1e6:.1f} | {tw * 1e6 / n:.3f} |")

    scenario = load_scenario("paper-fig4").with_inverse("damped")
    problem = BaselineProblem.from_scenario(scenario)
    ts = np.linspace(0.0, 5.0, 1001)
    print("\npaper-fig4, damped inverse, 0..5 s, DOP853 (atol = rtol / 100):")
    print("| rtol | wall [s] | nfev | pieces | us per nfev |")
    print("|---|---|---|---|---|")
    for rtol in (1e-8, 1e-10):
        *_, stats = simulate_baseline(problem, ts, rtol=rtol, atol=rtol / 100)
        print(f"| {rtol:.0e} | {stats['wall_s']:.2f} | {stats['nfev']} | {stats['n_pieces']} | "
              f"{stats['wall_s'] / stats['nfev'] * 1e6:.1f} |")


if __name__ == "__main__":
    main()
