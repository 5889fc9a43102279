"""A task-space start (issue 27 item 10): ``[[agents]] x0`` solved at load time by the arm's
inverse kinematics (armsync.robots.ik), ``q0_guess`` choosing the branch, the table keeping
x0 (so a saved scenario rebuilds the same q0), ``--set``/``replace`` swapping q0 and x0, the
errors of bad x0, and ``armsync ik``."""

import numpy as np
import pytest

import armsync  # noqa: F401  (float64)
from armsync.errors import ScenarioError
from armsync.robots import paper_arms
from armsync.robots.ik import IK_TOL, solve_ik
from armsync.robots.urdf import UrdfArm, shipped_urdf
from armsync.scenario import load_scenario, scenario_from_dict
from armsync.scenario.edit import export_toml

from cli_run import run_cli

# The task point of the planar tests: inside the paper arm's annulus 0.3 m < |x| < 2.7 m.
PLANAR_X0 = [2.0, 0.5]
# In front of a panda-fig4 base, near the built-in's starts.
PANDA_X0 = [0.05, 0.1, 0.5]


@pytest.fixture(scope="module")
def fig4():
    return load_scenario("paper-fig4")


def test_planar_x0_puts_the_tool_at_x0(fig4):
    scenario = fig4.replace({"agents[1].x0": PLANAR_X0})
    q0 = scenario.q0[0]
    tool = np.asarray(scenario.arms[0].position(q0))
    assert np.linalg.norm(tool - PLANAR_X0) <= IK_TOL
    # The default guess bends every joint the same way: the elbow branch det J > 0
    # (q_2 in (0, pi)), the paper scenarios' branch.
    assert 0 < q0[1] < np.pi
    # The table keeps what was asked for, not the solved angles; the other agents unchanged.
    assert scenario.raw["agents"][0] == {"robot": "arm_a", "x0": PLANAR_X0}
    np.testing.assert_array_equal(scenario.q0[1:], fig4.q0[1:])


def test_q0_guess_chooses_the_branch(fig4):
    scenario = fig4.replace({"agents[1].x0": PLANAR_X0, "agents[1].q0_guess": [0.3, -1.5]})
    q0 = scenario.q0[0]
    assert -np.pi < q0[1] < 0
    assert np.linalg.norm(np.asarray(scenario.arms[0].position(q0)) - PLANAR_X0) <= IK_TOL


def test_saved_scenario_keeps_x0_and_rebuilds_the_same_q0(fig4):
    scenario = fig4.replace({"agents[2].x0": [1.5, 1.0]})
    text = export_toml(scenario)
    assert "x0 = [1.5, 1.0]" in text
    import tomllib

    again = scenario_from_dict(tomllib.loads(text))
    np.testing.assert_array_equal(again.q0, scenario.q0)  # bit for bit


def test_setting_q0_removes_x0_and_the_other_way_round(fig4):
    with_x0 = fig4.replace({"agents[1].x0": PLANAR_X0, "agents[1].q0_guess": [0.3, -1.5]})
    assert "q0" not in with_x0.raw["agents"][0]
    back = with_x0.replace({"agents[1].q0": [0.1, 1.2]})
    assert back.raw["agents"][0] == {"robot": "arm_a", "q0": [0.1, 1.2]}
    np.testing.assert_array_equal(back.q0[0], [0.1, 1.2])


def test_panda_x0_puts_the_flange_at_x0():
    scenario = load_scenario("panda-fig4").replace({"agents[2].x0": PANDA_X0})
    arm, q0 = scenario.arms[1], scenario.q0[1]
    tool, _ = arm.tool_pose(q0)
    assert np.linalg.norm(np.asarray(tool) - PANDA_X0) <= IK_TOL
    assert np.all(q0 >= np.asarray(arm.lower)) and np.all(q0 <= np.asarray(arm.upper))


def test_pose_task_solves_position_and_orientation():
    arm = UrdfArm.from_file(shipped_urdf("panda"), task="pose",
                            orientation_reference=(np.pi, 0.0, 0.0))
    x = np.array([0.4, 0.1, 0.4, 0.1, -0.05, 0.2])
    solution = solve_ik(arm, x)
    assert solution.converged and solution.residual <= IK_TOL
    np.testing.assert_allclose(np.asarray(arm.position(solution.q)), x, atol=IK_TOL)


def test_the_solution_is_deterministic():
    arm = paper_arms()[1]
    first, second = solve_ik(arm, [0.4, -1.9]), solve_ik(arm, [0.4, -1.9])
    np.testing.assert_array_equal(first.q, second.q)


# --- bad x0 ---------------------------------------------------------------------------------
@pytest.mark.parametrize("changes, expected", [
    ({"agents[1].x0": [2.0]}, "agents[1].x0 has 1 entries; expected 2, one per coordinate of "
                              "the task 'position'"),
    ({"agents[1].x0": [2.0, float("nan")]}, "agents[1].x0 = [2.0, nan]: entries must be "
                                            "finite"),
    ({"agents[1].x0": "near"}, "agents[1].x0 = 'near': expected a list of 2 numbers"),
    ({"agents[3].x0": [5.0, 0.0]}, "agents[3].x0 = [5.0, 0.0]: robots.arm_a cannot reach it: "
                                   "it is 5 m from the base, beyond the arm's reach (2.7 m)"),
    ({"agents[3].x0": [1e308, 1e308]}, "agents[3].x0 = [1e+308, 1e+308]: robots.arm_a cannot "
                                       "reach it: it is 1.414e+308 m from the base"),
    # Inside the reach but not in the annulus |l1 - l2| <= |x| of a 2-link arm: solved, and
    # the residual that remains is named.
    ({"agents[1].x0": [0.1, 0.0]}, "agents[1].x0 = [0.1, 0.0]: robots.arm_a's inverse "
                                   "kinematics did not converge from the default guess and 16 "
                                   "more seeds: the residual |h(q) - x0| is 0.2 m (tolerance "
                                   "1e-09); no joint angles within the joint limits were found"),
    ({"agents[1].x0": PLANAR_X0, "agents[1].q0_guess": [1e7, 0.0]},
     "agents[1].q0_guess[1] = 1e+07: expected |q0_guess| <= 1e+06 (rad or m)"),
    ({"agents[1].x0": [0.1, 0.0], "agents[1].q0_guess": [0.5, 0.5]},
     "agents[1].x0 = [0.1, 0.0]: robots.arm_a's inverse kinematics did not converge from "
     "q0_guess = [0.5, 0.5]: the residual |h(q) - x0| is 0.2 m"),
    ({"agents[2].q0_guess": [0.1, 0.2]}, "agents[2].q0_guess: only with x0"),
    ({"agents[1].x0": PLANAR_X0, "agents[1].q0_guess": [1.0]},
     "agents[1].q0_guess has 1 entries; expected 2"),
])
def test_bad_x0_is_refused(fig4, changes, expected):
    with pytest.raises(ScenarioError) as info:
        fig4.replace(changes)
    assert expected in str(info.value)


def test_q0_and_x0_together_are_refused(fig4):
    raw = dict(fig4.raw)
    raw["agents"] = [dict(a) for a in raw["agents"]]
    raw["agents"][0]["x0"] = PLANAR_X0
    with pytest.raises(ScenarioError, match=r"agents\[1\]: give q0 \(joint angles\) or x0 .*"
                                            "not both"):
        scenario_from_dict(raw)
    del raw["agents"][0]["x0"], raw["agents"][0]["q0"]
    with pytest.raises(ScenarioError, match=r"agents\[1\]\.q0: missing; give q0 \(joint "
                                            r"angles\) or x0"):
        scenario_from_dict(raw)


# --- the command line -----------------------------------------------------------------------
def test_cli_ik_prints_q_residual_and_tool(capsys):
    code, out, err = run_cli(["ik", "paper-fig4", "2.0", "0.5", "--agent", "2"], capsys)
    assert code == 0, err
    assert out.startswith("agent 2: robots.arm_b, a 2-link arm with task 'position'")
    q = eval(out.split("q        = ")[1].split("]")[0] + "]")  # the printed list
    arm = load_scenario("paper-fig4").arms[1]
    assert np.linalg.norm(np.asarray(arm.position(np.asarray(q))) - PLANAR_X0) <= IK_TOL
    assert "residual = " in out and "(tolerance 1e-09)" in out and "h(q)     = [" in out


def test_cli_set_x0_through_show(capsys):
    code, out, err = run_cli(["show", "paper-fig4", "--set", "agents[1].x0=[2.0,0.5]"], capsys)
    assert code == 0, err
    assert "-0.3676" in out  # the solved q0 of agent 1


@pytest.mark.parametrize("argv, expected", [
    (["ik", "paper-fig4", "5", "0"], "X = [5.0, 0.0]: robots.arm_a cannot reach it: it is 5 m "
                                     "from the base, beyond the arm's reach (2.7 m)"),
    (["ik", "paper-fig4", "0.1", "0"], "X = [0.1, 0.0]: robots.arm_a's inverse kinematics did "
                                       "not converge from the default guess and 16 more seeds"),
    (["ik", "paper-fig4", "1", "2", "3"], "X has 3 entries; expected 2"),
    (["ik", "paper-fig4", "1", "2", "--agent", "7"], "--agent 7: expected an agent in 1..6"),
    (["ik", "paper-fig4", "1", "2", "--guess", "0.1"], "--guess 0.1: expected 2 finite "
                                                       "numbers, one per joint of robots.arm_a"),
])
def test_cli_ik_bad_input_exits_2(argv, expected, capsys):
    code, _, err = run_cli(argv, capsys)
    assert code == 2 and expected in err, err


def test_a_saved_run_keeps_x0_and_reruns_bit_for_bit(tmp_path, capsys):
    """`armsync run ... --set agents[2].x0=[...]`: result.nc's scenario_toml holds x0 (no
    q0), its q0 the solved angles, and the rebuilt scenario reruns to the same arrays."""
    from armsync.result_io import load_result, scenario_from_result
    from armsync.scenario import run_scenario

    out = tmp_path / "x0run"
    code, _, err = run_cli(["run", "paper-fig4", "--set", "simulation.t1=0.05", "--set",
                            "output.settle_time=0.01", "--set", "agents[2].x0=[1.5, 1.0]",
                            "--out", out], capsys)
    assert code == 0, err
    rebuilt = scenario_from_result(out)
    assert rebuilt.raw["agents"][1] == {"robot": "arm_b", "x0": [1.5, 1.0]}
    saved = load_result(out)
    np.testing.assert_array_equal(np.asarray(saved.q)[0], rebuilt.q0)  # q: (T, N, n)
    arm = rebuilt.arms[1]
    assert np.linalg.norm(np.asarray(arm.position(rebuilt.q0[1])) - [1.5, 1.0]) <= IK_TOL
    rerun = run_scenario(rebuilt)
    for name in ("t", "q", "dq", "u", "x"):
        np.testing.assert_array_equal(getattr(rerun, name), getattr(saved, name),
                                      err_msg=name)


def test_cli_ik_help_has_examples(capsys):
    code, out, _ = run_cli(["ik", "--help"], capsys)
    assert code == 0 and "examples:\n  armsync ik paper-fig4 2.0 0.5" in out
