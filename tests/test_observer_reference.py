"""The observer law (`law = "observer"`) against an independent scipy implementation of the
same hybrid system (tests/observer_reference.py), on the issue's three-arm example: the
reference on its own against the closed form of the estimation error under streaming, then
armsync against it with an event-triggered leader and neighbours, periodic held neighbour
messages, event-triggered neighbours with a constant delay and explicit losses, and the
example as written (an exact "model" leader that sends only message 0). Event
times to 1e-9 s (times the amplification of a location error down a chain of sends),
joint angles and estimates C w_i to 1e-7 at every saved instant, the same messages on the
same channels, the same counts."""

import tomllib

import numpy as np
import pytest
from observer_reference import Bank, ObserverReference
from scipy.linalg import expm

ARM = (1.5, 1.2, 2.2, 1.8, 0.6, 0.5)
Q0 = np.array([[-0.0905, 1.2416], [-0.0063, 1.2025], [0.0136, 1.5296]])
EDGES = [(1, 2), (2, 3), (1, 3)]  # j -> i
S = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 2.0], [0.0, -2.0, 0.0]])
C = np.array([[1.7, 0.2, 0.0], [0.9, 0.0, 0.2]])
W0 = np.array([1.0, 0.0, 1.0])
LAM, K, MU = 5.0, 40.0, 4.0
LEADER_WEIGHT = np.array([1.0, 0.0, 0.0])  # pinned = [1]
# t1 = 2.0 is also a periodic send time of case (b): an event exactly at t1 is not
# processed, on both sides.
T1 = 2.0

# Event times: both sides locate the zero of the same event function, armsync by bisection
# to 1e-10 (+ 1e-10 relative) and scipy by brentq on DOP853's dense output (4 ulp): 1e-9 s
# for an event on its own. An event rule's send time depends on the time stamp of the
# sender's previous send (its prediction starts there), so a location error travels down
# the chain of sends and grows where the error |w_j - w^_j| rises slowly (late in a run, as
# the estimates settle: up to 2.7e-9 s seen at t = 1.16 s in case (a)). Each message is
# held to EVENT_ATOL times its amplification: how far it moves, per second of shift, when
# the reference processes every event LATE after its root (1 for an isolated event).
EVENT_ATOL = 1e-9
LATE = 1e-10
# Joint angles and the estimates w_i (C w_i): Dopri8 at rtol 1e-11 against DOP853 at 1e-12
# over 2 s of a stable loop, restarted at every message (4e-11 seen); an event time off by
# 1e-9 s moves a predicted payload by |w'| 1e-9 = 2e-9 and what the receiver integrates
# from it by less. Two decades of margin over that.
ANGLE_ATOL = 1e-7
ESTIMATE_ATOL = 1e-7


def adjacency():
    a = np.zeros((3, 3))
    for j, i in EDGES:
        a[i - 1, j - 1] = 1.0
    return a


def reference_model(leader: Bank, neighbours: Bank) -> ObserverReference:
    return ObserverReference([ARM] * 3, adjacency(), S=S, C=C, w0=W0, t0=0.0, mu=MU,
                             lam=LAM, k=K, leader_weight=LEADER_WEIGHT, leader=leader,
                             neighbours=neighbours)


def test_the_reference_follows_the_closed_form_error_under_streaming():
    # Streaming both banks: w~_i = w_i - w obeys W~' = W~ S^T - mu H W~ with
    # H = L + diag(b) (L the in-degree Laplacian), so
    # vec W~(t) = (expm(-mu H t) kron expm(S t)) vec W~(0), whatever the arms do.
    t1 = 1.0
    ref = reference_model(Bank(), Bank())
    q_end, w_end, messages = ref.run(Q0, np.zeros_like(Q0), t1)
    assert messages == []
    a = adjacency()
    h = np.diag(a.sum(axis=1)) - a + np.diag(LEADER_WEIGHT)
    error0 = ref.initial_estimates(Q0) - W0
    expected = (np.kron(expm(-MU * h * t1), expm(S * t1)) @ error0.ravel()).reshape(3, 3)
    assert np.abs(expected).max() > 1e-2  # not yet converged: the check has teeth
    np.testing.assert_allclose(w_end - expm(S * t1) @ W0, expected, rtol=0, atol=1e-12)
    # Position initialisation: C w_i(t0) is where the arm is (C has full row rank).
    x0 = ref.arms.kinematics(Q0)[0]
    np.testing.assert_allclose(ref.initial_estimates(Q0) @ C.T, x0, rtol=0, atol=1e-14)


def test_the_reference_model_leader_sends_nothing_after_message_zero():
    # predictor "model" on the leader is exact: its event rule never fires.
    ref = reference_model(Bank("event", "model", threshold=1e-3),
                          Bank("event", "model", threshold=0.02, min_interval=0.001))
    ref.run(Q0, np.zeros_like(Q0), 0.5)
    assert ref.channels["leader->1"].sent == 1
    assert ref.channels["1->2"].sent > 1


def scenario_text(leader: str, neighbours: str) -> str:
    agents = "\n".join(f'[[agents]]\nrobot = "a"\nq0 = {list(q)}\n' for q in Q0.tolist())
    edges = ", ".join(f"{{from = {a}, to = {b}}}" for a, b in EDGES)
    return f"""
name = "observer check"
[robots.a]
link_lengths = [1.5, 1.2]
link_masses = [2.2, 1.8]
com_distances = [0.6, 0.5]
{agents}
[graph]
edges = [{edges}]
[desired]
kind = "exosystem"
S = {S.tolist()}
C = {C.tolist()}
w0 = {W0.tolist()}
[control]
law = "observer"
lambda = {LAM}
c = 0
k = {K}
pinned = [1]
inverse = "exact"
[control.observer]
mu = {MU}
[control.leader]
{leader}
[control.neighbours]
{neighbours}
[simulation]
t0 = 0.0
t1 = {T1}
"""


def first_mismatch(ours, theirs, tolerance):
    """A readable description of the first message that differs (channel, number, both
    (sent, arrived)), or None; ``tolerance`` maps (channel, sent) to the allowed error [s]."""
    for name in sorted({m[0] for m in ours} | {m[0] for m in theirs}):
        a = [m[1:] for m in ours if m[0] == name]
        b = [m[1:] for m in theirs if m[0] == name]
        for n, (x, y) in enumerate(zip(a, b)):
            tol = tolerance[(name, y[0])]
            same_arrival = (np.isnan(x[1]) and np.isnan(y[1]) or x[1] == y[1] == np.inf
                            or abs(x[1] - y[1]) <= tol)
            if abs(x[0] - y[0]) > tol or not same_arrival:
                return (f"{name} message {n + 1}: armsync (sent, arrived) {x}, reference {y}, "
                        f"tolerance {tol:.3g} s")
        if len(a) != len(b):
            return f"{name}: armsync {len(a)} messages, reference {len(b)}"
    return None


def amplification(leader: Bank, neighbours: Bank, messages):
    """{(channel, sent): how far the reference moves that send, per second of LATE, when
    every event is processed LATE after its root (at least 1)}."""
    shifted = reference_model(leader, neighbours).run(Q0, np.zeros_like(Q0), T1, late=LATE)[2]
    exact, shifted = sorted(messages), sorted(shifted)
    assert [m[0] for m in exact] == [m[0] for m in shifted]
    return {(a[0], a[1]): max(1.0, abs(b[1] - a[1]) / LATE) for a, b in zip(exact, shifted)}


def compare(leader_toml: str, neighbours_toml: str, leader: Bank, neighbours: Bank):
    """armsync's run of the example with these banks against the reference: the same
    channels, messages (send and arrival times to EVENT_ATOL times their amplification),
    counts, final joint angles and final C w_i. Returns (result, reference, its messages
    with NaN for a lost one and inf for one in flight at t1, the amplifications)."""
    from armsync.scenario import load_scenario, run_scenario

    result = run_scenario(load_scenario(tomllib.loads(scenario_text(leader_toml,
                                                                    neighbours_toml))))
    assert result.status.code == "ok", result.status.message
    ref = reference_model(leader, neighbours)
    q_end, w_end, messages = ref.run(Q0, np.zeros_like(Q0), T1, save_at=result.t)
    gain = amplification(leader, neighbours, messages)
    tolerance = {key: EVENT_ATOL * g for key, g in gain.items()}
    log = result.communication
    names = [c.name for c in log.channels]
    assert sorted(names) == sorted(ref.channels)
    ours = sorted((names[c], s, a) for c, s, a in zip(
        log.messages["channel"], log.messages["sent"], log.messages["arrived"], strict=True))
    # Lost: NaN; still in flight at the end: inf.
    theirs = sorted((n, s, np.nan if a is None else np.inf if a > T1 else a)
                    for n, s, a in messages)
    assert log.complete
    mismatch = first_mismatch(ours, theirs, tolerance)
    assert mismatch is None, mismatch
    for k, name in enumerate(names):
        assert not log.streamed[k]
        # Message 0 at t0 counts.
        assert log.sent[k] == 1 + sum(1 for t in theirs if t[0] == name), name
        assert log.lost[k] == sum(1 for t in theirs if t[0] == name and np.isnan(t[2])), name
        assert ref.channels[name].sent == log.sent[k] and ref.channels[name].lost == log.lost[k]
    np.testing.assert_allclose(result.q[-1], q_end, rtol=0, atol=ANGLE_ATOL)
    # The estimates as the run saves them, C w_i (Result.reference), at every saved
    # instant: (C, S) is observable, so C w_i over time pins down all of w_i.
    assert result.t[-1] == T1 and set(ref.saved) == {float(t) for t in result.t}
    np.testing.assert_allclose(result.reference[-1], w_end @ C.T, rtol=0,
                               atol=ESTIMATE_ATOL)
    saved_q = np.stack([ref.saved[float(t)][0] for t in result.t])
    saved_estimates = np.stack([ref.saved[float(t)][1] @ C.T for t in result.t])
    np.testing.assert_allclose(result.q, saved_q, rtol=0, atol=ANGLE_ATOL)
    np.testing.assert_allclose(result.reference, saved_estimates, rtol=0, atol=ESTIMATE_ATOL)
    return result, ref, theirs, gain


def count(messages, name):
    return sum(1 for m in messages if m[0] == name)


def test_event_triggered_leader_and_neighbours_with_model_prediction():
    # A first-order predictor on w, so the leader's event rule fires (with "model" it is
    # exact); neighbours predict w_j with the exosystem.
    result, ref, messages, gain = compare(
        'send = "event"\npredictor = "first-order"\nthreshold = 1e-3',
        'send = "event"\npredictor = "model"\nthreshold = 0.02\nmin_interval = 0.001',
        Bank("event", "first-order", threshold=1e-3, min_interval=1e-3),
        Bank("event", "model", threshold=0.02, min_interval=1e-3))
    # |w - (w + S w tau)| = 2 tau^2 + O(tau^4) here: one send every ~22.4 ms.
    assert 80 <= count(messages, "leader->1") <= 95
    assert count(messages, "1->2") > 10 and count(messages, "2->3") > 10


# In `slow` (about 13 s each on 2 cores, to keep the default run under 10 minutes): the
# default run keeps the observer's event-triggered case and the example as written; the
# channels' periodic rule, delays and losses are also checked against scipy in the default
# run under law = "networked" (test_networked.py, networked_reference.py).
@pytest.mark.slow
def test_periodic_neighbours_with_held_estimates():
    result, ref, messages, gain = compare(
        'send = "event"\npredictor = "first-order"\nthreshold = 1e-3',
        'send = "periodic"\npredictor = "hold"\nperiod = 0.05',
        Bank("event", "first-order", threshold=1e-3, min_interval=1e-3),
        Bank("periodic", "hold", period=0.05))
    # t = 0.05, ..., 1.95 (the one at t1 = 2.0 is not processed) on each of the 3 edges.
    assert all(count(messages, name) == 39 for name in ("1->2", "1->3", "2->3"))


# In `slow` (about 13 s each on 2 cores, to keep the default run under 10 minutes): the
# default run keeps the observer's event-triggered case and the example as written; the
# channels' periodic rule, delays and losses are also checked against scipy in the default
# run under law = "networked" (test_networked.py, networked_reference.py).
@pytest.mark.slow
def test_event_neighbours_with_a_delay_and_explicit_losses():
    # 5 ms delay under a 10 ms minimum interval (one message in flight per channel); agent
    # 1's first message to 3 and second to 2 lost, and the leader's third.
    result, ref, messages, gain = compare(
        'send = "event"\npredictor = "first-order"\nthreshold = 1e-3\nmin_interval = 0.01\n'
        'drop = [[1, 3]]',
        'send = "event"\npredictor = "model"\nthreshold = 0.02\nmin_interval = 0.01\n'
        'delay = 0.005\ndrop = [[1, 3, 1], [1, 2, 2]]',
        Bank("event", "first-order", threshold=1e-3, min_interval=0.01, drop=[(1, 3)]),
        Bank("event", "model", threshold=0.02, min_interval=0.01, delay=0.005,
             drop=[(1, 3, 1), (1, 2, 2)]))
    lost = sorted((m[0], round(m[1], 9)) for m in messages if np.isnan(m[2]))
    assert [name for name, _ in lost] == ["1->2", "1->3", "leader->1"]
    delayed = [m for m in messages if m[0] != "leader->1" and not np.isnan(m[2])]
    assert all(m[2] == np.inf or abs(m[2] - m[1] - 0.005) < 1e-12 for m in delayed)
    assert ref.channels["1->2"].lost == 1 and ref.channels["leader->1"].lost == 1


def test_the_example_as_written_model_leader_sends_only_message_zero():
    # The example: the leader's "model" predictor is exact, so its event rule
    # never fires after message 0; the neighbours' event rule does.
    result, ref, messages, gain = compare(
        'send = "event"\npredictor = "model"\nthreshold = 1e-3',
        'send = "event"\npredictor = "model"\nthreshold = 0.02\nmin_interval = 0.001',
        Bank("event", "model", threshold=1e-3, min_interval=1e-3),
        Bank("event", "model", threshold=0.02, min_interval=1e-3))
    assert count(messages, "leader->1") == 0 and ref.channels["leader->1"].sent == 1
    assert count(messages, "1->2") > 10
