"""The two forms of the sliding variable (6), J#(de + lambda e) and dq - J#(dx_d - lambda e):
one vector for the exact inverse, two for the damped one, apart where J# J is not I."""

import jax.numpy as jnp
import numpy as np
import pytest

from armsync.control.pinning import EdgeCoupling, PinningControl
from armsync.robots import paper_arms, stack_arms

# Far from singular (|det J| >= 0.5 m^2, so sigma_min(J) >= 0.19 m) the damped inverse
# differs from J^-1 by a factor mu^2 / sigma_min^2 <= 3e-5 for mu = 1e-3 m; the forms then
# agree with the exact s to that relative size. The exact forms agree to round-off.
DAMPED_RTOL = 1e-4
EXACT_RTOL = 1e-9


def sliding(form, inverse, q, dq, *, damping=1e-3):
    arm = stack_arms([paper_arms()[0]] * len(q))
    control = PinningControl.build(k=1.0, pinned=np.ones(len(q)), lam=3.0, c=1.0,
                                   inverse=inverse, damping=damping, sliding=form)
    q_rows = [jnp.asarray(q[:, a]) for a in range(2)]
    dq_rows = [jnp.asarray(dq[:, a]) for a in range(2)]
    x, jac = arm.kinematics_rows(q_rows)
    dx = [sum(jac[i][j] * dq_rows[j] for j in range(2)) for i in range(2)]
    xd, dxd = jnp.asarray([1.1, 0.7]), jnp.asarray([0.4, -0.3])
    coupling = EdgeCoupling.from_edges([], [], [], len(q))
    _, _, s = control.torques_from(1.0, x, dx, dq_rows, jac, xd, dxd, coupling)
    return np.stack([np.asarray(v) for v in s], axis=1)


def states(n, *, q2):
    rng = np.random.default_rng(7)
    q = np.stack([rng.uniform(-np.pi, np.pi, n), q2], axis=1)
    return q, rng.normal(scale=2.0, size=(n, 2))


def test_forms_agree_far_from_singular_configurations():
    rng = np.random.default_rng(3)
    q, dq = states(50, q2=rng.choice([-1, 1], 50) * rng.uniform(0.3, 2.8, 50))
    exact = sliding("error", "exact", q, dq)
    np.testing.assert_allclose(sliding("reference", "exact", q, dq), exact, rtol=EXACT_RTOL,
                               atol=EXACT_RTOL * np.abs(exact).max())
    for form in ("error", "reference"):
        np.testing.assert_allclose(sliding(form, "damped", q, dq), exact, rtol=DAMPED_RTOL,
                                   atol=DAMPED_RTOL * np.abs(exact).max())


def test_damped_forms_differ_near_a_singular_configuration():
    """At q2 = 1e-4 (|det J| = 1.8e-4 m^2) J# J is far from I: the "reference" form keeps dq
    whole, the "error" form only its part J# J dq; they differ by (I - J# J) dq."""
    q, dq = states(20, q2=np.full(20, 1e-4))
    error = sliding("error", "damped", q, dq, damping=0.05)
    reference = sliding("reference", "damped", q, dq, damping=0.05)
    gap = np.linalg.norm(error - reference, axis=1)
    assert np.all(gap > 0.1 * np.linalg.norm(dq, axis=1))


def test_the_form_is_a_scenario_field():
    from armsync.errors import ScenarioError
    from armsync.scenario import load_scenario, scenario_from_dict

    raw = dict(load_scenario("paper-fig4").raw)
    raw["control"] = dict(raw["control"], inverse="damped", sliding="reference")
    assert scenario_from_dict(raw).control.sliding == "reference"
    raw["control"]["sliding"] = "joint"
    with pytest.raises(ScenarioError, match=r"^control\.sliding = 'joint'"):
        scenario_from_dict(raw)
