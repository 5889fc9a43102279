"""The hot path on rows (one array per entry, agents along it) against the per-agent array
forms: the closed forms, the flat joint-major state, and the compiled field."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from armsync._fastmath import (det_rows, gram_rows, materialize, matrix_rows, matvec_rows,
                               solve_rows, stack_matrix, transpose_times_rows, unit_like)
from armsync.control.pinning import EdgeCoupling, PinningControl
from armsync.desired import Trajectory
from armsync.robots import PlanarArm, stack_arms
from armsync.schedules import work_indicator
from armsync.engine import Network, Problem, closed_loop
from armsync.engine.closed_loop import Segment, flat_field
from armsync.engine.layout import flatten, unflatten

# Same operations in another order and kernel layout: a few ulps of the largest term.
FIELD_RTOL = 1e-12


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_solve_and_det_on_rows_match_lapack(n):
    rng = np.random.default_rng(20 + n)
    a = rng.normal(size=(30, n, n)) + 3 * np.eye(n)
    b = rng.normal(size=(30, n))
    rows = matrix_rows(jnp.asarray(a))
    x = np.stack(solve_rows(rows, [jnp.asarray(b[:, i]) for i in range(n)]), axis=-1)
    np.testing.assert_allclose(x, np.linalg.solve(a, b[..., None])[..., 0], rtol=1e-10,
                               atol=1e-12)
    np.testing.assert_allclose(det_rows(rows), np.linalg.det(a), rtol=1e-10)
    np.testing.assert_array_equal(stack_matrix(rows), a)


def test_products_on_rows_match_numpy():
    rng = np.random.default_rng(5)
    a = rng.normal(size=(20, 3, 4))
    x, w = rng.normal(size=(20, 4)), rng.normal(size=(20, 3))
    rows = matrix_rows(jnp.asarray(a))
    cols = [jnp.asarray(x[:, k]) for k in range(4)]
    np.testing.assert_allclose(np.stack(matvec_rows(rows, cols), -1),
                               np.einsum("nij,nj->ni", a, x), rtol=1e-13)
    np.testing.assert_allclose(
        np.stack(transpose_times_rows(rows, [jnp.asarray(w[:, i]) for i in range(3)]), -1),
        np.einsum("nij,ni->nj", a, w), rtol=1e-13)
    np.testing.assert_allclose(stack_matrix(gram_rows(rows)), a @ np.swapaxes(a, 1, 2),
                               rtol=1e-13)


def test_materialize_is_the_identity():
    """Bit for bit over the normal range, zeros and infinities. (Subnormals are flushed to
    zero by XLA:CPU, as by every arithmetic operation there.)"""
    x = np.random.default_rng(0).normal(size=600) * 10.0 ** np.arange(-300, 300)
    x = jnp.asarray(np.concatenate([x, [0.0, -0.0, np.inf, -np.inf]]))
    for t in (0.0, -3.5, 1e9):
        unit = unit_like(jnp.asarray(t))
        assert float(unit) == 1.0
        np.testing.assert_array_equal(jax.jit(materialize)(x, unit), x)
    assert np.isnan(float(unit_like(jnp.asarray(np.nan))))


def network_case(n_links, task, inverse, n_agents=7, seed=0):
    rng = np.random.default_rng(seed)
    arms = stack_arms([PlanarArm.from_parameters(link_lengths=rng.uniform(0.6, 1.4, n_links),
                                                 link_masses=rng.uniform(1, 3, n_links),
                                                 com_distances=rng.uniform(0.2, 0.5, n_links),
                                                 task=task)
                       for _ in range(n_agents)])
    senders = list(range(n_agents - 1)) + [3, 5, 0]
    receivers = list(range(1, n_agents)) + [1, 2, 6]
    coupling = EdgeCoupling.from_edges(senders, receivers, rng.uniform(0.5, 2, len(senders)),
                                       n_agents)
    pinned = np.zeros(n_agents)
    pinned[[0, 4]] = 1.0
    control = PinningControl.build(k=rng.uniform(50, 300, n_agents), pinned=pinned, lam=7.0,
                                   c=3.0, inverse=inverse, damping=0.05)
    exprs = ["1.2 + 0.3*cos(t)", "0.8 + 0.3*sin(2*t)", "0.4*sin(t)"][: arms.task_dim]
    desired = Trajectory.from_expressions(exprs)
    args = Problem(network=Network(arms=arms, coupling=coupling), control=control,
                   desired=desired, starts=jnp.asarray([0.5, 2.0]), ends=jnp.asarray([1.5, 3.0]))
    q = rng.uniform(-np.pi, np.pi, (n_agents, n_links))
    dq = rng.normal(size=(n_agents, n_links))
    return args, (jnp.asarray(q), jnp.asarray(dq), jnp.asarray(rng.uniform(0, 1, n_agents)))


@pytest.mark.parametrize("n_links, task, inverse", [
    (2, "position", "exact"), (2, "position", "damped"), (3, "position", "exact"),
    (3, "pose", "exact"), (4, "pose", "damped")])
def test_flat_field_equals_closed_loop(n_links, task, inverse):
    """The solver's field (joint-major flat state, rows, stored intermediates, written row by
    row) is the closed loop of closed_loop() (per-agent arrays), in work and rest time."""
    args, y = network_case(n_links, task, inverse)
    field = jax.jit(flat_field)
    for t in (0.7, 1.7, 2.5):
        work = work_indicator(t, args.starts, args.ends)
        assert bool(work) == (t != 1.7)
        want = np.asarray(flatten(closed_loop(jnp.asarray(t), y, args)[0]))
        got = np.asarray(field(jnp.asarray(t), flatten(y), segment_of(args, work)))
        np.testing.assert_allclose(got, want, rtol=FIELD_RTOL, atol=FIELD_RTOL * np.abs(want).max())


def segment_of(problem, work):
    n = problem.network.n_agents
    return Segment(problem=problem, work=jnp.asarray(work, float), in_use=jnp.ones(n, bool),
                   watched=jnp.zeros(n, bool), sign=jnp.ones(n))


def test_flat_state_is_joint_major_and_round_trips():
    q = jnp.arange(10.0).reshape(5, 2)
    dq = -q
    v = flatten((q, dq, jnp.arange(5.0)))
    np.testing.assert_array_equal(v[:5], q[:, 0])
    np.testing.assert_array_equal(v[5:10], q[:, 1])
    np.testing.assert_array_equal(v[10:15], dq[:, 0])
    for got, want in zip(unflatten(v, 5, 2), (q, dq, jnp.arange(5.0)), strict=True):
        np.testing.assert_array_equal(got, want)
    batch = jnp.stack([v, 2 * v])
    np.testing.assert_array_equal(unflatten(batch, 5, 2)[0][1], 2 * q)
    np.testing.assert_array_equal(flatten(unflatten(batch, 5, 2)), batch)


def test_compiled_field_computes_sin_cos_once():
    """The optimised program of the field reduces the joint angles once for the sines and once
    for the cosines (one round-to-nearest each, in the two kernels that store them), not once
    per kernel that reads them (there were 10 before sin/cos were stored)."""
    args, y = network_case(2, "position", "damped", n_agents=50)
    hlo = jax.jit(flat_field).lower(jnp.asarray(0.7), flatten(y),
                                    segment_of(args, 1.0)).compile().as_text()
    assert hlo.count("round-nearest-even(") == 2


def test_implicit_solver_differentiates_the_field():
    """Kvaerno5 linearises the field (jacfwd through the stored values and the in-place
    writes); over 0.2 s of paper-fig4 it agrees with the default explicit solve."""

    from armsync.scenario import load_scenario, run_scenario

    sc = load_scenario("paper-fig4").with_inverse("damped")
    sc = sc.replace({"simulation.t1": 0.2, "output.settle_time": 0.1})
    implicit = run_scenario(sc.replace({"solver.method": "kvaerno5", "solver.rtol": 1e-8,
                                        "solver.atol": 1e-10}))
    explicit = run_scenario(sc)
    assert implicit.status.code == explicit.status.code == "ok"
    # Kvaerno5 at rtol 1e-8 against Dopri8 at 1e-11: 5e-11 rad measured over 0.3 s.
    np.testing.assert_allclose(implicit.q, explicit.q, atol=1e-8)
