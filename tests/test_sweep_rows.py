"""A sweep's row rebuilds as a scenario (issue 27 item 1): every varied column of
runs.parquet is a dotted path Scenario.replace takes, holding the value the run used; the
rebuilt scenarios, solved as the sweep solved them, give its rows bit for bit, and alone
each agrees with its row to the batch-vs-single round-off."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from armsync.engine import Variation, simulate_batch
from armsync.metrics import run_summary
from armsync.scenario import build_control, build_network, load_scenario, run_scenario
from armsync.sweep import chunk_metrics, parse_vary, run_sweep
from armsync.sweep.rows import scenario_of_row

# A vmapped member against its run alone (tests/test_batch.py: states within 1e-9).
METRICS_ATOL = 1e-8
# Columns of a row that are the run's own numbers (not timings): equal bit for bit.
SAME = ("t_end", "num_steps", "max_error_after_t0", "worst_agent_after_t0",
        "rms_error_after_t0", "final_error", "control_effort", "min_manipulability")


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """paper-fig4 cut to 0.05 s, two runs: lambda on a grid of 2, agent 1's second angle
    perturbed (drawn: its column holds the angle the run used, not the draw)."""
    raw = load_scenario("paper-fig4").raw
    scenario = load_scenario({**raw, "simulation": {**raw["simulation"], "t1": 0.05},
                              "output": {**raw["output"], "settle_time": 0.02}})
    out = tmp_path_factory.mktemp("sweep") / "sw"
    varies = [parse_vary("control.lambda=30,40"), parse_vary("agents[1].q0[2]=perturb(0.01)"),
              parse_vary("control.k[2]=300,310")]
    run_sweep(scenario, varies, out, runs=1, seed=3, workers=1, progress=False,
              log=lambda m: None)
    return scenario, out, pd.read_parquet(out / "runs.parquet")


def test_every_varied_column_is_a_path_replace_takes(sweep):
    scenario, _, table = sweep
    varied = [c for c in table.columns if "." in c]
    assert varied == ["control.lambda", "agents[1].q0[2]", "control.k[2]"]
    for _, row in table.iterrows():
        changed = scenario.replace({c: row[c] for c in varied})
        assert changed.control.lam == row["control.lambda"]
        assert changed.control.k[1] == row["control.k[2]"]
        assert changed.q0[0, 1] == row["agents[1].q0[2]"]
    # the perturbed angle's column is the angle (near q0 = 1.2416), not the draw (near 0)
    assert np.all(np.abs(table["agents[1].q0[2]"] - 1.2416) < 0.1)


def test_rebuilt_rows_solved_as_the_sweep_solved_them_give_its_rows_bit_for_bit(sweep):
    """The rebuilt scenarios carry exactly the sweep's inputs: stacked into one batch of the
    chunk's width (save = "metrics", the rows' step budget), as the sweep's task solved
    them, they give the rows' values bit for bit."""
    import json

    scenario, out, table = sweep
    job = json.loads((out / "sweep.json").read_text())
    assert len(table) == 4 and job["n_chunks"] == 1
    rebuilt = [scenario_of_row(out, int(run)) for run in table["run"]]
    width = job["chunk_size"]
    pad = [rebuilt[-1]] * (width - len(rebuilt))
    members = rebuilt + pad
    variation = Variation(q0=np.stack([s.q0 for s in members]),
                          dq0=np.stack([s.dq0 for s in members]),
                          k=np.stack([s.control.k for s in members]),
                          lam=np.array([s.control.lam for s in members]),
                          c=np.array([s.control.c for s in members]),
                          desired_params=np.stack([np.asarray(s.desired.params)
                                                   for s in members]))
    solver = dataclasses.replace(scenario.solver, max_steps=int(table["step_budget"][0]))
    batch = simulate_batch(build_network(scenario), build_control(scenario),
                           scenario.schedule, scenario.desired, scenario.t_span, variation,
                           q0=scenario.q0, dq0=scenario.dq0, solver=solver,
                           save_dt=scenario.save_dt, mode=job["mode"], save="metrics")
    rows = chunk_metrics(scenario, batch, variation)
    for key in SAME + ("status",):
        np.testing.assert_array_equal(np.asarray(rows[key])[:len(table)], table[key],
                                      err_msg=key)


def test_a_rebuilt_row_rerun_alone_agrees_with_its_row(sweep):
    """Alone (run_scenario) a rebuilt row's scenario is the same run up to the round-off by
    which a vmapped solve differs from a single one (tests/test_batch.py's tolerances)."""
    _, out, table = sweep
    for _, row in table.iterrows():
        rebuilt = scenario_of_row(out, int(row["run"]))
        assert rebuilt.control.lam == row["control.lambda"]
        result = run_scenario(rebuilt.replace({"output.save": "metrics"}))
        assert result.status.code == row["status"] and result.t[-1] == row["t_end"]
        summary = run_summary(result.t, result.error[None], result.manipulability[None],
                              result.effort[-1][None], rebuilt.settle_time, None)
        for key in ("max_error_after_t0", "final_error", "min_manipulability"):
            assert np.asarray(summary[key])[0] == pytest.approx(row[key], rel=0,
                                                                abs=METRICS_ATOL), key


def test_a_run_the_sweep_does_not_hold_is_refused(sweep):
    from armsync.errors import ScenarioError

    _, out, _ = sweep
    with pytest.raises(ScenarioError, match="run 9: the sweep in .* has no such run; "
                                            "expected one of 0..3"):
        scenario_of_row(out, 9)
