"""The distributed observer law (``law = "observer"``, armsync.control.observer): what is
refused at load time, the estimate against the analytic solution of the observer and its
predicted rate, and message counts equal to events on every channel. The cross-check
against an independent scipy implementation is tests/test_observer_reference.py."""

import copy
import dataclasses
import tomllib

import numpy as np
import pytest
from observer_example import ARMS
from scipy.linalg import expm

from armsync.design.observer import analyse_observer
from armsync.errors import ScenarioError
from armsync.scenario import load_scenario, run_scenario

# Three arms tracking a circle of radius |w0| = 1.63 m: w' = S w, x_d = C w with C = I, so
# x_d is w itself and ||C w~_i|| = ||w~_i||. Edges 1 -> 2, 2 -> 3, 1 -> 3; only agent 1
# hears the leader, with b_1 = 3: H = L + diag(b) has the eigenvalues 3, 1, 2.
OMEGA, MU, B1 = 1.0, 4.0, 3.0
W0 = [0.3, 1.6]
TEXT = f"""
name = "observer rate"
{ARMS}
[desired]
kind = "exosystem"
S = [[0.0, {OMEGA}], [{-OMEGA}, 0.0]]
C = [[1.0, 0.0], [0.0, 1.0]]
w0 = {W0}
[control]
law = "observer"
lambda = 5.0
c = 0
k = 40.0
pinned = [1]
[control.observer]
mu = {MU}
leader_weight = {B1}
[control.leader]
send = "continuous"
[control.neighbours]
send = "continuous"
[simulation]
t0 = 0.0
t1 = 1.5
[output]
save_dt = 0.01
"""
# The observer's states are integrated with the arms at rtol 1e-11, atol 1e-13 (the
# defaults): over 1.5 s the estimate is good to ~1e-10 m; 1e-8 leaves two decades.
ESTIMATE_ATOL = 1e-8
# The slowest mode's rate read off the log of ||w~_2|| over [1.0, 1.5] s: the faster modes
# (e^{-8 t}, e^{-12 t}) are below e^{-4} of it there, so 1 % holds with margin.
RATE_RTOL = 0.01


def data(text=TEXT):
    return tomllib.loads(text)


@pytest.fixture(scope="module")
def streamed():
    return run_scenario(load_scenario(data()))


def test_the_estimate_follows_the_observer_analytic_solution(streamed):
    r = streamed
    assert r.status.code == "ok", r.status.message
    S = np.array([[0.0, OMEGA], [-OMEGA, 0.0]])
    H = np.array([[B1, 0, 0], [-1, 1, 0], [-1, -1, 2]], dtype=float)
    error0 = r.reference[0] - r.xd[0]          # w~_i(0) (C = I)
    np.testing.assert_allclose(error0, r.x[0] - r.xd[0], atol=1e-12)  # starts at x_i(t0)
    expected = np.stack([(expm(-MU * H * t) @ error0) @ expm(S * t).T for t in r.t])
    np.testing.assert_allclose(r.reference - r.xd[:, None, :], expected, rtol=0,
                               atol=ESTIMATE_ATOL)


def test_the_estimate_converges_at_the_predicted_rate(streamed):
    r = streamed
    analysis = analyse_observer(load_scenario(data()).graph, [0], B1, MU,
                                np.array([[0.0, OMEGA], [-OMEGA, 0.0]]), np.eye(2))
    assert analysis.rate == pytest.approx(MU * 1.0, rel=1e-12)
    norms = np.linalg.norm(r.reference - r.xd[:, None, :], axis=-1)
    # Agent 1 hears only the leader: one exponential, e^{-mu b_1 t}, exactly.
    slope1 = np.polyfit(r.t, np.log(norms[:, 0]), 1)[0]
    assert slope1 == pytest.approx(-MU * B1, rel=1e-6)
    # The slowest agent decays at the design's rate mu min Re eig(H).
    late = r.t >= 1.0
    slope2 = np.polyfit(r.t[late], np.log(norms[late, 1]), 1)[0]
    assert slope2 == pytest.approx(-analysis.rate, rel=RATE_RTOL)


def test_message_counts_equal_events_on_every_channel():
    raw = data()
    raw["control"]["leader"] = {"send": "event", "predictor": "hold", "threshold": 0.02}
    raw["control"]["neighbours"] = {"send": "event", "predictor": "model",
                                    "threshold": 0.01, "threshold_initial": 0.05,
                                    "threshold_time": 0.2}
    raw["simulation"]["t1"] = 0.6
    r = run_scenario(load_scenario(raw))
    assert r.status.code == "ok", r.status.message
    log = r.communication
    assert [c.name for c in log.channels] == ["leader->1", "1->2", "2->3", "1->3"]
    assert log.complete
    sends = log.messages["sent"]
    for k in range(len(log.channels)):
        mine = sends[log.messages["channel"] == k]
        assert log.sent[k] == 1 + mine.size  # message 0 at t0, then one per event
        assert np.all(np.isin(mine, r.law_events))
    # An agent broadcasts: agent 1's channels send at the same instants.
    np.testing.assert_array_equal(sends[log.messages["channel"] == 1],
                                  sends[log.messages["channel"] == 3])
    assert log.sent[0] > 1 and log.sent[1] > 1  # both banks did send


@pytest.mark.parametrize("change, message", [
    (lambda d: d["graph"].update(edges=[{"from": 1, "to": 2}]),
     r"agent 3 cannot learn the trajectory"),
    (lambda d: d["control"].update(pinned=[2]),
     r"agent 1 cannot learn the trajectory"),
    (lambda d: d["control"].update(c=4.0), r"control\.c = 4: .*expected 0"),
    (lambda d: d["control"].pop("observer"), r"control\.observer: missing"),
    (lambda d: d["control"]["observer"].pop("mu"), r"control\.observer\.mu: missing"),
    (lambda d: d["control"]["observer"].update(mu=-1), r"control\.observer\.mu"),
    (lambda d: d["control"]["observer"].update(initial="guess"),
     r"control\.observer\.initial = 'guess': expected one of position, zero, leader"),
    (lambda d: d["control"]["observer"].update(gain=1), r"control\.observer.*gain"),
    (lambda d: d["control"].update(k=[40.0, 0.0, 40.0]),
     r"control\.k\[2\] = 0: expected > 0 \(every agent tracks its own estimate\)"),
    (lambda d: d.update(desired={"x": ["1.7", "0.9"]}),
     r"needs \[desired\] kind = 'exosystem'"),
    (lambda d: d.update(schedule={"kind": "periodic", "period": 0.1, "work": [[0.0, 0.05]]}),
     r"control\.law = 'observer' runs all the time"),
    (lambda d: d["control"]["neighbours"].update(predictor="first-order"),
     r"control\.neighbours\.predictor = 'first-order': expected one of model, hold"),
    (lambda d: d["control"]["leader"].update(send="self"),
     r"control\.leader\.send = 'self': expected one of"),
    (lambda d: d["control"]["neighbours"].update(send="event", threshold=0.01,
                                                 threshold_initial=0.1),
     r"threshold_initial and threshold_time go together"),
])
def test_bad_observer_input_is_refused_at_load_time(change, message):
    d = copy.deepcopy(data())
    change(d)
    with pytest.raises(ScenarioError, match=message):
        load_scenario(d)


def test_the_paper_graph_needs_leader_channels_at_agents_1_and_2():
    raw = copy.deepcopy(load_scenario("obs-event").raw)
    raw["control"].pop("pin_count")
    raw["control"]["pinned"] = [3, 4, 5]
    with pytest.raises(ScenarioError, match=r"agents 1, 2 cannot learn the trajectory"):
        load_scenario(raw)
    raw["control"]["pinned"] = [1, 2]
    assert load_scenario(raw).control.pinned.tolist() == [True, True] + [False] * 4


def test_a_sweep_varies_every_agents_gain_and_has_no_coupling_to_vary():
    from armsync.sweep.plan import plan_sweep
    from armsync.sweep.spec import parse_vary

    scenario = load_scenario("obs-event")
    plan = plan_sweep(scenario, [parse_vary("control.k=3000,6000")])
    # agent 6 has no leader channel but tracks its own estimate with its own k
    np.testing.assert_array_equal(plan.variation.k, [[3000.0] * 6, [6000.0] * 6])
    assert plan.variation.c is None
    with pytest.raises(ScenarioError, match=r"--vary control\.c: control\.law = 'observer' "
                                            r"has no coupling strength c to vary"):
        plan_sweep(scenario, [parse_vary("control.c=0,1")])


def test_an_event_rule_with_a_refresh_sends_when_that_long_has_passed():
    import jax.numpy as jnp

    from armsync.communication.bank import Bank
    from armsync.communication.links import Link

    link = Link.from_table({"send": "event", "threshold": 0.1, "refresh": 0.5}, "x",
                           n_receivers=1, receiver_names={(1,): 0}, t_span=(0.0, 2.0))
    bank = Bank(link=link, source=jnp.zeros(1, jnp.int32), n_senders=1, dim=2,
                payload_size=2)
    state = bank.initial(0.0, jnp.array([[1.0, 2.0]]))
    still = jnp.array([[1.0, 2.0]])  # the value has not moved: the threshold never fires
    assert float(bank.send_values(state, 0.4, still)[0]) == pytest.approx(-0.1)
    assert float(bank.send_values(state, 0.6, still)[0]) == pytest.approx(0.1)
    plain = Link.from_table({"send": "event", "threshold": 0.1}, "x", n_receivers=1,
                            receiver_names={(1,): 0}, t_span=(0.0, 2.0))
    assert float(dataclasses.replace(bank, link=plain).send_values(state, 0.6, still)[0]) < 0
    with pytest.raises(ScenarioError, match=r"x\.refresh = 0\.0005 s: expected >= "
                                            r"min_interval = 0\.001 s"):
        Link.from_table({"send": "event", "threshold": 0.1, "refresh": 0.0005}, "x",
                        n_receivers=1, receiver_names={(1,): 0})
    with pytest.raises(ScenarioError, match=r"x\.refresh: does not apply to send = "
                                            r"'periodic'"):
        Link.from_table({"send": "periodic", "period": 0.1, "refresh": 0.5}, "x",
                        n_receivers=1, receiver_names={(1,): 0})
