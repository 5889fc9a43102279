"""Joint-space model bounds that Theorem 4.1 needs, computed from the arms rather than assumed.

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

The search covers the arm's joint box (:meth:`AbstractArm.joint_box`): the torus
[-pi, pi)^n for revolute joints without limits, the URDF limits for a
:class:`~armsync.robots.UrdfArm` (a revolute joint whose range spans a full turn or more is
searched, and reported, on one turn: M and J are 2 pi periodic in it). For the planar arm M,
||J|| and the singular values of J do not depend on q1 (J(q) = blockdiag(R(q1), 1) J(0,
q2..qn); ``FIRST_JOINT_SYMMETRY``), so each bound is an extremum over q2..qn and is reported
with q1 = 0. The search: a uniform grid for one searched joint, a scrambled Sobol sample of
the box for more, then local refinement (L-BFGS-B on the smooth squared quantities, bounded
by the limits of the limited joints, angles of full-turn joints wrapped) from the best few
samples.

For a redundant arm (m < n) J is m x n: Jbar is its largest singular value sigma_max(J) =
||J||_2 (what (21) uses: x^T J s <= ||J||_2 |x| |s|) and "min sigma(J)" the smallest of its m
singular values (0 exactly where J loses row rank).

M(q) and the singular values of J(q) do not depend on where a URDF arm's base stands, nor on
gravity (and for the position task not on how the base is turned: J -> R_b J), so arms that
differ only there share one computation (:func:`bounds_key`).

Bounds along the desired trajectory are in :mod:`armsync.design.trajectory_bounds`, along a
simulated run in :mod:`armsync.design.run_bounds`.

Bad arguments raise :class:`~armsync.errors.DesignError`; an arm that is not one
:class:`AbstractArm` raises :class:`~armsync.errors.RobotError`. Both are ``ValueError``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from scipy import optimize
from scipy.stats import qmc

from armsync.design.bound_checks import agent_arms, check_arm, check_int, in_chunks
from armsync.errors import DesignError
from armsync.robots import AbstractArm

# Refinement starts from this many well-separated best samples per bound: enough to reach
# the symmetric twins (q and -q give the same M and ||J||) and a second local optimum.
N_STARTS = 5


# --- result types -----------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Extremum:
    """Where a bound is attained.

    Attributes:
        value: the extremal value (SI: kg m^2 for M, m for J of a position task).
        q: joint coordinates [rad, or m for a prismatic joint] where it is attained. For
            joint-space extrema q lies in the arm's joint box (full-turn joints in one turn,
            [-pi, pi) where the box allows), with q1 = 0 by convention for a model with
            ``FIRST_JOINT_SYMMETRY`` (the quantity does not depend on q1); for
            time-indexed extrema q is the configuration at time ``t``.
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
        method: ``"grid"`` (one searched joint) or ``"sobol"`` (scrambled, more joints).
        samples: number of global samples evaluated.
        seed: seed of the Sobol sample (None for the grid).
        refined: whether local refinement ran.
        joint_box: the (lower, upper) box searched per joint when some joint is limited
            (None: every joint revolute over a full turn, the torus).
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
    joint_box: tuple[tuple[float, ...], tuple[float, ...]] | None = None

    def to_dict(self) -> dict:
        out = dict(
            **{name: getattr(self, name).to_dict() for name in _BOUND_NAMES},
            n_dof=self.n_dof, task=self.task, method=self.method, samples=self.samples,
            seed=self.seed, refined=self.refined,
        )
        if self.joint_box is not None:
            out["joint_box"] = dict(lower=list(self.joint_box[0]),
                                    upper=list(self.joint_box[1]))
        return out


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


def _full_q(arm, z):
    """The joint angles searched over: q2..qn with q1 = 0 for a model whose M and |J| do
    not depend on q1 (AbstractArm.FIRST_JOINT_SYMMETRY), all of q otherwise."""
    if arm.FIRST_JOINT_SYMMETRY:
        return jnp.concatenate([jnp.zeros(z.shape[:-1] + (1,), dtype=z.dtype), z], axis=-1)
    return z


def _search_objectives(arm: AbstractArm, z) -> jax.Array:
    q = _full_q(arm, z)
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
        q = _full_q(arm, z)
        mass = jnp.linalg.eigvalsh(arm.mass_matrix(q))
        sigma = jnp.linalg.svd(arm.jacobian(q), compute_uv=False)
        return jnp.stack([mass[-1], mass[0], mass[-1], sigma[0], sigma[-1]])

    return jax.vmap(one)(zs)


@dataclasses.dataclass(frozen=True)
class _SearchBox:
    """The box searched for the joints searched (q2..qn under FIRST_JOINT_SYMMETRY).

    ``lower`` (d,) and ``width`` (d,) give the box, ``circle`` (d,) marks the joints searched
    on one turn [lower, lower + 2 pi) (``width`` exactly 2 pi there, angles wrapped), the
    others are the intervals [lower, upper] (limits of L-BFGS-B, never wrapped; ``upper``
    is the limit itself, not lower + width, which may round above it)."""

    lower: np.ndarray
    width: np.ndarray
    circle: np.ndarray
    upper: np.ndarray

    @property
    def torus(self) -> bool:
        return bool(np.all(self.circle))

    def wrap(self, z):
        """Points into the box: full-turn joints wrapped into their turn, limited ones
        clipped (L-BFGS-B keeps them inside; clipping only removes round-off)."""
        z = np.asarray(z, dtype=float)
        wrapped = (z - self.lower) % (2 * np.pi) + self.lower
        clipped = np.clip(z, self.lower, self.upper)
        return np.where(self.circle, wrapped, clipped)

    def scaled_difference(self, a, b):
        """a - b per joint, wrapped on full-turn joints, scaled so the box is 2 pi wide."""
        diff = np.asarray(a) - np.asarray(b)
        diff = np.where(self.circle, (diff + np.pi) % (2 * np.pi) - np.pi, diff)
        return diff * (2 * np.pi / self.width)

    def lbfgsb_bounds(self):
        """L-BFGS-B bounds: None when every joint is a full turn (unbounded search)."""
        if self.torus:
            return None
        return [(None, None) if c else (float(lo), float(hi))
                for lo, hi, c in zip(self.lower, self.upper, self.circle)]


def _search_box(arm: AbstractArm) -> tuple[_SearchBox, tuple | None]:
    """The box of the searched joints, and the arm's full (lower, upper) box for the report
    (None when every joint is a full turn)."""
    lower, upper = (np.asarray(v, dtype=float).reshape(-1) for v in arm.joint_box())
    n = arm.n_dof
    if lower.shape != (n,) or upper.shape != (n,) or not (
            np.all(np.isfinite(lower)) and np.all(np.isfinite(upper)) and np.all(upper > lower)):
        raise DesignError(f"{type(arm).__name__}.joint_box() = ({lower.tolist()}, "
                          f"{upper.tolist()}): expected finite (n,) arrays with lower < upper "
                          f"for the {n} joints")
    revolute = _revolute_joints(arm)
    # a full turn or more is one turn (M and J are 2 pi periodic in a revolute angle); a
    # range short of it by any amount is an interval, searched up to its limits
    circle = revolute & (upper - lower >= 2 * np.pi)
    # one turn: [-pi, pi) when the range holds it, else the turn from the lower limit
    start = np.where(circle & (lower <= -np.pi) & (upper >= np.pi), -np.pi, lower)
    lo = np.where(circle, start, lower)
    width = np.where(circle, 2 * np.pi, upper - lower)
    report = None if np.all(circle) else (tuple(map(float, lower)), tuple(map(float, upper)))
    first = 1 if arm.FIRST_JOINT_SYMMETRY else 0
    hi = np.where(circle, lo + width, upper)
    return _SearchBox(lo[first:], width[first:], circle[first:], hi[first:]), report


def _revolute_joints(arm: AbstractArm) -> np.ndarray:
    """(n,) True for revolute joints: all of them unless the model says which are prismatic
    (a ``prismatic`` (n,) array field, as :class:`~armsync.robots.UrdfArm` has), and a
    prismatic coordinate is never wrapped."""
    prismatic = getattr(arm, "prismatic", None)
    if prismatic is None:
        return np.ones(arm.n_dof, dtype=bool)
    return np.asarray(prismatic, dtype=float).reshape(arm.n_dof) == 0


def robot_bounds(arm: AbstractArm, *, samples: int = 16384, seed: int = 0,
                 refine: bool = True) -> RobotBounds:
    """Joint-space bounds of one arm: Mbar_i, min eig M, min ||M||, Jbar_i, min sigma(J).

    Implements the constants of Property 3.2 and eq. (14) (see the module docstring for which
    lower bound of M the proof of Theorem 4.1 needs). Global search over the arm's joint box
    (:meth:`AbstractArm.joint_box`; [-pi, pi) per revolute joint without limits): q2..qn
    (q1 = 0) for a model with ``FIRST_JOINT_SYMMETRY``, all of q otherwise. One searched
    joint: a uniform grid of ``samples`` points (a full turn without its end point, a limited
    range with both ends); more: a scrambled Sobol sample of the box (seeded by ``seed``) of
    ``samples`` rounded up to a power of two. With ``refine``, L-BFGS-B (exact gradients,
    bounded by the limits of limited joints, full-turn angles wrapped afterwards) from the
    ``N_STARTS`` best well-separated samples of each bound; the best point found is kept.
    The 7-joint Panda with the defaults: 5 to 10 s on 2 busy cores, once compiled (the
    16384 Sobol points take well under 1 s; the 25 L-BFGS-B runs the rest).
    """
    check_arm(arm, "arm")
    samples = check_int(samples, "samples", minimum=16)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise DesignError(f"seed = {seed!r}: expected an int")
    if not isinstance(refine, bool):
        raise DesignError(f"refine = {refine!r}: expected True or False")
    box, report_box = _search_box(arm)
    d = len(box.lower)
    if d == 1:
        method, used_seed = "grid", None
        if box.torus:
            zs = (box.lower[0] + 2 * np.pi * np.arange(samples) / samples)[:, None]
        else:
            zs = np.linspace(box.lower[0], box.lower[0] + box.width[0], samples)[:, None]
    else:
        method, used_seed = "sobol", int(seed)
        m = math.ceil(math.log2(samples))
        sobol = qmc.Sobol(d, scramble=True, rng=np.random.default_rng(int(seed)))
        zs = box.lower + box.width * sobol.random_base2(m)
    objectives = in_chunks(_sampled_objectives, (arm,), (zs,))
    spacing = 2 * np.pi / len(zs) ** (1.0 / d)
    found = {}
    for name, (k, sign) in _OBJECTIVES.items():
        starts = _separated_best(box, zs, sign * objectives[:, k],
                                 _start_separation(spacing))
        points = [zs[i] for i in starts]
        if refine:
            points += [_refine(arm, box, zs[i], k, sign) for i in starts]
        points = box.wrap(np.stack(points))
        values = in_chunks(_exact_values, (arm,), (points,))[:, _BOUND_NAMES.index(name)]
        best = int(np.nanargmin(sign * values))
        q_best = np.asarray(_full_q(arm, jnp.asarray(points[best])))
        found[name] = Extremum(float(values[best]), tuple(map(float, q_best)))
    return RobotBounds(**found, n_dof=arm.n_dof, task=arm.task_name, method=method,
                       samples=len(zs), seed=used_seed, refined=refine, joint_box=report_box)


def _separated_best(box, zs, scores, min_distance, pool=512):
    """Indices of up to N_STARTS lowest scores, pairwise farther apart than ``min_distance``
    (max-norm, on the torus for full-turn joints, limited ranges scaled to 2 pi), so the
    starts are not all the neighbours of one optimum."""
    chosen = []
    for i in np.argsort(scores)[:pool]:
        if all(np.max(np.abs(box.scaled_difference(zs[i], zs[j]))) > min_distance
               for j in chosen):
            chosen.append(int(i))
            if len(chosen) == N_STARTS:
                break
    return chosen


def _start_separation(spacing: float) -> float:
    """How far apart the refinement starts must be: 4 sample spacings, or a quarter turn
    (pi/2, in the scaled max-norm of :func:`_separated_best`) when 4 spacings reach pi,
    farther than two points of a full turn can be apart (a sparse sample of many joints: 7
    joints, 16384 samples give 4 x 2 pi / 4), where 4 spacings would leave a single start."""
    return 4 * spacing if 4 * spacing < np.pi else np.pi / 2


def _refine(arm, box, z0, k, sign):
    def fun(z):
        values, jac = (np.asarray(a) for a in _objectives_and_jacobian(arm, jnp.asarray(z)))
        return sign * float(values[k]), sign * jac[k]

    # gtol/ftol far below the defaults: sigma_min^2 ~ a dz^2 near its zero, and the default
    # gtol 1e-5 would stop at dz ~ 1e-5, i.e. sigma_min ~ 1e-5 instead of ~1e-12.
    res = optimize.minimize(fun, np.asarray(z0, dtype=float), jac=True, method="L-BFGS-B",
                            bounds=box.lbfgsb_bounds(),
                            options=dict(gtol=1e-14, ftol=1e-16, maxiter=200))
    return res.x if np.all(np.isfinite(res.x)) else np.asarray(z0, dtype=float)


def bounds_key(arm: AbstractArm) -> tuple:
    """A key equal for arms whose joint-space bounds are the same computation: the model,
    its structure and its parameters, less what M(q) and the singular values of J(q) do not
    depend on. For a :class:`~armsync.robots.UrdfArm` that is the base's position and gravity
    (every task; the task map is a point's position or the tool's orientation, and only its
    derivative enters J), the base's rotation and the orientation reference too for the
    "position" task (J -> R_b J, M unchanged). Other models: every parameter."""
    from armsync.robots import UrdfArm

    if isinstance(arm, UrdfArm):
        neutral = dict(base_translation=np.zeros(3), gravity=np.zeros(3))
        if arm.task == "position":
            neutral.update(base_rotation=np.eye(3), reference=np.eye(3))
        present = {k: v for k, v in neutral.items() if hasattr(arm, k)}
        if present:
            arm = eqx.tree_at(lambda a: [getattr(a, k) for k in present], arm,
                              [jnp.asarray(v, dtype=jnp.asarray(getattr(arm, k)).dtype)
                               for k, v in present.items()])
    leaves, treedef = jax.tree_util.tree_flatten(arm)
    return (type(arm), treedef, *(np.asarray(leaf).tobytes() for leaf in leaves))


def network_bounds(arms: Sequence[AbstractArm] | AbstractArm, *, samples: int = 16384,
                   seed: int = 0, refine: bool = True) -> NetworkBounds:
    """Theorem 4.1's network constants: Mbar = max_i Mbar_i, Mlow = min_i (both readings),
    Jbar = max_i Jbar_i, each with the first agent (1-based) attaining it.

    ``arms``: one arm per agent, or one stacked arm (:func:`armsync.robots.stack_arms`).
    Agents whose arms have the same bounds (one model, the same parameters, up to what the
    bounds do not depend on: :func:`bounds_key`) share one computation.
    """
    agents = agent_arms(arms, "arms")
    keys, robots, groups = [], [], []
    for i, arm in enumerate(agents):
        key = bounds_key(arm)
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
