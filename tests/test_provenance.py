"""A saved run says exactly what was run (issue 27 items 1 and 2): every override (CLI flags,
``--set``, ``with_inverse``, ``replace_solver``, ``Scenario.replace``) lands in the saved
scenario, the rebuilt scenario reruns to the same arrays bit for bit, and a Scenario cannot
be changed without validation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from armsync.errors import ScenarioError
from armsync.result_io import load_result, scenario_from_result
from armsync.scenario import load_scenario, run_scenario
from armsync.scenario.overrides import parse_assignment, set_path
from armsync.scenario.run import label, replace_solver

from cli_run import run_cli


def _same_run(a, b):
    """Bit for bit: the same solve of the same scenario."""
    assert a.status == b.status
    for name in ("t", "q", "dq", "u", "x"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_cli_flags_and_set_land_in_the_saved_scenario(tmp_path, capsys):
    out = tmp_path / "fig5"
    code, _, err = run_cli(["run", "paper-fig5", "--inverse", "damped", "--set",
                            "simulation.t1=0.3", "--settle-time", "0.1", "--set", "control.c=20",
                            "--set", "agents[2].q0=[0.01, 1.2]", "--out", out], capsys)
    assert code == 0, err
    rebuilt = scenario_from_result(out)
    assert rebuilt.control.inverse == "damped" and rebuilt.control.c == 20.0
    assert rebuilt.t_span == (0.0, 0.3) and rebuilt.q0[1].tolist() == [0.01, 1.2]
    assert rebuilt.settle_time == 0.1
    assert label(rebuilt) == "paper-fig5 (damped inverse, error form of s)"
    _same_run(run_scenario(rebuilt), load_result(out))


def test_python_overrides_land_in_the_saved_scenario():
    sc = replace_solver(load_scenario("paper-fig5").with_inverse("damped", sliding="reference")
                        .replace({"simulation.t1": 0.2, "output.settle_time": 0.1,
                                  "control.k": 300.0}),
                        rtol=1e-9, atol=1e-11)
    result = run_scenario(sc)
    rebuilt = scenario_from_result(result)
    assert (rebuilt.control.inverse, rebuilt.control.sliding) == ("damped", "reference")
    assert rebuilt.solver == sc.solver and rebuilt.solver.rtol == 1e-9
    assert np.all(rebuilt.control.k[rebuilt.control.pinned] == 300.0)
    _same_run(run_scenario(rebuilt), result)


def test_a_scenario_cannot_be_changed_without_validation():
    sc = load_scenario("paper-fig4")
    with pytest.raises(ScenarioError, match="scenario.replace"):
        dataclasses.replace(sc, control=dataclasses.replace(sc.control, c=-5.0))
    with pytest.raises(ScenarioError, match=r"control.c = -5: expected a number >= 0"):
        sc.replace({"control.c": -5})
    with pytest.raises(ScenarioError, match=r"\[\[agents\]\] has 6 entries; expected an index "
                                            r"in 1..6"):
        sc.replace({"agents[9].q0": [0.0, 1.0]})
    with pytest.raises(ScenarioError, match="indices count from 1"):
        sc.replace({"agents[0].q0": [0.0, 1.0]})
    with pytest.raises(ScenarioError, match="6 entries; expected a list of 6 values"):
        sc.replace({"agents.q0": [[0.0, 1.0]]})


def test_set_refuses_a_bad_value_before_compiling(tmp_path, capsys):
    code, _, err = run_cli(["run", "paper-fig4", "--set", "control.c=-5", "--out",
                            tmp_path / "x"], capsys)
    assert code == 2 and "control.c = -5: expected a number >= 0" in err
    code, _, err = run_cli(["show", "paper-fig4", "--set", "control.c"], capsys)
    assert code == 2 and "expected PATH=VALUE" in err
    code, out, err = run_cli(["show", "paper-fig4", "--set", "control.lambda=12.5", "--json"],
                             capsys)
    assert code == 0, err
    assert "12.5" in out


def test_paths_and_values():
    assert parse_assignment("control.inverse=damped") == ("control.inverse", "damped")
    assert parse_assignment("agents[2].q0=[0.1,1.2]") == ("agents[2].q0", [0.1, 1.2])
    assert parse_assignment("solver.rtol=1e-8") == ("solver.rtol", 1e-8)
    table = {"control": {"pin_count": 2, "k": 3.0}, "agents": [{"q0": [0, 0]}, {"q0": [1, 1]}]}
    set_path(table, "control.pinned", np.array([1, 3]))
    set_path(table, "agents.q0", np.array([[0.5, 0.5], [2.0, 2.0]]))
    set_path(table, "solver.method", "rodas5p")
    set_path(table, "control.k", None)
    assert table == {"control": {"pinned": [1, 3]}, "solver": {"method": "rodas5p"},
                     "agents": [{"q0": [0.5, 0.5]}, {"q0": [2.0, 2.0]}]}


def test_save_dt_equal_to_a_horizon_that_does_not_start_at_zero():
    # 0.11 - 0.1 = 0.009999999999999995 < 0.01: refused before (issue 27 item 4)
    sc = load_scenario("paper-fig4").replace({"simulation.t0": 0.1, "simulation.t1": 0.11,
                                              "output.save_dt": 0.01,
                                              "output.settle_time": 0.1})
    assert sc.save_dt == 0.01
    with pytest.raises(ScenarioError, match="longer than the horizon"):
        sc.replace({"output.save_dt": 0.0101})
