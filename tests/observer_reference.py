"""An independent implementation of the distributed-observer law's hybrid system, for
cross-checks.

Written from the observer law's semantics (issue 18: each agent i runs
``w_i' = S w_i + mu (sum_j a_ij (w^_ij - w_i) + b_i (w^_0i - w_i))`` and tracks
``x_d,i = C w_i`` with eqs. (6) and (9)), sharing no code with armsync: planar two-link arms
with the dynamics of :mod:`paper_reference` (gravity compensated exactly: M q'' + C q' = u),
a dense adjacency matrix, the exosystem's w(t) = expm(S (t - t0)) w0 from scipy.linalg.expm,
per-channel Python objects (last payload, time stamp, message count), the observer states
w_i appended to the ODE state, and scipy's DOP853 between events with every send and every
arrival a terminal event of its own (located by scipy's root finder on the dense output).
An agent with no out-edge has no channel, so its rule is not run (it could send nothing).
"""

from __future__ import annotations

import contextlib
import ctypes

import numpy as np
from paper_reference import PaperNetwork
from scipy.integrate import solve_ivp
from scipy.linalg import expm

# An event function within this of 0 at a located event counts as reached (scipy locates
# the root to ~4 ulp in t; a simultaneous one from the same clock is within round-off).
REACHED = 1e-9


# OpenBLAS's thread-count setters, (set, get), in the builds NumPy and SciPy ship.
BLAS_THREAD_CALLS = [("scipy_openblas_set_num_threads64_", "scipy_openblas_get_num_threads64_"),
                     ("scipy_openblas_set_num_threads", "scipy_openblas_get_num_threads"),
                     ("openblas_set_num_threads", "openblas_get_num_threads")]


@contextlib.contextmanager
def one_blas_thread():
    """OpenBLAS on one thread while the reference runs, then as it was: scipy's expm of a
    3 x 3 matrix (at every right-hand side) takes ~120 us with a thread pool against ~11 us
    without, and far longer when other processes share the cores (the pool's threads
    spin). A no-op where no OpenBLAS is loaded."""
    restore = []
    with open("/proc/self/maps") as maps:
        paths = sorted({line.split()[-1] for line in maps if "openblas" in line.lower()
                        and line.split()[-1].startswith("/")})
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for set_name, get_name in BLAS_THREAD_CALLS:
            if hasattr(lib, set_name) and hasattr(lib, get_name):
                restore.append((getattr(lib, set_name), getattr(lib, get_name)()))
                getattr(lib, set_name)(1)
                break
    try:
        yield
    finally:
        for setter, count in restore:
            setter(count)


class Bank:
    """One bank's rule: ``rule`` "continuous", "periodic" or "event"; ``predictor``
    "model", "hold" (both banks), "first-order" or "second-order" (leader only); the
    network: a constant ``delay`` and ``drop`` a set of lost messages, (receiver, number)
    for the leader and (sender, receiver, number) for the neighbours, agents from 1 and
    messages numbered from 1 (message 0 at t0 is never lost)."""

    def __init__(self, rule="continuous", predictor="model", period=None, offset=0.0,
                 threshold=0.0, relative=0.0, min_interval=1e-3, delay=0.0, drop=()):
        self.rule, self.predictor = rule, predictor
        self.period, self.offset = period, offset
        self.threshold, self.relative, self.min_interval = threshold, relative, min_interval
        self.delay, self.drop = delay, {tuple(d) for d in drop}


class Channel:
    """One receiver channel: what the receiver holds (payload, time stamp), the message in
    flight (payload, time stamp, arrival time) and how many messages were sent and lost."""

    def __init__(self, name, payload, stamp):
        self.name = name
        self.payload, self.stamp = payload, stamp
        self.flight = None
        self.sent, self.lost = 1, 0  # message 0 at t0 counts


class Sender:
    """A sender's copy of what it last sent (payload, time stamp), its message count (from
    1, message 0 not counted) and the index of its next periodic send."""

    def __init__(self, payload, stamp, next_index):
        self.payload, self.stamp, self.next_index = payload, stamp, next_index
        self.count = 0


class ObserverReference:
    """N planar two-link arms under the observer law: ``robots`` (l1, l2, m1, m2, lc1, lc2)
    per agent, ``adjacency[i, j]`` = a_ij (i receives from j), ``leader_weight`` (N,) b_i
    (b_i > 0: agent i has a leader channel), the exosystem (S, C, w0, t0), ``mu``, ``lam``
    and ``k`` (scalar or (N,)), ``initial`` "position", "zero" or "leader"."""

    def __init__(self, robots, adjacency, *, S, C, w0, t0=0.0, mu, lam, k, leader_weight,
                 leader: Bank, neighbours: Bank, initial="position"):
        self.n = len(robots)
        self.arms = PaperNetwork(robots, np.zeros((self.n, self.n)), k=k, pinned=np.ones(
            self.n), lam=lam, c=0.0, xd=None, dxd=None)
        self.A = np.asarray(adjacency, dtype=float)
        self.S, self.C = np.asarray(S, float), np.asarray(C, float)
        self.w0, self.t0 = np.asarray(w0, float), float(t0)
        self.dim = self.S.shape[0]
        self.mu, self.lam = float(mu), float(lam)
        self.k = np.broadcast_to(np.asarray(k, float), (self.n,)).copy()
        self.b = np.broadcast_to(np.asarray(leader_weight, float), (self.n,)).copy()
        self.leader, self.neighbours, self.initial = leader, neighbours, initial
        self.edges = [(j, i) for i in range(self.n) for j in range(self.n) if self.A[i, j]]
        self.listeners = [i for i in range(self.n) if self.b[i] > 0]

    # -- the exosystem and the predictors --------------------------------------------------
    def true_w(self, t):
        """The leader's w(t) = expm(S (t - t0)) w0."""
        return expm(self.S * (t - self.t0)) @ self.w0

    def payload(self, predictor, w):
        """What a message carries for ``predictor``: w, (w, S w) or (w, S w, S^2 w)."""
        if predictor == "first-order":
            return np.concatenate([w, self.S @ w])
        if predictor == "second-order":
            return np.concatenate([w, self.S @ w, self.S @ self.S @ w])
        return np.array(w, dtype=float)

    def predict(self, predictor, payload, stamp, t):
        """w^(t) from a message (payload, stamp): expm(S tau) w (model), w (hold),
        w + S w tau (first order), + S^2 w tau^2 / 2 (second order), tau = t - stamp."""
        tau, k = t - stamp, self.dim
        if predictor == "model":
            return expm(self.S * tau) @ payload
        if predictor == "hold":
            return payload[:k]
        out = payload[:k] + payload[k:2 * k] * tau
        if predictor == "second-order":
            out = out + payload[2 * k:3 * k] * tau**2 / 2
        return out

    # -- the closed loop -------------------------------------------------------------------
    def split(self, y):
        n = self.n
        return (y[:2 * n].reshape(n, 2), y[2 * n:4 * n].reshape(n, 2),
                y[4 * n:].reshape(n, self.dim))

    def heard_leader(self, i, t):
        if self.leader.rule == "continuous":
            return self.true_w(t)
        ch = self.lead_channels[i]
        return self.predict(self.leader.predictor, ch.payload, ch.stamp, t)

    def heard_neighbour(self, edge, t, w):
        if self.neighbours.rule == "continuous":
            return w[edge[0]]
        ch = self.edge_channels[edge]
        return self.predict(self.neighbours.predictor, ch.payload, ch.stamp, t)

    def rhs(self, t, y):
        q, dq, w = self.split(y)
        x, jac = self.arms.kinematics(q)
        # Every agent tracks its own estimate: x_d,i = C w_i, x_d,i' = C S w_i.
        xd = w @ self.C.T
        dxd = w @ (self.C @ self.S).T
        e = x - xd
        de = np.einsum("nij,nj->ni", jac, dq) - dxd
        s = np.linalg.solve(jac, (de + self.lam * e)[..., None])[..., 0]        # eq. (6)
        u = -self.k[:, None] * s - self.lam * np.einsum("nji,nj->ni", jac, e)   # eq. (9)
        th1, th2, th3 = self.arms.th.T
        c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
        mass = np.empty((self.n, 2, 2))
        mass[:, 0, 0] = th1 + 2 * th2 * c2
        mass[:, 0, 1] = mass[:, 1, 0] = th3 + th2 * c2
        mass[:, 1, 1] = th3
        cdq = np.stack([-th2 * s2 * (2 * dq[:, 0] * dq[:, 1] + dq[:, 1] ** 2),
                        th2 * s2 * dq[:, 0] ** 2], axis=1)
        ddq = np.linalg.solve(mass, (u - cdq)[..., None])[..., 0]
        # The observer: w_i' = S w_i + mu (sum_j a_ij (w^_ij - w_i) + b_i (w^_0i - w_i)).
        innovation = np.zeros_like(w)
        for (j, i) in self.edges:
            innovation[i] += self.A[i, j] * (self.heard_neighbour((j, i), t, w) - w[i])
        for i in self.listeners:
            innovation[i] += self.b[i] * (self.heard_leader(i, t) - w[i])
        dw = w @ self.S.T + self.mu * innovation
        return np.concatenate([dq.ravel(), ddq.ravel(), dw.ravel()])

    # -- the event functions ---------------------------------------------------------------
    def leader_error(self, t):
        lead, sender = self.leader, self.lead_sender
        v = self.true_w(t)
        guess = self.predict(lead.predictor, sender.payload, sender.stamp, t)
        return min(np.linalg.norm(v - guess) - lead.threshold
                   - lead.relative * np.linalg.norm(v),
                   t - sender.stamp - lead.min_interval)

    def neighbour_error(self, j, t, y):
        nb, sender = self.neighbours, self.nb_senders[j]
        v = self.split(y)[2][j]
        guess = self.predict(nb.predictor, sender.payload, sender.stamp, t)
        return min(np.linalg.norm(v - guess) - nb.threshold - nb.relative * np.linalg.norm(v),
                   t - sender.stamp - nb.min_interval)

    def send_functions(self):
        """[(name, g(t, y))]: each send or arrival's event function, now."""
        out = []
        lead, nb = self.leader, self.neighbours
        if lead.rule == "periodic":
            out.append(("leader", lambda t, y: t - self.periodic_time(
                lead, self.lead_sender.next_index)))
        elif lead.rule == "event":
            out.append(("leader", lambda t, y: self.leader_error(t)))
        for i, ch in self.lead_channels.items():
            if ch.flight is not None:
                out.append((("arrive", ch.name), lambda t, y, ta=ch.flight[2]: t - ta))
        for j in self.nb_senders:
            if nb.rule == "periodic":
                out.append((("nb", j), lambda t, y, j=j: t - self.periodic_time(
                    nb, self.nb_senders[j].next_index)))
            elif nb.rule == "event":
                out.append((("nb", j), lambda t, y, j=j: self.neighbour_error(j, t, y)))
        for ch in self.edge_channels.values():
            if ch.flight is not None:
                out.append((("arrive", ch.name), lambda t, y, ta=ch.flight[2]: t - ta))
        return out

    def initial_estimates(self, q0):
        x0 = self.arms.kinematics(np.asarray(q0, float))[0]
        from_position = x0 @ np.linalg.pinv(self.C).T
        if self.initial == "zero":
            return np.zeros((self.n, self.dim))
        if self.initial == "leader":
            w = from_position.copy()
            w[self.listeners] = self.true_w(self.t0)
            return w
        return from_position

    def periodic_time(self, bank: Bank, index):
        """The periodic rule's send ``index`` at t0 + offset + index period (index 0 at
        t0 + offset; with offset 0 that is message 0 itself)."""
        return self.t0 + bank.offset + index * bank.period

    def first_index(self, bank: Bank):
        """The index of the first periodic send after message 0."""
        return 0 if bank.offset > 0 else 1

    def run(self, q0, dq0, t1, late=0.0, save_at=()):
        """(final q (N, 2), final w (N, k), messages: list of (channel name, send time,
        arrival time or None if lost)); ``self.channels`` maps each channel's name to its
        :class:`Channel` (its ``sent`` and ``lost`` counts), ``self.saved``
        {t: (q (N, 2), w (N, k))} at the times ``save_at`` reached.

        ``late`` > 0 processes every event that much after its root (a located event time
        off by ``late``): comparing with ``late = 0`` shows how far a location error of
        one event moves the later ones."""
        with one_blas_thread():
            return self.integrate(q0, dq0, t1, late, np.sort(np.asarray(save_at, float)))

    def integrate(self, q0, dq0, t1, late, save_at):
        t0 = self.t0
        w_start = self.initial_estimates(q0)
        lead_payload = self.payload(self.leader.predictor, self.true_w(t0))
        self.lead_sender = Sender(lead_payload, t0, self.first_index(self.leader))
        self.lead_channels = {i: Channel(f"leader->{i + 1}", lead_payload, t0)
                              for i in self.listeners}
        senders = sorted({j for j, _ in self.edges})
        self.nb_senders = {j: Sender(w_start[j].copy(), t0, self.first_index(self.neighbours))
                           for j in senders}
        self.edge_channels = {(j, i): Channel(f"{j + 1}->{i + 1}", w_start[j].copy(), t0)
                              for (j, i) in self.edges}
        self.channels = {ch.name: ch for ch in [*self.lead_channels.values(),
                                                *self.edge_channels.values()]}
        self.messages = []
        self.saved = {}
        y = np.concatenate([np.ravel(q0), np.ravel(dq0), w_start.ravel()])
        t = t0
        while True:
            events = []
            for _, g in self.send_functions():
                def ev(t, y, g=g):
                    return g(t, y)
                ev.terminal, ev.direction = True, 1.0
                events.append(ev)
            sol = solve_ivp(self.rhs, (t, t1), y, method="DOP853", rtol=1e-12, atol=1e-12,
                            events=events or None, dense_output=save_at.size > 0)
            assert sol.status >= 0, sol.message
            for ts in save_at[(save_at >= t) & (save_at <= sol.t[-1])]:
                q, _, w = self.split(sol.sol(ts))
                self.saved[float(ts)] = (q.copy(), w.copy())
            t, y = sol.t[-1], sol.y[:, -1]
            # An event exactly at t1 is not processed (nothing it changes is integrated).
            if sol.status != 1 or t >= t1:
                q, _, w = self.split(y)
                return q.copy(), w.copy(), self.messages
            if late > 0 and t + late < t1:
                t, y = t + late, solve_ivp(self.rhs, (t, t + late), y, method="DOP853",
                                           rtol=1e-12, atol=1e-12).y[:, -1]
            self.apply(t, y)

    def apply(self, t, y):
        """Arrivals due, then the leader's send, then every agent whose rule says so sends
        w_j(t) (w is continuous: nothing jumps)."""
        for ch in self.channels.values():
            if ch.flight is not None and t - ch.flight[2] >= -REACHED:
                ch.payload, ch.stamp = ch.flight[0], ch.flight[1]
                ch.flight = None
        funcs = dict(self.send_functions())
        if "leader" in funcs and funcs["leader"](t, y) >= -REACHED:
            sender = self.lead_sender
            sender.count += 1
            payload = self.payload(self.leader.predictor, self.true_w(t))
            sender.payload, sender.stamp = payload, t
            if self.leader.rule == "periodic":
                sender.next_index += 1
            for i, ch in self.lead_channels.items():
                self.deliver(ch, self.leader, (i + 1, sender.count), payload, t)
        w = self.split(y)[2]
        for j, sender in self.nb_senders.items():
            due = funcs.get(("nb", j))
            if due is not None and due(t, y) >= -REACHED:
                sender.count += 1
                sender.payload, sender.stamp = w[j].copy(), t
                if self.neighbours.rule == "periodic":
                    sender.next_index += 1
                for (a, i), ch in self.edge_channels.items():
                    if a == j:
                        self.deliver(ch, self.neighbours, (j + 1, i + 1, sender.count),
                                     w[j].copy(), t)

    def deliver(self, ch: Channel, bank: Bank, key, payload, t):
        ch.sent += 1
        if key in bank.drop:
            ch.lost += 1
            self.messages.append((ch.name, t, None))
            return
        if bank.delay > 0:
            ch.flight = (payload, t, t + bank.delay)
            self.messages.append((ch.name, t, t + bank.delay))
            return
        ch.payload, ch.stamp = payload, t
        self.messages.append((ch.name, t, t))
