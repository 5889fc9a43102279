"""`armsync design`: the whole-scenario report, its files and the synthesised scenario."""

import json
import subprocess
import sys

import numpy as np
import pytest

from armsync.cli import main
from armsync.design.theorem import check_theorem
from armsync.design.workflow import design_workflow
from armsync.design.workflow_types import (
    CheckEntry,
    DesignReport,
    NetworkBoundsEntry,
    PrintedFigure,
    RobotBoundsEntry,
    SynthesisOutcome,
)
from armsync.io import json_ready
from armsync.report.design_report import (
    design_inputs,
    design_scenario,
    design_scenario_report,
    format_design,
    write_design,
)
from armsync.scenario import load_scenario

PAPER = {"xi2_min": 79.7, "xi1_low": 73.3, "lambda_min": 37.0, "a1_lhs": 326.8,
         "a1_rhs": 325.6}


@pytest.fixture(scope="module")
def fig4_report():
    return design_scenario(load_scenario("paper-fig4"), simulate=False, log=lambda m: None)


def test_printed_figures_recomputed_with_verdicts(fig4_report):
    rows = {r["figure"]: r for r in fig4_report["printed_figures"]}
    assert set(rows) == set(PAPER)
    for key in ("xi1_low", "lambda_min"):
        assert rows[key]["verdict"] == "holds", key
    # The paper's arithmetic holds with its own bounds but not with the computed ones
    # (Mlow 0.140 < 0.15, Jbar 2.978 > 2.8, Mbar 8.866 > 8.8).
    for key in ("xi2_min", "a1_rhs"):
        assert rows[key]["printed bounds holds"] and not rows[key]["computed bounds holds"]
        assert rows[key]["verdict"].startswith("holds with the printed bounds, not")
    assert rows["xi2_min"]["computed bounds"] == pytest.approx(87.28, abs=0.01)
    a1 = rows["a1_lhs"]
    assert a1["verdict"] == "does not hold"
    assert a1["printed bounds"] == pytest.approx(10.903275, abs=1e-5)
    assert "326.87" in a1["note"] and "all agents as pinned" in a1["note"]


def test_checks_side_by_side(fig4_report):
    labels = [c["label"] for c in fig4_report["checks"]]
    assert labels == ["printed bounds, xi as given", "printed bounds, best xi",
                      "computed bounds, xi as given", "computed bounds, best xi"]
    printed, computed = fig4_report["checks"][0]["check"], fig4_report["checks"][2]["check"]
    assert printed["bounds"]["Mbar"] == 8.8 and computed["bounds"]["source"] == "computed"
    # Computed bounds are worse than printed ones: Mlow smaller, Jbar larger.
    assert computed["xi2_min"] > printed["xi2_min"]
    assert not any(c["check"]["holds"] for c in fig4_report["checks"])


def test_network_bounds_name_their_robots(fig4_report):
    nb = fig4_report["network_bounds"]
    assert nb["Mbar_robot"] == "arm_a" and nb["Jbar_robot"] == "arm_b"
    assert fig4_report["robots"]["arm_a"]["agents"] == [1, 3, 5]
    assert fig4_report["robots"]["arm_b"]["agents"] == [2, 4, 6]
    text = format_design(fig4_report)
    for piece in ("Model bounds", "Conditions", "printed figures", "Longest rest"):
        assert piece in text


def test_synthesis_writes_a_runnable_scenario(tmp_path):
    sc = load_scenario("paper-fig5")
    report = design_scenario(sc, synthesize="k", simulate=False, c_max=500.0, k_max=5000.0,
                             log=lambda m: None)
    syn = report["synthesis"]
    assert syn["gains"]["status"] == "ok"
    assert syn["check"]["holds"]
    files = write_design(report, tmp_path)
    saved = json.loads((tmp_path / "design.json").read_text())
    assert saved["synthesis"]["scenario"] == "paper-fig5-synth-k"
    synth = load_scenario(files["scenario"])
    assert synth.control.lam == pytest.approx(syn["xi"]["lam"])
    # The written gains satisfy Theorem 4.1 when checked from the file alone.
    ch = check_theorem(synth.graph, pinned=synth.control.pinned, k=synth.control.k,
                       c=synth.control.c, lam=synth.control.lam, omega1=0.6, omega2=1.15,
                       eps=10.0, bounds=_bounds(report), xi1=syn["xi"]["xi1"],
                       xi2=syn["xi"]["xi2"])
    assert ch.holds
    assert np.all(synth.control.pinned == sc.control.pinned)
    # and `armsync run` accepts it (a short horizon keeps the test fast)
    short = tmp_path / "short.toml"
    text = files_text(files["scenario"]).replace("t1 = 10.0", "t1 = 0.05")
    short.write_text(text.replace("settle_time = 5.0", "settle_time = 0.0"))
    assert main(["run", str(short), "--out", str(tmp_path / "run"), "--quiet"]) in (0, 1)
    assert (tmp_path / "run" / "metrics.json").exists()


def files_text(path):
    with open(path) as fh:
        return fh.read()


def _bounds(report):
    from armsync.design.theorem import ModelBounds

    nb = report["network_bounds"]
    return ModelBounds(Mbar=nb["Mbar"], Mlow=nb["Mlow"], Jbar=nb["Jbar"])


def test_cli_design_prints_and_writes(tmp_path, capsys):
    rc = main(["design", "paper-continuous", "--no-simulate", "--out", str(tmp_path)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "Theorem 4.1 for paper-continuous" in out
    data = json.loads((tmp_path / "design.json").read_text())
    assert data["law"] == "continuous"
    assert "longest_rest" not in data  # no rest time in law (28)


def test_cli_design_bad_input(tmp_path, capsys):
    assert main(["design", "paper-fig4", "--eps", "-1", "--out", str(tmp_path)]) == 2
    assert "eps = -1.0" in capsys.readouterr().err


# --- the typed workflow (armsync.design.workflow) ----------------------------------------
def _without_timings(report: dict) -> str:
    out = dict(report)
    out.pop("timings")
    return json.dumps(json_ready(out))


def test_typed_report_is_the_dict(fig4_report):
    typed = design_scenario_report(load_scenario("paper-fig4"), simulate=False,
                                   log=lambda m: None)
    assert isinstance(typed, DesignReport)
    assert all(isinstance(r, RobotBoundsEntry) for r in typed.robots)
    assert isinstance(typed.network_bounds, NetworkBoundsEntry)
    assert all(isinstance(c, CheckEntry) for c in typed.checks)
    assert all(isinstance(r, PrintedFigure) for r in typed.printed_figures)
    assert typed.synthesis is None and typed.delta.simulation_run is None
    assert [r.robot for r in typed.robots] == ["arm_a", "arm_b"]
    assert typed.robots[0].agents == (1, 3, 5)
    # same keys in the same order, same values: design.json does not change
    assert list(typed.to_dict()) == list(fig4_report)
    assert _without_timings(typed.to_dict()) == _without_timings(fig4_report)
    text, expected = format_design(typed), format_design(fig4_report)
    assert text.splitlines()[:-1] == expected.splitlines()[:-1]  # all but the timings


def test_workflow_runs_through_its_callbacks():
    inputs = design_inputs(load_scenario("paper-fig5"))
    calls = []

    class Stop(Exception):
        pass

    def simulate(design, inverse):
        calls.append((design, inverse))
        raise Stop

    with pytest.raises(Stop):
        design_workflow(inputs, simulate=simulate, log=lambda m: None)
    assert calls == [(None, inputs.inverse)]  # the delta run: the network at its own gains

    made = []
    report = design_workflow(inputs, synthesize="k", c_max=500.0, k_max=5000.0,
                             make_variant=lambda d: made.append(d) or f"variant {d.name}",
                             log=lambda m: None)
    syn = report.synthesis
    assert isinstance(syn, SynthesisOutcome) and syn.check.holds and syn.simulation is None
    assert made == [syn.design] and syn.design.name == "paper-fig5-synth-k"
    assert np.all(syn.design.k[~inputs.pinned] == 0)
    assert report.to_dict()["synthesis"]["scenario"] == "variant paper-fig5-synth-k"


def test_design_layer_imports_no_scenario_or_report():
    code = ("import sys, armsync.design.workflow, armsync.design.synthesis_run; "
            "print([m for m in sys.modules if m.startswith(('armsync.scenario', "
            "'armsync.report'))])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


def test_design_json_says_lambda_as_the_scenario_does(fig4_report, tmp_path):
    """Issue 27 item 2: one spelling in files: design.json's checks and xi say "lambda"
    (the TOML key), never "lam" (the Python name; the report dict keeps it)."""
    write_design(fig4_report, tmp_path)
    text = (tmp_path / "design.json").read_text()
    assert '"lam"' not in text
    saved = json.loads(text)
    assert saved["checks"][0]["check"]["lambda"] == 37.0
    assert fig4_report["checks"][0]["check"]["lam"] == 37.0
