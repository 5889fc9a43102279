"""Model bounds that Theorem 4.1 needs, computed from the arms rather than assumed.

Joint-space bounds (Property 3.2 and the constants of eq. (14)): for each arm

- ``mass_max``      Mbar_i = max_q ||M_i(q)||_2 = max_q lambda_max(M_i(q))  [kg m^2];
- ``mass_min_eig``  min_q lambda_min(M_i(q)): the Mlow the proof uses, since eq. (22) needs
  s^T M s >= Mlow s^T s;
- ``mass_min_norm`` min_q ||M_i(q)||_2: the literal lower bound of Property 3.2, which does
  NOT give eq. (22); reported so the difference is visible;
- ``jacobian_max``  Jbar_i = max_q ||J_i(q)||_2 (eqs. (14), (21));
- ``jacobian_min_singular`` min_q sigma_min(J_i(q)): 0 for every planar arm (stretched or
  folded), which is why J^{-1} is not bounded over the whole joint space (Section 3.1 assumes
  it is).

M, ||J|| and the singular values of J do not depend on q1 (J(q) = blockdiag(R(q1), 1) J(0,
q2..qn)), and the joints are revolute without limits, so each bound is an extremum over the
torus [-pi, pi)^(n-1) of q2..qn: a uniform grid for n = 2, a scrambled Sobol sample for n >= 3,
then local refinement (L-BFGS-B on the smooth squared quantities) from the best few samples.
Joint-space extrema are reported with q1 = 0.

Along the desired trajectory: the smallest singular value of J on the inverse kinematics of
x_d (per branch), and two sampled ESTIMATES of delta, the bound on ||Delta_i|| with
Delta_i = M_i r_i' + C_i r_i (eq. (10), r_i from eq. (5)). The theorem needs delta valid for
all time; the estimates are maxima over sampled instants and are labelled as such.

Inverse-kinematics branches. For the planar family every non-redundant case (2 links with
task "position", 3 links with "pose") has det J = l1 l2 sin q2 and, at each reachable x, one
solution (mod 2 pi) on each side of det J = 0. Branches are therefore named by the sign of
det J: ``"det J > 0"`` is q2 in (0, pi), the "elbow" branch of the paper scenarios' q0.

Bad arguments raise :class:`~armsync.errors.DesignError`; an arm that is not one
:class:`PlanarArm`, or is redundant where a square Jacobian is needed, raises
:class:`~armsync.errors.RobotError`. Both are ``ValueError``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from scipy import optimize
from scipy.stats import qmc

from armsync import _jax  # noqa: F401
from armsync.desired import Trajectory
from armsync.errors import DesignError, RobotError
from armsync.robots.planar import PlanarArm, stack_arms, unstack_arm

BRANCHES = ("det J > 0", "det J < 0")
_BRANCH_SIGNS = (1.0, -1.0)

# Refinement starts from this many well-separated best samples per bound: enough to reach
# the symmetric twins (q and -q give the same M and ||J||) and a second local optimum.
N_STARTS = 5
# |cos q2| up to 1 + this is taken as reachable (and clipped): a trajectory designed to touch
# the workspace boundary must not be reported unreachable because of round-off in l1^2 + l2^2.
REACH_SLACK = 1e-12
# Numerical IK: multi-start Gauss-Newton (tiny Levenberg damping, clipped steps) from
# 2 * IK_SEED_PAIRS seeds, IK_ITERATIONS fixed iterations; a seed has converged when its
# residual is below IK_TOL (m, or rad for the orientation). Quadratic convergence from within
# ~0.5 rad takes < 10 iterations; the rest is for seeds that start far or near a singularity.
IK_SEED_PAIRS = 8
IK_ITERATIONS = 60
IK_DAMPING = 1e-10
IK_MAX_STEP = 0.5  # rad
IK_TOL = 1e-9
# Batched evaluations run in blocks of at most CHUNK items (the last block padded), so that
# any sample count reuses one compilation and because XLA:CPU (jaxlib 0.10.2) was seen to
# hang intermittently, all workers idle, executing these vmapped programs on batches of
# >= 16384 items (never on <= 12001 in hundreds of calls).
CHUNK = 4096
# delta_from_result skips saved instants where |det J_i| is below this (m^2 for the 2-link
# position task): J_i^{-1} in eq. (5) is not defined there.
DET_THRESHOLD = 1e-9


# --- result types -----------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Extremum:
    """Where a bound is attained.

    Attributes:
        value: the extremal value (SI: kg m^2 for M, m for J of a position task).
        q: joint angles [rad] where it is attained. For joint-space extrema q1 = 0 by
            convention (the quantity does not depend on q1) and q2..qn lie in [-pi, pi);
            for time-indexed extrema q is the configuration at time ``t``.
        t: time [s] for extrema over a trajectory, else None.
        agent: 1-based agent for network or per-agent extrema, else None.
    """

    value: float
    q: tuple[float, ...]
    t: float | None = None
    agent: int | None = None

    def to_dict(self) -> dict:
        return dict(value=float(self.value), q=[float(v) for v in self.q],
                    t=None if self.t is None else float(self.t), agent=self.agent)


@dataclasses.dataclass(frozen=True)
class RobotBounds:
    """Joint-space bounds of one arm (Property 3.2; Mbar_i, Mlow, Jbar_i of eq. (14)).

    Attributes:
        mass_max: Mbar_i = max_q lambda_max(M(q)) = max_q ||M(q)||_2 [kg m^2].
        mass_min_eig: min_q lambda_min(M(q)) [kg m^2], the Mlow of eq. (22).
        mass_min_norm: min_q ||M(q)||_2 [kg m^2], the literal Property 3.2 lower bound (not
            what the proof needs: s^T M s >= ||M|| s^T s is false in general).
        jacobian_max: Jbar_i = max_q ||J(q)||_2.
        jacobian_min_singular: min_q sigma_min(J(q)); 0 at a stretched/folded arm.
        n_dof, task: the arm.
        method: ``"grid"`` (uniform in q2, n = 2) or ``"sobol"`` (scrambled, n >= 3).
        samples: number of global samples evaluated.
        seed: seed of the Sobol sample (None for the grid).
        refined: whether local refinement ran.
    """

    mass_max: Extremum
    mass_min_eig: Extremum
    mass_min_norm: Extremum
    jacobian_max: Extremum
    jacobian_min_singular: Extremum
    n_dof: int
    task: str
    method: str
    samples: int
    seed: int | None
    refined: bool

    def to_dict(self) -> dict:
        return dict(
            **{name: getattr(self, name).to_dict() for name in _BOUND_NAMES},
            n_dof=self.n_dof, task=self.task, method=self.method, samples=self.samples,
            seed=self.seed, refined=self.refined,
        )


@dataclasses.dataclass(frozen=True)
class NetworkBounds:
    """Network constants of Theorem 4.1: Mbar = max_i Mbar_i, Mlow = min_i, Jbar = max_i.

    Each field is an :class:`Extremum` whose ``agent`` is the first (1-based) agent attaining
    it. ``robots[k]`` are the bounds of the k-th distinct robot and ``groups[k]`` the agents
    (1-based) that share it; each distinct robot is computed once.
    """

    mass_max: Extremum
    mass_min_eig: Extremum
    mass_min_norm: Extremum
    jacobian_max: Extremum
    jacobian_min_singular: Extremum
    robots: tuple[RobotBounds, ...]
    groups: tuple[tuple[int, ...], ...]

    def for_agent(self, agent: int) -> RobotBounds:
        """Bounds of the robot of ``agent`` (1-based)."""
        for bounds, group in zip(self.robots, self.groups):
            if agent in group:
                return bounds
        n = sum(map(len, self.groups))
        raise DesignError(f"agent = {agent!r}: expected an agent number from 1 to {n}")

    def to_dict(self) -> dict:
        return dict(
            **{name: getattr(self, name).to_dict() for name in _BOUND_NAMES},
            robots=[b.to_dict() for b in self.robots],
            groups=[list(g) for g in self.groups],
        )


_BOUND_NAMES = ("mass_max", "mass_min_eig", "mass_min_norm", "jacobian_max",
                "jacobian_min_singular")


@dataclasses.dataclass(frozen=True)
class BranchExtremum:
    """One inverse-kinematics branch's extremum over time (None: the branch was not solved
    at any sample). ``n_unsolved`` counts reachable samples left out: no IK seed converged on
    this branch there, or J(q_d) is exactly singular (the value is not finite)."""

    branch: str
    extremum: Extremum | None
    n_unsolved: int = 0

    def to_dict(self) -> dict:
        return dict(branch=self.branch, n_unsolved=self.n_unsolved,
                    extremum=None if self.extremum is None else self.extremum.to_dict())


@dataclasses.dataclass(frozen=True)
class IdealMotion:
    """The perfectly tracking motion x_i = x_d sampled at ``ts``, per IK branch.

    Shapes: B branches (``branches``), T times, n joints. Arrays are NaN where the branch is
    not solved (``solved`` False), in particular where x_d is unreachable.

    Attributes:
        ts: (T,) [s].
        reachable: (T,) x_d(t) inside the workspace.
        solved: (B, T).
        q, dq, ddq: (B, T, n) q_d, q_d' = J^{-1} x_d', q_d'' = J^{-1}(x_d'' - J' q_d').
        sigma_min: (B, T) smallest singular value of J(q_d).
        delta: (B, T, n) Delta = M(q_d) q_d'' + C(q_d, q_d') q_d' [N m] (eq. (10) with
            x_i = x_d, so r_i = q_d' and r_i' = q_d'').
        ik_method: how q_d was found.
    """

    ts: np.ndarray
    branches: tuple[str, ...]
    reachable: np.ndarray
    solved: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    sigma_min: np.ndarray
    delta: np.ndarray
    ik_method: str

    def to_dict(self) -> dict:
        return dict(
            ts=_json_list(self.ts), branches=list(self.branches),
            reachable=self.reachable.tolist(), solved=self.solved.tolist(),
            q=_json_list(self.q), dq=_json_list(self.dq), ddq=_json_list(self.ddq),
            sigma_min=_json_list(self.sigma_min), delta=_json_list(self.delta),
            ik_method=self.ik_method,
        )


@dataclasses.dataclass(frozen=True)
class TrajectoryConditioning:
    """min over sampled t of sigma_min(J(q_d(t))) per IK branch of x_d on [t0, t1].

    Where x_d leaves the workspace there is no q_d and sigma is undefined: those samples are
    excluded from the minimum and listed in ``unreachable`` as (first, last) sample times of
    each run of unreachable samples (``n_unreachable`` samples in all).
    """

    branches: tuple[BranchExtremum, ...]
    t0: float
    t1: float
    n_times: int
    ik_method: str
    unreachable: tuple[tuple[float, float], ...]
    n_unreachable: int

    @property
    def reachable(self) -> bool:
        """x_d is inside the workspace at every sample."""
        return self.n_unreachable == 0

    def to_dict(self) -> dict:
        return dict(
            quantity="min_t sigma_min(J(q_d(t)))", branches=[b.to_dict() for b in self.branches],
            t0=self.t0, t1=self.t1, n_times=self.n_times, ik_method=self.ik_method,
            reachable=self.reachable, unreachable=[list(iv) for iv in self.unreachable],
            n_unreachable=self.n_unreachable,
            note=None if self.reachable else
            "x_d leaves the workspace: no inverse kinematics and sigma undefined there",
        )


@dataclasses.dataclass(frozen=True)
class IdealMotionDelta:
    """ESTIMATE of delta on the perfectly tracking motion: per IK branch, the max over
    sampled t of ||M(q_d) q_d'' + C(q_d, q_d') q_d'|| [N m] (eq. (10) with x_i = x_d; it does
    not depend on lambda). A lower estimate of the smallest delta admissible for the arm:
    any motion that tracks x_d exactly has this Delta, and sampling can miss the peak.
    Unreachable samples are excluded and listed as in :class:`TrajectoryConditioning`."""

    branches: tuple[BranchExtremum, ...]
    t0: float
    t1: float
    n_times: int
    ik_method: str
    unreachable: tuple[tuple[float, float], ...]
    n_unreachable: int
    kind: str = "estimate"
    label: str = "delta estimate: max_t ||Delta|| on the ideal motion x_i = x_d (sampled)"

    def to_dict(self) -> dict:
        return dict(
            kind=self.kind, label=self.label, branches=[b.to_dict() for b in self.branches],
            t0=self.t0, t1=self.t1, n_times=self.n_times, ik_method=self.ik_method,
            unreachable=[list(iv) for iv in self.unreachable], n_unreachable=self.n_unreachable,
        )


@dataclasses.dataclass(frozen=True)
class ResultConditioning:
    """Per agent, min over the saved instants of a run of sigma_min(J_i(q_i(t)))."""

    agents: tuple[Extremum | None, ...]
    n_samples: int

    @property
    def overall(self) -> Extremum | None:
        """The smallest over agents."""
        found = [e for e in self.agents if e is not None]
        return min(found, key=lambda e: e.value) if found else None

    def to_dict(self) -> dict:
        return dict(quantity="min_t sigma_min(J_i(q_i(t)))", n_samples=self.n_samples,
                    agents=[None if e is None else e.to_dict() for e in self.agents],
                    overall=None if self.overall is None else self.overall.to_dict())


@dataclasses.dataclass(frozen=True)
class ResultDelta:
    """ESTIMATE of delta from a run: per agent, the max over saved instants of ||Delta_i|| with
    Delta_i = M_i r_i' + C_i(q_i, q_i') r_i (eq. (10)), r_i = J_i^{-1}(x_d' - lam e_i) (eq. (5))
    and r_i' = -J_i^{-1}[lam (x_i' - x_d') - x_d'' + J_i' r_i] (below eq. (10)), exact J^{-1}.
    Only valid along that run and at the saved instants. ``n_skipped[i]`` instants of agent i
    were skipped because |det J_i| < ``det_threshold`` or the state was not finite."""

    agents: tuple[Extremum | None, ...]
    n_skipped: tuple[int, ...]
    n_samples: int
    lam: float
    det_threshold: float = DET_THRESHOLD
    kind: str = "estimate"
    label: str = "delta estimate: max_t ||Delta_i|| along a simulated run (saved instants)"

    @property
    def delta(self) -> Extremum | None:
        """max over agents (the network's delta estimate)."""
        found = [e for e in self.agents if e is not None]
        return max(found, key=lambda e: e.value) if found else None

    def to_dict(self) -> dict:
        return dict(kind=self.kind, label=self.label, lam=self.lam, n_samples=self.n_samples,
                    det_threshold=self.det_threshold, n_skipped=list(self.n_skipped),
                    agents=[None if e is None else e.to_dict() for e in self.agents],
                    delta=None if self.delta is None else self.delta.to_dict())


# --- joint-space bounds -------------------------------------------------------------------
# Smooth search objectives of z = (q2..qn): eigenvalues of M and of J J^T (sigma^2: smooth
# where sigma itself has a kink at 0). Order: lambda_max(M) (max and min), lambda_min(M),
# sigma_max^2, sigma_min^2.
_OBJECTIVES = {  # bound name -> (objective index, +1 to minimise / -1 to maximise)
    "mass_max": (0, -1.0),
    "mass_min_norm": (0, 1.0),
    "mass_min_eig": (1, 1.0),
    "jacobian_max": (2, -1.0),
    "jacobian_min_singular": (3, 1.0),
}


def _full_q(z):
    return jnp.concatenate([jnp.zeros(1, dtype=z.dtype), z])


def _search_objectives(arm: PlanarArm, z) -> jax.Array:
    q = _full_q(z)
    mass = jnp.linalg.eigvalsh(arm.mass_matrix(q))
    jac = arm.jacobian(q)
    sigma2 = jnp.linalg.eigvalsh(jac @ jac.T)
    return jnp.stack([mass[-1], mass[0], sigma2[-1], sigma2[0]])


@jax.jit
def _sampled_objectives(arm, zs):
    return jax.vmap(lambda z: _search_objectives(arm, z))(zs)


@jax.jit
def _objectives_and_jacobian(arm, z):
    f = lambda z: _search_objectives(arm, z)  # noqa: E731
    return f(z), jax.jacfwd(f)(z)


@jax.jit
def _exact_values(arm, zs):
    """(S, 5) reported values in _BOUND_NAMES order: eigenvalues of M and singular values of J
    by SVD (accurate near sigma = 0, where sqrt of an eigenvalue of J J^T is not)."""

    def one(z):
        q = _full_q(z)
        mass = jnp.linalg.eigvalsh(arm.mass_matrix(q))
        sigma = jnp.linalg.svd(arm.jacobian(q), compute_uv=False)
        return jnp.stack([mass[-1], mass[0], mass[-1], sigma[0], sigma[-1]])

    return jax.vmap(one)(zs)


def _wrap(angles):
    """Angles into [-pi, pi)."""
    return (np.asarray(angles) + np.pi) % (2 * np.pi) - np.pi


def robot_bounds(arm: PlanarArm, *, samples: int = 16384, seed: int = 0,
                 refine: bool = True) -> RobotBounds:
    """Joint-space bounds of one arm: Mbar_i, min eig M, min ||M||, Jbar_i, min sigma(J).

    Implements the constants of Property 3.2 and eq. (14) (see the module docstring for which
    lower bound of M the proof of Theorem 4.1 needs). Global search over q2..qn in
    [-pi, pi)^(n-1): for n = 2 a uniform grid of ``samples`` points in q2; for n >= 3 a
    scrambled Sobol sample (seeded by ``seed``) of ``samples`` rounded up to a power of two.
    With ``refine``, L-BFGS-B (exact gradients, angles wrapped afterwards) from the
    ``N_STARTS`` best well-separated samples of each bound; the best point found is kept.
    """
    _check_arm(arm, "arm")
    samples = _check_int(samples, "samples", minimum=16)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise DesignError(f"seed = {seed!r}: expected an int")
    if not isinstance(refine, bool):
        raise DesignError(f"refine = {refine!r}: expected True or False")
    d = arm.n_dof - 1
    if d == 1:
        method, used_seed = "grid", None
        zs = (-np.pi + 2 * np.pi * np.arange(samples) / samples)[:, None]
    else:
        method, used_seed = "sobol", int(seed)
        m = math.ceil(math.log2(samples))
        sobol = qmc.Sobol(d, scramble=True, rng=np.random.default_rng(int(seed)))
        zs = -np.pi + 2 * np.pi * sobol.random_base2(m)
    objectives = _in_chunks(_sampled_objectives, (arm,), (zs,))
    spacing = 2 * np.pi / len(zs) ** (1.0 / d)
    found = {}
    for name, (k, sign) in _OBJECTIVES.items():
        starts = _separated_best(zs, sign * objectives[:, k], 4 * spacing)
        points = [zs[i] for i in starts]
        if refine:
            points += [_refine(arm, zs[i], k, sign) for i in starts]
        points = _wrap(np.stack(points))
        values = _in_chunks(_exact_values, (arm,), (points,))[:, _BOUND_NAMES.index(name)]
        best = int(np.nanargmin(sign * values))
        found[name] = Extremum(float(values[best]), (0.0, *map(float, points[best])))
    return RobotBounds(**found, n_dof=arm.n_dof, task=arm.task, method=method,
                       samples=len(zs), seed=used_seed, refined=refine)


def _in_chunks(fn, fixed, batched, size=CHUNK):
    """``fn(*fixed, *batched)`` as NumPy, evaluated on blocks of ``size`` along the leading
    axis of the ``batched`` arrays (see CHUNK). Inputs are padded to whole blocks by repeating
    a row, so every call has one shape and compiles once whatever the sample count."""
    n = len(batched[0])
    pad = -n % size
    batched = [np.concatenate([a, np.repeat(a[:1], pad, axis=0)]) for a in batched]
    parts = [fn(*fixed, *(jnp.asarray(a[i:i + size]) for a in batched))
             for i in range(0, n + pad, size)]
    return jax.tree_util.tree_map(lambda *p: np.concatenate(p)[:n], *parts)


def _separated_best(zs, scores, min_distance, pool=512):
    """Indices of up to N_STARTS lowest scores, pairwise farther apart than ``min_distance``
    on the torus (max-norm), so the starts are not all the neighbours of one optimum."""
    chosen = []
    for i in np.argsort(scores)[:pool]:
        if all(np.max(np.abs(_wrap(zs[i] - zs[j]))) > min_distance for j in chosen):
            chosen.append(int(i))
            if len(chosen) == N_STARTS:
                break
    return chosen


def _refine(arm, z0, k, sign):
    def fun(z):
        values, jac = (np.asarray(a) for a in _objectives_and_jacobian(arm, jnp.asarray(z)))
        return sign * float(values[k]), sign * jac[k]

    # gtol/ftol far below the defaults: sigma_min^2 ~ a dz^2 near its zero, and the default
    # gtol 1e-5 would stop at dz ~ 1e-5, i.e. sigma_min ~ 1e-5 instead of ~1e-12.
    res = optimize.minimize(fun, np.asarray(z0, dtype=float), jac=True, method="L-BFGS-B",
                            options=dict(gtol=1e-14, ftol=1e-16, maxiter=200))
    return res.x if np.all(np.isfinite(res.x)) else np.asarray(z0, dtype=float)


def network_bounds(arms: Sequence[PlanarArm] | PlanarArm, *, samples: int = 16384,
                   seed: int = 0, refine: bool = True) -> NetworkBounds:
    """Theorem 4.1's network constants: Mbar = max_i Mbar_i, Mlow = min_i (both readings),
    Jbar = max_i Jbar_i, each with the first agent (1-based) attaining it.

    ``arms``: one arm per agent, or one stacked arm (:func:`armsync.robots.stack_arms`).
    Agents whose arms have equal link lengths, masses, centre-of-mass distances, inertias and
    task share one computation (gravity enters neither M nor J).
    """
    agents = _agent_arms(arms, "arms")
    keys, robots, groups = [], [], []
    for i, arm in enumerate(agents):
        key = (arm.task, *(tuple(np.asarray(getattr(arm, f)).tolist())
                           for f in ("link_lengths", "link_masses", "com_distances",
                                     "inertias")))
        if key in keys:
            groups[keys.index(key)].append(i + 1)
        else:
            keys.append(key)
            robots.append(robot_bounds(arm, samples=samples, seed=seed, refine=refine))
            groups.append([i + 1])
    network = {}
    for name, (_, sign) in _OBJECTIVES.items():
        pick = min if sign > 0 else max
        k = pick(range(len(robots)), key=lambda j: getattr(robots[j], name).value)
        network[name] = dataclasses.replace(getattr(robots[k], name), agent=groups[k][0])
    return NetworkBounds(**network, robots=tuple(robots),
                         groups=tuple(tuple(g) for g in groups))


# --- the desired trajectory: inverse kinematics and the ideal motion ----------------------
def _ik_closed_form(arm: PlanarArm, x):
    """2-link position IK by the law of cosines: (B, n) solutions and reachability."""
    l1, l2 = arm.link_lengths[0], arm.link_lengths[1]
    cos2 = (x[0] ** 2 + x[1] ** 2 - l1**2 - l2**2) / (2 * l1 * l2)
    reachable = jnp.abs(cos2) <= 1.0 + REACH_SLACK
    elbow = jnp.arccos(jnp.clip(cos2, -1.0, 1.0))
    qs = []
    for sign in _BRANCH_SIGNS:
        q2 = sign * elbow
        q1 = jnp.arctan2(x[1], x[0]) - jnp.arctan2(l2 * jnp.sin(q2), l1 + l2 * jnp.cos(q2))
        qs.append(jnp.stack([q1, q2]))
    qs = jnp.stack(qs)
    solved = jnp.broadcast_to(reachable, (len(_BRANCH_SIGNS),))
    return qs, solved, reachable


def _ik_residual(arm: PlanarArm, q, x):
    residual = arm.position(q) - x
    if arm.task == "pose":  # the orientation is an angle: compare it mod 2 pi
        residual = residual.at[2].set(jnp.mod(residual[2] + jnp.pi, 2 * jnp.pi) - jnp.pi)
    return residual


def _ik_seeds(n):
    """Seeds in pairs mirrored in q2..qn (q -> (q1, -q2, ..., -qn)), so both signs of
    det J = l1 l2 sin q2 start somewhere."""
    sobol = qmc.Sobol(n, scramble=True, rng=np.random.default_rng(0))
    half = -np.pi + 2 * np.pi * sobol.random(IK_SEED_PAIRS)
    mirror = half.copy()
    mirror[:, 1:] *= -1
    return jnp.asarray(np.concatenate([half, mirror]))


def _ik_numeric(arm: PlanarArm, x, seeds):
    """Multi-start Gauss-Newton IK: per branch, one converged seed with that sign of det J."""
    eye = jnp.eye(arm.n_dof)

    def solve(q0):
        def step(_, q):
            jac = arm.jacobian(q)
            dq = -jnp.linalg.solve(jac.T @ jac + IK_DAMPING * eye,
                                   jac.T @ _ik_residual(arm, q, x))
            norm = jnp.linalg.norm(dq)
            return q + dq * jnp.minimum(1.0, IK_MAX_STEP / jnp.maximum(norm, 1e-300))

        q = lax.fori_loop(0, IK_ITERATIONS, step, q0)
        return q, jnp.linalg.norm(_ik_residual(arm, q, x)), jnp.linalg.det(arm.jacobian(q))

    qs, residual, det = jax.vmap(solve)(seeds)
    converged = residual < IK_TOL
    picked, solved = [], []
    for sign in _BRANCH_SIGNS:
        ok = converged & (sign * det > 0)
        picked.append(qs[jnp.argmax(ok)])
        solved.append(jnp.any(ok))
    return jnp.stack(picked), jnp.stack(solved), jnp.any(converged)


def _motion_at(arm: PlanarArm, q, x_dot, x_ddot):
    """q_d', q_d'', sigma_min(J), Delta at one configuration of the ideal motion."""
    jac = arm.jacobian(q)
    dq = jnp.linalg.solve(jac, x_dot)
    jac_dot = jax.jvp(arm.jacobian, (q,), (dq,))[1]
    ddq = jnp.linalg.solve(jac, x_ddot - jac_dot @ dq)
    delta = arm.mass_matrix(q) @ ddq + arm.coriolis(q, dq) @ dq
    sigma = jnp.linalg.svd(jac, compute_uv=False)[-1]
    return dq, ddq, sigma, delta


@jax.jit
def _ideal_motion_arrays(arm, desired, ts):
    seeds = _ik_seeds(arm.n_dof)

    def at(t):
        x, x_dot, x_ddot = desired.evaluate(t)
        if arm.n_dof == 2 and arm.task == "position":
            qs, solved, reachable = _ik_closed_form(arm, x)
        else:
            qs, solved, reachable = _ik_numeric(arm, x, seeds)
        qs = jnp.mod(qs + jnp.pi, 2 * jnp.pi) - jnp.pi  # report q_d in [-pi, pi)
        dq, ddq, sigma, delta = jax.vmap(lambda q: _motion_at(arm, q, x_dot, x_ddot))(qs)
        return qs, dq, ddq, sigma, delta, solved, reachable

    return jax.vmap(at)(ts)


def ideal_motion(arm: PlanarArm, desired: Trajectory, ts) -> IdealMotion:
    """The perfectly tracking motion q_d(t) (x_i = x_d) at the times ``ts`` [s], per IK
    branch, with q_d', q_d'', sigma_min(J(q_d)) and Delta (eq. (10) with r = q_d').

    Non-redundant arms only (n_dof == task_dim). The 2-link position task uses the law of
    cosines (both elbow branches); other cases multi-start Gauss-Newton at every sample
    (vectorised over time), one solution per sign of det J. Derivatives are exact:
    q_d' = J^{-1} x_d', q_d'' = J^{-1}(x_d'' - J' q_d') with J' by a jvp of ``arm.jacobian``.
    """
    _check_arm(arm, "arm")
    _check_square(arm, "ideal_motion")
    _check_desired(desired, arm)
    ts = np.asarray(ts, dtype=float)
    if ts.ndim != 1 or ts.size == 0 or not np.all(np.isfinite(ts)):
        raise DesignError(f"ts has shape {ts.shape}: expected a non-empty 1-D array of finite "
                          "times [s]")
    closed = arm.n_dof == 2 and arm.task == "position"
    problems = len(BRANCHES) if closed else 2 * IK_SEED_PAIRS  # IK problems per time
    out = _in_chunks(_ideal_motion_arrays, (arm, desired), (ts,), size=CHUNK // problems)
    qs, dq, ddq, sigma, delta, solved, reachable = out
    solved = np.swapaxes(solved, 0, 1)  # (B, T)

    def branch_major(a):
        a = np.moveaxis(a, 1, 0).copy()
        a[~solved] = np.nan
        return a

    return IdealMotion(
        ts=ts, branches=BRANCHES, reachable=reachable, solved=solved,
        q=branch_major(qs), dq=branch_major(dq), ddq=branch_major(ddq),
        sigma_min=branch_major(sigma), delta=branch_major(delta),
        ik_method="closed form (law of cosines)" if closed
        else f"Gauss-Newton, {2 * IK_SEED_PAIRS} seeds, tol {IK_TOL:g}",
    )


def trajectory_conditioning(arm: PlanarArm, desired: Trajectory, t0: float, t1: float, *,
                            n_times: int = 2001) -> TrajectoryConditioning:
    """min over ``n_times`` evenly spaced t in [t0, t1] of sigma_min(J(q_d(t))), per IK
    branch, with the time and q_d where attained; unreachable samples are reported, not
    folded in. This is how far from singular the exact J^{-1} of eqs. (5), (6), (9) is when
    tracking is perfect. Redundant arms raise :class:`RobotError` (the IK is not unique:
    use :func:`conditioning_from_result` on a run)."""
    motion = _sampled_motion(arm, desired, t0, t1, n_times, "trajectory_conditioning")
    branches = tuple(
        _branch_extremum(motion, b, motion.sigma_min[b], np.nanargmin)
        for b in range(len(motion.branches))
    )
    return TrajectoryConditioning(branches, float(t0), float(t1), n_times, motion.ik_method,
                                  *_unreachable_runs(motion))


def delta_ideal_motion(arm: PlanarArm, desired: Trajectory, t0: float, t1: float, *,
                       n_times: int = 2001) -> IdealMotionDelta:
    """ESTIMATE of delta (eq. (10)) on the perfectly tracking motion, per IK branch: the max
    over ``n_times`` evenly spaced t in [t0, t1] of ||M(q_d) q_d'' + C(q_d, q_d') q_d'|| [N m]
    with the time. Independent of lambda; a lower estimate of the smallest admissible delta
    (the theorem needs a bound for all t and all motions, not sampled values). Redundant arms
    raise :class:`RobotError`."""
    motion = _sampled_motion(arm, desired, t0, t1, n_times, "delta_ideal_motion")
    norms = np.linalg.norm(motion.delta, axis=-1)
    branches = tuple(
        _branch_extremum(motion, b, norms[b], np.nanargmax) for b in range(len(motion.branches))
    )
    return IdealMotionDelta(branches, float(t0), float(t1), n_times, motion.ik_method,
                            *_unreachable_runs(motion))


def _sampled_motion(arm, desired, t0, t1, n_times, caller):
    _check_arm(arm, "arm")
    _check_square(arm, caller)
    for name, value in (("t0", t0), ("t1", t1)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating,
                                                             np.integer)) \
                or not math.isfinite(value):
            raise DesignError(f"{name} = {value!r}: expected a finite time [s]")
    if not t1 > t0:
        raise DesignError(f"t1 = {t1!r} is not after t0 = {t0!r}: expected t1 > t0")
    n_times = _check_int(n_times, "n_times", minimum=2)
    return ideal_motion(arm, desired, np.linspace(float(t0), float(t1), n_times))


def _branch_extremum(motion: IdealMotion, b: int, values, arg) -> BranchExtremum:
    usable = motion.solved[b] & np.isfinite(values)  # not finite: J exactly singular there
    n_unsolved = int(np.sum(motion.reachable & ~usable))
    if not usable.any():
        return BranchExtremum(motion.branches[b], None, n_unsolved)
    i = int(arg(np.where(usable, values, np.nan)))
    extremum = Extremum(float(values[i]), tuple(map(float, motion.q[b, i])),
                        t=float(motion.ts[i]))
    return BranchExtremum(motion.branches[b], extremum, n_unsolved)


def _unreachable_runs(motion: IdealMotion):
    """((first, last) sample time of each run of unreachable samples, their count)."""
    bad = ~motion.reachable
    edges = np.diff(np.concatenate([[0], bad.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    runs = tuple((float(motion.ts[a]), float(motion.ts[b])) for a, b in zip(starts, stops))
    return runs, int(bad.sum())


# --- along a simulated run ----------------------------------------------------------------
@jax.jit
def _sigma_min_series(arms, q):
    """(T, N) sigma_min(J_i(q_i(t))) for a stacked arm and q of shape (T, N, n)."""

    def agent(arm, q_i):
        return jnp.linalg.svd(arm.jacobian(q_i), compute_uv=False)[-1]

    return jax.vmap(lambda q_t: jax.vmap(agent)(arms, q_t))(q)


def conditioning_from_result(result, arms: Sequence[PlanarArm] | PlanarArm
                             ) -> ResultConditioning:
    """Per agent, min over the saved instants of sigma_min(J_i(q_i(t))), with the time and q.

    ``result``: a :class:`armsync.result.Result` (or anything with ``t`` (T,) and ``q``
    (T, N, n)); ``arms``: one arm per agent or one stacked arm. Works for redundant arms too
    (sigma_min of the task_dim x n Jacobian). Non-finite states are ignored.
    """
    agents = _agent_arms(arms, "arms")
    t, q, _ = _result_arrays(result, agents, need_dq=False)
    sigma = _in_chunks(_sigma_min_series, (stack_arms(agents),), (q,),
                       size=max(1, CHUNK // len(agents)))
    sigma = np.where(np.isfinite(sigma), sigma, np.nan)
    out = []
    for i in range(len(agents)):
        if np.all(np.isnan(sigma[:, i])):
            out.append(None)
            continue
        k = int(np.nanargmin(sigma[:, i]))
        out.append(Extremum(float(sigma[k, i]), tuple(map(float, q[k, i])), t=float(t[k]),
                            agent=i + 1))
    return ResultConditioning(tuple(out), len(t))


@jax.jit
def _desired_positions(desired, t):
    return jax.vmap(desired.position)(t)


@jax.jit
def _delta_series(arms, desired, lam, t, q, dq):
    """(T, N, n) Delta_i and (T, N) det J_i along saved states (eqs. (5), (10))."""

    def agent(arm, q_i, dq_i, x_d, x_d_dot, x_d_ddot):
        jac = arm.jacobian(q_i)
        e = arm.position(q_i) - x_d
        x_dot = jac @ dq_i
        r = jnp.linalg.solve(jac, x_d_dot - lam * e)  # eq. (5)
        jac_dot = jax.jvp(arm.jacobian, (q_i,), (dq_i,))[1]
        r_dot = -jnp.linalg.solve(jac, lam * (x_dot - x_d_dot) - x_d_ddot + jac_dot @ r)
        delta = arm.mass_matrix(q_i) @ r_dot + arm.coriolis(q_i, dq_i) @ r
        return delta, jnp.linalg.det(jac)

    def at(t_k, q_k, dq_k):
        x_d, x_d_dot, x_d_ddot = desired.evaluate(t_k)
        return jax.vmap(lambda a, qi, dqi: agent(a, qi, dqi, x_d, x_d_dot, x_d_ddot))(
            arms, q_k, dq_k)

    return jax.vmap(at)(t, q, dq)


def delta_from_result(result, arms: Sequence[PlanarArm] | PlanarArm, desired: Trajectory,
                      lam: float) -> ResultDelta:
    """ESTIMATE of delta from a run: per agent, max over saved instants of ||Delta_i(t)||
    (eq. (10) with r_i of eq. (5) and r_i' as written under eq. (10), exact J_i^{-1}), with
    the time and q. Instants with |det J_i| < ``DET_THRESHOLD`` are skipped and counted.

    ``result``: a :class:`armsync.result.Result` (or anything with ``t``, ``q``, ``dq``;
    a ``xd`` (T, m) attribute, if present, is checked against ``desired``); ``arms``: one arm
    per agent or one stacked arm, square Jacobians only; ``lam``: the lambda of the run.
    """
    agents = _agent_arms(arms, "arms")
    for i, arm in enumerate(agents):
        _check_square(arm, "delta_from_result", field=f"arms[{i + 1}]")
    _check_desired(desired, agents[0])
    if isinstance(lam, bool) or not isinstance(lam, (int, float, np.floating, np.integer)) \
            or not (math.isfinite(lam) and lam > 0):
        raise DesignError(f"lam = {lam!r}: expected a finite number > 0 (the lambda of eq. (5))")
    t, q, dq = _result_arrays(result, agents, need_dq=True)
    xd = getattr(result, "xd", None)
    if xd is not None:
        expected = _in_chunks(_desired_positions, (desired,), (t,))
        xd = np.asarray(xd, dtype=float)
        # result.xd was computed from the same expression in float64; 1e-9 m only tolerates
        # a different evaluation order, not a different trajectory.
        if xd.shape != expected.shape:
            raise DesignError(f"result.xd has shape {xd.shape}: expected {expected.shape} "
                              "from desired at result.t")
        gap = float(np.nanmax(np.abs(xd - expected)))
        if gap > 1e-9:
            raise DesignError(f"desired differs from result.xd by up to {gap:.3g} m: expected "
                              "the trajectory the run tracked")
    delta, det = _in_chunks(_delta_series, (stack_arms(agents), desired, float(lam)),
                            (t, q, dq), size=max(1, CHUNK // len(agents)))
    norms = np.linalg.norm(delta, axis=-1)
    usable = (np.abs(det) >= DET_THRESHOLD) & np.isfinite(norms)
    out, skipped = [], []
    for i in range(len(agents)):
        skipped.append(int(np.sum(~usable[:, i])))
        if not usable[:, i].any():
            out.append(None)
            continue
        k = int(np.argmax(np.where(usable[:, i], norms[:, i], -np.inf)))
        out.append(Extremum(float(norms[k, i]), tuple(map(float, q[k, i])), t=float(t[k]),
                            agent=i + 1))
    return ResultDelta(tuple(out), tuple(skipped), len(t), float(lam))


# --- validation -----------------------------------------------------------------------------
def _check_arm(arm, field: str):
    if not isinstance(arm, PlanarArm):
        raise RobotError(f"{field} = {type(arm).__name__}: expected a PlanarArm")
    if np.ndim(arm.link_lengths) != 1:
        raise RobotError(f"{field}.link_lengths has shape {np.shape(arm.link_lengths)}: "
                         "expected one arm (shape (n,)), not a stacked one; use "
                         "armsync.robots.unstack_arm")


def _check_square(arm: PlanarArm, caller: str, field: str = "arm"):
    if arm.n_dof != arm.task_dim:
        raise RobotError(
            f"{field}: a {arm.n_dof}-link arm with task {arm.task!r} is redundant (n_dof "
            f"{arm.n_dof} > task_dim {arm.task_dim}); {caller} needs a square Jacobian: the "
            "inverse kinematics of x_d is not unique and J^{-1} does not exist. Use "
            "conditioning_from_result on a simulated run instead."
        )


def _check_desired(desired, arm: PlanarArm):
    if not isinstance(desired, Trajectory):
        raise DesignError(f"desired = {type(desired).__name__}: expected an "
                          "armsync.desired.Trajectory")
    if desired.dim != arm.task_dim:
        raise DesignError(f"desired.dim = {desired.dim}: expected {arm.task_dim}, the task "
                          f"dimension of the arm (task {arm.task!r})")


def _check_int(value, field: str, *, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise DesignError(f"{field} = {value!r}: expected an int >= {minimum}")
    return int(value)


def _agent_arms(arms, field: str) -> tuple[PlanarArm, ...]:
    """One arm per agent, from a sequence of arms or one stacked arm."""
    if isinstance(arms, PlanarArm):
        if np.ndim(arms.link_lengths) == 2:
            return tuple(unstack_arm(arms, i) for i in range(arms.link_lengths.shape[0]))
        return (arms,)
    if isinstance(arms, (str, bytes)) or not isinstance(arms, Sequence) or not arms:
        raise RobotError(f"{field} = {arms!r}: expected a non-empty sequence of PlanarArm "
                         "(one per agent) or one stacked PlanarArm")
    for i, arm in enumerate(arms):
        _check_arm(arm, f"{field}[{i + 1}]")
    return tuple(arms)


def _result_arrays(result, agents, *, need_dq: bool):
    try:
        t = np.asarray(result.t, dtype=float)
        q = np.asarray(result.q, dtype=float)
        dq = np.asarray(result.dq, dtype=float) if need_dq else None
    except AttributeError as error:
        raise DesignError(f"result: {error}; expected a Result (t, q, dq)") from None
    n_agents, n_dof = len(agents), agents[0].n_dof
    if t.ndim != 1 or t.size == 0:
        raise DesignError(f"result.t has shape {t.shape}: expected (T,) with T >= 1")
    expected = (t.size, n_agents, n_dof)
    for name, a in (("q", q), ("dq", dq)):
        if a is not None and a.shape != expected:
            raise DesignError(f"result.{name} has shape {a.shape}: expected (T, N, n) = "
                              f"{expected} for {n_agents} arm(s) of {n_dof} joints")
    return t, q, dq


def _json_list(a):
    """Nested lists with NaN as None."""
    a = np.asarray(a, dtype=float)
    return np.where(np.isfinite(a), a, None).tolist()
