"""Resume that checks what it trusts (armsync.sweep.run_sweep): every chunk file is checked
against its record in sweep.json (rows, schema, size, sha256) and a bad one is rerun with a
line saying why; a folder holding another sweep is refused naming what differs; the rate
counts this call's work only; the end summary."""

import json

import numpy as np
import pandas as pd
import pytest

from armsync.errors import ScenarioError
from armsync.scenario import load_scenario
from armsync.sweep import format_summary, parse_vary, run_sweep
from armsync.sweep.chunks import check_file, chunk_name, chunk_path, sweep_differences
from armsync.sweep.progress import QUANTILES, SweepProgress

VARIES = ("control.k=200,335", "agents[2].q0[1]=perturb(0.01)")
RUNS = 2          # per grid point: 4 runs, 2 chunks of 2
TIMING = ["compile_s", "chunk_run_s"]


def scenario(t1=0.1):
    sc = load_scenario("paper-fig4").with_inverse("damped")
    return sc.replace({"simulation.t0": 0.0, "simulation.t1": t1, "output.settle_time": 0.0})


def sweep(out, *, runs=RUNS, seed=0, sc=None, varies=VARIES, **kw):
    lines = []
    summary = run_sweep(sc or scenario(), [parse_vary(v) for v in varies], out, runs=runs,
                        seed=seed, chunk_size=2, workers=1, progress=False, log=lines.append,
                        **kw)
    return summary, lines


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    out = tmp_path_factory.mktemp("resume") / "sweep"
    summary, _ = sweep(out)
    return out, summary, pd.read_parquet(out / "runs.parquet")


def table_of(out):
    return pd.read_parquet(out / "runs.parquet").drop(columns=TIMING)


def damage(path, how):
    frame = pd.read_parquet(path)
    if how == "truncated":
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])
    elif how == "unreadable":
        path.write_bytes(b"not parquet" * (path.stat().st_size // 11 + 1))  # not shorter
    elif how == "rows":
        frame.iloc[:1].to_parquet(path, index=False)
    elif how == "schema":
        frame.assign(final_error=frame["final_error"].astype("float32")).to_parquet(
            path, index=False)
    elif how == "checksum":  # the same rows and schema, other bytes
        frame.to_parquet(path, index=False, compression="gzip")


@pytest.mark.parametrize("how, reason", [
    ("truncated", "truncated"), ("unreadable", "unreadable (ArrowInvalid"),
    ("rows", "wrong row count (1 rows, the manifest says 2)"),
    ("schema", "wrong schema (differs in final_error)"), ("checksum", "checksum mismatch")])
def test_a_bad_chunk_is_detected_and_rerun(done, how, reason):
    out, _, table = done
    damage(chunk_path(out, chunk_name(1)), how)
    summary, lines = sweep(out)
    assert summary["chunks_run"] == 1
    assert any(line.startswith("chunk-00001: " + reason) for line in lines), lines
    pd.testing.assert_frame_equal(table.drop(columns=TIMING), table_of(out))
    record = json.loads((out / "sweep.json").read_text())["chunks"][chunk_name(1)]
    assert check_file(out, record, chunk_name(1)) is None      # the new file is recorded


def test_a_whole_resume_solves_nothing_and_reports_no_rate(done):
    out, _, _ = done
    summary, lines = sweep(out)
    assert summary["chunks_run"] == 0
    assert summary["work"]["runs_solved"] == 0 and summary["work"]["runs_resumed"] == 4
    assert summary["work"]["runs_per_s"] is None
    assert "0 solved" in format_summary(summary) and "runs/s" not in format_summary(summary)
    assert any("resuming: 2 of 2 chunks" in line for line in lines)


def test_files_sweep_json_does_not_list_yet_are_trusted_by_the_record_beside_them(done):
    # A client killed within a second of a task's end leaves the task's file and its record
    # (chunks/NAME.json) but not sweep.json's entry: the next run checks the file against
    # that record and keeps it, rather than solving it again.
    out, _, table = done
    manifest = json.loads((out / "sweep.json").read_text())
    manifest["chunks"] = {}
    (out / "sweep.json").write_text(json.dumps(manifest))
    summary, lines = sweep(out)
    assert summary["chunks_run"] == 0 and summary["work"]["runs_resumed"] == 4, lines
    pd.testing.assert_frame_equal(table.drop(columns=TIMING), table_of(out))
    # a record that does not match its file is no alibi: the file is run again
    manifest["chunks"] = {}
    (out / "sweep.json").write_text(json.dumps(manifest))
    beside = chunk_path(out, chunk_name(0)).with_suffix(".json")
    record = json.loads(beside.read_text())
    beside.write_text(json.dumps({**record, "sha256": "0" * 64}))
    summary, lines = sweep(out)
    assert summary["chunks_run"] == 1
    assert any(line.startswith("chunk-00000: checksum mismatch") for line in lines), lines


def test_a_partial_resume_counts_only_its_own_runs(done):
    out, _, _ = done
    chunk_path(out, chunk_name(0)).unlink()
    summary, _ = sweep(out)
    assert summary["work"]["runs_solved"] == 2 and summary["work"]["runs_resumed"] == 2


def test_the_refusal_names_what_differs(done):
    out, _, _ = done
    with pytest.raises(ScenarioError, match=r"--runs 3 != 2") as err:
        sweep(out, runs=3)
    assert "--seed" not in str(err.value) and "--vary" not in str(err.value)
    with pytest.raises(ScenarioError, match=r"--seed 1 != 0") as err:
        sweep(out, seed=1)
    assert "--runs" not in str(err.value) and "--vary" not in str(err.value)
    with pytest.raises(ScenarioError, match=r"scenario simulation.t1: 0.2 != 0.1"):
        sweep(out, sc=scenario(t1=0.2))
    with pytest.raises(ScenarioError, match=r"--vary \[control.k=200,300, "):
        sweep(out, varies=("control.k=200,300", VARIES[1]))


def test_differences_of_nested_scenario_tables():
    a = dict(scenario={"control": {"k": [1.0]}, "solver": {"rtol": 1e-9}}, runs=1, seed=0)
    b = dict(scenario={"control": {"k": [2.0]}, "solver": {}}, runs=1, seed=0)
    assert sweep_differences(a, b) == ["scenario control.k: [2.0] != [1.0]",
                                       "scenario solver.rtol: (unset) != 1e-09"]
    assert sweep_differences(a, a) == []


def test_folders_that_are_not_this_sweeps_are_refused(tmp_path):
    legacy = tmp_path / "legacy"
    legacy.mkdir()
    (legacy / "sweep.json").write_text(json.dumps({"key": "abc", "varies": list(VARIES)}))
    with pytest.raises(ScenarioError, match="older armsync"):
        sweep(legacy)
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "sweep.json").write_text("{not json")
    with pytest.raises(ScenarioError, match="its sweep.json cannot be read"):
        sweep(broken)
    afile = tmp_path / "afile"
    afile.write_text("x")
    with pytest.raises(ScenarioError, match="is not a folder"):
        sweep(afile)
    for folder in (legacy, broken):  # refused before anything was written
        assert sorted(p.name for p in folder.iterdir()) == ["sweep.json"]


def test_the_summary_holds_quantiles_worst_runs_and_counts(done):
    _, summary, table = done
    assert summary["status_counts"] == {"ok": 4}
    q = summary["quantiles"]["max_error_after_t0"]
    assert list(q) == ["n"] + [f"{p * 100:g}%" for p in QUANTILES] and q["n"] == 4
    values = table["max_error_after_t0"].to_numpy()
    assert q["0%"] == values.min() and q["100%"] == values.max()
    assert q["50%"] == pytest.approx(np.median(values))
    worst = summary["worst_runs"]
    assert len(worst) == 4 and worst[0]["max_error_after_t0"] == values.max()
    assert [w["max_error_after_t0"] for w in worst] == sorted(values, reverse=True)
    assert "control.k" in worst[0]
    text = format_summary(summary)
    assert "status: ok 4" in text and "max_error_after_t0" in text and "worst runs" in text
    saved = json.loads((done[0] / "sweep.json").read_text())
    assert saved["quantiles"]["max_error_after_t0"]["n"] == 4


def test_progress_counts_resumed_runs_as_done_but_not_as_work():
    bar = SweepProgress(30, resumed=20, resumed_failed=2, enabled=False)
    assert bar.rate() == 0.0 and bar.done == 20 and bar.failed == 2
    bar.finished(5, 1, running=5)
    assert (bar.done, bar.failed, bar.running, bar.solved) == (25, 3, 5, 5)
    assert "running 5, failed 3" in bar.postfix()
    work = bar.close()
    assert work["runs_solved"] == 5 and work["runs_resumed"] == 20


def test_a_worker_rebuilds_the_plan_exactly_from_the_job():
    """Workers rebuild the sweep from the job's specs in full: linspace(100, 400, 8) has
    values that Vary.text()'s 6 digits round (142.857...), which once made a worker's
    columns differ from the client's."""
    from armsync.sweep import plan_sweep
    from armsync.sweep.plan import effective_raw
    from armsync.sweep.tasks import SWEEPS, sweep_of

    sc = scenario()
    varies = [parse_vary("control.k=linspace(100, 400, 8)"),
              parse_vary("agents[2].q0[1]=perturb(0.01)")]
    job = dict(key="rebuild-test", scenario=effective_raw(sc), source=sc.source,
               varies=[v.exact() for v in varies], runs=2, seed=4)
    try:
        _, rebuilt, _, _ = sweep_of(job)
    finally:
        SWEEPS.pop("rebuild-test", None)
    here = plan_sweep(sc, varies, runs=2, seed=4)
    assert list(rebuilt.columns) == list(here.columns)
    for name, values in here.columns.items():
        np.testing.assert_array_equal(rebuilt.columns[name], values, err_msg=name)
    assert rebuilt.columns["control.k"][2] == 100 + 300 / 7     # not 142.857


def test_values_beyond_the_digits_shown_are_a_different_sweep(tmp_path):
    out = tmp_path / "s"
    sweep(out, varies=("control.k=200,335.0000001",), runs=1)
    with pytest.raises(ScenarioError, match="values beyond the 6 digits shown"):
        sweep(out, varies=("control.k=200,335",), runs=1)
