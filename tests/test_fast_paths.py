"""The hot path's closed forms against the reference formulas they replace."""

import jax.numpy as jnp
import numpy as np
import pytest

from armsync._fastmath import det_small, solve_small
from armsync.robots.planar import PlanarArm
from armsync.schedules import RandomAperiodic, work_indicator

# Closed forms vs LAPACK: both are backward stable for these sizes, so they agree to a few
# ulps times the condition number; the random matrices here have cond < 1e4.
LINALG_RTOL = 1e-10


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_small_solve_and_det_match_lapack(n):
    rng = np.random.default_rng(n)
    a = rng.normal(size=(50, n, n)) + 3 * np.eye(n)
    b = rng.normal(size=(50, n))
    x = np.asarray(solve_small(jnp.asarray(a), jnp.asarray(b)))
    np.testing.assert_allclose(x, np.linalg.solve(a, b[..., None])[..., 0], rtol=LINALG_RTOL,
                               atol=1e-12)
    np.testing.assert_allclose(np.asarray(det_small(jnp.asarray(a))), np.linalg.det(a),
                               rtol=LINALG_RTOL)


@pytest.mark.parametrize("n, task", [(2, "position"), (3, "position"), (3, "pose"),
                                     (4, "position"), (5, "pose")])
def test_dynamics_equals_the_reference_methods(n, task):
    """dynamics() (absolute-angle form, entry by entry) = mass_matrix, coriolis_force
    (Christoffel symbols), position, jacobian."""
    rng = np.random.default_rng(10 + n)
    arm = PlanarArm.from_parameters(link_lengths=rng.uniform(0.5, 1.5, n),
                                    link_masses=rng.uniform(1, 3, n),
                                    com_distances=rng.uniform(0.2, 0.4, n), task=task)
    for _ in range(5):
        q = jnp.asarray(rng.uniform(-np.pi, np.pi, n))
        dq = jnp.asarray(rng.normal(size=n) * 3)
        x, jac, mass, cdq = arm.dynamics(q, dq)
        np.testing.assert_allclose(x, arm.position(q), atol=1e-14)
        np.testing.assert_allclose(jac, arm.jacobian(q), atol=1e-14)
        np.testing.assert_allclose(mass, arm.mass_matrix(q), rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(cdq, arm.coriolis_force(q, dq), rtol=1e-12, atol=1e-12)


def test_work_indicator_paths_agree():
    """Few intervals: direct comparison; many: binary search. Same answers, boundaries
    included (closed work intervals)."""
    sched = RandomAperiodic(work_min=0.2, work_max=0.5, rest_min=0.1, rest_max=0.3, seed=4)
    starts, ends = sched.as_arrays(0.0, 60.0)
    assert starts.size > 64
    t = np.concatenate([np.linspace(-1, 61, 5001), starts[:70], ends[:70]])
    many = np.asarray(work_indicator(jnp.asarray(t), starts, ends))
    few = np.asarray(work_indicator(jnp.asarray(t), starts[:60], ends[:60]))
    inside = np.any((starts[:, None] <= t) & (t <= ends[:, None]), axis=0)
    np.testing.assert_array_equal(many, inside)
    inside60 = np.any((starts[:60, None] <= t) & (t <= ends[:60, None]), axis=0)
    np.testing.assert_array_equal(few, inside60)


def test_sincos_matches_numpy():
    """fdlibm-style sin/cos of the hot path: 2.3e-16 absolute up to |x| = 1e5."""
    from armsync._fastmath import sincos

    rng = np.random.default_rng(7)
    for bound in (np.pi, 100.0, 1e5):
        x = rng.uniform(-bound, bound, 100_000)
        x[:5] = [0.0, np.pi / 2, -np.pi, np.pi / 4, 3 * np.pi / 4]
        s, c = (np.asarray(v) for v in sincos(jnp.asarray(x)))
        np.testing.assert_allclose(s, np.sin(x), rtol=0, atol=2.3e-16)
        np.testing.assert_allclose(c, np.cos(x), rtol=0, atol=2.3e-16)
