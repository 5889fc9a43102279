"""An independent NumPy implementation of the paper's closed loop, for cross-checks.

Written from the paper's Section 5 formulas (theta_1..3 form of M and C, h, J) and
eqs. (6)-(9) with a dense Laplacian, sharing no code with armsync's engine. Integrated with
scipy's DOP853 piecewise between switching instants, the mode fixed on each piece.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp


def thetas(l1, l2, m1, m2, lc1, lc2, i1=None, i2=None):
    i1 = m1 * lc1**2 / 3 if i1 is None else i1
    i2 = m2 * lc2**2 / 3 if i2 is None else i2
    return (i1 + i2 + m1 * lc1**2 + m2 * (l1**2 + lc2**2), m2 * l1 * lc2, i2 + m2 * lc2**2)


class PaperNetwork:
    """N two-link arms; ``robots`` is a list of (l1, l2, m1, m2, lc1, lc2) per agent."""

    def __init__(self, robots, laplacian, *, k, pinned, lam, c, xd, dxd, damping=None):
        self.lengths = np.array([(r[0], r[1]) for r in robots])
        self.th = np.array([thetas(*r) for r in robots])
        self.L = np.asarray(laplacian, dtype=float)
        self.k = np.asarray(k, dtype=float)
        self.pinned = np.asarray(pinned, dtype=float)
        self.lam, self.c = float(lam), float(c)
        self.xd, self.dxd = xd, dxd
        self.damping = damping
        self.n = len(robots)

    def kinematics(self, q):
        l1, l2 = self.lengths[:, 0], self.lengths[:, 1]
        q1, q12 = q[:, 0], q[:, 0] + q[:, 1]
        x = np.stack([l1 * np.cos(q1) + l2 * np.cos(q12), l1 * np.sin(q1) + l2 * np.sin(q12)], 1)
        jac = np.empty((self.n, 2, 2))
        jac[:, 0, 0] = -l1 * np.sin(q1) - l2 * np.sin(q12)
        jac[:, 0, 1] = -l2 * np.sin(q12)
        jac[:, 1, 0] = l1 * np.cos(q1) + l2 * np.cos(q12)
        jac[:, 1, 1] = l2 * np.cos(q12)
        return x, jac

    def inverse_apply(self, jac, v):
        if self.damping is None:
            # The explicit 2x2 inverse, so that an agent exactly at a singular configuration
            # gives a non-finite s_i instead of an exception; such an s_i acts on nothing
            # (rest time, or an agent that is neither pinned nor coupled) and is set to 0
            # below, as the paper's u_i = 0 and c(t) = 0 say.
            det = jac[:, 0, 0] * jac[:, 1, 1] - jac[:, 0, 1] * jac[:, 1, 0]
            with np.errstate(all="ignore"):
                x0 = (jac[:, 1, 1] * v[:, 0] - jac[:, 0, 1] * v[:, 1]) / det
                x1 = (jac[:, 0, 0] * v[:, 1] - jac[:, 1, 0] * v[:, 0]) / det
            return np.stack([x0, x1], axis=1)
        jjt = jac @ np.swapaxes(jac, 1, 2) + self.damping**2 * np.eye(2)
        return np.einsum("nji,nj->ni", jac, np.linalg.solve(jjt, v[..., None])[..., 0])

    def rhs(self, t, y, work):
        q = y[: 2 * self.n].reshape(self.n, 2)
        dq = y[2 * self.n : 4 * self.n].reshape(self.n, 2)
        th1, th2, th3 = self.th.T
        c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
        mass = np.empty((self.n, 2, 2))
        mass[:, 0, 0] = th1 + 2 * th2 * c2
        mass[:, 0, 1] = mass[:, 1, 0] = th3 + th2 * c2
        mass[:, 1, 1] = th3
        cor = np.empty((self.n, 2, 2))
        cor[:, 0, 0] = -th2 * dq[:, 1] * s2
        cor[:, 0, 1] = -th2 * (dq[:, 0] + dq[:, 1]) * s2
        cor[:, 1, 0] = th2 * dq[:, 0] * s2
        cor[:, 1, 1] = 0.0
        x, jac = self.kinematics(q)
        e = x - self.xd(t)
        de = np.einsum("nij,nj->ni", jac, dq) - self.dxd(t)
        s = self.inverse_apply(jac, de + self.lam * e)
        s = np.where(np.isfinite(s), s, 0.0)
        coupling = -work * self.c * (self.L @ s)
        u = work * self.pinned[:, None] * (
            -self.k[:, None] * s - self.lam * np.einsum("nji,nj->ni", jac, e)
        )
        tau = coupling + u - np.einsum("nij,nj->ni", cor, dq)
        ddq = np.linalg.solve(mass, tau[..., None])[..., 0]
        return np.concatenate([dq.ravel(), ddq.ravel(), np.sum(u**2, axis=1)])

    def integrate(self, q0, dq0, work_intervals, t_eval, *, rtol=1e-12, atol=1e-12):
        """x at t_eval, shape (T, N, 2), from this NumPy right-hand side."""
        y0 = np.concatenate([np.ravel(q0), np.ravel(dq0), np.zeros(self.n)])
        ys = integrate_piecewise(self.rhs, y0, work_intervals, t_eval, rtol=rtol, atol=atol)
        return np.stack([self.kinematics(y[: 2 * self.n].reshape(self.n, 2))[0] for y in ys])


def integrate_piecewise(rhs, y0, work_intervals, t_eval, *, rtol=1e-12, atol=1e-12):
    """DOP853 from switch to switch with the mode fixed on each piece: ``rhs(t, y, work)``.

    Returns the states at t_eval, shape (T, len(y0)).
    """
    t0, t1 = t_eval[0], t_eval[-1]
    cuts = sorted({t0, t1, *[v for ab in work_intervals for v in ab if t0 < v < t1]})
    y = np.asarray(y0, dtype=float)
    out = np.full((t_eval.size, y.size), np.nan)
    for a, b in zip(cuts[:-1], cuts[1:]):
        mid = 0.5 * (a + b)
        work = float(any(s <= mid <= e for s, e in work_intervals))
        inside = (t_eval >= a) & (t_eval <= b)
        n_inside = int(inside.sum())
        te = np.unique(np.append(t_eval[inside], b))
        sol = solve_ivp(rhs, (a, b), y, method="DOP853", rtol=rtol, atol=atol, t_eval=te,
                        args=(work,))
        assert sol.success, sol.message
        out[inside] = sol.y[:, :n_inside].T
        y = sol.y[:, -1]
    return out


def det_jacobians(network: PaperNetwork, y) -> np.ndarray:
    """(N,) det J_i = l1 l2 sin q2 of every agent at the state y."""
    q = y[: 2 * network.n].reshape(network.n, 2)
    return network.lengths[:, 0] * network.lengths[:, 1] * np.sin(q[:, 1])


def inverse_in_use(network: PaperNetwork, work: float) -> np.ndarray:
    """(N,) the agents whose J^{-1} law (9) applies in this mode: pinned, or with an edge
    while the coupling is on (written from the paper's eqs. (7)-(9), not from armsync)."""
    off = network.L - np.diag(np.diag(network.L))
    connected = (np.abs(off).sum(axis=0) + np.abs(off).sum(axis=1)) > 0
    return (work > 0) & ((network.pinned > 0) | ((network.c > 0) & connected))


def integrate_with_watch(network: PaperNetwork, q0, dq0, work_intervals, t0, t1, *,
                         threshold, rtol=1e-12, atol=1e-12, method="DOP853"):
    """DOP853 (or ``method``, e.g. Radau for a stiff loop) from switch to switch with
    scipy's event location: the run stops where a
    watched agent's sign_i det J_i falls to ``threshold`` (sign_i taken at the segment's
    start); the other agents' det J_i = 0 crossings are recorded.

    Returns dict(t_end, y_end, stopped_agent (0-based or None), passages=[(t, agent, before)])."""
    cuts = sorted({t0, t1, *[v for ab in work_intervals for v in ab if t0 < v < t1]})
    y = np.concatenate([np.ravel(q0), np.ravel(dq0), np.zeros(network.n)])
    passages = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        mid = 0.5 * (a + b)
        work = float(any(s <= mid <= e for s, e in work_intervals))
        watched = inverse_in_use(network, work)
        sign = np.where(det_jacobians(network, y) < 0, -1.0, 1.0)
        events = []
        for i in range(network.n):
            if watched[i]:
                def stop(t, yy, w, i=i, s=sign[i]):
                    return s * det_jacobians(network, yy)[i] - threshold
                stop.terminal, stop.direction = True, -1
                events.append(stop)
            else:
                def cross(t, yy, w, i=i):
                    return det_jacobians(network, yy)[i]
                cross.terminal, cross.direction = False, 0
                events.append(cross)
        sol = solve_ivp(network.rhs, (a, b), y, method=method, rtol=rtol, atol=atol,
                        args=(work,), events=events)
        assert sol.status >= 0, sol.message
        for i, times in enumerate(sol.t_events):
            if not watched[i]:
                for t_cross, y_cross in zip(times, sol.y_events[i]):
                    # det J_i = l1 l2 sin q2 decreases through 0 if l1 l2 cos q2 dq2 < 0
                    q2, dq2 = y_cross[2 * i + 1], y_cross[2 * network.n + 2 * i + 1]
                    passages.append((float(t_cross), i, -float(np.sign(np.cos(q2) * dq2))))
        y = sol.y[:, -1]
        if sol.status == 1:
            stopped = next(i for i, times in enumerate(sol.t_events) if watched[i] and len(times))
            return dict(t_end=float(sol.t[-1]), y_end=y, stopped_agent=stopped,
                        passages=sorted(passages))
    return dict(t_end=t1, y_end=y, stopped_agent=None, passages=sorted(passages))
