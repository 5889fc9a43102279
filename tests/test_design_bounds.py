"""Tests of armsync.design.joint_bounds, armsync.design.trajectory_bounds and
armsync.design.run_bounds against independent NumPy computations written here from the
paper's Section 5 formulas (theta_1..3 form of M and C, h, J), dense grids and samples,
finite differences, and a short simulated run."""

import json
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from armsync.design.joint_bounds import network_bounds, robot_bounds
from armsync.design.run_bounds import conditioning_from_result, delta_from_result
from armsync.design.trajectory_bounds import (
    BRANCHES,
    delta_ideal_motion,
    ideal_motion,
    trajectory_conditioning,
)
from armsync.desired import Trajectory, paper_trajectory
from armsync.errors import DesignError, RobotError
from armsync.robots import PlanarArm, paper_arms, stack_arms
from armsync.scenario import load_scenario, run_scenario

# Dense grid on q2 of the independent check: 2 pi / GRID_POINTS ~ 3e-5 rad apart, q2 = 0 and
# +-pi on the grid. For a smooth f with |f''| <= K the true max is within K h^2 / 8 of the grid
# max; K <= 2 (theta_2 + l1 l2) ~ 10 for the paper arms, so K h^2 / 8 ~ 1.2e-9. GRID_TOL
# (kg m^2 or m) leaves a decade on top.
GRID_POINTS = 200_001
GRID_TOL = 1e-8
# A value recomputed at the reported q by the NumPy formulas: the same float64 quantity by a
# different route (closed-form 2x2 eigenvalues vs LAPACK), O(10) values -> ~1e-14.
REPRODUCE_TOL = 1e-12
# Exact formulas in two implementations (eqs. (5), (10), law of cosines): round-off amplified
# by cond(J) <= ~1e2 on the samples used, so ~1e-13 relative; 1e-10 leaves margin.
EXACT_RTOL = 1e-10
# Central differences of q_d with step FD_STEP: truncation h^2 |q''''| / 12 and round-off
# 4 eps |q| / h^2 ~ 1e-7 rad/s^2; away from the near-singular stretch of the paper path
# |q''''| <~ 1e4, so ~1e-5 of ||Delta|| ~ 10..100 N m. Measured: <= 2.3e-7 relative to the
# largest sample, so FD_RTOL = 1e-5 leaves more than a decade and still catches a wrong term
# (C q' q' alone is >= 4% of ||Delta|| on these samples).
FD_STEP = 1e-4
FD_RTOL = 1e-5

# Dense random sample of the n-link check: 50 blocks of 4096 (blocks because XLA:CPU was
# seen to hang on single vmapped batches of >= 16384 items; see
# armsync.design.bound_checks.CHUNK).
SAMPLE_BLOCK = 4096
SAMPLE_BLOCKS = 50

PAPER_ROBOTS = {  # (l1, l2, m1, m2, lc1, lc2), Section 5
    1: (1.5, 1.2, 2.2, 1.8, 0.6, 0.5),
    2: (0.9 * 1.5, 1.1 * 1.2, 0.9 * 2.2, 1.1 * 1.8, 0.95 * 0.6, 1.05 * 0.5),
}


# --- the paper's 2-link formulas in NumPy ----------------------------------------------------
def thetas(l1, l2, m1, m2, lc1, lc2):
    i1, i2 = m1 * lc1**2 / 3, m2 * lc2**2 / 3
    return i1 + i2 + m1 * lc1**2 + m2 * (l1**2 + lc2**2), m2 * l1 * lc2, i2 + m2 * lc2**2


def mass(params, q2):
    th1, th2, th3 = thetas(*params)
    c2 = np.cos(q2)
    return np.stack([np.stack([th1 + 2 * th2 * c2, th3 + th2 * c2], -1),
                     np.stack([th3 + th2 * c2, np.full_like(c2, th3)], -1)], -2)


def coriolis(params, q, dq):
    _, th2, _ = thetas(*params)
    s2 = np.sin(q[..., 1])
    return np.stack([
        np.stack([-th2 * dq[..., 1] * s2, -th2 * (dq[..., 0] + dq[..., 1]) * s2], -1),
        np.stack([th2 * dq[..., 0] * s2, np.zeros_like(s2)], -1)], -2)


def position(params, q):
    l1, l2 = params[:2]
    q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
    return np.stack([l1 * np.cos(q1) + l2 * np.cos(q12), l1 * np.sin(q1) + l2 * np.sin(q12)], -1)


def jacobian(params, q):
    l1, l2 = params[:2]
    q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
    return np.stack([
        np.stack([-l1 * np.sin(q1) - l2 * np.sin(q12), -l2 * np.sin(q12)], -1),
        np.stack([l1 * np.cos(q1) + l2 * np.cos(q12), l2 * np.cos(q12)], -1)], -2)


def jacobian_dot(params, q, dq):
    l1, l2 = params[:2]
    q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
    w = dq[..., 0] + dq[..., 1]
    return np.stack([
        np.stack([-l1 * np.cos(q1) * dq[..., 0] - l2 * np.cos(q12) * w, -l2 * np.cos(q12) * w], -1),
        np.stack([-l1 * np.sin(q1) * dq[..., 0] - l2 * np.sin(q12) * w, -l2 * np.sin(q12) * w],
                 -1)], -2)


def eig2(a):
    """Eigenvalues (min, max) of symmetric 2x2 matrices, closed form."""
    mean = (a[..., 0, 0] + a[..., 1, 1]) / 2
    rad = np.hypot((a[..., 0, 0] - a[..., 1, 1]) / 2, a[..., 0, 1])
    return mean - rad, mean + rad


def singular2(jac):
    """Singular values (min, max) of 2x2 matrices; sigma_min = |det| / sigma_max (accurate)."""
    _, big = eig2(np.swapaxes(jac, -1, -2) @ jac)
    smax = np.sqrt(big)
    return np.abs(np.linalg.det(jac)) / smax, smax


def grid_quantities(params, q2):
    lo, hi = eig2(mass(params, q2))
    smin, smax = singular2(jacobian(params, np.stack([np.zeros_like(q2), q2], -1)))
    return dict(mass_max=hi, mass_min_eig=lo, mass_min_norm=hi, jacobian_max=smax,
                jacobian_min_singular=smin)


MAXIMA = ("mass_max", "jacobian_max")
MINIMA = ("mass_min_eig", "mass_min_norm", "jacobian_min_singular")


def paper_ik(params, x, sign):
    """Law of cosines: q with sign(sin q2) = sign, NaN where unreachable."""
    l1, l2 = params[:2]
    c2 = (np.sum(x**2, -1) - l1**2 - l2**2) / (2 * l1 * l2)
    q2 = sign * np.arccos(np.where(np.abs(c2) <= 1, c2, np.nan))
    q1 = np.arctan2(x[..., 1], x[..., 0]) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
    return np.stack([q1, q2], -1)


def paper_xd(t):
    """x_d, x_d', x_d'' of the paper's trajectory, by hand."""
    a, b = 3 * t + 1, 2 * t + 6
    return (np.stack([2 * np.sin(a), np.cos(b)], -1),
            np.stack([6 * np.cos(a), -2 * np.sin(b)], -1),
            np.stack([-18 * np.sin(a), -4 * np.cos(b)], -1))


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def arm_of(n, seed, task="position"):
    rng = np.random.default_rng(seed)
    lengths = rng.uniform(0.4, 1.5, n)
    return PlanarArm.from_parameters(link_lengths=lengths, link_masses=rng.uniform(0.5, 3.0, n),
                                     com_distances=lengths * rng.uniform(0.2, 0.8, n), task=task)


# --- joint-space bounds ------------------------------------------------------------------
@pytest.fixture(scope="module")
def paper_bounds():
    return {k: robot_bounds(arm) for k, arm in zip((1, 2), paper_arms())}


@pytest.mark.parametrize("robot", [1, 2])
def test_paper_robot_bounds_match_a_dense_grid(paper_bounds, robot):
    params = PAPER_ROBOTS[robot]
    grid = grid_quantities(params, np.linspace(-np.pi, np.pi, GRID_POINTS))
    bounds = paper_bounds[robot]
    assert bounds.method == "grid" and bounds.refined and bounds.n_dof == 2
    for name in MAXIMA + MINIMA:
        found = getattr(bounds, name)
        best = grid[name].max() if name in MAXIMA else grid[name].min()
        if name in MAXIMA:
            assert best - GRID_TOL <= found.value <= best + GRID_TOL, name
        else:
            assert best - GRID_TOL <= found.value <= best + GRID_TOL, name
        assert found.q[0] == 0.0 and -np.pi <= found.q[1] < np.pi
        again = grid_quantities(params, np.array([found.q[1]]))[name][0]
        assert abs(again - found.value) <= REPRODUCE_TOL, name


def test_paper_robot_bounds_orientation(paper_bounds):
    """The paper prints Mbar = 8.8, Mlow = 0.15, Jbar = 2.8; the computed values differ in
    ways worth seeing: min ||M|| (Property 3.2 read literally) is far above min eig M."""
    first, second = paper_bounds[1], paper_bounds[2]
    assert first.mass_max.value > 8.8 and first.jacobian_max.value > 2.8
    assert first.mass_min_eig.value < 0.15  # the paper's Mlow is not a lower bound for robot 1
    for b in (first, second):
        assert b.mass_min_norm.value > 10 * b.mass_min_eig.value
        assert b.mass_min_eig.value <= b.mass_min_norm.value <= b.mass_max.value
        assert b.jacobian_min_singular.value <= 1e-12  # stretched arm, q2 = 0


def test_network_bounds_pick_the_agent_and_share_robots(paper_bounds):
    a, b = paper_arms()
    net = network_bounds([a, b, a, b, a, b])
    assert net.groups == ((1, 3, 5), (2, 4, 6))
    assert len(net.robots) == 2
    assert net.mass_max.agent == 1 and net.mass_max.value == paper_bounds[1].mass_max.value
    assert net.mass_min_eig.agent == 1
    assert net.mass_min_eig.value == min(paper_bounds[k].mass_min_eig.value for k in (1, 2))
    assert net.jacobian_max.agent == 2
    assert net.jacobian_max.value == paper_bounds[2].jacobian_max.value
    assert net.for_agent(4) is net.robots[1]
    stacked = network_bounds(stack_arms([b, a]))
    assert stacked.mass_max.agent == 2 and stacked.jacobian_max.agent == 1
    json.dumps(net.to_dict(), allow_nan=False)


@pytest.mark.parametrize("n,task", [(3, "position"), (3, "pose"), (4, "pose")])
def test_n_link_bounds_beat_a_dense_random_sample(n, task):
    arm = arm_of(n, seed=n, task=task)
    bounds = robot_bounds(arm, samples=4096)
    assert bounds.method == "sobol" and bounds.samples == 4096

    def quantities(z):
        q = jnp.concatenate([jnp.zeros(1), z])
        m = jnp.linalg.eigvalsh(arm.mass_matrix(q))
        s = jnp.linalg.svd(arm.jacobian(q), compute_uv=False)
        return jnp.stack([m[-1], m[0], m[-1], s[0], s[-1]])

    evaluate = jax.jit(jax.vmap(quantities))
    zs = np.random.default_rng(1).uniform(-np.pi, np.pi, (SAMPLE_BLOCKS * SAMPLE_BLOCK, n - 1))
    sample = np.concatenate([np.asarray(evaluate(jnp.asarray(block)))
                             for block in np.split(zs, SAMPLE_BLOCKS)])
    names = ("mass_max", "mass_min_eig", "mass_min_norm", "jacobian_max",
             "jacobian_min_singular")
    for k, name in enumerate(names):
        found = getattr(bounds, name)
        if name in MAXIMA:
            assert found.value >= sample[:, k].max() - REPRODUCE_TOL, name
        else:
            assert found.value <= sample[:, k].min() + REPRODUCE_TOL, name
        again = np.asarray(evaluate(jnp.asarray([found.q[1:]])))[0, k]
        assert abs(again - found.value) <= REPRODUCE_TOL, name
    # every planar arm is singular somewhere (links aligned)
    assert bounds.jacobian_min_singular.value < 1e-6


def test_sobol_search_is_seeded():
    arm = arm_of(3, seed=7)
    one, two = robot_bounds(arm, samples=256, seed=3), robot_bounds(arm, samples=256, seed=3)
    assert one == two and one.seed == 3
    assert robot_bounds(arm, samples=300, refine=False).samples == 512  # next power of two


# --- along the desired trajectory ----------------------------------------------------------
@pytest.mark.parametrize("robot", [1, 2])
def test_trajectory_conditioning_matches_law_of_cosines(robot):
    params = PAPER_ROBOTS[robot]
    arm = paper_arms()[robot - 1]
    # 5001 samples: more than one evaluation block (CHUNK), so the padding is exercised
    result = trajectory_conditioning(arm, paper_trajectory(), 0.0, 10.0, n_times=5001)
    assert result.reachable and result.unreachable == () and result.n_unreachable == 0
    ts = np.linspace(0.0, 10.0, 5001)
    x, _, _ = paper_xd(ts)
    assert [b.branch for b in result.branches] == list(BRANCHES)
    for branch, sign in zip(result.branches, (1, -1)):
        q = paper_ik(params, x, sign)
        sigma, _ = singular2(jacobian(params, q))
        i = int(np.argmin(sigma))
        assert branch.extremum.t == ts[i]
        assert abs(branch.extremum.value - sigma[i]) <= EXACT_RTOL * sigma[i]
        assert np.allclose(wrap(np.array(branch.extremum.q) - q[i]), 0.0, atol=1e-12)
        assert np.sign(branch.extremum.q[1]) == sign
    # J(q1, -q2) = R (-S) J(q1', q2): both branches have the same singular values
    lo, hi = (b.extremum.value for b in result.branches)
    assert abs(lo - hi) <= EXACT_RTOL * lo


def test_unreachable_trajectory_is_reported_with_times():
    arm = paper_arms()[0]
    desired = Trajectory.from_expressions(["2 + sin(t)", "0"])  # radius 1..3 m, reach 2.7 m
    ts = np.linspace(0.0, 2 * np.pi, 629)
    result = trajectory_conditioning(arm, desired, 0.0, 2 * np.pi, n_times=629)
    outside = 2 + np.sin(ts) > 2.7
    assert not result.reachable and result.n_unreachable == int(outside.sum())
    assert result.unreachable == ((ts[outside][0], ts[outside][-1]),)
    for branch in result.branches:
        assert not outside[np.searchsorted(ts, branch.extremum.t)]
        assert np.isfinite(branch.extremum.value)
    report = result.to_dict()
    assert report["reachable"] is False and "workspace" in report["note"]
    json.dumps(report, allow_nan=False)

    far = trajectory_conditioning(arm, Trajectory.from_expressions(["3*cos(t)", "3*sin(t)"]),
                                  0.0, 1.0, n_times=11)
    assert far.unreachable == ((0.0, 1.0),) and far.n_unreachable == 11
    assert all(b.extremum is None for b in far.branches)
    json.dumps(far.to_dict(), allow_nan=False)
    motion = ideal_motion(arm, Trajectory.from_expressions(["3*cos(t)", "3*sin(t)"]), [0.0])
    assert not motion.reachable[0] and np.isnan(motion.delta).all()


def test_numerical_ik_of_a_3_link_pose_arm_matches_the_wrist_closed_form():
    lengths = (1.0, 0.8, 0.3)
    arm = PlanarArm.from_parameters(link_lengths=lengths, link_masses=[2.0, 1.5, 1.0],
                                    com_distances=[0.5, 0.4, 0.15], task="pose")
    desired = Trajectory.from_expressions(["0.9*cos(t) + 0.3", "0.6*sin(2*t)", "0.5*t"])
    ts = np.linspace(0.0, 6.0, 121)
    motion = ideal_motion(arm, desired, ts)
    l1, l2, l3 = lengths
    phi = 0.5 * ts
    wrist = np.stack([0.9 * np.cos(ts) + 0.3 - l3 * np.cos(phi),
                      0.6 * np.sin(2 * ts) - l3 * np.sin(phi)], -1)
    c2 = (np.sum(wrist**2, -1) - l1**2 - l2**2) / (2 * l1 * l2)
    assert np.min(np.abs(np.abs(c2) - 1)) > 1e-4  # no sample on the workspace boundary
    assert np.array_equal(motion.reachable, np.abs(c2) <= 1)
    assert 0 < motion.reachable.sum() < ts.size  # the test crosses the boundary
    for b, sign in enumerate((1, -1)):
        assert np.array_equal(motion.solved[b], motion.reachable)
        q12 = paper_ik((l1, l2), wrist, sign)
        q = np.concatenate([q12, (phi - q12.sum(-1))[:, None]], -1)
        ok = motion.reachable
        assert np.allclose(wrap(motion.q[b][ok] - q[ok]), 0.0, atol=1e-8)
        s1, s12, s123 = (np.sin(np.cumsum(q, -1)[:, k]) for k in range(3))
        c1, c12, c123 = (np.cos(np.cumsum(q, -1)[:, k]) for k in range(3))
        jac = np.stack([
            np.stack([-l1 * s1 - l2 * s12 - l3 * s123, -l2 * s12 - l3 * s123, -l3 * s123], -1),
            np.stack([l1 * c1 + l2 * c12 + l3 * c123, l2 * c12 + l3 * c123, l3 * c123], -1),
            np.ones((ts.size, 3))], -2)
        sigma = np.linalg.svd(jac[ok], compute_uv=False)[:, -1]
        assert np.allclose(motion.sigma_min[b][ok], sigma, rtol=1e-7, atol=0)


def fd_delta(params, sign, ts):
    """Delta on the ideal motion with q_d'' by central differences of the law of cosines."""
    h = FD_STEP
    q = [paper_ik(params, paper_xd(ts + k * h)[0], sign) for k in (-1, 0, 1)]
    q_minus, q_plus = q[1] + wrap(q[0] - q[1]), q[1] + wrap(q[2] - q[1])
    dq = (q_plus - q_minus) / (2 * h)
    ddq = (q_plus - 2 * q[1] + q_minus) / h**2
    m = mass(params, q[1][..., 1])
    return (m @ ddq[..., None])[..., 0] + (coriolis(params, q[1], dq) @ dq[..., None])[..., 0]


@pytest.mark.parametrize("robot", [1, 2])
def test_delta_ideal_motion_against_finite_differences(robot):
    params = PAPER_ROBOTS[robot]
    arm = paper_arms()[robot - 1]
    ts = np.array([0.3, 1.7, 2.9, 5.2, 8.1])
    motion = ideal_motion(arm, paper_trajectory(), ts)
    for b, sign in enumerate((1, -1)):
        expected = fd_delta(params, sign, ts)
        scale = np.max(np.abs(expected))
        assert np.max(np.abs(motion.delta[b] - expected)) <= FD_RTOL * scale

    estimate = delta_ideal_motion(arm, paper_trajectory(), 0.0, 10.0, n_times=2001)
    assert estimate.kind == "estimate" and "estimate" in estimate.label
    grid = np.linspace(0.0, 10.0, 2001)
    for branch, sign in zip(estimate.branches, (1, -1)):
        norms = np.linalg.norm(fd_delta(params, sign, grid), axis=-1)
        assert branch.extremum.t == grid[np.argmax(norms)]
        # the peak sits near the folded arm, where q'''' is large: measured 2.4e-6 relative
        assert abs(branch.extremum.value - norms.max()) <= 1e-4 * norms.max()
    json.dumps(estimate.to_dict(), allow_nan=False)


def test_elbow_branches_share_sigma_but_not_delta():
    """Computed, not assumed: sigma_min(J) is equal on the two branches at every t (mirror
    symmetry of J), Delta is not (the links move differently)."""
    motion = ideal_motion(paper_arms()[0], paper_trajectory(), np.linspace(0.0, 10.0, 401))
    assert np.allclose(motion.sigma_min[0], motion.sigma_min[1], rtol=EXACT_RTOL, atol=0)
    norms = np.linalg.norm(motion.delta, axis=-1)
    assert np.max(np.abs(norms[0] - norms[1]) / norms.max()) > 1e-2


# --- along a simulated run ---------------------------------------------------------------
def numpy_delta(params, lam, t, q, dq):
    """eq. (10) with r of eq. (5) and r' as below eq. (10), all by hand."""
    xd, dxd, ddxd = paper_xd(np.asarray(t))
    jac = jacobian(params, q)
    e = position(params, q) - xd
    r = np.linalg.solve(jac, dxd - lam * e)
    dx = jac @ dq
    jdot = jacobian_dot(params, q, dq)
    dr = -np.linalg.solve(jac, lam * (dx - dxd) - ddxd + jdot @ r)
    return mass(params, q[1]) @ dr + coriolis(params, q, dq) @ r


def test_delta_from_result_on_hand_built_states():
    rng = np.random.default_rng(5)
    t = np.array([0.0, 0.4, 1.1, 2.5])
    q = rng.uniform(-np.pi, np.pi, (4, 2, 2))
    q[..., 1] = rng.uniform(0.5, 2.5, (4, 2))  # away from det J = 0
    q[2, 1, 1] = 0.0  # agent 2 stretched at t = 1.1: skipped
    dq = rng.uniform(-2.0, 2.0, (4, 2, 2))
    lam = 37.0
    result = types.SimpleNamespace(t=t, q=q, dq=dq)
    out = delta_from_result(result, paper_arms(), paper_trajectory(), lam)
    assert out.n_skipped == (0, 1) and out.n_samples == 4 and out.kind == "estimate"
    for i, params in enumerate(PAPER_ROBOTS.values()):
        norms = np.array([np.linalg.norm(numpy_delta(params, lam, t[k], q[k, i], dq[k, i]))
                          if not (i == 1 and k == 2) else -np.inf for k in range(4)])
        k = int(np.argmax(norms))
        assert out.agents[i].t == t[k] and out.agents[i].agent == i + 1
        assert abs(out.agents[i].value - norms[k]) <= EXACT_RTOL * norms[k]
    assert out.delta.value == max(e.value for e in out.agents)
    stacked = delta_from_result(result, stack_arms(paper_arms()), paper_trajectory(), lam)
    assert stacked == out
    json.dumps(out.to_dict(), allow_nan=False)


@pytest.fixture(scope="module")
def short_run():
    scenario = load_scenario("paper-continuous")
    scenario = scenario.replace({"simulation.t0": 0.0, "simulation.t1": 0.2,
                                 "output.settle_time": 0.1})
    return scenario, run_scenario(scenario)


def test_delta_and_conditioning_from_a_short_run(short_run):
    scenario, result = short_run
    assert result.status.ok
    lam = scenario.control.lam
    out = delta_from_result(result, scenario.arms, scenario.desired, lam)
    assert out.n_samples == result.t.size and out.n_skipped == (0,) * 6
    for i, arm_params in enumerate([PAPER_ROBOTS[1], PAPER_ROBOTS[2]] * 3):
        k = int(np.searchsorted(result.t, out.agents[i].t))
        expected = numpy_delta(arm_params, lam, result.t[k], result.q[k, i], result.dq[k, i])
        assert abs(out.agents[i].value - np.linalg.norm(expected)) \
            <= EXACT_RTOL * np.linalg.norm(expected)
        every = [np.linalg.norm(numpy_delta(arm_params, lam, result.t[j], result.q[j, i],
                                            result.dq[j, i])) for j in range(result.t.size)]
        assert out.agents[i].value >= max(every) * (1 - EXACT_RTOL)

    cond = conditioning_from_result(result, scenario.arms)
    for i, arm_params in enumerate([PAPER_ROBOTS[1], PAPER_ROBOTS[2]] * 3):
        sigma = np.linalg.svd(jacobian(arm_params, result.q[:, i]), compute_uv=False)[:, -1]
        k = int(np.argmin(sigma))
        assert cond.agents[i].t == result.t[k]
        assert abs(cond.agents[i].value - sigma[k]) <= EXACT_RTOL * sigma[k]
    assert cond.overall.value == min(e.value for e in cond.agents)
    json.dumps(cond.to_dict(), allow_nan=False)

    other = Trajectory.from_expressions(["2*sin(3*t + 1)", "cos(2*t + 5)"])
    with pytest.raises(DesignError, match="result.xd"):
        delta_from_result(result, scenario.arms, other, lam)


# --- validation ------------------------------------------------------------------------------
def test_bad_inputs_name_the_argument():
    a, b = paper_arms()
    xd = paper_trajectory()
    with pytest.raises(DesignError, match="n_times = 1"):
        trajectory_conditioning(a, xd, 0.0, 1.0, n_times=1)
    with pytest.raises(DesignError, match="t1 = 0.0 is not after t0 = 1.0"):
        delta_ideal_motion(a, xd, 1.0, 0.0)
    with pytest.raises(DesignError, match="t0 = nan"):
        trajectory_conditioning(a, xd, float("nan"), 1.0)
    with pytest.raises(DesignError, match="samples = 3"):
        robot_bounds(a, samples=3)
    with pytest.raises(DesignError, match="seed = True"):
        robot_bounds(a, seed=True)
    with pytest.raises(RobotError, match="stacked"):
        robot_bounds(stack_arms([a, b]))
    with pytest.raises(RobotError, match="arm = str"):
        robot_bounds("arm")
    with pytest.raises(DesignError, match="desired.dim = 2: expected 3"):
        trajectory_conditioning(arm_of(3, 0, "pose"), xd, 0.0, 1.0)
    with pytest.raises(RobotError, match="redundant.*conditioning_from_result"):
        trajectory_conditioning(arm_of(3, 0), xd, 0.0, 1.0)
    with pytest.raises(RobotError, match="redundant"):
        delta_ideal_motion(arm_of(3, 0), xd, 0.0, 1.0)
    run = types.SimpleNamespace(t=np.zeros(3), q=np.zeros((3, 2, 2)), dq=np.zeros((3, 2, 2)))
    with pytest.raises(DesignError, match="lam = -1"):
        delta_from_result(run, [a, b], xd, -1.0)
    with pytest.raises(DesignError, match=r"result.q has shape \(3, 2, 2\)"):
        delta_from_result(run, [a, b, a], xd, 1.0)
    with pytest.raises(RobotError, match=r"arms\[2\]"):
        conditioning_from_result(run, [a, "b"])
    with pytest.raises(DesignError, match="ts has shape"):
        ideal_motion(a, xd, [[0.0]])
    with pytest.raises(DesignError, match="agent = 7"):
        network_bounds([a, b]).for_agent(7)
