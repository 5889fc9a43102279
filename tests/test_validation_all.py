"""The scenario loader reports every problem at once (one ScenarioError, one line each,
``errors`` listing them), with "did you mean" for misspelt keys (issue 16)."""

from __future__ import annotations

import copy
import pickle

import pytest

from armsync.errors import RobotError, ScenarioError
from armsync.scenario import load_scenario
from armsync.validate import FAILED, Problems, no_unknown, unknown_keys


@pytest.fixture(scope="module")
def fig4_raw():
    return load_scenario("paper-fig4").raw


def errors_of(raw) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        load_scenario(raw)
    return info.value


def test_three_errors_in_three_sections_are_all_reported(fig4_raw):
    raw = copy.deepcopy(fig4_raw)
    raw["control"]["lamda"] = raw["control"].pop("lambda")
    raw["simulation"]["t1"] = -1.0
    raw["robots"]["arm_a"]["kind"] = "scara"
    error = errors_of(raw)
    message = str(error)
    lines = message.splitlines()
    assert lines[0] == "3 errors in scenario <dict>:"
    assert len(error.errors) == 3 and len(lines) == 4
    assert [line.strip() for line in lines[1:]] == error.errors
    starts = sorted(e.split(" ")[0].rstrip(":") for e in error.errors)
    assert starts == ["control.lamda", "robots.arm_a.kind", "simulation.t1"]
    assert "did you mean 'lambda'?" in message
    assert "'scara'" in message and "after t0" in message
    # the agents need the robots: skipped, not reported again
    assert not any(e.startswith("agents") for e in error.errors)


def test_a_single_error_reads_as_before(fig4_raw):
    raw = copy.deepcopy(fig4_raw)
    raw["simulation"]["t1"] = 0.0
    error = errors_of(raw)
    assert str(error) == "simulation.t1 = 0: expected a time after t0 = 0"
    assert error.errors == [str(error)]


def test_every_unknown_key_of_a_table_is_listed_with_suggestions(fig4_raw):
    raw = copy.deepcopy(fig4_raw)
    raw["control"]["lamda"] = 37.0
    raw["control"]["kk"] = 1.0
    raw["output"]["setle_time"] = 5.0
    raw["colour"] = "red"
    error = errors_of(raw)
    assert len(error.errors) == 4
    by_field = {e.split(":")[0]: e for e in error.errors}
    assert "did you mean 'lambda'?" in by_field["control.lamda"]
    assert "did you mean 'settle_time'?" in by_field["output.setle_time"]
    assert "did you mean" not in by_field["scenario.colour"]  # nothing is close to it
    assert "allowed: " in by_field["control.kk"]


def test_a_section_that_needs_a_failed_one_is_skipped(fig4_raw):
    raw = copy.deepcopy(fig4_raw)
    raw["graph"]["edges"][0]["from"] = 9  # the control needs the graph (pin_count)
    raw["control"]["lambda"] = -1.0
    raw["solver"] = {"rtol": -1.0}
    error = errors_of(raw)
    assert [e.split(" ")[0].split(":")[0] for e in error.errors] == \
        ["graph.edges[1]", "solver.rtol"]


def test_several_bad_robots_are_each_reported(fig4_raw):
    raw = copy.deepcopy(fig4_raw)
    raw["robots"]["arm_a"]["link_lengths"] = [-1.0, 1.2]
    raw["robots"]["arm_b"]["gravity"] = -9.81
    error = errors_of(raw)
    assert [e.split(" ")[0] for e in error.errors] == \
        ["robots.arm_a.link_lengths[1]", "robots.arm_b.gravity"]


def test_the_error_survives_pickling(fig4_raw):
    raw = copy.deepcopy(fig4_raw)
    raw["control"]["lamda"] = 1.0
    raw["output"]["setle_time"] = 1.0
    error = errors_of(raw)
    again = pickle.loads(pickle.dumps(error))
    assert again.errors == error.errors and str(again) == str(error)


def test_no_unknown_lists_every_key_in_the_callers_error_class():
    with pytest.raises(RobotError) as info:
        no_unknown({"mass": 1, "lenght": 2, "link_lengths": 1}, "robots.arm",
                   {"link_lengths", "link_masses", "length"}, error=RobotError)
    assert info.value.errors == unknown_keys({"mass": 1, "lenght": 2}, "robots.arm",
                                             {"link_lengths", "link_masses", "length"})
    assert str(info.value).startswith("2 errors:\n")
    assert "robots.arm.lenght: unknown field (did you mean 'length'?)" in str(info.value)
    with pytest.raises(ValueError, match="^x.b: unknown field; allowed: a$"):
        no_unknown({"a": 1, "b": 2}, "x", {"a"})


def test_problems_collects_what_checks_raise():
    problems = Problems()

    def bad():
        raise ScenarioError("x: bad", errors=["x: bad", "y: bad"])

    assert problems.attempt(bad) is FAILED
    assert problems.attempt(lambda: None) is None  # a check may return None
    problems.add(["z: bad"])
    with pytest.raises(ScenarioError) as info:
        problems.raise_if_any(error=ScenarioError, where="here")
    assert info.value.errors == ["x: bad", "y: bad", "z: bad"]
    assert str(info.value).splitlines()[0] == "3 errors in here:"
    Problems().raise_if_any(error=ScenarioError)  # nothing to report: no error


# --- issue 27 item 7: every problem of [control] and its subtables in one round ----------
def test_three_typos_in_control_and_its_leader_table_are_one_error(tmp_path):
    """Three typos, two in [control] and one in [control.leader], took three rounds: the
    common fields raised at their first problem and the law's subtables were checked only
    once [control] was clean. Now one error lists the three (and nothing else)."""
    from armsync.scenario.edit import export_toml

    text = export_toml(load_scenario("net-event"))
    for old, new in [("lambda = 80", "lamda = 80"), ('inverse = "exact"', 'inverse = "exakt"'),
                     ('[control.leader]\nsend = "event"', '[control.leader]\nsend = "evnt"')]:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path = tmp_path / "typos.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    error = info.value
    assert str(error).splitlines()[0] == f"3 errors in scenario {path}:"
    starts = [e.split(" ")[0].rstrip(":") for e in error.errors]
    assert starts == ["control.lamda", "control.inverse", "control.leader.send"], error.errors
    assert "did you mean 'lambda'?" in error.errors[0]  # and no "control.lambda: missing"


def test_every_subtable_of_control_is_checked_with_the_common_fields(fig4_raw):
    """A bad common field (k < 0) does not hide the law's own keys: both banks' tables and
    [control] rest are reported with it."""
    raw = copy.deepcopy(load_scenario("net-event").raw)
    raw["control"]["k"] = -1.0
    raw["control"]["rest"] = "sometimes"
    raw["control"]["leader"]["threshold"] = -1.0
    raw["control"]["neighbours"]["min_interval"] = "fast"
    error = errors_of(raw)
    starts = sorted(e.split(" ")[0].rstrip(":") for e in error.errors)
    assert starts == ["control.k", "control.leader.threshold", "control.neighbours.min_interval",
                      "control.rest"], error.errors


def test_the_observer_tables_are_reported_together():
    raw = copy.deepcopy(load_scenario("obs-event").raw)
    raw["control"]["observer"]["mu"] = -1.0
    raw["control"]["leader"] = {"send": "bogus"}
    raw["control"]["rate"] = 0
    error = errors_of(raw)
    starts = sorted(e.split(" ")[0].rstrip(":") for e in error.errors)
    assert starts == ["control.leader.send", "control.observer.mu", "control.rate"], error.errors


def test_lam_in_a_scenario_says_the_key_is_lambda(fig4_raw):
    """Issue 27 item 2: ``lam`` (the Python name) in [control] names the key, lambda."""
    raw = copy.deepcopy(fig4_raw)
    raw["control"]["lam"] = raw["control"].pop("lambda")
    error = errors_of(raw)
    assert error.errors == ["control.lam: unknown field (did you mean 'lambda'?): the "
                            "scenario's key is lambda, the paper's symbol; lam is only its "
                            "Python name (ControlSpec.lam), lambda being a Python keyword"]


def test_a_runs_metadata_says_lambda(fig4_raw):
    """result.nc's metadata (Result.metadata) names lambda as the TOML does."""
    from armsync.scenario.run import run_metadata

    metadata = run_metadata(load_scenario("paper-fig4"))
    assert metadata["lambda"] == 37 and "lam" not in metadata
