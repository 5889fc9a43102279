"""The networked law against an independent scipy implementation of the same hybrid system
(tests/networked_reference.py), on three planar arms: a sampled and held x_d, an
event-triggered x_d with a static threshold, a constant delay, an explicit pattern of lost
messages, and event-triggered neighbour messages. Event times to 1e-9 s, joint angles to
1e-7 rad, the same messages."""

import tomllib

import numpy as np
import pytest
from networked_reference import Link, Reference

from armsync.scenario import load_scenario, run_scenario

# Event times: both sides locate the zero of the same event function, armsync by bisection
# to 1e-10 (+ 1e-10 relative) and scipy by brentq on DOP853's dense output.
EVENT_ATOL = 1e-9
# Joint angles: Dopri8 at rtol 1e-11 against DOP853 at 1e-12 over 2 s of a stable loop,
# restarted at every message: ~1e-9 rad seen; an event time off by 1e-10 s moves a held
# value by |x_d'| 1e-10 ~ 1e-9 m. Two decades of margin.
ANGLE_ATOL = 1e-7

ARM_A = (1.5, 1.2, 2.2, 1.8, 0.6, 0.5)
ARM_B = (1.35, 1.32, 1.98, 1.98, 0.57, 0.525)
Q0 = np.array([[-0.0905, 1.2416], [-0.0063, 1.2025], [0.0136, 1.5296]])
# a_ij for j -> i: 1 -> 2, 2 -> 3, 3 -> 1, 1 -> 3.
EDGES = [(1, 2), (2, 3), (3, 1), (1, 3)]
LAM, C, K = 5.0, 6.0, 40.0
T1 = 2.01


def scenario_text(leader: str, neighbours: str = 'send = "continuous"', extra: str = "",
                  dq0=None) -> str:
    edges = ", ".join(f"{{from = {a}, to = {b}}}" for a, b in EDGES)
    dq0 = np.zeros_like(Q0) if dq0 is None else np.asarray(dq0)
    agents = "\n".join(f'[[agents]]\nrobot = "{r}"\nq0 = {list(q)}\ndq0 = {list(dq)}\n'
                       for r, q, dq in zip(["a", "b", "a"], Q0.tolist(), dq0.tolist(),
                                           strict=True))
    return f"""
name = "networked check"
[robots.a]
link_lengths = [1.5, 1.2]
link_masses = [2.2, 1.8]
com_distances = [0.6, 0.5]
[robots.b]
link_lengths = [1.35, 1.32]
link_masses = [1.98, 1.98]
com_distances = [0.57, 0.525]
{agents}
[graph]
edges = [{edges}]
[desired]
x = ["1.7 + 0.2*sin(2*t)", "0.9 + 0.2*cos(3*t)"]
[control]
law = "networked"
rest = "on"
lambda = {LAM}
c = {C}
k = {K}
pinned = [1]
{extra}
[control.leader]
{leader}
[control.neighbours]
{neighbours}
[simulation]
t0 = 0.0
t1 = {T1}
"""


def reference(leader: Link, neighbours: Link = Link(), dq0=None, **options):
    adjacency = np.zeros((3, 3))
    for a, b in EDGES:
        adjacency[b - 1, a - 1] = 1.0
    ref = Reference([ARM_A, ARM_B, ARM_A], adjacency, k=np.array([K, 0, 0]),
                    pinned=np.array([1.0, 0, 0]), lam=LAM, c=C,
                    xd=lambda t: np.array([1.7 + 0.2 * np.sin(2 * t), 0.9 + 0.2 * np.cos(3 * t)]),
                    dxd=lambda t: np.array([0.4 * np.cos(2 * t), -0.6 * np.sin(3 * t)]),
                    leader=leader, neighbours=neighbours, **options)
    return ref.run(Q0, np.zeros_like(Q0) if dq0 is None else np.asarray(dq0), 0.0, T1)


def compare(text: str, leader: Link, neighbours: Link = Link(), event_atol=EVENT_ATOL,
            dq0=None, **options):
    result = run_scenario(load_scenario(tomllib.loads(text)))
    assert result.status.code == "ok", result.status.message
    q_end, messages = reference(leader, neighbours, dq0=dq0, **options)
    log = result.communication
    names = [c.name for c in log.channels]
    ours = sorted((names[c], s, a) for c, s, a in zip(
        log.messages["channel"], log.messages["sent"], log.messages["arrived"], strict=True))
    # Lost: NaN; still in flight at the end: inf.
    theirs = sorted((n, s, np.nan if a is None else np.inf if a > T1 else a)
                    for n, s, a in messages)
    assert [o[0] for o in ours] == [t[0] for t in theirs]
    np.testing.assert_allclose([o[1] for o in ours], [t[1] for t in theirs], rtol=0,
                               atol=event_atol)
    np.testing.assert_allclose([o[2] for o in ours], [t[2] for t in theirs], rtol=0,
                               atol=event_atol)
    np.testing.assert_allclose(result.q[-1], q_end, rtol=0, atol=ANGLE_ATOL)
    # A channel that sends messages counts them (plus message 0, at t0); a stream counts
    # 1000 a second.
    for k, name in enumerate(names):
        if log.streamed[k]:
            assert log.sent[k] == pytest.approx(1000 * T1, rel=1e-12) and log.streamed[k] == T1
        else:
            assert log.sent[k] == 1 + sum(1 for t in theirs if t[0] == name)
            assert log.lost[k] == sum(1 for t in theirs if t[0] == name and np.isnan(t[2]))
    assert log.complete
    return result, theirs


def test_sampled_and_held_desired_trajectory():
    result, messages = compare(scenario_text('send = "periodic"\nperiod = 0.05'),
                               Link("periodic", period=0.05))
    assert len(messages) == 3 * 40  # t = 0.05, ..., 2.0 to each of the 3 agents


def test_event_triggered_desired_trajectory_with_a_static_threshold():
    result, messages = compare(
        scenario_text('send = "event"\nthreshold = 0.02\nmin_interval = 0.01\n'
                      'predictor = "first-order"'),
        Link("event", "first-order", threshold=0.02, min_interval=0.01))
    assert 10 <= len(messages) / 3 <= 150


def test_a_constant_delay():
    compare(scenario_text('send = "periodic"\nperiod = 0.05\ndelay = 0.02\n'
                          'predictor = "first-order"'),
            Link("periodic", "first-order", period=0.05, delay=0.02))


def test_an_explicit_pattern_of_lost_messages():
    result, messages = compare(
        scenario_text('send = "periodic"\nperiod = 0.05\ndrop = [[2, 3], [1, 5], [2, 4]]'),
        Link("periodic", period=0.05, drop=[(2, 3), (1, 5), (2, 4)]))
    lost = [m for m in messages if np.isnan(m[2])]
    assert [(m[0], round(m[1], 9)) for m in sorted(lost)] == [
        ("leader->1", 0.25), ("leader->2", 0.15), ("leader->2", 0.2)]


def test_event_triggered_neighbour_messages():
    compare(scenario_text('send = "continuous"',
                          'send = "event"\nthreshold = 0.05\nrelative = 0.05\n'
                          'min_interval = 0.005'),
            Link(), Link("event", threshold=0.05, relative=0.05, min_interval=0.005))


SLOW_CROSSING_ATOL = 1e-8
# Moving at t0: message 0 of every neighbour channel is s_j(t0) with these speeds.
DQ0 = np.array([[0.0, 0.5], [0.3, -0.2], [-0.4, 0.1]])


def test_event_triggered_neighbour_messages_from_moving_arms():
    neighbours = 'send = "event"\nthreshold = 0.05\nmin_interval = 0.005'
    # Later crossings here are slow (the held error creeps over the threshold): the same
    # 1e-11 of state error moves them by up to 3.3e-9 s. A decade above EVENT_ATOL.
    compare(scenario_text('send = "continuous"', neighbours, dq0=DQ0), Link(),
            Link("event", threshold=0.05, min_interval=0.005), dq0=DQ0,
            event_atol=SLOW_CROSSING_ATOL)


def _two_arms(law: str, dq0_first) -> str:
    channels = ("" if law != "networked" else
                '[control.leader]\nsend = "continuous"\n'
                '[control.neighbours]\nsend = "event"\nthreshold = 0.3\n')
    return f"""
name = "message zero"
[robots.a]
link_lengths = [1.5, 1.2]
link_masses = [2.2, 1.8]
com_distances = [0.6, 0.5]
[[agents]]
robot = "a"
q0 = [-0.0905, 1.2416]
dq0 = {list(dq0_first)}
[[agents]]
robot = "a"
q0 = [0.0136, 1.5296]
[graph]
edges = [{{from = 1, to = 2}}]
[desired]
x = ["1.7 + 0.2*sin(2*t)", "0.9 + 0.2*cos(3*t)"]
[control]
law = "{law}"
lambda = {LAM}
c = {C}
k = {K}
pinned = [1]
{'rest = "on"' if law == "networked" else ""}
{channels}
[simulation]
t0 = 0.0
t1 = 0.1
"""


def test_message_zero_is_s_at_t0_with_the_initial_speeds():
    # Issue 27 item 3: message 0 was s_j(t0) with dq0 = 0, so agent 2's coupling at t0 was
    # off by c dq0(agent 1) and a message went out at the first min_interval (1 ms).
    dq0 = [0.0, 0.5]
    held = run_scenario(load_scenario(tomllib.loads(_two_arms("networked", dq0))))
    exact = run_scenario(load_scenario(tomllib.loads(_two_arms("continuous", dq0))))
    assert held.status.code == exact.status.code == "ok"
    # at t0 what agent 2 holds is the exact s_1: the same coupling as law (28)
    np.testing.assert_allclose(held.coupling[0], exact.coupling[0], rtol=0, atol=1e-12)
    sent = held.communication.messages["sent"]
    assert len(sent) and sent.min() > 0.01
