"""Design bounds of URDF arms (armsync.design on armsync.robots.UrdfArm): the joint-space
search stays in the joint box (limits, a prismatic joint never wrapped), its extrema are
attained where reported and beat a dense random sample of the box; redundant arms (m < n)
get Jbar = sigma_max(J), the nominal motion along x_d and Delta with J^+, checked here
against finite differences; and the panda-fig4 design workflow runs."""

import dataclasses
import functools
import types
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from rp_arm import rp_urdf

import armsync.design.workflow as workflow_module
from armsync.design.joint_bounds import bounds_key, network_bounds, robot_bounds
from armsync.design.run_bounds import delta_from_result
from armsync.design.trajectory_bounds import (
    conditioning_of_motion,
    delta_of_motion,
    nominal_motion,
    sampled_motion,
)
from armsync.design.workflow import design_workflow
from armsync.desired import Trajectory
from armsync.errors import DesignError, RobotError
from armsync.robots import UrdfArm
from armsync.robots.urdf import shipped_urdf
from armsync.scenario import load_scenario

OFFSETS = Path(__file__).parent / "data" / "offsets.urdf"
NAMES = ("mass_max", "mass_min_eig", "mass_min_norm", "jacobian_max", "jacobian_min_singular")
MAXIMA = ("mass_max", "jacobian_max")
# The reported value recomputed at the reported q by NumPy's LAPACK instead of XLA's: the same
# float64 quantity, O(1..10) values -> ~1e-14; 1e-11 leaves margin.
REPRODUCE_TOL = 1e-11
# Random sample of the box: blocks of 4096 (see armsync.design.bound_checks.CHUNK).
SAMPLE_BLOCK = 4096
SAMPLE_BLOCKS = 12
# A tiny RP arm: a continuous joint about z, then a prismatic joint along x with 4 m of travel
# either way (more than 2 pi: a wrap would be visible) carrying a point mass.
RP_URDF = rp_urdf(4)


def offsets_arm():
    return UrdfArm.from_file(OFFSETS, base="base", tip="tool")


@jax.jit
def _terms(arm, q, dq):
    """h, J, M, C dq and the matrix C of one arm (compiled once per arm structure: eager
    calls of the URDF model dispatch op by op and are slow)."""
    return (arm.position(q), arm.jacobian(q), arm.mass_matrix(q), arm.coriolis_force(q, dq),
            arm.coriolis(q, dq))


def terms(arm, q, dq=None):
    q = jnp.asarray(q, dtype=float)
    dq = jnp.zeros_like(q) if dq is None else jnp.asarray(dq, dtype=float)
    return tuple(np.asarray(a) for a in _terms(arm, q, dq))


def numpy_values(arm, q):
    """(lambda_max M, lambda_min M, lambda_max M, sigma_max J, sigma_min J) by NumPy."""
    _, jac, mass_matrix, _, _ = terms(arm, q)
    mass = np.linalg.eigvalsh(mass_matrix)
    sigma = np.linalg.svd(jac, compute_uv=False)
    return np.array([mass[-1], mass[0], mass[-1], sigma[0], sigma[-1]])


@pytest.fixture(scope="module")
def offsets_bounds():
    arm = offsets_arm()
    return arm, robot_bounds(arm, samples=4096)


# --- joint-space bounds ------------------------------------------------------------------
def test_offsets_bounds_stay_in_the_box_and_are_attained(offsets_bounds):
    arm, bounds = offsets_bounds
    lower, upper = arm.joint_box()
    assert bounds.method == "sobol" and bounds.samples == 4096 and bounds.n_dof == 4
    # j1, j2 revolute with limits, j3 prismatic [-0.1, 0.2] m, j4 continuous: [-pi, pi)
    assert bounds.joint_box == (tuple(lower), tuple(upper))
    assert bounds.to_dict()["joint_box"] == dict(lower=list(lower), upper=list(upper))
    for k, name in enumerate(NAMES):
        found = getattr(bounds, name)
        q = np.asarray(found.q)
        assert q.shape == (4,)
        assert np.all(q >= lower) and np.all(q <= upper), name
        assert q[3] < np.pi, name  # the continuous joint reported in [-pi, pi)
        again = numpy_values(arm, q)[k]
        assert abs(again - found.value) <= REPRODUCE_TOL * max(1.0, abs(found.value)), name


def test_offsets_bounds_beat_a_dense_random_sample_of_the_box(offsets_bounds):
    arm, bounds = offsets_bounds
    lower, upper = arm.joint_box()

    def quantities(q):
        mass = jnp.linalg.eigvalsh(arm.mass_matrix(q))
        sigma = jnp.linalg.svd(arm.jacobian(q), compute_uv=False)
        return jnp.stack([mass[-1], mass[0], mass[-1], sigma[0], sigma[-1]])

    evaluate = jax.jit(jax.vmap(quantities))
    zs = lower + (upper - lower) * np.random.default_rng(3).random(
        (SAMPLE_BLOCKS * SAMPLE_BLOCK, 4))
    sample = np.concatenate([np.asarray(evaluate(jnp.asarray(b)))
                             for b in np.split(zs, SAMPLE_BLOCKS)])
    for k, name in enumerate(NAMES):
        value = getattr(bounds, name).value
        if name in MAXIMA:
            assert value >= sample[:, k].max() - REPRODUCE_TOL, name
        else:
            assert value <= sample[:, k].min() + REPRODUCE_TOL, name
    # m = 3 < n = 4: three singular values; Jbar is the largest, min sigma the smallest
    assert np.asarray(arm.jacobian(jnp.zeros(4))).shape == (3, 4)
    assert bounds.jacobian_max.value > bounds.jacobian_min_singular.value >= 0.0


def test_a_prismatic_coordinate_is_searched_in_its_limits_and_never_wrapped(tmp_path):
    path = tmp_path / "rp.urdf"
    path.write_text(RP_URDF)
    arm = UrdfArm.from_file(path, base="base", tip="slider", task="planar")
    lower, upper = arm.joint_box()
    assert lower.tolist() == [-np.pi, -4.0] and upper.tolist() == [np.pi, 4.0]
    bounds = robot_bounds(arm, samples=1024)
    # M = diag(0.1 + 0.01 + 2 (0.5 + d)^2, 2) (the slider moves along the arm, orthogonal
    # to the turn): lambda_max is largest at d = 4 (the limit, beyond pi, so not wrapped),
    # lambda_min smallest at d = -0.5
    d_max = bounds.mass_max.q[1]
    assert d_max == pytest.approx(4.0, abs=1e-9)
    assert bounds.mass_max.value == pytest.approx(0.11 + 2 * 4.5**2, rel=1e-12)
    assert bounds.mass_min_eig.value == pytest.approx(0.11, rel=1e-9)
    assert all(-4.0 <= getattr(bounds, n).q[1] <= 4.0 for n in NAMES)


def test_bounds_do_not_depend_on_where_the_base_stands():
    sc = load_scenario("panda-fig4")
    arms = list(sc.arms)
    assert len({bounds_key(a) for a in arms}) == 1  # six placements, one computation
    qs = np.random.default_rng(0).uniform(-1.5, 1.5, (5, 7))
    for q in qs:
        np.testing.assert_allclose(numpy_values(arms[0], q), numpy_values(arms[3], q),
                                   rtol=1e-12, atol=1e-14)
    # the pose task's orientation chart depends on the base's rotation: not shared
    panda = shipped_urdf("panda")
    a = UrdfArm.from_file(panda, task="pose")
    b = UrdfArm.from_file(panda, task="pose", base_rpy=(0.0, 0.0, 1.0))
    c = UrdfArm.from_file(panda, task="pose", base_xyz=(1.0, 2.0, 0.0),
                          gravity=(0.0, 0.0, 0.0))
    assert bounds_key(a) != bounds_key(b) and bounds_key(a) == bounds_key(c)


def test_network_bounds_share_one_computation_for_moved_arms():
    a = offsets_arm()
    b = UrdfArm.from_file(OFFSETS, base="base", tip="tool", base_xyz=(0.5, 0.0, 0.0),
                          base_rpy=(0.0, 0.0, 2.0))
    net = network_bounds([a, b, a], samples=512, refine=False)
    assert len(net.robots) == 1 and net.groups == ((1, 2, 3),)


# --- along x_d: the nominal motion of a redundant arm --------------------------------------
def _offsets_trajectory(arm):
    """A small circle (4 cm) with a vertical wobble around the tool point at q_ref."""
    x0 = [float(v) for v in arm.position(jnp.asarray([0.3, -0.4, 0.05, 0.2]))]
    return Trajectory.from_expressions([f"{x0[0]!r} + 0.04*sin(2*t)",
                                        f"{x0[1]!r} + 0.04*cos(2*t) - 0.04",
                                        f"{x0[2]!r} + 0.02*sin(3*t)"])


def test_nominal_motion_tracks_x_d_with_the_least_norm_velocity():
    arm = offsets_arm()
    desired = _offsets_trajectory(arm)
    ts = np.linspace(0.0, 2.0, 401)
    start = np.array([[0.25, -0.35, 0.0, 0.1]])
    motion = nominal_motion(arm, desired, ts, start, labels=["agent 1"])
    assert motion.nominal and motion.branches == ("agent 1",)
    assert motion.solved.all() and np.nanmax(motion.task_error) < 1e-9
    q, dq, ddq = motion.q[0], motion.dq[0], motion.ddq[0]
    x_dot = np.asarray(jax.jit(jax.vmap(desired.velocity))(jnp.asarray(ts)))
    for k in range(0, len(ts), 100):
        jac = terms(arm, q[k])[1]
        np.testing.assert_allclose(jac @ dq[k], x_dot[k], atol=1e-12)  # J q' = x_d'
        # least norm: q' is in the row space of J (no self-motion)
        in_row_space = jac.T @ np.linalg.lstsq(jac.T, dq[k], rcond=None)[0]
        np.testing.assert_allclose(in_row_space, dq[k], atol=1e-12)
    # q', q'' against central differences of the path (h = 5 ms: truncation ~ h^2 q''' / 6)
    h = ts[1] - ts[0]
    fd1 = (q[2:] - q[:-2]) / (2 * h)
    fd2 = (q[2:] - 2 * q[1:-1] + q[:-2]) / h**2
    assert np.max(np.abs(fd1 - dq[1:-1])) <= 1e-4 * np.max(np.abs(dq))
    assert np.max(np.abs(fd2 - ddq[1:-1])) <= 1e-3 * np.max(np.abs(ddq))
    # Delta = M q'' + C(q, q') q'
    k = 200
    _, _, mass, cdq, _ = terms(arm, q[k], dq[k])
    np.testing.assert_allclose(motion.delta[0, k], mass @ ddq[k] + cdq, rtol=1e-10, atol=1e-12)
    cond, delta = conditioning_of_motion(motion), delta_of_motion(motion)
    assert cond.branches[0].extremum.value == pytest.approx(np.nanmin(motion.sigma_min[0]))
    assert delta.branches[0].extremum.value == pytest.approx(
        np.nanmax(np.linalg.norm(motion.delta[0], axis=-1)))
    assert "nominal" in delta.label


def test_redundant_arm_along_x_d_needs_a_start():
    arm = offsets_arm()
    desired = _offsets_trajectory(arm)
    with pytest.raises(RobotError, match="redundant"):
        sampled_motion(arm, desired, 0.0, 1.0)
    with pytest.raises(DesignError, match="q_start has shape"):
        nominal_motion(arm, desired, [0.0, 1.0], np.zeros(3))


def test_delta_from_a_redundant_run_matches_finite_differences_of_r():
    """Delta_i = M r' + C(q, dq) r with r = J^+ (x_d' - lam e) along a hand-built path,
    r' by central differences of r(t)."""
    arm = offsets_arm()
    desired = _offsets_trajectory(arm)
    lam = 3.0
    q_ref = np.array([0.3, -0.4, 0.05, 0.2])
    amp, freq = np.array([0.1, -0.08, 0.02, 0.3]), np.array([1.3, 0.7, 2.1, 1.7])

    def path(t):
        return q_ref + amp * np.sin(freq * t)

    def path_dot(t):
        return amp * freq * np.cos(freq * t)

    xd = jax.jit(lambda t: desired.evaluate(t))

    def r_of(t):
        x, jac, *_ = terms(arm, path(t))
        x_d, x_d_dot, _ = (np.asarray(a) for a in xd(t))
        v = x_d_dot - lam * (x - x_d)
        return jac.T @ np.linalg.solve(jac @ jac.T, v)

    ts = np.array([0.2, 0.9, 1.6])
    run = types.SimpleNamespace(t=ts, q=np.stack([path(t) for t in ts])[:, None],
                                dq=np.stack([path_dot(t) for t in ts])[:, None])
    est = delta_from_result(run, [arm], desired, lam)
    assert est.n_skipped == (0,)
    h = 1e-5
    norms = []
    for t in ts:
        r_dot = (r_of(t + h) - r_of(t - h)) / (2 * h)
        _, _, mass, _, c_mat = terms(arm, path(t), path_dot(t))
        norms.append(np.linalg.norm(mass @ r_dot + c_mat @ r_of(t)))
    k = int(np.argmax(norms))
    assert est.agents[0].t == ts[k]
    assert est.agents[0].value == pytest.approx(norms[k], rel=1e-6)


# --- the workflow on panda-fig4 --------------------------------------------------------------
def _panda_inputs():
    from armsync.report.design_report import design_inputs

    sc = load_scenario("panda-fig4")
    return dataclasses.replace(design_inputs(sc), q0=np.asarray(sc.q0)), sc


def _check_panda_report(report, inputs):
    assert len(report.robots) == 6
    first = report.robots[0].bounds
    for entry in report.robots:
        assert entry.bounds is first  # one computation for the six placements
        assert entry.error is None and entry.conditioning.branches[0].extremum is not None
        assert entry.delta_ideal_value > 0 and entry.conditioning_value > 0
    nb = report.network_bounds
    assert nb.Mbar == first.mass_max.value and nb.Jbar == first.jacobian_max.value
    assert 0 < nb.Mlow < nb.Mbar
    assert report.delta.used == max(e.delta_ideal_value for e in report.robots)
    check = report.checks[-1].check
    assert check.bounds.Jbar == nb.Jbar and check.bounds.delta == report.delta.used
    assert check.xi2_terms[0] == pytest.approx((4 * report.eps + nb.Jbar**2) / (4 * nb.Mlow))
    report.to_dict()


@pytest.mark.slow  # 12 s: the workflow's URDF path is also run by the default tests above
def test_panda_fig4_workflow_runs_with_cheap_bounds(monkeypatch):
    cheap = functools.partial(robot_bounds, samples=1024, refine=False)
    monkeypatch.setattr(workflow_module, "robot_bounds", cheap)
    inputs, _ = _panda_inputs()
    report = design_workflow(inputs, log=lambda m: None)
    _check_panda_report(report, inputs)
    assert report.robots[0].bounds.samples == 1024


@pytest.mark.slow
def test_panda_fig4_design_end_to_end(tmp_path):
    from armsync.report.design_report import design_scenario_report, format_design

    inputs, sc = _panda_inputs()
    report = design_workflow(inputs, log=lambda m: None)
    _check_panda_report(report, inputs)
    # Sobol + refinement beat a random sample of the Panda's box
    arm = inputs.arms[0]
    lower, upper = arm.joint_box()
    zs = lower + (upper - lower) * np.random.default_rng(11).random((8192, 7))
    values = np.stack([numpy_values(arm, z) for z in zs[:512]])
    b = report.robots[0].bounds
    assert b.mass_max.value >= values[:, 0].max() and b.jacobian_max.value >= values[:, 3].max()
    assert b.mass_min_eig.value <= values[:, 1].min()
    for k, name in enumerate(NAMES):
        found = getattr(b, name)
        assert abs(numpy_values(arm, found.q)[k] - found.value) <= REPRODUCE_TOL, name
        assert np.all(np.asarray(found.q) >= lower) and np.all(np.asarray(found.q) <= upper)
    # the scenario path with the run (q0 from its first state, delta also from the run)
    full = design_scenario_report(sc, log=lambda m: None)
    assert full.delta.simulation_run is not None and full.robots[0].error is None
    assert "panda-fig4" in format_design(full)
