"""Joint limits reached during a run: the first crossing of each joint, placed between the
saved instants (armsync.joint_limits)."""

import numpy as np
from rp_arm import rp_urdf

from armsync.joint_limits import format_joint_limits, joint_limit_crossings

# Linear interpolation is exact for a joint angle linear in t: only round-off remains.
LINEAR_ATOL = 1e-12


def test_a_linear_ramp_crosses_its_limit_where_it_should():
    t = np.linspace(0.0, 1.0, 11)
    q = np.zeros((11, 2, 3))
    q[:, 1, 2] = 2.0 * t            # agent 2, joint 3: upper limit 1.5 reached at t = 0.75
    q[:, 0, 0] = -0.5 - t           # agent 1, joint 1: lower limit -1.2 at t = 0.7
    lower = np.full((2, 3), -1.2)
    upper = np.full((2, 3), 1.5)
    names = [("a", "b", "c"), ("d", "e", "f")]
    found = joint_limit_crossings(t, q, lower, upper, names)
    assert [(c["agent"], c["joint"], c["limit"], c["name"]) for c in found] == [
        (1, 1, "lower", "a"), (2, 3, "upper", "f")]
    assert abs(found[0]["t"] - 0.7) < LINEAR_ATOL
    assert abs(found[1]["t"] - 0.75) < LINEAR_ATOL
    assert found[1]["extreme"] == 2.0 and found[0]["extreme"] == -1.5
    text = format_joint_limits(found)
    assert "agent 2 joint 3 (f)" in text and "upper limit 1.5" in text


def test_no_limits_no_report():
    t = np.linspace(0.0, 1.0, 5)
    q = np.ones((5, 1, 2))
    inf = np.full((1, 2), np.inf)
    assert joint_limit_crossings(t, q, -inf, inf) == []
    assert format_joint_limits([]) == "no joint limit reached"


def test_a_start_outside_the_limits_is_reported_at_t0():
    t = np.linspace(2.0, 3.0, 3)
    q = np.full((3, 1, 1), 5.0)
    found = joint_limit_crossings(t, q, np.zeros((1, 1)), np.ones((1, 1)))
    assert found[0]["t"] == 2.0 and found[0]["limit"] == "upper"


# --- placed on the solver's values: a run crossing its limit -------------------------------
# Measured on the RP arm's slide (0.1886 s), against the same run saved every 1e-5 s: the
# crossing re-simulated over its save interval (scenario.run.refined_crossings) is 1.4e-11 s
# off at 0.01 s saving; on the saved instants alone (cubic Hermite in q, dq, the fallback for
# a law with a state) 2.0e-9 s; linear interpolation (before) 3.2e-6 s. The tolerances leave
# a decade of margin and still fail the method before each.
REFINED_TOL = 1e-10
HERMITE_TOL = 1e-8


def rp_limit_table(path, save_dt):
    """One RP arm (tests/test_units.py) whose slide (upper limit 0.3 m) is pulled out by
    x_d on a circle of radius 0.85 m: it crosses at about 0.1886 s."""
    return {"name": "rp-limit", "robots": {"rp": {"kind": "urdf", "path": str(path),
                                                  "task": "planar"}},
            "agents": [{"robot": "rp", "q0": [0.0, 0.25]}], "graph": {"edges": []},
            "desired": {"x": ["0.85*cos(t)", "0.85*sin(t)"]},
            "control": {"law": "continuous", "lambda": 5, "c": 5, "k": 20, "pinned": [1]},
            "simulation": {"t1": 0.3}, "output": {"save_dt": save_dt}}


def test_a_crossing_is_placed_to_1e_10_s(tmp_path):
    from armsync.scenario import scenario_from_dict
    from armsync.scenario.run import run_scenario

    (tmp_path / "rp.urdf").write_text(rp_urdf(0.3))
    coarse, fine = (run_scenario(scenario_from_dict(rp_limit_table(tmp_path / "rp.urdf", dt)))
                    for dt in (0.01, 1e-5))
    (got,), (reference,) = coarse.joint_limits, fine.joint_limits
    assert (got["joint"], got["name"], got["limit"]) == (2, "slide", "upper")
    assert 0.18 < reference["t"] < 0.19
    assert abs(got["t"] - reference["t"]) < REFINED_TOL
    inf = np.full((1, 2), np.inf)
    lower, upper = -inf, np.array([[np.inf, 0.3]])
    (saved,) = joint_limit_crossings(coarse.t, coarse.q, lower, upper, dq=coarse.dq)
    assert REFINED_TOL < abs(saved["t"] - reference["t"]) < HERMITE_TOL
    (linear,) = joint_limit_crossings(coarse.t, coarse.q, lower, upper)
    assert abs(linear["t"] - reference["t"]) > 100 * HERMITE_TOL


def test_hermite_crossing_is_exact_for_a_cubic():
    """q(t) = t^3 on [0, 1] with its own speeds: the interpolant is q itself, and 0.3 is
    reached at 0.3^(1/3)."""
    from armsync.joint_limits import hermite_crossing

    assert abs(hermite_crossing(0.0, 1.0, 0.0, 1.0, 0.0, 3.0, 0.3) - 0.3 ** (1 / 3)) \
        < LINEAR_ATOL
