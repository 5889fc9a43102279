"""compute_metrics and json_ready on hand-built results whose metrics are known by hand."""

import json
import math

import numpy as np
import pytest

from armsync.io import json_ready, json_text
from armsync.metrics import compute_metrics
from armsync.result import Result, Status

# The hand values below are sums of a few decimals; float64 reproduces them to ~1e-16
# relative, so 1e-12 only allows for the order of summation.
HAND_RTOL = 1e-12

T = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5])
WORK = np.array([True, True, False, True, False, True])
# Tracking error norms per agent (columns) at the instants T.
ERR = np.array([
    [0.50, 0.80],
    [0.40, 0.10],
    [0.30, 0.60],
    [0.20, 0.05],
    [0.10, 0.30],
    [0.05, 0.15],
])
EFFORT = np.array([[0.0, 0.0], [2.0, 5.0], [5.0, 11.0], [8.0, 20.0], [10.0, 26.0], [12.0, 30.0]])
MANIP = np.array([
    [1.0, 1.2],
    [0.9, 1.1],
    [0.7, 0.9],
    [0.8, 0.2],
    [0.9, 0.5],
    [1.0, 0.6],
])
# Not the fraction of saved instants in work time (4/6): the metric must take the schedule's.
WORK_FRACTION = 0.62


def make_result(t=T, err=ERR, *, work=WORK, effort=EFFORT, manip=MANIP, t_span=(0.0, 2.5),
                status=None):
    """A Result whose error norms are ``err``: x_i = x_d + err_i * (0.6, 0.8)."""
    n_t, n_agents = err.shape
    xd = np.stack([1.5 + 0.2 * np.cos(t), 0.9 + 0.2 * np.sin(t)], axis=-1)
    x = xd[:, None, :] + err[..., None] * np.array([0.6, 0.8])
    zeros = np.zeros((n_t, n_agents, 2))
    return Result(
        t=np.asarray(t, dtype=float), q=zeros, dq=zeros, effort=effort, x=x, xd=xd,
        # u = 1 everywhere: its quadrature (10 per agent) is not the effort, which must be
        # read from the integrated state.
        u=np.ones((n_t, n_agents, 2)), coupling=zeros, manipulability=manip, work=work,
        status=status or Status("ok", "completed", float(t[-1])), t_span=t_span,
        work_fraction=WORK_FRACTION, solver={"method": "dopri8"}, stats={}, timings={},
        metadata={"scenario": "synthetic"},
    )


def close(a, b):
    return a == pytest.approx(b, rel=HAND_RTOL, abs=0.0)


def test_error_metrics_after_t0_split_into_work_and_rest():
    m = compute_metrics(make_result(), settle_time=1.0)  # T0 on a saved instant: included
    a1, a2 = m["agents"]
    assert (a1["agent"], a2["agent"]) == (1, 2)
    # Agent 1 after T0 (t = 1.0, 1.5, 2.0, 2.5): 0.3 rest, 0.2 work, 0.1 rest, 0.05 work.
    assert close(a1["max_error_after_t0"], 0.30)
    assert close(a1["max_error_after_t0_work"], 0.20)
    assert close(a1["max_error_after_t0_rest"], 0.30)
    assert close(a1["final_error"], 0.05)
    assert close(a1["rms_error"], math.sqrt((0.25 + 0.16 + 0.09 + 0.04 + 0.01 + 0.0025) / 6))
    assert close(a1["rms_error_after_t0"], math.sqrt((0.09 + 0.04 + 0.01 + 0.0025) / 4))
    # Agent 2 after T0: 0.6 rest, 0.05 work, 0.3 rest, 0.15 work.
    assert close(a2["max_error_after_t0"], 0.60)
    assert close(a2["max_error_after_t0_work"], 0.15)
    assert close(a2["max_error_after_t0_rest"], 0.60)
    assert close(a2["final_error"], 0.15)
    assert close(a2["rms_error"], math.sqrt((0.64 + 0.01 + 0.36 + 0.0025 + 0.09 + 0.0225) / 6))
    assert close(a2["rms_error_after_t0"], math.sqrt((0.36 + 0.0025 + 0.09 + 0.0225) / 4))
    # Overall maxima are the worst agent's (the work maximum comes from agent 1); the RMS
    # values are over every (instant, agent) sample.
    o = m["overall"]
    assert close(o["max_error_after_t0"], 0.60)
    assert close(o["max_error_after_t0_work"], 0.20)
    assert close(o["max_error_after_t0_rest"], 0.60)
    assert close(o["final_error"], 0.15)
    assert close(o["rms_error"], math.sqrt((0.5525 + 1.125) / 12))
    assert close(o["rms_error_after_t0"], math.sqrt((0.1425 + 0.475) / 8))


def test_settle_time_between_instants_uses_the_later_ones():
    m = compute_metrics(make_result(), settle_time=1.2)  # t = 1.5, 2.0, 2.5
    a1, a2 = m["agents"]
    assert close(a1["max_error_after_t0"], 0.20)
    assert close(a2["max_error_after_t0"], 0.30)
    assert close(a2["max_error_after_t0_rest"], 0.30)
    assert close(a2["rms_error_after_t0"], math.sqrt((0.0025 + 0.09 + 0.0225) / 3))


def test_effort_is_the_integral_at_the_last_instant():
    m = compute_metrics(make_result(), settle_time=1.0)
    assert [a["control_effort"] for a in m["agents"]] == [12.0, 30.0]
    assert m["overall"]["control_effort"] == 42.0


def test_transmission_fraction_is_the_schedules_work_fraction():
    assert compute_metrics(make_result())["transmission_fraction"] == WORK_FRACTION


def test_min_manipulability_and_its_agent():
    m = compute_metrics(make_result())
    # Agent 1's minimum (0.7) comes at another instant than agent 2's (0.2).
    assert [a["min_manipulability"] for a in m["agents"]] == [0.7, 0.2]
    assert m["overall"]["min_manipulability"] == 0.2
    assert m["overall"]["min_manipulability_agent"] == 2  # 1-based
    swapped = compute_metrics(make_result(err=ERR[:, ::-1], manip=MANIP[:, ::-1],
                                          effort=EFFORT[:, ::-1]))
    assert swapped["overall"]["min_manipulability_agent"] == 1


def test_status_fields_and_horizon():
    status = Status("singular", "agent 2: |det J| fell to the threshold", 2.5, 2)
    m = compute_metrics(make_result(status=status), settle_time=1.0)
    assert m["status"] == "singular"
    assert m["status_message"] == "agent 2: |det J| fell to the threshold"
    assert m["status_t"] == 2.5
    assert m["status_agent"] == 2
    assert m["settle_time"] == 1.0
    assert m["horizon"] == [0.0, 2.5]
    ok = compute_metrics(make_result())
    assert (ok["status"], ok["status_agent"]) == ("ok", None)


def test_default_settle_time_is_half_the_horizon():
    # t0 = 1, t1 = 3: half the horizon is T0 = 2 (not t1 / 2 = 1.5).
    result = make_result(T[:5] + 1.0, ERR[:5], work=WORK[:5], effort=EFFORT[:5],
                         manip=MANIP[:5], t_span=(1.0, 3.0))
    m = compute_metrics(result)
    assert m["settle_time"] == 2.0
    a1, a2 = m["agents"]  # t >= 2: rows 2, 3, 4
    assert close(a1["max_error_after_t0"], 0.30)
    assert close(a2["max_error_after_t0"], 0.60)
    assert close(a2["rms_error_after_t0"], math.sqrt((0.36 + 0.0025 + 0.09) / 3))


def test_values_after_t0_are_none_when_the_run_stopped_before_t0():
    status = Status("singular", "agent 1: singular", 1.0, 1)
    result = make_result(T[:3], ERR[:3], work=WORK[:3], effort=EFFORT[:3], manip=MANIP[:3],
                         status=status)
    m = compute_metrics(result)  # T0 = 1.25 > t = 1.0 where it stopped
    after_keys = ("max_error_after_t0", "max_error_after_t0_work", "max_error_after_t0_rest",
                  "rms_error_after_t0")
    for record in (m["overall"], *m["agents"]):
        assert all(record[k] is None for k in after_keys), record
    # What does not need instants after T0 is still reported.
    assert close(m["agents"][0]["final_error"], 0.30)
    assert close(m["overall"]["final_error"], 0.60)
    assert m["overall"]["control_effort"] == 16.0
    json.dumps(m, allow_nan=False)


def test_no_work_instant_after_t0_gives_none_for_the_work_maximum_only():
    work = np.array([True, True, True, False, False, False])
    m = compute_metrics(make_result(work=work), settle_time=1.5)
    assert m["overall"]["max_error_after_t0_work"] is None
    assert close(m["overall"]["max_error_after_t0_rest"], 0.30)


def test_json_ready_replaces_non_finite_floats_by_none():
    obj = {"a": math.inf, "b": [-math.inf, 1.5, (math.nan, 2)], "c": np.float64(np.nan),
           "d": {"e": "text", "f": True, "g": None, "h": 3}}
    safe = json_ready(obj)
    assert safe == {"a": None, "b": [None, 1.5, [None, 2]], "c": None,
                    "d": {"e": "text", "f": True, "g": None, "h": 3}}
    json.dumps(safe, allow_nan=False)


def test_json_ready_turns_numpy_dataclasses_and_to_dict_into_python():
    import dataclasses
    from pathlib import Path

    @dataclasses.dataclass
    class Point:
        x: float
        tags: tuple

    class Report:
        def to_dict(self):
            return {"k": np.array([1, 2], dtype=np.int32)}

    obj = {"a": np.array([[1.0, np.inf], [np.nan, -0.5]]), "b": np.float32(np.nan),
           "c": np.int64(7), "d": np.bool_(True), np.int64(3): "int key",
           "p": Point(np.float64(2.5), (np.inf, "t")), "r": Report(), "path": Path("x/y")}
    safe = json_ready(obj)
    assert safe == {"a": [[1.0, None], [None, -0.5]], "b": None, "c": 7, "d": True,
                    3: "int key", "p": {"x": 2.5, "tags": [None, "t"]}, "r": {"k": [1, 2]},
                    "path": "x/y"}
    assert type(safe["c"]) is int and type(safe["d"]) is bool
    assert np.isinf(obj["a"][0, 1])  # the input is not modified
    assert json.loads(json_text(obj))["3"] == "int key"


def test_json_text_is_indented_strict_json_with_a_final_newline():
    assert json_text({"a": [1, math.nan]}) == '{\n  "a": [\n    1,\n    null\n  ]\n}\n'


@pytest.mark.parametrize("bad_agent", [0, 1])
def test_metrics_of_a_diverged_run_pass_strict_json(bad_agent):
    err = ERR.copy()
    err[-1, bad_agent] = np.nan  # the state blew up at the last saved instant
    status = Status("diverged", "non-finite state", 2.5, bad_agent + 1)
    m = compute_metrics(make_result(err=err, status=status), settle_time=1.0)
    with pytest.raises(ValueError):
        json.dumps(m, allow_nan=False)
    safe = json_ready(m)
    json.dumps(safe, allow_nan=False)
    # The overall worst is undefined (None), whichever agent diverged; the other agent's
    # values survive.
    assert safe["overall"]["final_error"] is None
    assert safe["overall"]["max_error_after_t0"] is None
    assert safe["agents"][bad_agent]["final_error"] is None
    assert safe["agents"][1 - bad_agent]["final_error"] is not None
