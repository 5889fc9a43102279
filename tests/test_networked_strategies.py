"""The networked law's limiting cases and guarantees: the lossless continuous strategy is
law (28), the paper's strategy is law (9), an exact internal model needs one message, the
same seed gives the same run, and a zero threshold does not chatter."""

import tomllib

import numpy as np
import pytest
from test_networked import scenario_text

from armsync.desired import paper_trajectory
from armsync.errors import ExpressionError
from armsync.exosystem import fit_sinusoids, sinusoids, toml_table
from armsync.scenario import load_scenario, run_scenario

# The same right-hand side computed through the channels' bypass: the solver takes the
# same steps, so only summation order differs, a few ulp a step (1.9e-10 rad seen on the
# paper's fig5 run, which approaches a singular configuration).
SAME_LAW_ATOL = 1e-9
STREAMS = 'send = "continuous"'
# Work [0, 0.6] of every 1 s, for law (9) on the small network.
SCHEDULE = '[schedule]\nkind = "periodic"\nperiod = 1.0\nwork = [[0.0, 0.6]]\n'


def plain(text: str, law: str, schedule: str = "") -> str:
    """The networked scenario of tests/test_networked.py as law (9) or (28): no channel
    tables, no rest key."""
    head, tail = text.split("[control.leader]")
    tail = tail[tail.index("[simulation]"):]
    head = head.replace('law = "networked"', f'law = "{law}"')
    for rest in ('rest = "on"\n', 'rest = "off"\n'):
        head = head.replace(rest, "")
    return with_schedule(head + tail, schedule)


def with_schedule(text: str, schedule: str) -> str:
    return text.replace("[simulation]", schedule + "[simulation]")


def run(text: str):
    return run_scenario(load_scenario(tomllib.loads(text)))


def test_the_continuous_lossless_strategy_is_law_28():
    text = scenario_text(STREAMS, STREAMS)
    law28, streams = run(plain(text, "continuous")), run(text)
    assert streams.status.ok and law28.status.ok
    np.testing.assert_allclose(streams.q, law28.q, rtol=0, atol=SAME_LAW_ATOL)
    log = streams.communication
    np.testing.assert_allclose(log.traffic, 1.0)  # the reference stream, on every channel
    np.testing.assert_allclose(law28.communication.sent, log.sent, rtol=1e-12)


def test_the_papers_strategy_is_law_9():
    text = scenario_text('send = "schedule"', 'send = "schedule"').replace(
        'rest = "on"', 'rest = "off"')
    law9, paper = run(plain(text, "intermittent", SCHEDULE)), run(with_schedule(text, SCHEDULE))
    assert paper.status.code == law9.status.code == "ok"
    np.testing.assert_allclose(paper.q, law9.q, rtol=0, atol=SAME_LAW_ATOL)
    # It streams in work time only: 0.6 + 0.6 + 0.01 s of the 2.01 s, on every channel.
    np.testing.assert_allclose(paper.communication.traffic, 1.21 / 2.01, rtol=1e-9)
    np.testing.assert_allclose(paper.communication.sent, law9.communication.sent, rtol=1e-12)


def test_an_exact_internal_model_needs_no_message_after_the_first():
    """predictor = "model" with the leader's own exosystem: the receivers' prediction is
    x_d itself, so an event trigger never fires and the run is law (28)'s. The exosystem
    is written by the sum-of-sinusoids tool from the expressions."""
    from armsync.desired import Trajectory

    xd = Trajectory.from_expressions(["1.7 + 0.2*sin(2*t)", "0.9 + 0.2*cos(3*t)"])
    offsets, amplitudes, phases = fit_sinusoids(xd, [2.0, 3.0])
    table = toml_table(sinusoids([2.0, 3.0], amplitudes, phases, offsets))
    text = scenario_text('send = "event"\nthreshold = 1e-6\npredictor = "model"', STREAMS)
    text = text.replace('[desired]\nx = ["1.7 + 0.2*sin(2*t)", "0.9 + 0.2*cos(3*t)"]\n',
                        table)
    law28, result = run(plain(text, "continuous")), run(text)
    assert result.status.ok and law28.status.ok
    log = result.communication
    lead = log.of_kind("leader")
    np.testing.assert_array_equal(log.sent[lead], 1.0)  # message 0 only
    # Against law (28) on the same exosystem: the receivers' w is integrated by the solver
    # (relative error ~1e-11), x_d by expm.
    np.testing.assert_allclose(result.q, law28.q, rtol=0, atol=1e-8)


def test_the_sum_of_sinusoids_tool_refuses_what_is_not_one():
    from armsync.desired import Trajectory
    with pytest.raises(ExpressionError, match="not a sum of sinusoids"):
        fit_sinusoids(Trajectory.from_expressions(["t**2", "cos(t)"]), [1.0])
    offsets, amplitudes, phases = fit_sinusoids(paper_trajectory(), [3.0, 2.0])
    np.testing.assert_allclose(amplitudes, [[2.0, 0.0], [0.0, 1.0]], atol=1e-12)
    np.testing.assert_allclose(phases[0, 0], 1.0, atol=1e-12)


def lossy(seed: int) -> str:
    return scenario_text(f'send = "periodic"\nperiod = 0.02\nloss = 0.3\nseed = {seed}\n'
                         'predictor = "first-order"')


def test_the_same_seed_gives_the_same_run_and_another_seed_another():
    first = run_scenario(load_scenario(tomllib.loads(lossy(7))))
    again = run_scenario(load_scenario(tomllib.loads(lossy(7))))
    other = run_scenario(load_scenario(tomllib.loads(lossy(8))))
    np.testing.assert_array_equal(first.q, again.q)
    np.testing.assert_array_equal(first.communication.messages["arrived"],
                                  again.communication.messages["arrived"])
    assert not np.array_equal(first.communication.lost, other.communication.lost)
    lead = first.communication.of_kind("leader")
    sent = first.communication.sent[lead] - 1  # messages that could be lost
    lost = first.communication.lost[lead]
    # Bernoulli(0.3) on 100 messages per channel: within 4 standard deviations.
    assert np.all(np.abs(lost - 0.3 * sent) <= 4 * np.sqrt(sent * 0.3 * 0.7))
    assert np.all(first.communication.delivered[lead] + lost == sent + 1)


def test_a_zero_threshold_is_held_to_the_minimum_interval():
    text = scenario_text('send = "event"\nthreshold = 0.0\nmin_interval = 0.01')
    result = run_scenario(load_scenario(tomllib.loads(text)))
    assert result.status.ok
    summary = result.communication.summary()["leader"]
    # Every message after the first waits exactly min_interval: the Zeno guard is what
    # sets the rate (100 a second), and the log says so.
    assert summary["at_min_interval"] == summary["sent"] - 3
    # Message 0 and one at 0.01, ..., 2.00 s (none at t1 = 2.01 s).
    assert summary["traffic_mean"] == pytest.approx((1 + 200) / 2010, abs=1e-12)


def test_a_batch_varies_a_threshold_and_keeps_each_runs_messages():
    """Two thresholds in one vmapped batch: each member equals its single run, messages
    and all (the error-traffic front of S3 is made this way)."""
    from armsync.engine import Variation, simulate_batch
    from armsync.scenario import build_control, build_network

    text = scenario_text('send = "event"\nthreshold = 0.02\nmin_interval = 0.01\n'
                         'predictor = "first-order"')
    singles = [run_scenario(load_scenario(tomllib.loads(text.replace("0.02", str(th)))))
               for th in (0.02, 0.005)]
    scenario = load_scenario(tomllib.loads(text))
    batch = simulate_batch(build_network(scenario), build_control(scenario),
                           scenario.schedule, scenario.desired, scenario.t_span,
                           Variation(law={"leader.link.threshold": np.array([0.02, 0.005])}),
                           q0=scenario.q0, dq0=scenario.dq0, solver=scenario.solver)
    for r, single in enumerate(singles):
        assert batch.status[r].ok
        np.testing.assert_allclose(batch.q[r, -1], single.q[-1], rtol=0, atol=1e-9)
        np.testing.assert_array_equal(batch.communication[r].sent, single.communication.sent)
        np.testing.assert_allclose(batch.communication[r].messages["sent"],
                                   single.communication.messages["sent"], rtol=0,
                                   atol=1e-9)  # the bisection's tolerance (2e-10 s seen)
    assert batch.communication[1].sent[0] > batch.communication[0].sent[0]


def test_the_guaranteed_minimum_inter_event_time_holds():
    """Taylor's bound for the event rule: no two leader messages closer than
    sqrt(2 a / D_2) for a first-order predictor; the run reports it beside the measured
    least gap, which it must not exceed (and here nearly meets: the bound is tight)."""
    text = scenario_text('send = "event"\nthreshold = 0.002\nmin_interval = 0.001\n'
                         'predictor = "first-order"')
    leader = run_scenario(load_scenario(tomllib.loads(text))).communication.summary()["leader"]
    bound = leader["guarantees"]["min_interval_guaranteed"]
    assert bound > 0.001  # the Taylor part, not the dwell, sets it
    assert leader["least_gap_s"] >= bound - 1e-9
    assert leader["least_gap_s"] <= 1.01 * bound


def test_a_send_due_at_t1_is_not_sent_and_the_run_ends_at_t1():
    """Samples every 0.05 s over [0, 2]: the one due at t1 = 2.0 changes nothing integrated,
    so it is not sent, and the run still ends at t1 with its last saved instant there
    (batch members alike: the next test)."""
    text = scenario_text('send = "periodic"\nperiod = 0.05').replace("t1 = 2.01", "t1 = 2.0")
    scenario = load_scenario(tomllib.loads(text))
    single = run_scenario(scenario)
    assert single.status.ok and single.t[-1] == 2.0
    np.testing.assert_array_equal(single.communication.sent[:3], 40)  # 0, 0.05, ..., 1.95


@pytest.mark.slow
def test_a_batch_member_with_a_send_due_at_t1_ends_at_t1():
    from armsync.engine import Variation, simulate_batch
    from armsync.scenario import build_control, build_network

    text = scenario_text('send = "periodic"\nperiod = 0.05').replace("t1 = 2.01", "t1 = 2.0")
    scenario = load_scenario(tomllib.loads(text))
    batch = simulate_batch(build_network(scenario), build_control(scenario),
                           scenario.schedule, scenario.desired, scenario.t_span,
                           Variation(q0=np.stack([scenario.q0, scenario.q0])),
                           q0=scenario.q0, dq0=scenario.dq0, solver=scenario.solver,
                           save="metrics")
    assert np.all(batch.t_end == 2.0) and not np.isnan(batch.error).any()


def test_the_dynamic_rule_counts_its_sends_held_back_by_the_minimum_interval():
    """Issue 27 item 5: at_min_interval counts, per receiving channel, each logged send
    exactly min_interval after that channel's previous one (message 0 at t0 the first),
    for every rule that min_interval holds back: the dynamic rule's too (it was 0). With
    threshold 0 every send after message 0 waits out min_interval."""
    text = scenario_text('send = "dynamic"\nthreshold = 0.0\nbeta = 1.0\ntheta = 1.0\n'
                         'min_interval = 0.01')
    result = run_scenario(load_scenario(tomllib.loads(text)))
    assert result.status.ok
    log = result.communication
    summary = log.summary()["leader"]
    # each of the 3 leader channels: message 0 (counted in sent, not in the log) and 200
    # sends held back, at 0.01, ..., 2.00 s
    assert summary["channels"] == 3 and summary["sent"] == 3 * 201
    assert summary["at_min_interval"] == 3 * 200
    assert log.at_min_interval()[log.of_kind("leader")].tolist() == [200.0] * 3
