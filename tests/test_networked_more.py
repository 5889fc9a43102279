"""More strategies against the independent scipy implementation
(tests/networked_reference.py), on tests/test_networked.py's three arms: sampled-data
control with saturation, a dynamic and a self-triggered rule, burst losses, impulsive
control and a controller whose kinematic model is not the plant. Tolerances as there."""

import tomllib

import numpy as np
import pytest
from networked_reference import Link
from test_networked import ARM_B, T1, compare, scenario_text

from armsync.scenario import load_scenario, run_scenario

# With impulses the neighbours' event crossings come after 50 velocity jumps, each of which
# carries the two integrations' ~1e-10 difference in s into the next error curve; a crossing
# of a slowly growing error moves by that over its slope: 1.2e-9 s seen (one of 60 events).
IMPULSE_EVENT_ATOL = 5e-9


def test_sampled_data_control_with_saturated_torques():
    """Torques computed every 5 ms from the state and held, each joint's total clipped to
    20 N m, with x_d sampled every 20 ms (the samples coincide every fourth control
    period: the messages first, then the sample)."""
    result, _ = compare(
        scenario_text('send = "periodic"\nperiod = 0.02\npredictor = "first-order"',
                      extra="torque_limit = 20.0\n[control.sampling]\nperiod = 0.005\n"),
        Link("periodic", "first-order", period=0.02), sample_period=0.005, torque_limit=20.0)
    total = result.u + result.coupling
    assert np.max(np.abs(total)) <= 20.0 + 1e-9
    assert np.max(np.abs(total)) >= 19.9  # the limit is reached: the case tests it


def test_a_dynamic_trigger_with_its_own_internal_variable():
    """Girard's dynamic rule: eta' = -beta eta + budget, a send when eta + theta budget
    reaches 0; eta is integrated by the solver (the law's continuous state)."""
    result, messages = compare(
        scenario_text('send = "dynamic"\nthreshold = 0.02\nbeta = 5.0\ntheta = 2.0\n'
                      'eta0 = 0.01\nmin_interval = 0.01\npredictor = "first-order"'),
        Link("dynamic", "first-order", threshold=0.02, beta=5.0, theta=2.0, eta0=0.01,
             min_interval=0.01))
    static, _ = compare(
        scenario_text('send = "event"\nthreshold = 0.02\nmin_interval = 0.01\n'
                      'predictor = "first-order"'),
        Link("event", "first-order", threshold=0.02, min_interval=0.01))
    # The saved-up budget lets it send less often than the static rule of the same threshold.
    assert result.communication.sent[0] < static.communication.sent[0]


def desired_bound(order: int) -> float:
    """sup |x_d^(order)| of the test trajectory as armsync.communication.theory defines it
    (a 20,001-point grid plus the next derivative's sup times half the step), from the
    analytic derivatives."""
    ts = np.linspace(0.0, T1, 20001)

    def derivative(k):
        return np.stack([0.2 * 2**k * np.sin(2 * ts + k * np.pi / 2),
                         0.2 * 3**k * np.cos(3 * ts + k * np.pi / 2)], axis=1)

    sups = [np.max(np.linalg.norm(derivative(k), axis=1)) for k in (order, order + 1)]
    return sups[0] + sups[1] * T1 / 20000 / 2


def test_a_self_triggered_leader():
    """The next send time computed at each send so that the first-order prediction stays
    within the threshold: t + ((2! a / D_2))^(1/2)."""
    result, messages = compare(
        scenario_text('send = "self"\nthreshold = 0.002\nmin_interval = 0.001\n'
                      'predictor = "first-order"'),
        Link("self", "first-order", threshold=0.002, min_interval=0.001,
             bound=desired_bound(2)))
    sends = sorted({m[1] for m in messages})
    # A constant wait here (no relative part): sqrt(2 a / D_2).
    np.testing.assert_allclose(np.diff(sends), np.sqrt(2 * 0.002 / desired_bound(2)),
                               rtol=1e-9)


@pytest.mark.slow
def test_burst_losses_are_seeded_and_bursty():
    text = scenario_text('send = "periodic"\nperiod = 0.005\nseed = 4\n'
                         'burst = {enter = 0.05, leave = 0.3, loss_bad = 1.0}')
    first = run_scenario(load_scenario(tomllib.loads(text)))
    again = run_scenario(load_scenario(tomllib.loads(text)))
    np.testing.assert_array_equal(first.q, again.q)
    log = first.communication
    lead = np.flatnonzero(log.of_kind("leader"))
    lost = log.lost[lead].sum()
    sent = (log.sent[lead] - 1).sum()
    # Stationary share of the bad state: enter / (enter + leave) = 0.143.
    assert 0.07 < lost / sent < 0.25
    # Bursts: a lost message is followed by another lost one far more often than the
    # average loss rate (1 - leave = 0.7 against ~0.14).
    runs = []
    for c in lead:
        mine = np.isnan(log.messages["arrived"][log.messages["channel"] == c])
        runs += [b for a, b in zip(mine[:-1], mine[1:], strict=True) if a]
    assert np.mean(runs) > 0.5


def test_impulsive_control_alone():
    """No continuous torque: every 20 ms each joint velocity jumps by -0.5 b_i s_i
    + 0.3 sum_j a_ij (s^_ij - s_i), with x_d sampled every 40 ms (each sample meets an
    impulse: the message first, then the jump, then the neighbours' sends)."""
    result, _ = compare(
        scenario_text('send = "periodic"\nperiod = 0.04\npredictor = "first-order"',
                      'send = "event"\nthreshold = 0.05\nmin_interval = 0.005',
                      extra="continuous_torque = false\n"
                            "[control.impulses]\nperiod = 0.02\ngain = 0.5\ncoupling = 0.3\n"),
        Link("periodic", "first-order", period=0.04),
        Link("event", threshold=0.05, min_interval=0.005),
        impulses=(0.02, 0.5, 0.3), continuous_torque=False, event_atol=IMPULSE_EVENT_ATOL)
    np.testing.assert_array_equal(result.u, 0.0)  # the impulses are the only control


@pytest.mark.slow
def test_a_controller_whose_model_of_the_arms_is_not_the_plant():
    """The controller computes x_i = h_i(q_i) and J_i with robot a's first link 2 % long
    ([control.model.a]): the plant's dynamics, the model's kinematics; x_d sampled every
    50 ms."""
    result, _ = compare(
        scenario_text('send = "periodic"\nperiod = 0.05\npredictor = "first-order"',
                      extra="[control.model.a]\nlink_lengths = [1.53, 1.2]\n"),
        Link("periodic", "first-order", period=0.05),
        model_robots=[(1.53, 1.2, 2.2, 1.8, 0.6, 0.5), ARM_B, (1.53, 1.2, 2.2, 1.8, 0.6, 0.5)])
    exact, _ = compare(scenario_text('send = "periodic"\nperiod = 0.05\n'
                                     'predictor = "first-order"'),
                       Link("periodic", "first-order", period=0.05))
    # The model is what the case tests: the runs part (by centimetres of x, here).
    assert np.max(np.abs(result.x - exact.x)) > 0.01
