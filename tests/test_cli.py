"""The command line, in-process through ``armsync.cli.main`` and once as a subprocess."""

import ast
import io
import json
import os
import re
import subprocess
import sys
import tomllib
from contextlib import redirect_stderr, redirect_stdout
from importlib import resources

import pytest
import xarray as xr

from armsync.cli import EXIT_BAD_INPUT, EXIT_OK, EXIT_RUN_STOPPED, main

# metrics.json and result.nc hold the same float64 numbers; only summation order differs.
CROSS_FILE_RTOL = 1e-12
# paper-fig4 with the exact inverse stops where agent 3's |det J| reaches 1e-3 while work
# time uses its J^-1, 17 ms after work resumed at 1.15 s (located by bisection to 1e-10 s;
# the passages through det J = 0 in the rest before are legal). 2 ms only allows for solver
# versions.
SINGULAR_T = 1.1669
SINGULAR_T_ATOL = 2e-3
SINGULAR_AGENT = 3
PASSAGE_VARIABLES = {"passage_t", "passage_agent", "passage_work", "passage_branch_before",
                     "passage_branch_after", "passage_inverse_in_use", "passage_count"}

# The communication log of every run (the paper's laws: streamed channels, no message).
LOG_VARIABLES = {"channel_kind", "channel_sender", "channel_receiver", "channel_payload",
                 "channel_sent", "channel_delivered", "channel_lost", "channel_streamed_s",
                 "channel_bytes", "channel_traffic", "message_channel", "message_sent",
                 "message_arrived"}

# What makes result.nc describe its own experiment (the graph, gains, start, schedule).
SCENARIO_VARIABLES = {"edge_from", "edge_to", "edge_weight", "pinned", "k", "q0", "dq0",
                      "law_event_t", "work_start", "work_end"}

BUILTINS = ["paper-continuous", "paper-fig4", "paper-fig5"]


def call(*argv):
    """main(argv) with stdout and stderr captured: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def fig4_toml(*edits):
    """The built-in paper-fig4 file with textual edits (old, new), each applied exactly once."""
    text = resources.files("armsync.scenario.builtin").joinpath("paper-fig4.toml").read_text()
    for old, new in edits:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    return text


SHORT = (
    ('name = "paper-fig4"', 'name = "short-fig4"'),
    ('x = ["2*sin(3*t + 1)", "cos(2*t + 6)"]', 'x = ["1.5 + 0.2*cos(t)", "0.9 + 0.2*sin(t)"]'),
    ("t1 = 10.0", "t1 = 2.5"),
    ("save_dt = 0.005", "save_dt = 0.05"),
    ("settle_time = 5.0", "settle_time = 1.25"),
)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("scenarios")
    short = folder / "short.toml"
    short.write_text(fig4_toml(*SHORT))
    bad = folder / "bad.toml"
    bad.write_text(fig4_toml(*SHORT, ("\nlambda = 37\n", "\nlambda = -1\n")))
    parsed = tomllib.loads(short.read_text())
    assert parsed["simulation"]["t1"] == 2.5 and parsed["output"]["save_dt"] == 0.05
    assert tomllib.loads(bad.read_text())["control"]["lambda"] == -1
    return dict(short=short, bad=bad, folder=folder)


def read_metrics(out):
    return json.loads((out / "metrics.json").read_text())


# --- run ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def csv_run(files, tmp_path_factory):
    out = tmp_path_factory.mktemp("csv-run") / "out"
    code, stdout, _ = call("run", files["short"], "--out", out, "--csv", "--quiet")
    return code, stdout, out


def test_run_writes_netcdf_csv_and_metrics(csv_run):
    code, stdout, out = csv_run
    assert code == EXIT_OK, stdout
    assert sorted(os.listdir(out)) == ["manifest.json", "metrics.json", "result.csv", "result.nc"]
    m = read_metrics(out)
    assert m["status"] == "ok"
    assert m["scenario"] == "short-fig4" and m["inverse"] == "exact"
    assert m["settle_time"] == 1.25  # output.settle_time of the file
    assert [a["agent"] for a in m["agents"]] == [1, 2, 3, 4, 5, 6]
    assert {"max_error_after_t0", "final_error", "control_effort",
            "min_manipulability_agent"} <= set(m["overall"])
    assert set(m["files"]) == {"netcdf", "csv"}
    assert m["timings"]["compile_s"] > 0 and m["timings"]["run_s"] > 0


def test_run_outputs_agree_with_each_other(csv_run):
    _, _, out = csv_run
    m = read_metrics(out)
    with xr.open_dataset(out / "result.nc") as ds:
        assert ds.attrs["status"] == "ok"
        effort = ds["effort"].values[-1]
        error = ds["error"].values
        t = ds["time"].values
    assert m["overall"]["control_effort"] == pytest.approx(effort.sum(), rel=CROSS_FILE_RTOL)
    assert m["overall"]["max_error_after_t0"] == pytest.approx(
        error[t >= 1.25].max(), rel=CROSS_FILE_RTOL)
    lines = (out / "result.csv").read_text().splitlines()
    assert lines[0] == ("t [s],agent [1],x_1 [m],x_2 [m],xd_1 [m],xd_2 [m],error [m],"
                        "work [1]")  # each header names its unit
    assert len(lines) == 1 + t.size * 6


def test_run_prints_status_and_compile_apart_from_run(csv_run):
    _, stdout, _ = csv_run
    assert "status: ok (completed)" in stdout
    m = re.search(r"compile (\d+\.\d+) s, run (\d+\.\d+) s", stdout)
    assert m and float(m.group(1)) > 0 and float(m.group(2)) > 0
    assert "max ||x_i - x_d|| for t >= 1.25 s:" in stdout


def test_run_damped_inverse_and_settle_time_override(files, tmp_path):
    out = tmp_path / "damped"
    code, stdout, _ = call("run", files["short"], "--out", out, "--inverse", "damped",
                           "--settle-time", "2", "--quiet")
    assert code == EXIT_OK, stdout
    assert "damped inverse" in stdout
    m = read_metrics(out)
    assert (m["status"], m["inverse"], m["settle_time"]) == ("ok", "damped", 2.0)
    assert sorted(os.listdir(out)) == ["manifest.json", "metrics.json", "result.nc"]  # no --csv
    with xr.open_dataset(out / "result.nc") as ds:
        assert json.loads(ds.attrs["metadata"])["inverse"] == "damped"


def test_run_that_stops_singular_exits_1_and_keeps_its_outputs(tmp_path):
    out = tmp_path / "fig4"
    code, stdout, _ = call("run", "paper-fig4", "--out", out, "--quiet")
    assert code == EXIT_RUN_STOPPED, stdout
    assert sorted(os.listdir(out)) == ["manifest.json", "metrics.json", "result.nc"]
    m = read_metrics(out)
    assert m["status"] == "singular" and m["status_agent"] == SINGULAR_AGENT
    assert m["status_t"] == pytest.approx(SINGULAR_T, abs=SINGULAR_T_ATOL)
    assert m["overall"]["max_error_after_t0"] is None  # stopped before T0 = 5 s
    assert "n/a (stopped before T0)" in stdout
    with xr.open_dataset(out / "result.nc") as ds:
        assert ds.attrs["status"] == "singular"
        assert float(ds["time"][-1]) == pytest.approx(m["status_t"])


# --- show, list ---------------------------------------------------------------------------
def _value(stdout, key):
    """The Python literal printed after '  key: ' in `show`'s text."""
    (line,) = [ln for ln in stdout.splitlines() if ln.strip().startswith(f"{key}:")]
    return ast.literal_eval(line.split(":", 1)[1].strip())


def test_show_prints_graph_and_schedule_facts():
    code, stdout, _ = call("show", "paper-fig4")
    assert code == EXIT_OK
    # Figure 2: out-degree minus in-degree; agents 1 and 2 receive from nobody, so there is
    # no spanning tree, and Remark 4.1 pins in the order of the degree difference.
    assert _value(stdout, "degree_difference") == [2, 1, 0, 0, -1, -2]
    assert _value(stdout, "has_spanning_tree") is False
    assert _value(stdout, "pinning_order") == [1, 2, 3, 4, 5, 6]
    assert _value(stdout, "omega1") == 0.6
    assert _value(stdout, "omega2") == 1.15
    assert "6: arm_b (2 joints)" in stdout and "not pinned" in stdout
    assert "control: law intermittent, lambda = 37, c = 8, inverse exact" in stdout


def test_show_json_parses():
    code, stdout, _ = call("show", "paper-fig4", "--json")
    assert code == EXIT_OK
    info = json.loads(stdout)
    assert info["name"] == "paper-fig4"
    assert info["graph"]["degree_difference"] == [2, 1, 0, 0, -1, -2]
    assert info["graph"]["pinning_order"] == [1, 2, 3, 4, 5, 6]
    assert (info["schedule"]["omega1"], info["schedule"]["omega2"]) == (0.6, 1.15)
    assert [a["pinned"] for a in info["agents"]] == [True] * 5 + [False]
    assert info["control"]["lambda"] == 37 and "lam" not in info["control"] and info["simulation"]["t1"] == 10


def test_list_prints_the_builtins():
    code, stdout, _ = call("list")
    assert code == EXIT_OK
    names = [line.split(":", 1)[0] for line in stdout.splitlines()]
    strategies = ["net-continuous", "net-event", "net-intermittent", "net-lossy", "net-model",
                  "net-paper", "net-periodic", "net-sampled-hold"]
    assert names == sorted(strategies + ["obs-event", "obs-lossy", "panda-event",
                                         "panda-fig4"]) + BUILTINS


# --- bad input ----------------------------------------------------------------------------
def _one_error_line(stderr):
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("armsync: error: ")
    return lines[0]


@pytest.mark.parametrize("command", ["run", "show"])
def test_bad_scenario_exits_2_with_one_line(files, tmp_path, command):
    extra = ["--out", tmp_path / "out"] if command == "run" else []
    code, stdout, stderr = call(command, files["bad"], *extra)
    assert code == EXIT_BAD_INPUT
    line = _one_error_line(stderr)
    assert line.startswith("armsync: error: control.lambda = -1")
    assert not (tmp_path / "out").exists()


def test_bad_scenario_as_a_subprocess(files, tmp_path):
    # The console entry: the exit code reaches the shell and no traceback is printed.
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    proc = subprocess.run(
        [sys.executable, "-m", "armsync.cli", "run", str(files["bad"]), "--out",
         str(tmp_path / "out")],
        capture_output=True, text=True, env=env, timeout=120,
    )
    assert proc.returncode == EXIT_BAD_INPUT, proc.stderr
    assert "Traceback" not in proc.stderr
    assert _one_error_line(proc.stderr).startswith("armsync: error: control.lambda = -1")
    assert proc.stdout == ""


@pytest.mark.parametrize("source, message", [
    ("missing.toml", "does not exist"),
    ("no-such-scenario", "neither a file nor a built-in"),
])
def test_missing_scenario_exits_2(tmp_path, source, message):
    code, _, stderr = call("run", tmp_path / source, "--out", tmp_path / "out", "--quiet")
    assert code == EXIT_BAD_INPUT
    assert message in _one_error_line(stderr)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("settle", ["3", "-0.5", "nan"])
def test_settle_time_outside_the_horizon_exits_2(files, tmp_path, settle):
    code, stdout, stderr = call("run", files["short"], "--out", tmp_path / "out",
                                "--settle-time", settle, "--quiet")
    assert code == EXIT_BAD_INPUT
    line = _one_error_line(stderr)
    assert line.startswith("armsync: error: --settle-time") and "[0, 2.5]" in line
    assert stdout == "" and not (tmp_path / "out").exists()  # rejected before simulating


def test_unknown_option_value_is_an_argparse_error(files, tmp_path):
    with pytest.raises(SystemExit) as exc, redirect_stderr(io.StringIO()):
        main(["run", str(files["short"]), "--out", str(tmp_path), "--inverse", "bogus"])
    assert exc.value.code == EXIT_BAD_INPUT


def test_run_metrics_only_keeps_the_metrics_and_drops_the_trajectory(files, tmp_path):
    full, reduced = tmp_path / "full", tmp_path / "metrics"
    assert call("run", files["short"], "--out", full, "--quiet")[0] == 0
    code, stdout, _ = call("run", files["short"], "--out", reduced, "--save", "metrics",
                           "--quiet")
    assert code == 0, stdout
    a, b = read_metrics(full), read_metrics(reduced)
    for key in ("max_error_after_t0", "final_error", "rms_error", "control_effort",
                "min_manipulability"):
        assert b["overall"][key] == pytest.approx(a["overall"][key], rel=CROSS_FILE_RTOL)
    with xr.open_dataset(reduced / "result.nc") as ds:
        # joint_units: the unit of each joint (from q0's shape; no task_units without x).
        assert {"error", "effort", "manipulability", "work", "joint_units"} \
            | PASSAGE_VARIABLES | LOG_VARIABLES | SCENARIO_VARIABLES == set(ds.data_vars)
    code, _, err = call("run", files["short"], "--out", tmp_path / "x", "--save", "metrics",
                        "--csv", "--quiet")
    assert code == 2 and "--csv needs the trajectory" in err


def test_run_prints_the_traffic_per_kind_of_channel(csv_run):
    _, stdout, out = csv_run
    lines = stdout.splitlines()
    (k,) = [i for i, ln in enumerate(lines) if ln.startswith("max ||x_i - x_d||")]
    # law (9) streams x_d and every s_j in work time: 62 % of the 2.5 s (1.55 s a channel).
    assert lines[k + 1] == ("traffic: leader 62 % of the 1 kHz stream (9300 messages, 0 lost),"
                            " neighbours 62 % (10850 messages, 0 lost);"
                            " all 13 channels together 62 %")
    comm = read_metrics(out)["communication"]
    assert comm["summary"]["leader"]["channels"] == 6
    assert comm["summary"]["neighbour"]["traffic_mean"] == pytest.approx(0.62, rel=1e-12)
    assert len(comm["channels"]) == 6 + 7  # leader -> each agent, one per edge of Fig. 2


# --- exosystem ----------------------------------------------------------------------------
PAPER_XD = ["2*sin(3*t + 1)", "cos(2*t + 6)"]
# x_d of the printed table against the expressions: a least-squares fit exact to 1e-9 of
# its scale (armsync.exosystem.FIT_RTOL), written with repr() of float64.
EXOSYSTEM_ATOL = 1e-9


@pytest.mark.parametrize("omegas, exprs, t0", [
    (["3", "2"], PAPER_XD, "0"),
    (["1", "2.5"], ["1.5 + 0.2*cos(t) - 0.1*sin(2.5*t)", "0.9 + 0.2*sin(t + 0.3)"], "1.5"),
])
def test_exosystem_prints_a_desired_table_that_reproduces_x_d(omegas, exprs, t0):
    import numpy as np

    from armsync.desired import Trajectory

    argv = ["exosystem", *[a for w in omegas for a in ("--omega", w)], *exprs, "--t0", t0]
    code, stdout, stderr = call(*argv)
    assert code == EXIT_OK, stderr
    table = tomllib.loads(stdout)["desired"]
    assert table["kind"] == "exosystem" and table["t0"] == float(t0)
    assert len(table["w0"]) == 1 + 2 * len(omegas) and len(table["C"]) == 2
    # The table as a scenario's [desired]: the paper-fig4 file with its x_d replaced.
    text = fig4_toml()
    start = text.index("[desired]")
    end = text.index("\n[", start + 1)
    scenario = load_scenario_text(text[:start] + stdout + text[end:])
    exact = Trajectory.from_expressions(exprs)
    for t in (0.0, 0.37, 1.0, 2.2, 7.9):
        np.testing.assert_allclose(np.asarray(scenario.desired.position(t)),
                                   np.asarray(exact.position(t)), rtol=0, atol=EXOSYSTEM_ATOL)


def load_scenario_text(text):
    from armsync.scenario import load_scenario

    return load_scenario(tomllib.loads(text))


def test_exosystem_of_the_paper_x_d_is_the_docs_example():
    code, stdout, _ = call("exosystem", "--omega", "3", "--omega", "2", *PAPER_XD)
    assert code == EXIT_OK
    table = tomllib.loads(stdout)["desired"]
    assert table["S"][1][2] == 3.0 and table["S"][3][4] == 2.0
    assert table["w0"] == [1.0, 0.0, 1.0, 0.0, 1.0]  # (1, sin 0, cos 0, sin 0, cos 0)


@pytest.mark.parametrize("exprs, message", [
    (["2*sin(3*t + 1)", "t**2"], "is not a sum of sinusoids at omegas = [3.0]"),
    (["2*sin(3*t + 1)", "cos(2*t + 6)"], "is not a sum of sinusoids"),  # omega 2 missing
    (["2*sin(3*t + 1", "t"], "is not a valid expression"),
])
def test_exosystem_of_other_expressions_exits_2_with_the_expression_error(exprs, message):
    code, stdout, stderr = call("exosystem", "--omega", "3", *exprs)
    assert code == EXIT_BAD_INPUT
    assert message in _one_error_line(stderr)
    assert stdout == ""


def test_exosystem_needs_an_omega():
    with pytest.raises(SystemExit) as exc, redirect_stderr(io.StringIO()):
        main(["exosystem", "sin(t)", "cos(t)"])
    assert exc.value.code == EXIT_BAD_INPUT
