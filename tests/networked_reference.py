"""An independent implementation of the networked law's hybrid system, for cross-checks.

Written from the semantics in docs/communication.md (what is sent, when it arrives, what a
receiver uses), sharing no code with armsync: planar two-link arms with the dynamics of
:mod:`paper_reference`, a dense adjacency matrix, per-channel Python objects, and
scipy's DOP853 between events with every send and arrival a terminal event of its own
(located by scipy's root finder on the dense output).
"""

from __future__ import annotations

import numpy as np
from paper_reference import PaperNetwork
from scipy.integrate import solve_ivp

# An event function within this of 0 at a located event counts as reached (scipy locates
# the root to ~4 ulp in t; a simultaneous one from the same clock is within round-off).
REACHED = 1e-9


class Link:
    """One bank's rule: ``rule`` "continuous", "periodic" or "event", ``predictor`` "hold"
    or "first-order", and the network: a constant ``delay`` and ``drop`` a set of
    (receiver, message number) lost."""

    def __init__(self, rule="continuous", predictor="hold", period=None, threshold=0.0,
                 relative=0.0, min_interval=1e-3, delay=0.0, drop=(), beta=1.0, theta=1.0,
                 eta0=0.0, bound=None):
        self.rule, self.predictor, self.period = rule, predictor, period
        # "dynamic": eta' = -beta eta + budget, send at eta + theta budget = 0; "self": the
        # next send after t at t + max(min_interval, ((p+1)! budget / bound)^(1/(p+1))).
        self.beta, self.theta, self.eta0, self.bound = beta, theta, eta0, bound
        self.threshold, self.relative, self.min_interval = threshold, relative, min_interval
        self.delay, self.drop = delay, set(drop)


ORDER = {"hold": 0, "first-order": 1, "second-order": 2}


def gravity(robots, q, g=9.81):
    """(N, 2) g(q) of two-link arms (l1, l2, m1, m2, lc1, lc2) in a vertical plane."""
    r = np.asarray(robots, dtype=float)
    l1, m1, m2, lc1, lc2 = r[:, 0], r[:, 2], r[:, 3], r[:, 4], r[:, 5]
    c1, c12 = np.cos(q[:, 0]), np.cos(q[:, 0] + q[:, 1])
    return g * np.stack([(m1 * lc1 + m2 * l1) * c1 + m2 * lc2 * c12, m2 * lc2 * c12], axis=1)


def predict(predictor, payload, stamp, t, dim):
    x = payload[:dim]
    if predictor == "hold":
        return x, np.zeros(dim)
    v = payload[dim:2 * dim]
    if predictor == "first-order":
        return x + v * (t - stamp), v
    a = payload[2 * dim:3 * dim]
    tau = t - stamp
    return x + v * tau + a * tau**2 / 2, v + a * tau


class Reference:
    """N arms, adjacency ``adjacency[i, j]`` = a_ij (j -> i), law "networked" with rest on."""

    def __init__(self, robots, adjacency, *, k, pinned, lam, c, xd, dxd, leader: Link,
                 neighbours: Link, sample_period=None, torque_limit=None, ddxd=None,
                 impulses=None, continuous_torque=True, model_robots=None):
        self.arms = PaperNetwork(robots, np.zeros((len(robots),) * 2), k=k, pinned=pinned,
                                 lam=lam, c=c, xd=xd, dxd=dxd)
        self.A = np.asarray(adjacency, dtype=float)
        self.n = len(robots)
        self.k, self.pinned = np.asarray(k, float), np.asarray(pinned, float)
        self.lam, self.c = lam, c
        self.xd, self.dxd, self.ddxd = xd, dxd, ddxd
        self.leader, self.neighbours = leader, neighbours
        self.edges = [(j, i) for i in range(self.n) for j in range(self.n) if self.A[i, j]]
        # Sampled-data control: torques computed at t0 + k h and held (zero-order hold).
        self.sample_period, self.torque_limit = sample_period, torque_limit
        # Impulses (period, gain, coupling): dq_i += -gain b_i s_i
        # + coupling sum_j a_ij (s^_ij - s_i) at t0 + k period.
        self.impulses, self.continuous_torque = impulses, continuous_torque
        # The controller's kinematic model of the arms (x_i and J_i), if not the plant.
        # Its gravity compensation comes from that model too: the plant feels
        # g_model(q) - g(q) (armsync.control.base.AbstractLaw.gravity_compensation).
        self.robots, self.model_robots = robots, model_robots
        self.model = self.arms if model_robots is None else PaperNetwork(
            model_robots, np.zeros((len(robots),) * 2), k=k, pinned=pinned, lam=lam, c=c,
            xd=xd, dxd=dxd)

    # -- what the agents use ---------------------------------------------------------------
    def desired_used(self, t):
        """(N, 2) x^_d,i and x^_d,i' of every agent."""
        if self.leader.rule == "continuous":
            return np.tile(self.xd(t), (self.n, 1)), np.tile(self.dxd(t), (self.n, 1))
        pairs = [predict(self.leader.predictor, p, ts, t, 2) for p, ts in self.heard_lead]
        return np.array([a for a, _ in pairs]), np.array([b for _, b in pairs])

    def sliding(self, t, y):
        q = y[:2 * self.n].reshape(self.n, 2)
        dq = y[2 * self.n:4 * self.n].reshape(self.n, 2)
        x, jac = self.model.kinematics(q)
        xh, dxh = self.desired_used(t)
        e = x - xh
        de = np.einsum("nij,nj->ni", jac, dq) - dxh
        return np.linalg.solve(jac, (de + self.lam * e)[..., None])[..., 0], x, jac, e, q, dq

    def torques(self, t, y):
        """(coupling, u), each (N, 2), at (t, y), with the total clipped to the limit."""
        s, x, jac, e, q, dq = self.sliding(t, y)
        heard = {}
        for (j, i) in self.edges:
            heard[(j, i)] = s[j] if self.neighbours.rule == "continuous" else \
                self.heard_edge[(j, i)][0]
        coupling = np.zeros((self.n, 2))
        for (j, i) in self.edges:
            coupling[i] += self.A[i, j] * (heard[(j, i)] - s[i])
        coupling *= self.c
        u = self.pinned[:, None] * (-self.k[:, None] * s
                                    - self.lam * np.einsum("nji,nj->ni", jac, e))
        if self.torque_limit is not None:
            u = np.clip(coupling + u, -self.torque_limit, self.torque_limit) - coupling
        return coupling, u

    def rhs(self, t, y):
        q = y[:2 * self.n].reshape(self.n, 2)
        dq = y[2 * self.n:4 * self.n].reshape(self.n, 2)
        coupling, u = self.held if self.sample_period else self.torques(t, y)
        if not self.continuous_torque:
            coupling, u = np.zeros_like(coupling), np.zeros_like(u)
        th1, th2, th3 = self.arms.th.T
        c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
        mass = np.empty((self.n, 2, 2))
        mass[:, 0, 0] = th1 + 2 * th2 * c2
        mass[:, 0, 1] = mass[:, 1, 0] = th3 + th2 * c2
        mass[:, 1, 1] = th3
        cdq = np.stack([-th2 * s2 * (2 * dq[:, 0] * dq[:, 1] + dq[:, 1] ** 2),
                        th2 * s2 * dq[:, 0] ** 2], axis=1)
        forces = coupling + u - cdq
        if self.model_robots is not None:
            forces = forces + gravity(self.model_robots, q) - gravity(self.robots, q)
        ddq = np.linalg.solve(mass, forces[..., None])[..., 0]
        out = [dq.ravel(), ddq.ravel()]
        if self.leader.rule == "dynamic":
            out.append([-self.leader.beta * y[-1] + self.leader_budget(t)])
        return np.concatenate(out)

    # -- the channels ----------------------------------------------------------------------
    def leader_payload(self, t):
        if self.leader.predictor == "hold":
            return self.xd(t).copy()
        if self.leader.predictor == "first-order":
            return np.concatenate([self.xd(t), self.dxd(t)])
        return np.concatenate([self.xd(t), self.dxd(t), self.ddxd(t)])

    def leader_budget(self, t):
        lead = self.leader
        guess = predict(lead.predictor, self.lead_sent[0], self.lead_sent[1], t, 2)[0]
        return (lead.threshold + lead.relative * np.linalg.norm(self.xd(t))
                - np.linalg.norm(self.xd(t) - guess))

    def self_wait(self, t):
        lead = self.leader
        p = ORDER[lead.predictor]
        budget = lead.threshold + lead.relative * np.linalg.norm(self.xd(t))
        return max(lead.min_interval,
                   (np.prod(np.arange(1, p + 2)) * budget / lead.bound) ** (1 / (p + 1)))

    def send_functions(self):
        """[(name, g(t, y))]: each send or arrival's event function, now."""
        out = []
        lead, nb = self.leader, self.neighbours
        if lead.rule in ("periodic", "self"):
            out.append(("leader", lambda t, y: t - self.lead_next))
        elif lead.rule == "dynamic":
            out.append(("leader", lambda t, y: min(
                -(y[-1] + lead.theta * self.leader_budget(t)),
                t - self.lead_sent[1] - lead.min_interval)))
        elif lead.rule == "event":
            def g(t, y):
                guess = predict(lead.predictor, self.lead_sent[0], self.lead_sent[1], t, 2)[0]
                err = np.linalg.norm(self.xd(t) - guess)
                return min(err - lead.threshold - lead.relative * np.linalg.norm(self.xd(t)),
                           t - self.lead_sent[1] - lead.min_interval)
            out.append(("leader", g))
        for i, flight in enumerate(self.flight_lead):
            if flight is not None:
                out.append((("arrive-leader", i), lambda t, y, ta=flight[2]: t - ta))
        for j in range(self.n):
            if nb.rule == "periodic":
                out.append((("nb", j), lambda t, y, j=j: t - self.nb_next[j]))
            elif nb.rule == "event":
                def g(t, y, j=j):
                    s = self.sliding(t, y)[0][j]
                    return min(np.linalg.norm(s - self.nb_sent[j][0]) - nb.threshold
                               - nb.relative * np.linalg.norm(s),
                               t - self.nb_sent[j][1] - nb.min_interval)
                out.append((("nb", j), g))
        for edge, flight in self.flight_edge.items():
            if flight is not None:
                out.append((("arrive-nb", edge), lambda t, y, ta=flight[2]: t - ta))
        if self.sample_period:
            out.append(("sample", lambda t, y: t - self.next_sample))
        if self.impulses:
            out.append(("impulse", lambda t, y: t - self.next_impulse))
        return out

    def run(self, q0, dq0, t0, t1):
        """(final q, messages: list of (channel name, send time, arrival time or None))."""
        self.lead_sent = (self.leader_payload(t0), t0)
        self.lead_count, self.lead_next = 0, t0 + (self.leader.period or 0.0)
        if self.leader.rule == "self":
            self.lead_next = t0 + self.self_wait(t0)
        self.heard_lead = [self.lead_sent] * self.n
        self.flight_lead = [None] * self.n
        y = np.concatenate([np.ravel(q0), np.ravel(dq0)]
                           + ([[self.leader.eta0]] if self.leader.rule == "dynamic" else []))
        s0 = self.sliding(t0, y)[0]
        self.nb_sent = [(s0[j].copy(), t0) for j in range(self.n)]
        self.nb_count = [0] * self.n
        self.nb_next = [t0 + (self.neighbours.period or 0.0)] * self.n
        self.heard_edge = {(j, i): (s0[j].copy(), t0) for (j, i) in self.edges}
        self.flight_edge = {edge: None for edge in self.edges}
        self.messages = []
        if self.sample_period:
            self.held = self.torques(t0, y)
            self.next_sample = t0 + self.sample_period
        if self.impulses:
            self.next_impulse = t0 + self.impulses[0]
        t = t0
        while True:
            named = self.send_functions()
            events = []
            for _, g in named:
                def ev(t, y, g=g):
                    return g(t, y)
                ev.terminal, ev.direction = True, 1.0
                events.append(ev)
            sol = solve_ivp(self.rhs, (t, t1), y, method="DOP853", rtol=1e-12, atol=1e-12,
                            events=events or None)
            t, y = sol.t[-1], sol.y[:, -1]
            if sol.status != 1:
                return y[:2 * self.n].reshape(self.n, 2), self.messages
            y = self.apply(t, y)

    def apply(self, t, y):
        """Arrivals, then the leader's sends, then the agents' (with s from the new x^_d)."""
        for i, flight in enumerate(self.flight_lead):
            if flight is not None and t - flight[2] >= -REACHED:
                self.heard_lead[i] = (flight[0], flight[1])
                self.flight_lead[i] = None
        for edge, flight in self.flight_edge.items():
            if flight is not None and t - flight[2] >= -REACHED:
                self.heard_edge[edge] = (flight[0], flight[1])
                self.flight_edge[edge] = None
        funcs = dict(self.send_functions())
        if "leader" in funcs and funcs["leader"](t, y) >= -REACHED:
            self.lead_count += 1
            payload = self.leader_payload(t)
            self.lead_sent = (payload, t)
            self.lead_next = (t + self.self_wait(t) if self.leader.rule == "self"
                              else self.lead_next + (self.leader.period or 0.0))
            for i in range(self.n):
                self.deliver("leader", i, payload, t, self.lead_count, self.leader)
        if self.impulses and t - self.next_impulse >= -REACHED:
            period, gain, coupling = self.impulses
            s = self.sliding(t, y)[0]
            heard = {edge: s[edge[0]] if self.neighbours.rule == "continuous"
                     else self.heard_edge[edge][0] for edge in self.edges}
            jump = -gain * self.pinned[:, None] * s
            for (j, i) in self.edges:
                jump[i] += coupling * self.A[i, j] * (heard[(j, i)] - s[i])
            y = y.copy()
            y[2 * self.n:4 * self.n] += jump.ravel()
            self.next_impulse += period
        funcs = dict(self.send_functions())
        s = self.sliding(t, y)[0]
        for j in range(self.n):
            if ("nb", j) in funcs and funcs[("nb", j)](t, y) >= -REACHED:
                self.nb_count[j] += 1
                self.nb_sent[j] = (s[j].copy(), t)
                self.nb_next[j] = self.nb_next[j] + (self.neighbours.period or 0.0)
                for edge in self.edges:
                    if edge[0] == j:
                        self.deliver("nb", edge, s[j].copy(), t, self.nb_count[j],
                                     self.neighbours)
        if self.sample_period and t - self.next_sample >= -REACHED:
            self.held = self.torques(t, y)  # with what the channels now hold
            self.next_sample += self.sample_period
        return y

    def deliver(self, bank, who, payload, t, number, link: Link):
        receiver = who + 1 if bank == "leader" else (who[0] + 1, who[1] + 1)
        key = (receiver, number) if bank == "leader" else (*receiver, number)
        name = f"leader->{who + 1}" if bank == "leader" else f"{who[0] + 1}->{who[1] + 1}"
        if key in link.drop:
            self.messages.append((name, t, None))
            return
        if link.delay > 0:
            flight = (payload, t, t + link.delay)
            if bank == "leader":
                self.flight_lead[who] = flight
            else:
                self.flight_edge[who] = flight
            self.messages.append((name, t, t + link.delay))
            return
        if bank == "leader":
            self.heard_lead[who] = (payload, t)
        else:
            self.heard_edge[who] = (payload, t)
        self.messages.append((name, t, t))
