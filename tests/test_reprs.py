"""Short reprs and what `armsync show` adds (issue 27 item 9): repr(Result) and
repr(Scenario) are one screen of facts, not arrays and module dumps; show and the
notebook's table give the channel settings, the posture term and, for URDF arms, the
parsed chain, the tool at q0 and its distance to x_d(t0)."""

import copy

import numpy as np
import pytest
from cli_run import run_cli

from armsync.scenario import load_scenario, scenario_from_dict
from armsync.scenario.run import run_scenario

# One screen: 25 lines of 80 characters. The old reprs were 51,000 (Result of paper-fig4
# at 0.8 s) and 3,240 (Scenario) characters.
ONE_SCREEN = 2000


@pytest.fixture(scope="module")
def short_run():
    raw = copy.deepcopy(load_scenario("net-lossy").raw)
    raw["simulation"] = {"t1": 0.05}
    raw["output"] = dict(raw.get("output", {}), settle_time=0.02)
    return run_scenario(scenario_from_dict(raw))


def test_result_repr_is_one_screen_of_facts(short_run):
    text = repr(short_run)
    assert len(text) < ONE_SCREEN
    assert text.startswith("Result(net-lossy")
    for fact in ("status: ok: completed", "horizon: [0, 0.05] s", "agents: 6",
                 "worst error after T0", "traffic: leader:", "[rad per joint]"):
        assert fact in text, fact
    assert "array(" not in text


def test_scenario_repr_is_one_screen_with_the_channels():
    scenario = load_scenario("net-lossy")
    text = repr(scenario)
    assert len(text) < ONE_SCREEN
    assert text.startswith("Scenario(net-lossy)")
    for fact in ("law: networked, exact inverse; lambda = 37, c = 50",
                 "leader channel (x_d): send = 'event'", "loss = 0.1", "seed = 2",
                 "watch |det J_s| <= 0.001 (L = 1 m)"):
        assert fact in text, fact
    assert "PlanarArm(" not in text and "Digraph(" not in text


def test_a_large_network_repr_stays_one_screen():
    raw = copy.deepcopy(load_scenario("paper-continuous").raw)
    agents = raw["agents"]
    raw["agents"] = [dict(agents[i % len(agents)]) for i in range(200)]
    raw["graph"] = {"edges": [{"from": i, "to": i + 1} for i in range(1, 200)]}
    raw["control"] = {k: v for k, v in raw["control"].items() if k != "pin_count"}
    raw["control"]["pinned"] = [1]
    scenario = scenario_from_dict(raw)
    assert len(repr(scenario)) < ONE_SCREEN and "200 (100 x arm_a, 100 x arm_b)" in \
        repr(scenario)


def test_show_gives_channels_urdf_chain_tool_and_distance(capsys):
    code, out, _ = run_cli(["show", "panda-event"], capsys)
    assert code == 0
    assert ("leader channel (x_d): send = event, predictor = second-order, threshold = "
            "0.0001, relative = 0, min_interval = 0.001 s, delay = 0 s, loss = 0, "
            "quantum = 0") in out
    assert "neighbour channels (s_j): send = event, predictor = hold, threshold = 0.03" in out
    assert "chain of panda1, panda2, panda3, panda4, panda5, panda6: 7 moving joints: " \
           "panda_joint1 (revolute)" in out
    # Each flange starts 0.1 m from x_d(0) (the scenario's comment).
    assert out.count("m, 0.1 m from x_d(t0)") == 6
    assert "agent 1: tool at q0 [0.100025, 0.119998, 0.450019] m" in out
    assert "posture: none" in out


POSTURE = {"name": "redundant", "robots": {"arm": {"link_lengths": [1.0, 0.8, 0.5],
                                                   "link_masses": [1.0, 1.0, 0.5],
                                                   "com_distances": [0.5, 0.4, 0.25]}},
           "agents": [{"robot": "arm", "q0": [0.2, 0.9, 0.6]}], "graph": {"edges": []},
           "desired": {"x": ["1.2", "0.9"]},
           "control": {"law": "continuous", "lambda": 5, "c": 5, "k": 20, "pinned": [1],
                       "posture": [0.0, 1.0, 0.5], "posture_gain": 3.0},
           "simulation": {"t1": 0.05}}


def test_show_and_the_notebook_give_the_posture_term(tmp_path, capsys):
    import tomli_w

    (tmp_path / "r.toml").write_text(tomli_w.dumps(POSTURE))
    code, out, _ = run_cli(["show", tmp_path / "r.toml"], capsys)
    assert code == 0
    line = ("posture: u_i += -k_p (I - J_i^+ J_i)(q_i - q_bar) while agent i's control is "
            "on, q_bar = [0.0, 1.0, 0.5], k_p = 3.0")
    assert line in out
    scenario = scenario_from_dict(POSTURE)
    assert line.split(": ", 1)[1] in repr(scenario)
    assert "q_bar = [0.0, 1.0, 0.5]" in scenario._repr_html_()


def test_show_json_has_the_same_facts(capsys):
    import json

    code, out, _ = run_cli(["show", "panda-event", "--json"], capsys)
    info = json.loads(out)
    assert code == 0 and info["posture"] is None
    assert info["channels"]["leader channel (x_d)"].startswith("send = event")
    assert np.isclose(float(info["urdf"]["agent 2"].split("m, ")[1].split(" m")[0]), 0.1)
