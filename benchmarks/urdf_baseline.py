"""The URDF baseline: the closed loop of N URDF arms with Pinocchio, integrated with solve_ivp.

Written the way a careful researcher writes it with Pinocchio, and no further: one Pinocchio
model per agent built from the agent's URDF (``pin.buildModelFromUrdf``), a plain Python loop
over the agents in a NumPy right-hand side, and scipy's ``solve_ivp`` called once per work/rest
interval of the schedule (:func:`baseline.simulate_baseline`, shared with the 2-link baseline).

armsync's base placement (``base_xyz``/``base_rpy`` of the robot's table) is put into the
Pinocchio model itself: the placement of the first joint becomes B * (its URDF placement),
B = (Rz(yaw) Ry(pitch) Rx(roll), xyz), so Pinocchio computes the tip frame and its Jacobian in
the world frame directly (no per-call transform of x and J). The tip frame is the robot table's
``tip`` (default: the URDF's last link, ``panda_link8`` for the Panda).

Per agent and right-hand side call (work time):

    pin.computeJointJacobians, pin.updateFramePlacement, pin.getFrameJacobian (the tip frame,
    LOCAL_WORLD_ALIGNED, linear rows): x_i (3,), J_i (3, n)
    e_i = x_i - x_d, r_i = J_i^+ (x_d' - lambda e_i), J^+ = J^T (J J^T)^{-1}   (m < n), or
    J^{-1} for a square J; s_i = dq_i - r_i ("reference" form) or J^+ (J dq - x_d' + lambda e)
    ("error" form)                                                              eq. (6)
    coupling_i = c sum_j a_ij (s_j - s_i)   (scipy.sparse A s - D s)            eqs. (7)-(8)
    u_i = -k_i s_i - lambda J_i^T e_i   (pinned i)                              eq. (9)
    M_i = pin.crba (symmetrised), C_i dq_i = pin.nonLinearEffects of a copy of the model with
    zero gravity (gravity is compensated exactly, so it cancels from the plant)
    ddq_i = solve(M_i, coupling_i + u_i - C_i dq_i),  effort_i' = |u_i|^2

In rest time coupling and u are off and only M and C dq are computed. ``dynamics="aba"``
replaces crba + nonLinearEffects + solve by one ``pin.aba`` (the same ddq, O(n)); the
benchmarks time both and keep the faster.

State layout: y = (q (N, n) row-major, dq (N, n), effort (N,)).

    python benchmarks/urdf_baseline.py     # checks against armsync at q0 and a random state,
                                           # and the RHS cost of both dynamics variants
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import scipy.sparse

sys.path.insert(0, str(Path(__file__).resolve().parent))

import baseline as bl  # noqa: E402

PANDA_EXPRESSIONS = ("0.12*sin(1.5*t)", "0.12*cos(1.5*t)", "0.45 + 0.05*sin(3*t)")
DYNAMICS = ("crba", "aba")


def panda_desired(t: float) -> tuple[np.ndarray, np.ndarray]:
    """panda-fig4's x_d(t) = (0.12 sin 1.5t, 0.12 cos 1.5t, 0.45 + 0.05 sin 3t) and x_d'."""
    s15, c15, s3, c3 = math.sin(1.5 * t), math.cos(1.5 * t), math.sin(3.0 * t), math.cos(3.0 * t)
    return (np.array([0.12 * s15, 0.12 * c15, 0.45 + 0.05 * s3]),
            np.array([0.18 * c15, -0.18 * s15, 0.15 * c3]))


def robot_tables(scenario) -> list[dict]:
    """The ``[robots.NAME]`` table of every agent."""
    robots = scenario.raw["robots"]
    return [robots[agent["robot"]] for agent in scenario.raw["agents"]]


def urdf_file(table: dict, scenario) -> Path:
    from armsync.robots.urdf import shipped_urdf

    if "model" in table:
        return shipped_urdf(table["model"])
    path = Path(table["path"])
    return path if path.is_absolute() else Path(scenario.source).parent / path


def placed_model(path, base_xyz=(0.0, 0.0, 0.0), base_rpy=(0.0, 0.0, 0.0)) -> pin.Model:
    """The Pinocchio model of the URDF at ``path`` with its base placed at (xyz, rpy) in the
    world frame, gravity zero (it cancels from the plant, see the module docstring)."""
    model = pin.buildModelFromUrdf(str(path))
    base = pin.SE3(pin.rpy.rpyToMatrix(*(float(v) for v in base_rpy)),
                   np.asarray(base_xyz, dtype=float))
    for j in range(1, model.njoints):  # joints whose parent is the universe (the root joint)
        if model.parents[j] == 0:
            model.jointPlacements[j] = base * model.jointPlacements[j]
    model.gravity = pin.Motion.Zero()
    return model


class UrdfBaselineProblem:
    """N URDF arms under the pinning law (9)/(28), for :func:`baseline.simulate_baseline`
    (which calls ``n_agents``, ``t0``, ``y0()``, ``pieces(a, b)`` and ``rhs(t, y, work)``).

    Build with :meth:`from_scenario`. Attributes as in :class:`baseline.BaselineProblem`
    where they have the same meaning (adjacency, in_degree, k, lam_pinned, lam, c,
    work_intervals, q0, dq0, t0), plus the per-agent ``models``, ``datas`` and tip frame ids.
    """

    # The switching instants of the schedule: the same cuts as the 2-link baseline.
    pieces = bl.BaselineProblem.pieces

    def __init__(self, *, models, tips, senders, receivers, weights, k, pinned, lam, c,
                 inverse, sliding, desired, work_intervals, q0, dq0, t0=0.0, damping=0.0,
                 dynamics="crba"):
        self.models = list(models)
        self.datas = [m.createData() for m in self.models]
        self.tips = [m.getFrameId(tip) for m, tip in zip(self.models, tips, strict=True)]
        for m, tip, fid in zip(self.models, tips, self.tips, strict=True):
            if fid >= m.nframes:
                raise ValueError(f"the URDF model has no frame {tip!r}")
        n_dof = {m.nv for m in self.models}
        if len(n_dof) != 1:
            raise ValueError(f"the agents have different joint counts {sorted(n_dof)}")
        self.n_dof = n_dof.pop()
        n = len(self.models)
        weights = np.asarray(weights, dtype=float)
        receivers, senders = np.asarray(receivers), np.asarray(senders)
        self.adjacency = scipy.sparse.csr_array((weights, (receivers, senders)), shape=(n, n))
        self.in_degree = np.bincount(receivers, weights, minlength=n).astype(float)
        pinned = np.asarray(pinned, dtype=bool)
        self.k = np.where(pinned, np.broadcast_to(np.asarray(k, dtype=float), (n,)), 0.0)
        self.lam_pinned = np.where(pinned, float(lam), 0.0)
        self.lam, self.c, self.damping = float(lam), float(c), float(damping)
        if inverse not in ("exact", "damped") or sliding not in ("error", "reference"):
            raise ValueError(f"inverse {inverse!r}, sliding {sliding!r}: unsupported")
        if dynamics not in DYNAMICS:
            raise ValueError(f"dynamics = {dynamics!r}: expected one of {DYNAMICS}")
        self.inverse, self.sliding, self.dynamics = inverse, sliding, dynamics
        self.desired = desired
        self.work_intervals = np.asarray(work_intervals, dtype=float).reshape(-1, 2)
        self.q0 = np.asarray(q0, dtype=float).reshape(n, self.n_dof)
        self.dq0 = np.asarray(dq0, dtype=float).reshape(n, self.n_dof)
        self.t0 = float(t0)
        self._zero = np.zeros(self.n_dof)

    @property
    def n_agents(self) -> int:
        return len(self.models)

    @classmethod
    def from_scenario(cls, scenario, *, dynamics="crba", q0=None) -> UrdfBaselineProblem:
        """From an armsync Scenario whose agents are URDF arms with task "position" (the
        world-frame position of the tip link; no tool offset). ``q0`` overrides the
        scenario's initial angles (N, n)."""
        tables = robot_tables(scenario)
        for i, (table, arm) in enumerate(zip(tables, scenario.arms, strict=True)):
            if table.get("kind") != "urdf" or arm.task != "position" or "tool" in table \
                    or "base" in table:
                raise ValueError(f"agents[{i + 1}]: the URDF baseline covers URDF arms with "
                                 "task 'position', the URDF's root as base and no tool")
        models = [placed_model(urdf_file(t, scenario), t.get("base_xyz", (0.0, 0.0, 0.0)),
                               t.get("base_rpy", (0.0, 0.0, 0.0))) for t in tables]
        tips = [t.get("tip") or m.frames[m.nframes - 1].name for t, m in zip(tables, models)]
        traj = scenario.desired
        if traj.expressions == PANDA_EXPRESSIONS and not traj.param_names:
            desired = panda_desired
        else:  # a JAX dispatch per call: slower than the RHS of six arms; say so where used
            desired = bl._jax_desired(traj)
        spec = scenario.control
        t0, t1 = scenario.t_span
        graph = scenario.graph
        return cls(models=models, tips=tips, senders=graph.senders, receivers=graph.receivers,
                   weights=graph.weights, k=spec.k, pinned=spec.pinned, lam=spec.lam, c=spec.c,
                   inverse=spec.inverse, sliding=spec.sliding, damping=spec.damping,
                   desired=desired,
                   work_intervals=scenario.schedule.work_intervals(t0, t0 + 100.0 * (t1 - t0)),
                   q0=scenario.q0 if q0 is None else q0, dq0=scenario.dq0, t0=t0,
                   dynamics=dynamics)

    def with_q0(self, q0) -> UrdfBaselineProblem:
        """The same problem from other initial angles (the models are shared)."""
        other = object.__new__(type(self))
        other.__dict__.update(self.__dict__)
        other.q0 = np.asarray(q0, dtype=float).reshape(self.n_agents, self.n_dof)
        return other

    # --- the closed loop -------------------------------------------------------------------
    def y0(self) -> np.ndarray:
        return np.concatenate([self.q0.ravel(), self.dq0.ravel(), np.zeros(self.n_agents)])

    def split(self, y: np.ndarray):
        """(q (..., N, n), dq (..., N, n), effort (..., N)) of flat states (..., (2n + 1) N)."""
        n, d = self.n_agents, self.n_dof
        lead = y.shape[:-1]
        return (y[..., : n * d].reshape(*lead, n, d), y[..., n * d: 2 * n * d].reshape(*lead, n, d),
                y[..., 2 * n * d:])

    def task(self, i: int, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """x (3,) and J (3, n) of agent i's tip in the world frame."""
        model, data, fid = self.models[i], self.datas[i], self.tips[i]
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacement(model, data, fid)
        jac = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return data.oMf[fid].translation.copy(), jac[:3]

    def positions(self, q: np.ndarray) -> np.ndarray:
        """Tip positions (..., N, 3) of joint angles (..., N, n)."""
        q = np.asarray(q)
        flat = q.reshape(-1, self.n_agents, self.n_dof)
        out = np.array([[self.task(i, qt[i])[0] for i in range(self.n_agents)] for qt in flat])
        return out.reshape(*q.shape[:-1], 3)

    def _inverse(self, jac: np.ndarray, v: np.ndarray) -> np.ndarray:
        m, n = jac.shape
        if self.inverse == "damped":
            return jac.T @ np.linalg.solve(jac @ jac.T + self.damping**2 * np.eye(m), v)
        if m == n:
            return np.linalg.solve(jac, v)
        return jac.T @ np.linalg.solve(jac @ jac.T, v)

    def _acceleration(self, i: int, q, dq, tau) -> np.ndarray:
        model, data = self.models[i], self.datas[i]
        if self.dynamics == "aba":
            return pin.aba(model, data, q, dq, tau)
        mass = pin.crba(model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        return np.linalg.solve(mass, tau - pin.nonLinearEffects(model, data, q, dq))

    def rhs(self, t: float, y: np.ndarray, work: bool) -> np.ndarray:
        """dy/dt of the flat state y ((2n + 1) N,) at t in work (True) or rest time."""
        n, d = self.n_agents, self.n_dof
        q, dq, _ = self.split(y)
        dy = np.empty_like(y)
        dy[: n * d] = y[n * d: 2 * n * d]
        ddq = dy[n * d: 2 * n * d].reshape(n, d)
        if not work:
            for i in range(n):
                ddq[i] = self._acceleration(i, q[i], dq[i], self._zero)
            dy[2 * n * d:] = 0.0
            return dy
        xd, dxd = self.desired(t)
        s = np.empty((n, d))
        jte = np.empty((n, d))
        for i in range(n):
            x, jac = self.task(i, q[i])
            e = x - xd
            if self.sliding == "reference":
                s[i] = dq[i] - self._inverse(jac, dxd - self.lam * e)
            else:
                s[i] = self._inverse(jac, jac @ dq[i] - dxd + self.lam * e)
            jte[i] = jac.T @ e
        coupling = self.c * (self.adjacency @ s - self.in_degree[:, None] * s)
        u = -self.k[:, None] * s - self.lam_pinned[:, None] * jte
        tau = coupling + u
        for i in range(n):
            ddq[i] = self._acceleration(i, q[i], dq[i], tau[i])
        dy[2 * n * d:] = np.sum(u * u, axis=1)
        return dy


def simulate(problem: UrdfBaselineProblem, t_eval, *, method="DOP853", rtol=1e-10,
             atol=1e-12):
    """:func:`baseline.simulate_baseline` on a URDF problem: returns (t, q (T, N, n),
    dq (T, N, n), effort (T, N), stats).

    ``simulate_baseline`` splits the flat state at 2N and 4N (the 2-link layout); its three
    outputs, concatenated back, are the flat states whatever the layout."""
    t, a, b, c, stats = bl.simulate_baseline(problem, t_eval, method=method, rtol=rtol,
                                             atol=atol)
    flat = np.concatenate([a.reshape(len(t), -1), b.reshape(len(t), -1), c], axis=1)
    q, dq, effort = problem.split(flat)
    return t, q, dq, effort, stats


# --- checks against armsync ----------------------------------------------------------------
def engine_problem(scenario):
    """armsync's :class:`armsync.engine.Problem` of the scenario (no schedule: the work flag
    is given per call)."""
    import jax.numpy as jnp

    from armsync.engine import Problem
    from armsync.scenario import build_control, build_network

    return Problem(network=build_network(scenario), control=build_control(scenario),
                   desired=scenario.desired, starts=jnp.zeros(0), ends=jnp.zeros(0))


def check_kinematics(problem: UrdfBaselineProblem, scenario, q=None) -> float:
    """Max difference [m, and m per rad for J] of x and J between the baseline and armsync's
    ``arms.position`` / ``arms.jacobian`` of every agent at ``q`` (default: q0)."""
    q = problem.q0 if q is None else np.asarray(q)
    worst = 0.0
    for i, arm in enumerate(scenario.arms):
        x, jac = problem.task(i, q[i])
        worst = max(worst, float(np.max(np.abs(x - np.asarray(arm.position(q[i]))))),
                    float(np.max(np.abs(jac - np.asarray(arm.jacobian(q[i]))))))
    return worst


def check_rhs(problem: UrdfBaselineProblem, scenario, *, seed=0, count=3,
              spread=0.3) -> dict:
    """Relative difference (to the largest entry) between the baseline's right-hand side and
    armsync's ``closed_loop`` at ``count`` random states near q0 (angles q0 +
    uniform(-spread, spread), speeds uniform(-1, 1) rad/s, t uniform in the horizon), in work
    and rest time. Returns {"work": worst, "rest": worst}."""
    import jax
    import jax.numpy as jnp

    from armsync.engine import closed_loop

    engine = engine_problem(scenario)
    n, d = problem.n_agents, problem.n_dof

    @jax.jit
    def field(t, q, dq, work):
        dy = closed_loop(t, (q, dq, jnp.zeros(n)), engine, work=work)[0]
        return jnp.concatenate([jnp.ravel(dy[0]), jnp.ravel(dy[1]), jnp.ravel(dy[2])])

    rng = np.random.default_rng(seed)
    t0, t1 = scenario.t_span
    worst = {"work": 0.0, "rest": 0.0}
    for _ in range(count):
        q = problem.q0 + rng.uniform(-spread, spread, (n, d))
        dq = rng.uniform(-1.0, 1.0, (n, d))
        t = float(rng.uniform(t0, t1))
        y = np.concatenate([q.ravel(), dq.ravel(), np.zeros(n)])
        for label, work in (("work", True), ("rest", False)):
            want = np.asarray(field(jnp.asarray(t), jnp.asarray(q), jnp.asarray(dq),
                                    jnp.asarray(float(work))))
            got = problem.rhs(t, y, work)
            worst[label] = max(worst[label],
                               float(np.max(np.abs(got - want)) / np.max(np.abs(want))))
    return worst


def rhs_cost(problem: UrdfBaselineProblem, work: bool, min_time: float = 0.5) -> float:
    """Seconds per RHS call at y0 (best of 5 batches)."""
    return bl._rhs_cost(problem, work, min_time)


def fastest_dynamics(scenario) -> tuple[str, dict]:
    """The faster of :data:`DYNAMICS` on the work-time RHS, and every variant's us per call
    (work, rest)."""
    cost = {}
    for dyn in DYNAMICS:
        prob = UrdfBaselineProblem.from_scenario(scenario, dynamics=dyn)
        cost[dyn] = (rhs_cost(prob, True) * 1e6, rhs_cost(prob, False) * 1e6)
    return min(cost, key=lambda k: cost[k][0]), cost


def main():
    from armsync.scenario import load_scenario

    sc = load_scenario("panda-fig4")
    for dyn in DYNAMICS:
        prob = UrdfBaselineProblem.from_scenario(sc, dynamics=dyn)
        start = time.perf_counter()
        print(f"{dyn}: x, J vs armsync at q0: {check_kinematics(prob, sc):.1e}; RHS vs armsync's "
              f"closed_loop (relative): {check_rhs(prob, sc)} "
              f"({time.perf_counter() - start:.1f} s)")
    best, cost = fastest_dynamics(sc)
    for dyn, (w, r) in cost.items():
        print(f"RHS cost {dyn}: work {w:.1f} us, rest {r:.1f} us per call (6 agents)")
    print(f"faster: {best}")


if __name__ == "__main__":
    main()
