"""Tests of armsync.robots.UrdfArm (URDF serial chains): Pinocchio as the reference for M, C,
g, forward kinematics and Jacobians of every shipped arm and of tests/data/offsets.urdf; the
paper's 2-link URDF against the closed-form PlanarArm; Property 3.1 (Mdot - 2C skew); energy
conservation of the free dynamics; stacked rows; the "pose" task's chart of SO(3); base
placement; URDF scenarios."""

import functools
import shutil
from pathlib import Path

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pinocchio as pin
import pytest

import armsync  # noqa: F401  (float64)
from armsync.config import ensure_configured
from armsync.robots import (PlanarArm, UrdfArm, paper_arms, robot_from_table, stack_arms,
                             unstack_arm)
from armsync.robots.urdf import shipped_urdf, so3_log
from armsync.robots.urdf_chain import load_chain, rpy_matrix
from armsync.scenario import load_scenario

DATA = Path(__file__).parent / "data"
OFFSETS = DATA / "offsets.urdf"

# armsync (products of joint transforms, Jacobians by cross products, C dq from Newton-Euler's
# velocity terms) and Pinocchio (CRBA, RNEA, spatial algebra) are different algorithms in float64:
# the round-off of a 7-joint chain is ~1e-15 relative (measured 2e-16..3e-15). 1e-10 leaves
# room for the conditioning of C and g at awkward states and for another platform's libm,
# and is still far below any modelling error (a wrong lever arm, sign or frame moves entries
# by >= 1e-4 relative).
PINOCCHIO_RTOL = 1e-10
# The URDF of the paper's arm against the closed-form PlanarArm: the same float64 numbers
# (the file is written to reproduce them bit for bit) through ~10 operations per entry of
# size O(10): round-off ~1e-14 of the largest entry; 1e-12 as in tests/test_robots.py.
CLOSED_FORM_RTOL = 1e-12
# The "pose" task's analytic Jacobian (J_r(phi)^{-1} R^T Jw) against forward-mode autodiff of
# the task map (through so3_log): two float64 evaluations of one derivative, ~1e-15; states
# stay well inside the chart (rotation < 2 rad from R_ref), where J_r^{-1} is well conditioned.
POSE_RTOL = 1e-10
# Free dynamics integrated by Dopri8 at rtol = atol = 1e-12 for 10 s: the local errors of
# ~2700 steps add up to ~1e-11 relative in the energy (measured 4e-12 for the panda, 2e-11
# for the ur5); 1e-7 leaves room for other states and still catches any inconsistency
# between M, C dq and g (a wrong term drifts the energy by far more).
ENERGY_RTOL = 1e-7
N_STATES = 5  # random states per arm (seeded)
STANDARD_GRAVITY = np.array([0.0, 0.0, -9.81])
PLANAR_GRAVITY = np.array([0.0, -9.81, 0.0])  # the paper's arm moves in the x-y plane
# XLA's CPU back end compiles the unrolled chains of a 7-joint arm about twice as fast at
# optimisation level 0 (compilation, not run time, is what these tests spend); the
# floating-point operations are the same, the numbers equal up to round-off.
FAST_COMPILE = {"xla_backend_optimization_level": 0}

# name -> (URDF file, base, tip, task, gravity in the world frame)
CASES = {
    "paper-2link": (shipped_urdf("paper-2link"), None, None, "planar", PLANAR_GRAVITY),
    "paper-2link-b": (shipped_urdf("paper-2link-b"), None, None, "planar", PLANAR_GRAVITY),
    "ur5": (shipped_urdf("ur5"), None, None, "position", STANDARD_GRAVITY),
    "panda": (shipped_urdf("panda"), None, None, "position", STANDARD_GRAVITY),
    "offsets": (OFFSETS, "base", "tool", "position", STANDARD_GRAVITY),
}
# The persistent compilation cache, as the engine sets it up (ARMSYNC_JAX_CACHE=off for none):
# this module compiles a dozen programs of a few seconds each, which a second run reuses.
ensure_configured()

SEEDS = {"paper-2link": 1, "paper-2link-b": 2, "ur5": 3, "panda": 4, "offsets": 5}


def assert_close(actual, expected, rtol, what=""):
    """max |actual - expected| <= rtol * max |expected| (normwise relative error)."""
    actual, expected = np.asarray(actual), np.asarray(expected)
    assert actual.shape == expected.shape, f"{what}: {actual.shape} != {expected.shape}"
    scale = float(np.max(np.abs(expected)))
    assert scale > 0, what
    err = float(np.max(np.abs(actual - expected)))
    assert err <= rtol * scale, f"{what}: max error {err:.3e} > {rtol:g} * {scale:.3g}"


def skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def exp_so3(phi):
    """Rodrigues' formula (NumPy, independent of armsync)."""
    theta = np.linalg.norm(phi)
    k = skew(phi)
    if theta < 1e-8:
        return np.eye(3) + k + 0.5 * k @ k
    return np.eye(3) + np.sin(theta) / theta * k + (1 - np.cos(theta)) / theta**2 * k @ k


def right_jacobian(phi):
    """J_r(phi) of SO(3): R(t) = R_ref Exp(phi(t)) has body angular velocity J_r(phi) phi'."""
    theta = np.linalg.norm(phi)
    k = skew(phi)
    if theta < 1e-6:
        return np.eye(3) - 0.5 * k + k @ k / 6.0
    return (np.eye(3) - (1 - np.cos(theta)) / theta**2 * k
            + (theta - np.sin(theta)) / theta**3 * k @ k)


# --- armsync, evaluated once per arm structure (jit with the arm as an argument) ----------
def _one_arm(arm, q, dq):
    p, rot = arm.tool_pose(q)
    mass, mass_dot = jax.jvp(arm.mass_matrix, (q,), (dq,))
    return dict(M=mass, Mdot=mass_dot, C=arm.coriolis(q, dq), Cdq=arm.coriolis_force(q, dq),
                g=arm.gravity_torque(q), x=arm.position(q), J=arm.jacobian(q), p=p, R=rot,
                joints=arm.joint_positions(q), T=arm.kinetic_energy(q, dq),
                U=arm.potential_energy(q))


@functools.partial(jax.jit, compiler_options=FAST_COMPILE)
def evaluate(arm, q, dq):
    """Every one-arm method of ``arm`` on a batch of states q, dq (k, n)."""
    return jax.vmap(functools.partial(_one_arm, arm))(q, dq)


@functools.partial(jax.jit, compiler_options=FAST_COMPILE)
def evaluate_pose(arm, q, reference):
    """The task map of a "pose" arm, its Jacobian, forward-mode autodiff of the task map, the
    tool pose and so3_log(R_ref^T R_tool)."""
    def one(qa):
        p, rot = arm.tool_pose(qa)
        return dict(x=arm.position(qa), J=arm.jacobian(qa), J_ad=jax.jacfwd(arm.position)(qa),
                    p=p, R=rot, log=so3_log(reference.T @ rot))
    return jax.vmap(one)(q)


@functools.partial(jax.jit, compiler_options=FAST_COMPILE)
def evaluate_rows(arm, q, dq):
    """dynamics_rows, kinematics_rows and gravity_rows of (stacked) arms on rows q, dq
    (lists of n arrays)."""
    return (arm.dynamics_rows(q, dq), arm.kinematics_rows(q), arm.gravity_rows(q))


@jax.jit
def evaluate_closed_form(arm, q, dq):
    """The one-arm methods a PlanarArm shares with UrdfArm, on a batch of states."""
    def one(qa, dqa):
        return dict(M=arm.mass_matrix(qa), C=arm.coriolis(qa, dqa),
                    Cdq=arm.coriolis_force(qa, dqa), g=arm.gravity_torque(qa),
                    x=arm.position(qa), J=arm.jacobian(qa), T=arm.kinetic_energy(qa, dqa))
    return jax.vmap(one)(q, dq)


def numpy_tree(tree):
    return jax.tree_util.tree_map(np.asarray, tree)


def random_states(arm, seed, count=N_STATES):
    """q uniform in the joint box (URDF limits, [-pi, pi] without), dq ~ N(0, 1)."""
    rng = np.random.default_rng(seed)
    lo, hi = arm.joint_box()
    return rng.uniform(lo, hi, (count, arm.n_dof)), rng.normal(size=(count, arm.n_dof))


# --- Pinocchio, the reference ----------------------------------------------------------------
class PinocchioChain:
    """Pinocchio's model of a URDF, with armsync's joint order, state and base frame."""

    def __init__(self, path, base, tip, gravity):
        chain = load_chain(path, base, tip, "robot")
        self.model = pin.buildModelFromUrdf(str(path))
        self.model.gravity.linear = np.asarray(gravity, float)
        self.data = self.model.createData()
        names = [self.model.names[j] for j in range(1, self.model.njoints)]
        assert names == list(chain.joint_names), (names, chain.joint_names)
        assert self.model.nv == chain.n_dof
        self.base = self.model.getFrameId(chain.base)
        self.tip = self.model.getFrameId(chain.tip)
        assert self.base < self.model.nframes and self.tip < self.model.nframes

    def configuration(self, q):
        """Pinocchio's q: continuous joints as (cos, sin) (nq = 2, nv = 1)."""
        out = np.zeros(self.model.nq)
        for j in range(1, self.model.njoints):
            joint = self.model.joints[j]
            angle = q[joint.idx_v]
            out[joint.idx_q:joint.idx_q + joint.nq] = \
                [np.cos(angle), np.sin(angle)] if joint.nq == 2 else [angle]
        return out

    def base_placement(self):
        """(R_b, t_b) of the base link in Pinocchio's world (the URDF root), fixed."""
        pin.framesForwardKinematics(self.model, self.data, self.configuration(
            np.zeros(self.model.nv)))
        placement = self.data.oMf[self.base]
        return placement.rotation.copy(), placement.translation.copy()

    def evaluate(self, q, dq):
        """M, C, g, the tool frame (p, R) and its 6 x n Jacobian (LOCAL_WORLD_ALIGNED), all in
        Pinocchio's world frame."""
        model, data = self.model, self.data
        qp = self.configuration(q)
        mass = pin.crba(model, data, qp)
        mass = np.triu(mass) + np.triu(mass, 1).T
        coriolis = pin.computeCoriolisMatrix(model, data, qp, dq).copy()
        gravity = pin.computeGeneralizedGravity(model, data, qp).copy()
        pin.framesForwardKinematics(model, data, qp)
        tool = data.oMf[self.tip]
        jac = pin.computeFrameJacobian(model, data, qp, self.tip, pin.LOCAL_WORLD_ALIGNED)
        return dict(M=mass, C=coriolis, g=gravity, p=tool.translation.copy(),
                    R=tool.rotation.copy(), J=jac.copy(),
                    T=pin.computeKineticEnergy(model, data, qp, dq),
                    U=pin.computePotentialEnergy(model, data, qp))


@functools.cache
def reference_case(name):
    """(arm, q, dq, armsync's values, Pinocchio's values per state, (R_b, t_b)) of one case.
    armsync's world frame is the base link; its gravity is the world's expressed there."""
    path, base, tip, task, gravity = CASES[name]
    chain = PinocchioChain(path, base, tip, gravity)
    rot_b, t_b = chain.base_placement()
    options = dict(base=base, tip=tip, task=task, gravity=list(rot_b.T @ gravity))
    if path.parent == shipped_urdf("panda").parent:
        table = {"model": name, **{k: v for k, v in options.items() if v is not None}}
        arm = UrdfArm.from_table(table, f"robots.{name}")
    else:
        arm = UrdfArm.from_file(path, **options)
    q, dq = random_states(arm, SEEDS[name])
    values = numpy_tree(evaluate(arm, jnp.asarray(q), jnp.asarray(dq)))
    expected = [chain.evaluate(q[i], dq[i]) for i in range(len(q))]
    return arm, q, dq, values, expected, (rot_b, t_b)


# --- against Pinocchio ---------------------------------------------------------------------
@pytest.mark.parametrize("name", list(CASES))
def test_matches_pinocchio(name):
    arm, _, dq, got, expected, (rot_b, t_b) = reference_case(name)
    planar = CASES[name][3] == "planar"
    for i, ref in enumerate(expected):
        what = f"{name} state {i}"
        assert_close(got["M"][i], ref["M"], PINOCCHIO_RTOL, f"{what} M")
        assert_close(got["C"][i], ref["C"], PINOCCHIO_RTOL, f"{what} C")
        assert_close(got["g"][i], ref["g"], PINOCCHIO_RTOL, f"{what} g")
        assert_close(got["Cdq"][i], ref["C"] @ dq[i], PINOCCHIO_RTOL, f"{what} C dq")
        # The tool frame, in Pinocchio's world: x_world = R_b x + t_b, J_world = R_b J.
        assert_close(rot_b @ got["p"][i] + t_b, ref["p"], PINOCCHIO_RTOL, f"{what} tool p")
        assert_close(rot_b @ got["R"][i], ref["R"], PINOCCHIO_RTOL, f"{what} tool R")
        # Energies; armsync's U is zero at the base, Pinocchio's at the world origin:
        # U_world = U - m_total g_world . t_b.
        assert_close(got["T"][i], ref["T"], PINOCCHIO_RTOL, f"{what} T")
        offset = -np.sum(arm.masses) * (rot_b @ np.asarray(arm.gravity)) @ t_b
        assert_close(got["U"][i] + offset, ref["U"], PINOCCHIO_RTOL, f"{what} U")
        if planar:  # the base link is the world: x = (p_x, p_y)
            np.testing.assert_array_equal(rot_b, np.eye(3))
            assert_close(got["x"][i], ref["p"][:2], PINOCCHIO_RTOL, f"{what} x")
            assert_close(got["J"][i], ref["J"][:2], PINOCCHIO_RTOL, f"{what} J")
        else:
            assert_close(rot_b @ got["x"][i] + t_b, ref["p"], PINOCCHIO_RTOL, f"{what} x")
            assert_close(rot_b @ got["J"][i], ref["J"][:3], PINOCCHIO_RTOL, f"{what} J")
    # The stick figure ends at the tool point and starts at the base.
    np.testing.assert_allclose(got["joints"][:, -1], got["p"], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(got["joints"][:, 0], 0.0)


def test_pinocchio_with_the_base_placed_at_its_mount():
    """offsets.urdf's base link sits at the fixed joint "mount" of the world link: the arm
    placed there with base_xyz/base_rpy (URDF's roll-pitch-yaw) and the world's gravity equals
    Pinocchio in the world frame, with no transform in the test."""
    chain = PinocchioChain(OFFSETS, "base", "tool", STANDARD_GRAVITY)
    rot_b, t_b = chain.base_placement()
    rpy = pin.rpy.matrixToRpy(rot_b)
    np.testing.assert_allclose(rpy_matrix(rpy), rot_b, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rpy, [0.1, 0.2, 0.3], rtol=0, atol=1e-12)  # the file's mount
    arm = UrdfArm.from_file(OFFSETS, base="base", tip="tool", base_xyz=list(t_b),
                            base_rpy=list(rpy), gravity=list(STANDARD_GRAVITY))
    q, dq = random_states(arm, 11)
    got = numpy_tree(evaluate(arm, jnp.asarray(q), jnp.asarray(dq)))
    for i in range(len(q)):
        ref = chain.evaluate(q[i], dq[i])
        for key in ("M", "C", "g", "p", "R"):
            assert_close(got[key][i], ref[key], PINOCCHIO_RTOL, f"state {i} {key}")
        assert_close(got["x"][i], ref["p"], PINOCCHIO_RTOL, f"state {i} x")
        assert_close(got["J"][i], ref["J"][:3], PINOCCHIO_RTOL, f"state {i} J")
        assert_close(got["joints"][i, 0], t_b, 1e-15, f"state {i} base point")


def test_base_placement_moves_the_task_space_rigidly():
    """base_xyz/base_rpy (R_b, t_b): x' = R_b x + t_b, J' = R_b J, R_tool' = R_b R_tool, the
    joint space (M, C) unchanged, and g (and U up to a constant) unchanged when gravity
    turns with the base."""
    t_b, rpy = np.array([0.4, -1.1, 0.25]), np.array([0.7, -0.4, 2.1])
    rot_b = rpy_matrix(rpy)
    g_base = np.array([0.3, -0.2, -9.7])
    plain = UrdfArm.from_file(OFFSETS, base="base", tip="tool", gravity=list(g_base))
    placed = UrdfArm.from_file(OFFSETS, base="base", tip="tool", gravity=list(rot_b @ g_base),
                               base_xyz=list(t_b), base_rpy=list(rpy))
    q, dq = (jnp.asarray(a) for a in random_states(plain, 12))
    a, b = numpy_tree(evaluate(plain, q, dq)), numpy_tree(evaluate(placed, q, dq))
    for i in range(N_STATES):
        assert_close(b["x"][i], rot_b @ a["x"][i] + t_b, PINOCCHIO_RTOL, "x")
        assert_close(b["J"][i], rot_b @ a["J"][i], PINOCCHIO_RTOL, "J")
        assert_close(b["R"][i], rot_b @ a["R"][i], PINOCCHIO_RTOL, "R")
        assert_close(b["joints"][i], a["joints"][i] @ rot_b.T + t_b, PINOCCHIO_RTOL, "joints")
        for key in ("M", "C", "g", "Cdq"):
            assert_close(b[key][i], a[key][i], PINOCCHIO_RTOL, key)
    # U = -sum m g0 . c up to a constant (its zero is a convention): the same g = dU/dq.
    shift = b["U"] - a["U"]
    assert np.ptp(shift) <= PINOCCHIO_RTOL * np.max(np.abs(a["U"]))


# --- the "pose" task -----------------------------------------------------------------------
def rpy_of(rot):
    """URDF roll, pitch, yaw of a rotation matrix (R = Rz(y) Ry(p) Rx(r))."""
    return [float(np.arctan2(rot[2, 1], rot[2, 2])), float(np.arcsin(-rot[2, 0])),
            float(np.arctan2(rot[1, 0], rot[0, 0]))]


@pytest.mark.parametrize("name", ["panda", "ur5"])  # offsets.urdf has 4 joints < 6
def test_pose_task(name):
    """x = (p, phi), phi = so3_log(R_ref^T R_tool); Exp(phi) = R_ref^T R_tool; J = dx/dq
    (jax.jacfwd), its rows 0:3 Pinocchio's linear Jacobian and R_tool J_r(phi) J[3:6] its
    angular one; at q0 (R_tool = R_ref) phi = 0, through so3_log's small-angle series."""
    path, base, tip, _, gravity = CASES[name]
    chain = PinocchioChain(path, base, tip, gravity)
    rot_b, _ = chain.base_placement()
    rng = np.random.default_rng(SEEDS[name] + 100)
    plain = UrdfArm.from_file(path, base=base, tip=tip)
    lo, hi = plain.joint_box()
    q0 = 0.5 * (lo + hi) + 0.2 * (hi - lo) * rng.uniform(-1, 1, plain.n_dof)
    tool0 = rot_b.T @ chain.evaluate(q0, np.zeros_like(q0))["R"]   # in the base frame
    reference = rpy_of(tool0)
    np.testing.assert_allclose(rpy_matrix(reference), tool0, rtol=0, atol=1e-14)
    arm = UrdfArm.from_file(path, base=base, tip=tip, task="pose",
                            orientation_reference=reference)
    q = np.vstack([q0, q0 + rng.uniform(-0.6, 0.6, (N_STATES, arm.n_dof))])
    q = np.clip(q, lo, hi)
    got = numpy_tree(evaluate_pose(arm, jnp.asarray(q), jnp.asarray(rpy_matrix(reference))))
    r_ref = rpy_matrix(reference)
    assert arm.task_dim == 6 and got["J"].shape == (len(q), 6, arm.n_dof)
    for i in range(len(q)):
        what = f"{name} state {i}"
        ref = chain.evaluate(q[i], np.zeros(arm.n_dof))
        p, phi, jac = got["x"][i][:3], got["x"][i][3:], got["J"][i]
        rot = got["R"][i]
        assert_close(rot_b @ rot, ref["R"], PINOCCHIO_RTOL, f"{what} R_tool")
        assert_close(p, got["p"][i], 1e-15, f"{what} p")
        np.testing.assert_allclose(phi, got["log"][i], rtol=0, atol=1e-15)
        assert np.linalg.norm(phi) < 2.0
        np.testing.assert_allclose(exp_so3(phi), r_ref.T @ rot, rtol=0, atol=1e-13,
                                   err_msg=f"{what} Exp(phi)")
        assert_close(jac, got["J_ad"][i], POSE_RTOL, f"{what} J vs jacfwd")
        assert_close(rot_b @ jac[:3], ref["J"][:3], PINOCCHIO_RTOL, f"{what} J linear")
        angular = rot_b @ rot @ right_jacobian(phi) @ jac[3:]
        assert_close(angular, ref["J"][3:], PINOCCHIO_RTOL, f"{what} J angular")
    assert np.linalg.norm(got["x"][0][3:]) < 1e-12  # at the reference orientation


def test_so3_log_inverts_exp():
    """so3_log(Exp(phi)) = phi for |phi| < pi: at tiny angles (the series), moderate ones and
    close to pi, and its result is the rotation vector of the matrix."""
    rng = np.random.default_rng(7)
    axes = rng.normal(size=(9, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = [0.0, 1e-12, 1e-6, 9e-5, 2e-4, 0.3, 1.5, 2.8, 3.1]
    phis = axes * np.array(angles)[:, None]
    logs = np.asarray(jax.jit(jax.vmap(so3_log))(jnp.asarray(np.array(
        [exp_so3(p) for p in phis]))))
    for phi, log in zip(phis, logs):
        # Near pi the axis comes from a vanishing skew part: error ~ eps / (pi - |phi|).
        slack = max(1.0, 1.0 / (np.pi - np.linalg.norm(phi)))
        np.testing.assert_allclose(log, phi, rtol=0, atol=1e-13 * slack)
        np.testing.assert_allclose(exp_so3(log), exp_so3(phi), rtol=0, atol=1e-14)


# --- the paper's arm: URDF == closed form --------------------------------------------------
@pytest.mark.parametrize("which", [0, 1])
def test_paper_urdf_equals_planar_arm(which):
    name = ("paper-2link", "paper-2link-b")[which]
    _, q, dq, got, _, _ = reference_case(name)
    closed = paper_arms()[which]
    assert isinstance(closed, PlanarArm)
    want = numpy_tree(evaluate_closed_form(closed, jnp.asarray(q), jnp.asarray(dq)))
    for i in range(len(q)):
        for key, value in want.items():
            assert_close(got[key][i], value[i], CLOSED_FORM_RTOL, f"{name} state {i} {key}")


def test_paper_urdf_rows_equal_planar_rows():
    """dynamics_rows (and kinematics/gravity rows) of stacked URDF arms = stacked PlanarArms."""
    urdf = [reference_case(n)[0] for n in ("paper-2link", "paper-2link-b")]
    closed = paper_arms()
    order = [0, 1, 0, 1]
    urdf_stack = stack_arms([urdf[k] for k in order])
    closed_stack = stack_arms([closed[k] for k in order])
    rng = np.random.default_rng(21)
    q, dq = rng.uniform(-np.pi, np.pi, (2, len(order))), rng.normal(size=(2, len(order)))
    q_rows, dq_rows = [jnp.asarray(r) for r in q], [jnp.asarray(r) for r in dq]
    got = numpy_tree(evaluate_rows(urdf_stack, q_rows, dq_rows))
    want = numpy_tree(evaluate_rows(closed_stack, q_rows, dq_rows))
    for (path, leaf), (_, expected) in zip(jax.tree_util.tree_leaves_with_path(got),
                                           jax.tree_util.tree_leaves_with_path(want)):
        assert leaf.shape == (len(order),)
        assert_close(leaf, expected, CLOSED_FORM_RTOL, jax.tree_util.keystr(path))


# --- Property 3.1 ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["panda", "ur5", "offsets"])
def test_mdot_minus_two_c_is_skew(name):
    """Mdot (jax.jvp of mass_matrix along dq) - 2 C(q, dq) is skew-symmetric, and C is the
    Christoffel matrix: C + C^T = Mdot."""
    _, q, dq, got, _, _ = reference_case(name)
    for i in range(len(q)):
        mdot, c = got["Mdot"][i], got["C"][i]
        scale = max(np.max(np.abs(mdot)), np.max(np.abs(c)))
        n = mdot - 2 * c
        assert np.max(np.abs(n + n.T)) <= PINOCCHIO_RTOL * scale, (name, i)
        assert abs(dq[i] @ n @ dq[i]) <= PINOCCHIO_RTOL * scale * dq[i] @ dq[i]


# --- energy of the free dynamics -------------------------------------------------------------
def _free_dynamics(t, y, arm):
    q, dq = y
    ddq = jnp.linalg.solve(arm.mass_matrix(q), -(arm.coriolis_force(q, dq)
                                                 + arm.gravity_torque(q)))
    return dq, ddq


@functools.partial(jax.jit, static_argnums=3, compiler_options=FAST_COMPILE)
def energy_along(arm, q0, dq0, t1):
    """E = T + U at 41 times of M ddq = -C dq - g (no control, no damping) on [0, t1]."""
    ts = jnp.linspace(0.0, t1, 41)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_free_dynamics), diffrax.Dopri8(), 0.0, t1, 1e-3, (q0, dq0), args=arm,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=1e-12, atol=1e-12),
        max_steps=200_000, throw=False)
    q, dq = sol.ys
    energy = jax.vmap(lambda a, b: arm.kinetic_energy(a, b) + arm.potential_energy(a))(q, dq)
    return energy, sol.result == diffrax.RESULTS.successful, sol.stats["num_steps"]


# ~5-8 s each, compilation included; the ur5 (whose M, C and g match Pinocchio above) only in
# the slow run (pytest -m slow), to keep the default run of this module cheap.
@pytest.mark.parametrize("name", ["panda", pytest.param("ur5", marks=pytest.mark.slow)])
def test_energy_is_conserved(name):
    """Without control or damping the total energy is constant: 10 s of the free fall of a
    random state (gravity included), |E(t) - E(0)| <= 1e-7 |E(0)| at 41 saved times."""
    arm = UrdfArm.from_table({"model": name}, "robots.arm")
    q0, dq0 = random_states(arm, 30 + SEEDS[name], count=1)
    energy, ok, steps = energy_along(arm, jnp.asarray(q0[0]), jnp.asarray(dq0[0]), 10.0)
    energy = np.asarray(energy)
    assert bool(ok) and int(steps) > 100
    assert abs(energy[0]) > 1.0
    drift = np.max(np.abs(energy - energy[0])) / abs(energy[0])
    assert drift <= ENERGY_RTOL, f"{name}: energy drift {drift:.3e} over {int(steps)} steps"


# --- stacked arms ---------------------------------------------------------------------------
def test_stacked_rows_equal_one_arm_methods():
    """stack_arms of three pandas placed differently: dynamics_rows, kinematics_rows and
    gravity_rows on (3,)-rows equal each agent's one-arm methods."""
    placements = [([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]), ([0.5, -0.2, 0.1], [0.0, 0.0, 2.0]),
                  ([-0.3, 0.4, 0.0], [0.1, -0.2, -1.0])]
    arms = [UrdfArm.from_table({"model": "panda", "base_xyz": xyz, "base_rpy": rpy},
                               f"robots.p{i}") for i, (xyz, rpy) in enumerate(placements)]
    stacked = stack_arms(arms)
    assert stacked.batch_shape == (3,)
    q, dq = random_states(arms[0], 40)  # agent i takes state i (all N_STATES: one compile)
    (x, jac, mass, cdq), (xk, jack), grav = numpy_tree(evaluate_rows(
        stacked, [jnp.asarray(q[:3, a]) for a in range(7)],
        [jnp.asarray(dq[:3, a]) for a in range(7)]))
    for i, arm in enumerate(arms):
        for one in (arm, unstack_arm(stacked, i)):
            want = numpy_tree(evaluate(one, jnp.asarray(q), jnp.asarray(dq)))
            what = f"agent {i}"
            for key, rows in (("x", x), ("x", xk), ("J", jac), ("J", jack), ("M", mass),
                              ("Cdq", cdq), ("g", grav)):
                got = np.moveaxis(np.array(rows), -1, 0)[i]
                assert_close(got, want[key][i], PINOCCHIO_RTOL, f"{what} {key}")
    # The three agents differ (their bases do), so the comparison above is per agent.
    assert not np.allclose(np.array(x)[:, 0], np.array(x)[:, 1])


# --- scenarios --------------------------------------------------------------------------------
def builtin_text(name):
    from importlib import resources

    return resources.files("armsync.scenario.builtin").joinpath(f"{name}.toml").read_text()


def test_builtin_panda_fig4_loads():
    scenario = load_scenario("panda-fig4")
    assert scenario.n_agents == 6
    for arm in scenario.arms:
        assert isinstance(arm, UrdfArm) and arm.n_dof == 7 and arm.task == "position"
        assert np.linalg.norm(np.asarray(arm.base_translation)) == pytest.approx(0.55, abs=1e-6)
        np.testing.assert_allclose(arm.gravity, STANDARD_GRAVITY)
    assert scenario.q0.shape == (6, 7)


def test_scenario_with_a_urdf_path_relative_to_the_file(tmp_path, monkeypatch):
    """panda-fig4 with ``path = "arm.urdf"`` (a copy of panda.urdf next to the scenario file)
    instead of ``model = "panda"``: loaded from another working directory, the same arms (and
    the same shapes: the compiled checks of the test above serve this one)."""
    text = builtin_text("panda-fig4")
    assert text.count('model = "panda"') == 6
    text = text.replace('model = "panda"', 'path = "arm.urdf"')
    folder = tmp_path / "scenarios"
    folder.mkdir()
    shutil.copy(shipped_urdf("panda"), folder / "arm.urdf")
    (folder / "fig4.toml").write_text(text)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # the path is relative to the scenario, not to the cwd
    scenario = load_scenario(folder / "fig4.toml")
    builtin = load_scenario("panda-fig4")
    assert scenario.n_agents == 6
    for arm, same in zip(scenario.arms, builtin.arms):
        assert isinstance(arm, UrdfArm)
        for a, b in zip(jax.tree_util.tree_leaves(arm), jax.tree_util.tree_leaves(same)):
            np.testing.assert_array_equal(a, b)
    for table in scenario.raw["robots"].values():
        path = Path(table["path"])
        assert path.is_absolute() and path.resolve() == (folder / "arm.urdf").resolve()


def test_scenario_with_base_and_tip(tmp_path):
    """``base``/``tip`` in the table select the chain of offsets.urdf."""
    shutil.copy(OFFSETS, tmp_path / "arm.urdf")
    table = {"kind": "urdf", "path": str(tmp_path / "arm.urdf"), "base": "base", "tip": "tool"}
    arm = robot_from_table(table, "robots.arm")
    direct = UrdfArm.from_file(OFFSETS, base="base", tip="tool")
    assert isinstance(arm, UrdfArm) and arm.n_dof == 4
    for a, b in zip(jax.tree_util.tree_leaves(arm), jax.tree_util.tree_leaves(direct)):
        np.testing.assert_array_equal(a, b)
