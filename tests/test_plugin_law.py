"""The law interface proved from outside: a law defined and registered in this file keeps a
state of its own (a held x_d) and refreshes it at a state-dependent, non-terminal trigger.
It runs from a TOML scenario end to end with nothing changed under src/, and agrees with an
independent scipy implementation of the same hybrid system: event times to 1e-9 s."""

from typing import ClassVar

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
from test_plugin_robot import NETWORK, SOLVER  # registers the point-mass robot

from armsync.control import PinningControl, register_law
from armsync.engine import Variation, simulate_batch
from armsync.errors import ScenarioError
from armsync.scenario import build_control, build_network, load_scenario, run_scenario
from armsync.validate import real

# Event times: both implementations locate the zero of the same function of t alone (x_d(t)
# against the held value) by root finding, armsync by bisection to 1e-10 + 1e-10 t and scipy
# by brentq on its dense output; a time error would also propagate to the next held value.
EVENT_ATOL = 1e-9
# Positions: Tsit5 at rtol 1e-10 against DOP853 at 1e-12 over 3 s of a stable linear loop
# restarted at every event: ~1e-9 m seen, a decade of margin.
POSITION_ATOL = 1e-8


@register_law
class HeldReference(PinningControl):
    """Law (28) on a held x_d: every agent uses the last x_d the leader sent (and x_d' = 0
    between messages); the leader sends a new one when x_d(t) has moved more than ``delta``
    from the held value. The held value is the law's state; the send is its trigger."""

    delta: float = 0.05

    kind: ClassVar[str] = "held-test"
    TRIGGERED: ClassVar[bool] = True
    TABLE_KEYS: ClassVar[frozenset] = frozenset({"delta"})

    @classmethod
    def from_spec(cls, spec, options, field="control", context=None):
        law = super().from_spec(spec, options, field)
        delta = real(options.get("delta", 0.05), f"{field}.delta", error=ScenarioError, gt=0)
        return type(law)(**{**vars(law), "delta": delta})

    def state_size(self, network):
        return network.arms.task_dim

    def initial_state(self, inputs):
        return inputs.xd

    def torques(self, inputs, state=None, unit=None):
        return self.torques_from(inputs.work, inputs.x, inputs.dx, inputs.dq, inputs.jac,
                                 state, jnp.zeros_like(state), inputs.coupling, unit=unit)

    def trigger(self, inputs, state):
        return jnp.sum((inputs.xd - state) ** 2) - self.delta**2

    def on_trigger(self, inputs, state):
        return inputs.xd


SCENARIO = 'name = "held reference"' + NETWORK + """
[desired]
x = ["0.3*sin(2*t)", "0.2*cos(t)"]
[control]
law = "held-test"
delta = 0.05
lambda = 2.0
c = 3.0
pinned = [1]
k = 5.0
[schedule]
kind = "always"
[simulation]
t0 = 0.0
t1 = 3.0
""" + SOLVER

MASSES = np.array([1.5, 4.0, 1.5])
LAPLACIAN = np.array([[0.0, 0.0, 0.0], [-1.0, 1.5, -0.5], [0.0, -1.0, 1.0]])
PINNED = np.array([1.0, 0.0, 0.0])
LAM, C, K, DELTA = 2.0, 3.0, 5.0, 0.05


def xd(t):
    return np.array([0.3 * np.sin(2 * t), 0.2 * np.cos(t)])


def reference(t0, t1, q0, dq0):
    """The same hybrid system by hand: m_i q_i'' = -c sum_j l_ij s_j - b_i (k s_i + lam e_i)
    with e_i = q_i - h, s_i = q_i' + lam e_i (J = I, M = m I, C = 0, x_d' = 0 while held),
    integrated by solve_ivp(DOP853) between sends; a send is the terminal event
    |x_d(t) - h|^2 = delta^2 (upward), after which h = x_d(t)."""
    def field(t, z, held):
        q, dq = z[:6].reshape(3, 2), z[6:].reshape(3, 2)
        e = q - held
        s = dq + LAM * e
        force = -C * LAPLACIAN @ s - PINNED[:, None] * (K * s + LAM * e)
        return np.concatenate([dq.ravel(), (force / MASSES[:, None]).ravel()])

    held, z, t, events = xd(t0), np.concatenate([np.ravel(q0), np.ravel(dq0)]), t0, []
    while True:
        def send(t, z, held=held):
            return np.sum((xd(t) - held) ** 2) - DELTA**2
        send.terminal, send.direction = True, 1.0
        sol = scipy.integrate.solve_ivp(field, (t, t1), z, method="DOP853", rtol=1e-12,
                                        atol=1e-12, events=send, args=(held,))
        z, t = sol.y[:, -1], sol.t[-1]
        if sol.status != 1:
            return np.array(events), z[:6].reshape(3, 2)
        events.append(t)
        held = xd(t)


@pytest.fixture(scope="module")
def scenario():
    import tomllib
    return load_scenario(tomllib.loads(SCENARIO))


def test_a_law_with_its_own_state_and_trigger_runs_from_toml_like_scipy(scenario):
    assert isinstance(build_control(scenario), HeldReference)
    result = run_scenario(scenario)
    assert result.status.code == "ok", result.status.message
    events, q_end = reference(0.0, 3.0, scenario.q0, scenario.dq0)
    assert 10 <= len(events) <= 200  # the trigger fires, and not on every step
    assert result.stats["num_law_events"] == len(events) == len(result.law_events)
    np.testing.assert_allclose(result.law_events, events, rtol=0, atol=EVENT_ATOL)
    np.testing.assert_allclose(result.q[-1], q_end, rtol=0, atol=POSITION_ATOL)
    # Between sends the law really tracks the held value, not x_d: the pinned agent lags.
    held_gap = np.max(np.linalg.norm(result.x[:, 0] - result.xd, axis=-1))
    assert held_gap > DELTA / 2


def test_its_own_key_is_validated_before_compiling():
    import tomllib
    with pytest.raises(ScenarioError, match=r"control\.delta = -1\.0: expected a number > 0"):
        load_scenario(tomllib.loads(SCENARIO.replace("delta = 0.05", "delta = -1.0")))
    with pytest.raises(ScenarioError, match=r"control\.delta: unknown field"):
        load_scenario(tomllib.loads(SCENARIO.replace('law = "held-test"', 'law = "intermittent"')))


def test_a_batch_runs_the_law_per_member(scenario):
    """Two members from different starts: each keeps its own held value and events."""
    network, law = build_network(scenario), build_control(scenario)
    batch = simulate_batch(network, law, scenario.schedule, scenario.desired,
                           (0.0, 3.0), Variation(q0=np.stack([scenario.q0, scenario.q0 * 0.5])),
                           q0=scenario.q0, dq0=scenario.dq0, solver=scenario.solver,
                           save_dt=0.05)
    events, q_end = reference(0.0, 3.0, scenario.q0, scenario.dq0)
    assert [s.code for s in batch.status] == ["ok", "ok"]
    np.testing.assert_allclose(batch.q[0, -1], q_end, rtol=0, atol=POSITION_ATOL)
    _, q_half = reference(0.0, 3.0, scenario.q0 * 0.5, scenario.dq0)
    np.testing.assert_allclose(batch.q[1, -1], q_half, rtol=0, atol=POSITION_ATOL)
