"""Joint limits reached during a run: the first crossing of each joint, placed between the
saved instants (armsync.joint_limits)."""

import numpy as np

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
