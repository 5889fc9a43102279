"""Tests of armsync.robots.planar: the paper's 2-link model, invariants of the n-link closed
form against autodiff, a cross-check with Pinocchio, validation and stacking."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pinocchio as pin
import pytest

from armsync.errors import RobotError
from armsync.robots import PlanarArm, paper_arms, stack_arms, unstack_arm

# Entries of M, C, h, J for the paper arms are O(10) and come from a handful of float64
# operations, so round-off is ~10 * 1e-16 * (few ops) ~ 1e-14; 1e-12 leaves margin and still
# catches any wrong coefficient (the smallest term, theta_2 sin q2 dq, is ~1e-1 or more).
PAPER_ATOL = 1e-12
# Closed form against autodiff of the same closed form (or of an independent energy): the two
# evaluate the same trig terms in a different order, so they agree to a few ulps of the
# largest entry; relative to max(1, max |entry|) with room for n = 6 sums of ~36 terms.
IDENTITY_RTOL = 1e-12
# Pinocchio runs CRBA/RNEA over 6-D spatial algebra, a different algorithm with many more
# operations (and rotations composed joint by joint), so it agrees to ~1e-14..1e-13 relative;
# the brief's 1e-10 is loose enough for n <= 4 on any platform and tight enough to catch a
# wrong sign, index or lever arm.
PINOCCHIO_RTOL = 1e-10
# paper_arms() parameters are one or two float64 products of the paper's decimals, each
# rounded once (<= 1.1e-16 relative), so 1e-15 allows a different association of the products.
PARAM_RTOL = 1e-15

G = 9.81
N_STATES = 10


def assert_close(actual, expected, rtol, what=""):
    """max |actual - expected| <= rtol * max(1, max |expected|)."""
    actual, expected = np.asarray(actual), np.asarray(expected)
    assert actual.shape == expected.shape, what
    scale = max(1.0, float(np.max(np.abs(expected))))
    err = float(np.max(np.abs(actual - expected)))
    assert err <= rtol * scale, f"{what}: max error {err:.3e} > {rtol:g} * {scale:.3g}"


def random_states(rng, n, count=N_STATES):
    return rng.uniform(-np.pi, np.pi, (count, n)), rng.uniform(-3.0, 3.0, (count, n))


def random_arm(n, seed, task="position", gravity=G):
    rng = np.random.default_rng(seed)
    lengths = rng.uniform(0.3, 2.0, n)
    masses = rng.uniform(0.5, 5.0, n)
    return PlanarArm.from_parameters(
        link_lengths=lengths,
        link_masses=masses,
        com_distances=lengths * rng.uniform(0.1, 1.0, n),
        inertias=rng.uniform(0.01, 1.0, n),
        gravity=gravity,
        task=task,
    )


ARMS = [pytest.param(n, seed, id=f"n{n}-seed{seed}") for n in range(2, 7) for seed in (0, 1)]


# --- 1. the paper's Section 5 model ------------------------------------------------------
def paper_model(arm, q, dq):
    """M, C, h, J for a batch of states, written out from Section 5 with NumPy."""
    l1, l2 = np.asarray(arm.link_lengths)
    m1, m2 = np.asarray(arm.link_masses)
    lc1, lc2 = np.asarray(arm.com_distances)
    i1, i2 = np.asarray(arm.inertias)
    th1 = i1 + i2 + m1 * lc1**2 + m2 * (l1**2 + lc2**2)
    th2, th3 = m2 * l1 * lc2, i2 + m2 * lc2**2
    q1, q2, dq1, dq2 = q[:, 0], q[:, 1], dq[:, 0], dq[:, 1]
    c2, s2, s1, c1 = np.cos(q2), np.sin(q2), np.sin(q1), np.cos(q1)
    s12, c12 = np.sin(q1 + q2), np.cos(q1 + q2)
    m = np.array([[th1 + 2 * th2 * c2, th3 + th2 * c2], [th3 + th2 * c2, th3 + 0 * c2]])
    c = np.array([[-th2 * dq2 * s2, -th2 * (dq1 + dq2) * s2], [th2 * dq1 * s2, 0 * s2]])
    h = np.array([l1 * c1 + l2 * c12, l1 * s1 + l2 * s12])
    j = np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])
    # Not printed in the paper: the textbook g(q) of its reference [30] (gravity along -y).
    g = G * np.array([(m1 * lc1 + m2 * l1) * c1 + m2 * lc2 * c12, m2 * lc2 * c12])
    move = lambda a: np.moveaxis(a, -1, 0)  # noqa: E731  (state axis first)
    return move(m), move(c), move(h), move(j), move(g)


@pytest.mark.parametrize("robot", [0, 1], ids=["robot1", "robot2"])
def test_paper_two_link_model(robot):
    arm = paper_arms()[robot]
    q, dq = random_states(np.random.default_rng(50 + robot), 2, count=50)
    m, c, h, j, g = paper_model(arm, q, dq)
    np.testing.assert_allclose(jax.vmap(arm.mass_matrix)(q), m, rtol=0, atol=PAPER_ATOL)
    np.testing.assert_allclose(jax.vmap(arm.coriolis)(q, dq), c, rtol=0, atol=PAPER_ATOL)
    np.testing.assert_allclose(jax.vmap(arm.position)(q), h, rtol=0, atol=PAPER_ATOL)
    np.testing.assert_allclose(jax.vmap(arm.jacobian)(q), j, rtol=0, atol=PAPER_ATOL)
    np.testing.assert_allclose(jax.vmap(arm.gravity_torque)(q), g, rtol=0, atol=PAPER_ATOL)


def test_paper_arm_parameters():
    first, second = paper_arms()
    m, l, lc = np.array([2.2, 1.8]), np.array([1.5, 1.2]), np.array([0.6, 0.5])
    expected = [(m, l, lc), (m * [0.9, 1.1], l * [0.9, 1.1], lc * [0.95, 1.05])]
    for arm, (mass, length, com) in zip((first, second), expected):
        np.testing.assert_allclose(arm.link_masses, mass, rtol=PARAM_RTOL)
        np.testing.assert_allclose(arm.link_lengths, length, rtol=PARAM_RTOL)
        np.testing.assert_allclose(arm.com_distances, com, rtol=PARAM_RTOL)
        np.testing.assert_allclose(arm.inertias, mass * com**2 / 3, rtol=PARAM_RTOL)
        assert arm.task == "position" and arm.n_dof == 2 and float(arm.gravity) == G


# --- 2. invariants of the n-link closed form -----------------------------------------------
@pytest.mark.parametrize("n, seed", ARMS)
def test_mass_matrix_spd_and_independent_of_q1(n, seed):
    arm, rng = random_arm(n, seed), np.random.default_rng(100 + seed)
    q, _ = random_states(rng, n)
    ms = np.asarray(jax.vmap(arm.mass_matrix)(q))
    # T (G o cos) T^T is symmetric only up to round-off: the two triangles sum in other orders.
    assert_close(ms, np.swapaxes(ms, 1, 2), IDENTITY_RTOL, "M - M^T")
    assert np.all(np.linalg.eigvalsh(ms) > 0)
    shifted = q + np.eye(n)[0] * rng.uniform(-np.pi, np.pi, (len(q), 1))
    assert_close(jax.vmap(arm.mass_matrix)(shifted), ms, IDENTITY_RTOL, "M(q1 + d)")


@pytest.mark.parametrize("n, seed", ARMS)
def test_mass_matrix_derivatives_match_autodiff(n, seed):
    arm = random_arm(n, seed)
    q, dq = random_states(np.random.default_rng(200 + seed), n)
    dm = jax.vmap(arm.mass_matrix_derivatives)(q)
    assert_close(dm, jax.vmap(jax.jacfwd(arm.mass_matrix))(q), IDENTITY_RTOL, "dM/dq")
    jvp = jax.vmap(lambda q, dq: jax.jvp(arm.mass_matrix, (q,), (dq,))[1])(q, dq)
    assert_close(jax.vmap(arm.mass_matrix_dot)(q, dq), jvp, IDENTITY_RTOL, "Mdot")


@pytest.mark.parametrize("n, seed", ARMS)
def test_mdot_minus_2c_is_skew(n, seed):
    arm, rng = random_arm(n, seed), np.random.default_rng(300 + seed)
    q, dq = random_states(rng, n)
    for qi, dqi, x in zip(q, dq, rng.normal(size=(len(q), n))):
        mdot, c = arm.mass_matrix_dot(qi, dqi), arm.coriolis(qi, dqi)
        scale = max(1.0, float(jnp.max(jnp.abs(mdot)) + 2 * jnp.max(jnp.abs(c))))
        skew = np.asarray(mdot - 2 * c)
        assert np.max(np.abs(skew + skew.T)) <= IDENTITY_RTOL * scale
        assert abs(x @ skew @ x) <= IDENTITY_RTOL * scale * (x @ x)


@pytest.mark.parametrize("n, seed", ARMS)
def test_coriolis_force_is_lagrangian(n, seed):
    """C dq = Mdot dq - 1/2 d/dq (dq^T M(q) dq), with Mdot and the gradient from autodiff."""
    arm = random_arm(n, seed)
    q, dq = random_states(np.random.default_rng(400 + seed), n)

    def lagrangian_coriolis(q, dq):
        mdot = jax.jvp(arm.mass_matrix, (q,), (dq,))[1]
        return mdot @ dq - 0.5 * jax.grad(lambda p: dq @ arm.mass_matrix(p) @ dq)(q)

    expected = jax.vmap(lagrangian_coriolis)(q, dq)
    assert_close(jax.vmap(arm.coriolis_force)(q, dq), expected, IDENTITY_RTOL, "C dq")


def com_heights(arm, q):
    """y_k of each link's centre of mass, walking the chain joint by joint."""
    phi, y_joint, heights = 0.0, 0.0, []
    for k in range(arm.n_dof):
        phi = phi + q[k]
        heights.append(y_joint + arm.com_distances[k] * jnp.sin(phi))
        y_joint = y_joint + arm.link_lengths[k] * jnp.sin(phi)
    return jnp.stack(heights)


@pytest.mark.parametrize("n, seed", ARMS)
def test_gravity_torque_is_potential_gradient(n, seed):
    arm = random_arm(n, seed)
    q, _ = random_states(np.random.default_rng(500 + seed), n)
    potential = lambda q: G * arm.link_masses @ com_heights(arm, q)  # noqa: E731
    expected = jax.vmap(jax.grad(potential))(q)
    assert_close(jax.vmap(arm.gravity_torque)(q), expected, IDENTITY_RTOL, "g(q)")


JACOBIAN_CASES = [
    pytest.param(n, seed, task, id=f"n{n}-seed{seed}-{task}")
    for n in range(2, 7)
    for seed in (0, 1)
    for task in ("position", "pose")
    if n >= 3 or task == "position"  # a 2-link arm cannot have the 3-D "pose" task
]


@pytest.mark.parametrize("n, seed, task", JACOBIAN_CASES)
def test_jacobian_matches_autodiff(n, seed, task):
    arm = random_arm(n, seed, task)
    q, _ = random_states(np.random.default_rng(600 + seed), n)
    jac = np.asarray(jax.vmap(arm.jacobian)(q))
    assert jac.shape == (len(q), arm.task_dim, n)
    assert_close(jac, jax.vmap(jax.jacfwd(arm.position))(q), IDENTITY_RTOL, "J")
    if task == "pose":
        np.testing.assert_array_equal(jac[:, 2], 1.0)
        assert_close(jax.vmap(arm.position)(q)[:, 2], q.sum(axis=1), IDENTITY_RTOL, "phi_n")


# --- 3. cross-implementation with Pinocchio ----------------------------------------------
def pinocchio_arm(arm):
    """The same planar chain in Pinocchio: revolute z joints, link k's joint at (l_{k-1}, 0, 0)
    in joint k-1's frame, COM at (lc_k, 0, 0), Izz = I_k (Ixx, Iyy do not enter planar motion)."""
    model, parent = pin.Model(), 0
    lengths, masses = np.asarray(arm.link_lengths), np.asarray(arm.link_masses)
    lc, inertias = np.asarray(arm.com_distances), np.asarray(arm.inertias)
    for k in range(arm.n_dof):
        offset = np.array([lengths[k - 1] if k else 0.0, 0.0, 0.0])
        parent = model.addJoint(parent, pin.JointModelRZ(), pin.SE3(np.eye(3), offset), f"q{k}")
        body = pin.Inertia(masses[k], np.array([lc[k], 0, 0]), np.diag([1e-3, 1e-3, inertias[k]]))
        model.appendBodyToJoint(parent, body, pin.SE3.Identity())
    tip = pin.SE3(np.eye(3), np.array([lengths[-1], 0.0, 0.0]))
    model.addFrame(pin.Frame("tip", parent, tip, pin.FrameType.OP_FRAME))
    model.gravity.linear = np.array([0.0, -float(arm.gravity), 0.0])
    return model


@pytest.mark.parametrize("n, seed", [p for p in ARMS if p.values[0] <= 4])
def test_dynamics_match_pinocchio(n, seed):
    arm = random_arm(n, seed, "pose" if n >= 3 else "position")
    model = pinocchio_arm(arm)
    data, frame = model.createData(), model.getFrameId("tip")
    for q, dq in zip(*random_states(np.random.default_rng(700 + seed), n)):
        m = pin.crba(model, data, q).copy()
        m = np.triu(m) + np.triu(m, 1).T  # crba fills the upper triangle
        grav = pin.computeGeneralizedGravity(model, data, q).copy()
        cdq = pin.nonLinearEffects(model, data, q, dq) - grav
        assert_close(arm.mass_matrix(q), m, PINOCCHIO_RTOL, "M vs crba")
        assert_close(arm.coriolis_force(q, dq), cdq, PINOCCHIO_RTOL, "C dq vs nle - g")
        assert_close(arm.gravity_torque(q), grav, PINOCCHIO_RTOL, "g vs generalized gravity")
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        placement = data.oMf[frame]
        assert_close(arm.position(q)[:2], placement.translation[:2], PINOCCHIO_RTOL, "h")
        jac = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
        rows = [0, 1, 5][: arm.task_dim]  # (vx, vy, wz) of the tip
        assert_close(arm.jacobian(q), jac[rows], PINOCCHIO_RTOL, "J vs frame Jacobian")
        if arm.task == "pose":
            wrapped = np.angle(np.exp(1j * float(arm.position(q)[2])))
            rot = placement.rotation
            assert_close(wrapped, np.arctan2(rot[1, 0], rot[0, 0]), PINOCCHIO_RTOL, "phi_n")


# --- 4. validation -----------------------------------------------------------------------
VALID = dict(link_lengths=[1.0, 0.8, 0.6], link_masses=[1.0, 2.0, 3.0], com_distances=[0.5] * 3)
INVALID = {
    "zero length": (dict(link_lengths=[1.0, 0.0, 0.6]), "robot.link_lengths[2] = 0.0"),
    "negative length": (dict(link_lengths=[1.0, 0.8, -0.6]), "robot.link_lengths[3] = -0.6"),
    "nan length": (dict(link_lengths=[float("nan"), 0.8, 0.6]), "robot.link_lengths[1] = nan"),
    "zero mass": (dict(link_masses=[1.0, 0.0, 1.0]), "robot.link_masses[2] = 0.0"),
    "nan mass": (dict(link_masses=[1.0, 1.0, float("nan")]), "robot.link_masses[3] = nan"),
    "inf mass": (dict(link_masses=[float("inf"), 1.0, 1.0]), "robot.link_masses[1] = inf"),
    "zero com": (dict(com_distances=[0.0, 0.5, 0.5]), "robot.com_distances[1] = 0.0"),
    "com beyond link": (dict(com_distances=[0.5, 0.9, 0.5]), "robot.com_distances[2] = 0.9"),
    "negative inertia": (dict(inertias=[0.1, -0.1, 0.1]), "robot.inertias[2] = -0.1"),
    "few masses": (dict(link_masses=[1.0, 1.0]), "robot.link_masses has 2 entries"),
    "many coms": (dict(com_distances=[0.5] * 4), "robot.com_distances has 4 entries"),
    "few inertias": (dict(inertias=[0.1]), "robot.inertias has 1 entries"),
    "empty lengths": (dict(link_lengths=[]), "robot.link_lengths = []"),
    "text mass": (dict(link_masses=["a", 1, 1]), "robot.link_masses = ['a', 1, 1]"),
    "unknown task": (dict(task="orientation"), "robot.task = 'orientation'"),
    "negative gravity": (dict(gravity=-9.81), "robot.gravity = -9.81"),
    "nan gravity": (dict(gravity=float("nan")), "robot.gravity = nan"),
    "1-link position": (
        dict(link_lengths=[1.0], link_masses=[1.0], com_distances=[0.5]),
        "robot: a 1-link arm",
    ),
    "2-link pose": (
        dict(link_lengths=[1.0, 1.0], link_masses=[1.0] * 2, com_distances=[0.5] * 2, task="pose"),
        "robot: a 2-link arm",
    ),
}


@pytest.mark.parametrize("override, message", INVALID.values(), ids=INVALID.keys())
def test_from_parameters_rejects(override, message):
    with pytest.raises(RobotError, match=re.escape(message)):
        PlanarArm.from_parameters(**{**VALID, **override})


def test_from_parameters_accepts_edge_cases_and_prefixes_field():
    arm = PlanarArm.from_parameters(**VALID, inertias=[0.0] * 3, gravity=0.0, task="pose")
    assert arm.n_dof == arm.task_dim == 3
    np.testing.assert_array_equal(arm.gravity_torque(jnp.ones(3)), 0.0)
    with pytest.raises(RobotError, match=re.escape("agents[4].robot.link_masses[2] = -1.0")):
        PlanarArm.from_parameters(**{**VALID, "link_masses": [1, -1, 1]}, field="agents[4].robot")


def test_stack_arms_rejects_mismatched_agents():
    two, three = random_arm(2, 0), random_arm(3, 0)
    with pytest.raises(RobotError, match=re.escape("agents[3] has a 3-link arm")):
        stack_arms([two, two, three])
    with pytest.raises(RobotError, match=re.escape("agents[2] has a 3-link arm with task 'pose'")):
        stack_arms([three, random_arm(3, 1, "pose")])
    with pytest.raises(RobotError, match="at least one robot"):
        stack_arms([])


# --- 5. stacking and vmap ----------------------------------------------------------------
def test_stacked_arms_vmap_like_individual_arms():
    arms = [random_arm(3, seed, gravity=G * (1 + 0.1 * seed)) for seed in range(4)]
    stacked = stack_arms(arms)
    assert stacked.link_lengths.shape == (4, 3) and stacked.gravity.shape == (4,)
    q, dq = random_states(np.random.default_rng(800), 3, count=len(arms))
    for method in ("mass_matrix", "gravity_torque", "position", "jacobian"):
        batched = jax.vmap(lambda arm, q: getattr(arm, method)(q))(stacked, q)
        single = [getattr(arm, method)(qi) for arm, qi in zip(arms, q)]
        assert_close(batched, np.stack(single), IDENTITY_RTOL, method)
    batched = jax.vmap(lambda arm, q, dq: arm.coriolis_force(q, dq))(stacked, q, dq)
    single = [arm.coriolis_force(qi, dqi) for arm, qi, dqi in zip(arms, q, dq)]
    assert_close(batched, np.stack(single), IDENTITY_RTOL, "coriolis_force")
    for i, arm in enumerate(arms):
        np.testing.assert_array_equal(unstack_arm(stacked, i).inertias, arm.inertias)


# --- 6. the interface's default methods ----------------------------------------------------
@pytest.mark.parametrize("n", [2, 3, 4])
def test_interface_defaults_equal_the_closed_forms(n):
    """AbstractArm's defaults, built from the rows alone (C by polarising C(q, v) v, which
    needs Christoffel symbols symmetric in their last two indices), against PlanarArm's own
    closed forms; and the structure a stacked arm reports."""
    from armsync.robots import AbstractArm

    arm = random_arm(n, 10 + n)
    q, dq = random_states(np.random.default_rng(900 + n), n, count=4)
    for qi, dqi in zip(q, dq):
        for method, args in (("coriolis", (qi, dqi)), ("mass_matrix", (qi,)),
                             ("jacobian", (qi,)), ("position", (qi,))):
            default = getattr(AbstractArm, method)(arm, *args)
            assert_close(default, getattr(arm, method)(*args), IDENTITY_RTOL, method)
    stacked = stack_arms([arm, random_arm(n, 20 + n)])
    assert stacked.batch_shape == (2,) and arm.batch_shape == ()
