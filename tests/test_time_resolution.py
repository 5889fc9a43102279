"""Time values below what the horizon's float64 times resolve, and values implying more
instants than a run can take, are refused before anything is compiled (issue 30); the
observer gain is bounded by the same resolution; the link messages name the key written and
state a drop entry's shape (docs/communication.md, docs/observer.md)."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from armsync.communication.links import TIME_TOL, Link
from armsync.control.impulses import Impulses
from armsync.control.sampling import Sampler
from armsync.errors import ScenarioError
from armsync.scenario import load_scenario
from armsync.scenario.edit import export_toml
from armsync.validate import MAX_INSTANTS, TIME_SPACINGS, time_resolution, time_value

HORIZON = (0.0, 10.0)
LEADER = {(1,): 0, (2,): 1}        # two agents with a leader channel
EDGES = {(1, 2): 0, (2, 3): 1}     # two edges 1 -> 2, 2 -> 3


def variant(name: str, old: str, new: str):
    """Built-in ``name`` with ``old`` replaced by ``new`` in its exported TOML, loaded."""
    text = export_toml(load_scenario(name))
    assert old in text, old
    return load_scenario(tomllib.loads(text.replace(old, new, 1)))


def leader_link(table, t_span=HORIZON, field="control.leader"):
    return Link.from_table(table, field, n_receivers=len(LEADER), receiver_names=LEADER,
                           t_span=t_span, derivative_bound=lambda k: 1.0)


def neighbour_link(table, t_span=HORIZON):
    return Link.from_table(table, "control.neighbours", n_receivers=len(EDGES),
                           receiver_names=EDGES, t_span=t_span)


# -- the shared check ----------------------------------------------------------------------

def test_the_resolution_is_the_event_tolerance_or_2_20_spacings_of_the_largest_time():
    assert time_resolution(HORIZON, TIME_TOL) == TIME_SPACINGS * np.spacing(10.0)
    assert time_resolution(HORIZON, TIME_TOL) == pytest.approx(1.86e-9, rel=1e-2)
    assert time_resolution((0.0, 1.0), TIME_TOL) == TIME_TOL
    assert time_resolution((-1e6, 0.0), TIME_TOL) == TIME_SPACINGS * np.spacing(1e6)
    assert time_resolution(None, TIME_TOL) == TIME_TOL


def test_time_value_refuses_below_the_resolution_and_accepts_it():
    least = time_resolution(HORIZON, TIME_TOL)
    assert time_value(least, "x", t_span=HORIZON, floor=TIME_TOL) == least
    with pytest.raises(ValueError, match=r"^x = 1e-12 s: shorter than 1\.86e-09 s, .*"
                                         r"expected >= 1\.86e-09 s$"):
        time_value(1e-12, "x", t_span=HORIZON, floor=TIME_TOL)
    assert time_value(0.0, "x", t_span=HORIZON, floor=TIME_TOL, zero=True) == 0.0
    with pytest.raises(ValueError, match=r"expected 0 or >= "):
        time_value(1e-300, "x", t_span=HORIZON, floor=TIME_TOL, zero=True)
    with pytest.raises(ValueError, match=r"x = 0\.0: expected a number > 0"):
        time_value(0.0, "x", t_span=HORIZON, floor=TIME_TOL)


def test_time_value_bounds_the_instants_it_implies():
    at_limit = (HORIZON[1] - HORIZON[0]) / MAX_INSTANTS
    assert time_value(at_limit, "x", t_span=HORIZON, floor=TIME_TOL, instants="ticks") \
        == at_limit
    with pytest.raises(ValueError, match=r"^x = 1e-08 s: 1,000,000,000 ticks on the horizon "
                                         r"\[0, 10\] s; expected at most 10,000,000; do less$"):
        time_value(1e-8, "x", t_span=HORIZON, floor=TIME_TOL, instants="ticks",
                   hint="do less")


# -- the links -----------------------------------------------------------------------------

def test_a_leader_period_of_1e_300_is_refused_naming_the_field_and_the_resolution():
    with pytest.raises(ScenarioError) as info:
        variant("net-periodic", "period = 0.02", "period = 1e-300")
    message = str(info.value)
    assert message.startswith("control.leader.period = 1e-300 s: shorter than 1.86e-09 s"), \
        message
    assert "1,048,576 float64 spacings at |t| = 10 s" in message


def test_a_period_implying_too_many_sends_is_refused_with_the_count_and_the_limit():
    with pytest.raises(ScenarioError, match=r"control\.leader\.period = 1e-08 s: "
                                            r"1,000,000,000 sends on the horizon \[0, 10\] s; "
                                            r"expected at most 10,000,000; use a longer "
                                            r"period or a shorter horizon"):
        variant("net-periodic", "period = 0.02", "period = 1e-8")


@pytest.mark.parametrize("table, key", [
    ({"send": "periodic", "period": 0.01, "offset": 1e-12}, "offset"),
    ({"send": "event", "threshold": 0.1, "min_interval": 1e-12}, "min_interval"),
    ({"send": "self", "threshold": 0.1, "min_interval": 1e-12}, "min_interval"),
    ({"send": "random", "min_interval": 1e-12, "max_interval": 0.1}, "min_interval"),
    ({"send": "event", "threshold": 0.1, "delay": 1e-12}, "delay"),
    ({"send": "event", "threshold": 0.1, "delay_max": 1e-12}, "delay_max"),
    ({"send": "event", "threshold": 0.1, "refresh": 1e-12}, "refresh"),
    ({"send": "event", "threshold": 0.1, "threshold_initial": 1.0, "threshold_time": 1e-12},
     "threshold_time"),
], ids=lambda v: v if isinstance(v, str) else v["send"])
def test_every_time_field_of_a_link_is_refused_below_the_resolution(table, key):
    with pytest.raises(ScenarioError, match=rf"^control\.leader\.{key} = 1e-12 s: shorter "
                                            r"than 1\.86e-09 s"):
        leader_link(table)


def test_a_default_below_the_resolution_is_refused_and_named_as_the_default():
    far = (1e9, 1e9 + 10.0)  # spacing 1.2e-7 s: 2**20 of them are 0.125 s
    with pytest.raises(ScenarioError, match=r"^control\.leader\.min_interval \(default\) = "
                                            r"0\.001 s: shorter than 0\.125 s"):
        leader_link({"send": "event", "threshold": 0.1}, t_span=far)


@pytest.mark.parametrize("table, key, count", [
    ({"send": "random", "min_interval": 1e-3, "max_interval": 3e-3}, "max_interval",
     "50,000,000 sends on average"),
    ({"send": "event", "threshold": 0.1, "refresh": 1e-3}, "refresh",
     "100,000,000 refresh sends at least"),
])
def test_random_intervals_and_refreshes_are_counted(table, key, count):
    with pytest.raises(ScenarioError, match=rf"^control\.leader\.{key} = 0\.00\d s: {count}"):
        leader_link(table, t_span=(0.0, 1e5))
    leader_link(table, t_span=(0.0, 1e3))  # 5e5 and 1e6: fine


def test_the_event_rules_min_interval_is_not_counted():
    # threshold 0 would send every min_interval: 1e8 bound the count only from above.
    leader_link({"send": "event", "threshold": 0.1, "min_interval": 1e-3}, t_span=(0.0, 1e5))


def test_delay_messages_name_delay_max_when_that_is_the_key_written():
    table = {"send": "event", "threshold": 0.1, "min_interval": 0.01}
    with pytest.raises(ScenarioError, match=r"^control\.leader\.delay_max = 0\.02 s: longer "
                                            r"than the least time between messages"):
        leader_link({**table, "delay_max": 0.02})
    with pytest.raises(ScenarioError, match=r"^control\.leader\.delay = 0\.02 s: longer"):
        leader_link({**table, "delay": 0.02})
    with pytest.raises(ScenarioError, match=r"^control\.leader\.delay_max = 15 s: not shorter "
                                            r"than the horizon"):
        leader_link({"send": "periodic", "period": 20.0, "delay_max": 15.0})


LEADER_SHAPE = r"\[agent, message number\]"
EDGE_SHAPE = r"\[sender, receiver, message number\]"


@pytest.mark.parametrize("bank, drop, middle, tail", [
    ("leader", 5, r" = 5: expected a list of entries, each ", ""),
    ("neighbours", 5, r" = 5: expected a list of entries, each ", ""),
    ("leader", [[1, 2, 3]], r"\[1\] = \[1, 2, 3\]: expected 2 integers ", ""),
    ("neighbours", [[1, 2]], r"\[1\] = \[1, 2\]: expected 3 integers ", ""),
    ("leader", [[9, 1]], r"\[1\] = \[9, 1\]: no channel leader->9; expected ",
     r".*agents with a leader channel: 1, 2$"),
    ("neighbours", [[2, 1, 1]], r"\[1\] = \[2, 1, 1\]: no channel 2->1; expected ",
     r".*edges: 1->2, 2->3$"),
    ("leader", [[1, 0]], r"\[1\] = \[1, 0\]: message numbers start at 1 .*expected ", ""),
    ("neighbours", [[1, 2, 0]], r"\[1\] = \[1, 2, 0\]: message numbers start at 1 .*expected ",
     ""),
], ids=["leader-not-a-list", "neighbours-not-a-list", "leader-three", "neighbours-two",
        "leader-no-channel", "neighbours-no-channel", "leader-message-0",
        "neighbours-message-0"])
def test_every_drop_message_states_the_shape_of_an_entry_of_its_bank(bank, drop, middle, tail):
    build = leader_link if bank == "leader" else neighbour_link
    shape = LEADER_SHAPE if bank == "leader" else EDGE_SHAPE
    with pytest.raises(ScenarioError, match=rf"^control\.{bank}\.drop{middle}{shape}{tail}"):
        build({"send": "periodic", "period": 0.1, "drop": drop})


def test_a_drop_entry_of_the_right_shape_is_kept():
    assert neighbour_link({"send": "periodic", "period": 0.1,
                           "drop": [[2, 3, 4]]}).drop.tolist() == [[1, 4]]


# -- the controller's clocks ---------------------------------------------------------------

@pytest.mark.parametrize("build, what", [(Sampler.from_table, "control samples"),
                                         (Impulses.from_table, "impulses")])
def test_sampling_and_impulse_periods_are_refused_below_the_resolution_and_counted(build, what):
    with pytest.raises(ScenarioError, match=r"^c\.period = 1e-12 s: shorter than 1e-09 s"):
        build({"period": 1e-12}, "c")  # no horizon: the event tolerance alone
    with pytest.raises(ScenarioError, match=r"^c\.period = 1e-12 s: shorter than 1\.86e-09"):
        build({"period": 1e-12}, "c", t_span=HORIZON)
    with pytest.raises(ScenarioError, match=rf"^c\.period = 1e-08 s: 1,000,000,000 {what}"):
        build({"period": 1e-8}, "c", t_span=HORIZON)
    build({"period": 1e-6}, "c", t_span=HORIZON)


def test_a_sampling_period_of_1e_12_is_refused_by_the_scenario_loader():
    with pytest.raises(ScenarioError, match=r"control\.sampling\.period = 1e-12 s: shorter "):
        variant("net-lossy", "period = 0.001", "period = 1e-12")


def test_at_the_resolution_the_sampling_clock_keeps_time():
    """The cause of issue 30: a sample's successor is due at its scheduled instant plus the
    period, and a period shorter than the error of a located instant puts it at or before
    the instant just processed, where no crossing is ever seen again (1e-12 s: one sample
    in 1e-6 s, status ok). At 2e-9 s, above the resolution of [0, 1e-6] s (1e-9 s), every
    sample is taken: k = 1..499 (the one at t1 is not processed)."""
    from armsync.scenario import run_scenario

    text = export_toml(load_scenario("net-continuous"))
    for old, new in (("[simulation]", "[control.sampling]\nperiod = 2e-9\n\n[simulation]"),
                     ("t1 = 10.0", "t1 = 1e-6"), ("save_dt = 0.005", "save_dt = 1e-7"),
                     ("settle_time = 2.0", "settle_time = 0.0")):
        assert old in text
        text = text.replace(old, new)
    result = run_scenario(load_scenario(tomllib.loads(text)))
    assert result.status.ok
    assert result.stats["num_law_events"] == 499


# -- the observer's gain -------------------------------------------------------------------

def test_an_observer_gain_beyond_what_the_horizon_resolves_is_refused_naming_mu():
    # obs-event: H = L + diag(b) on Fig. 2 with leader channels to 1-5, max|eig(H)| = 4;
    # [0, 10] s holds at most 1e7 time constants: mu <= 1e7 / (10 x 4) = 2.5e5.
    with pytest.raises(ScenarioError) as info:
        variant("obs-event", "mu = 8.0", "mu = 1e308")
    message = str(info.value)
    assert message.startswith("control.observer.mu = 1e+308: the observer's fastest mode has "
                              "the time constant 1 / (mu max|eig(H)|) = 2.5e-309 s"), message
    assert "max|eig(H)| = 4" in message and "expected mu <= 2.5e+05 1/s" in message
    with pytest.raises(ScenarioError, match=r"control\.observer\.mu = 260000\.0: .*"
                                            r"expected mu <= 2\.5e\+05"):
        variant("obs-event", "mu = 8.0", "mu = 2.6e5")
    variant("obs-event", "mu = 8.0", "mu = 2.4e5")
