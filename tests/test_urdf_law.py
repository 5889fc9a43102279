"""The laws on URDF arms: the null-space posture term of a redundant arm, the gravity
compensation from the controller's model, and the 3-D built-ins load."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from armsync.control.pinning import PinningControl
from armsync.errors import ScenarioError
from armsync.scenario import load_scenario
from armsync.scenario.schema import build_control

# Round-off of a 3 x 3 solve and 7-term sums of O(1) numbers.
PROJECTION_ATOL = 1e-12


def test_the_posture_term_acts_in_the_null_space_only():
    rng = np.random.default_rng(3)
    n, m = 7, 3
    jac = rng.normal(size=(m, n))
    q, posture = rng.normal(size=n), rng.normal(size=n)
    law = dataclasses.replace(PinningControl.build(k=[1.0], pinned=[1.0], lam=1.0, c=0.0),
                              posture=jnp.asarray(posture), posture_gain=jnp.asarray(2.5))
    rows = [[jnp.asarray(jac[i, j]) for j in range(n)] for i in range(m)]
    out = np.array(law.null_space_posture([jnp.asarray(v) for v in q], rows))
    pinv = jac.T @ np.linalg.inv(jac @ jac.T)
    expected = -2.5 * (np.eye(n) - pinv @ jac) @ (q - posture)
    np.testing.assert_allclose(out, expected, atol=PROJECTION_ATOL)
    np.testing.assert_allclose(jac @ out, 0.0, atol=PROJECTION_ATOL)


def _raw(name):
    return dict(load_scenario(name).raw)


def test_posture_needs_its_gain_and_a_redundant_arm():
    data = _raw("panda-fig4")
    data["control"] = {**data["control"], "posture": [0.0] * 7}
    with pytest.raises(ScenarioError, match="posture and posture_gain go together"):
        load_scenario(data)
    data["control"]["posture_gain"] = 5.0
    law = build_control(load_scenario(data))
    assert law.posture.shape == (7,) and float(law.posture_gain) == 5.0
    paper = _raw("paper-fig4")
    paper["control"] = {**paper["control"], "posture": [0.0, 0.0], "posture_gain": 1.0}
    with pytest.raises(ScenarioError, match="needs a redundant arm"):
        load_scenario(paper)


def test_the_3d_builtins_load_with_urdf_arms():
    for name in ("panda-fig4", "panda-event"):
        scenario = load_scenario(name)
        assert scenario.n_agents == 6
        assert scenario.arms[0].kind == "urdf" and scenario.arms[0].n_dof == 7
        assert scenario.arms[0].task_dim == 3


def test_gravity_is_compensated_from_the_controllers_model():
    """With [control.model] 20 % heavier than the plant, the plant feels g_model - g =
    0.2 g(q): ddq moves by M^{-1} 0.2 g(q) and by nothing else (the kinematics are equal)."""
    from armsync.engine.closed_loop import Problem, closed_loop
    from armsync.scenario.schema import build_network

    data = _raw("panda-event")
    data["control"] = {**data["control"], "leader": {"send": "continuous"},
                       "neighbours": {"send": "continuous"}}
    base = load_scenario(data)
    data["control"]["model"] = {"panda1": {"mass_scale": 1.2}}
    heavier = load_scenario(data)
    network = build_network(base)
    rng = np.random.default_rng(5)
    q = jnp.asarray(base.q0 + rng.uniform(-0.05, 0.05, base.q0.shape))
    dq = jnp.asarray(rng.normal(size=q.shape) * 0.1)
    y = (q, dq, jnp.zeros(6))
    ddq = []
    for scenario in (base, heavier):
        law = build_control(scenario)
        state = law.initial_state  # the streamed law keeps no state that matters here
        problem = Problem(network=network, control=law, desired=scenario.desired,
                          starts=jnp.zeros(1), ends=jnp.ones(1) * 10)
        n_state = law.state_size(network)
        (_, acc, _), _ = closed_loop(jnp.asarray(0.3), y, problem,
                                     law_state=jnp.zeros(n_state) if n_state else None)
        ddq.append(np.asarray(acc))
        del state
    arm = base.arms[0]
    mass = np.asarray(arm.mass_matrix(q[0]))
    expected = np.linalg.solve(mass, 0.2 * np.asarray(arm.gravity_torque(q[0])))
    np.testing.assert_allclose(ddq[1][0] - ddq[0][0], expected, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ddq[1][1:], ddq[0][1:], rtol=0, atol=1e-12)
