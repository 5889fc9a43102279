"""`armsync batch` over channel parameters of the networked law: ``--vary
control.leader.NAME=SPEC`` / ``control.neighbours.NAME=SPEC`` reach the law's channels, each
row carries the run's traffic, a member equals its single run, and bad input is refused
before anything is compiled, naming the ``--vary`` argument."""

import tomllib

import numpy as np
import pandas as pd
import pytest
from test_networked import scenario_text

from armsync.errors import ScenarioError
from armsync.metrics import compute_metrics
from armsync.scenario import load_scenario, run_scenario
from armsync.sweep import parse_vary, plan_sweep, run_sweep
from armsync.sweep.run import TRAFFIC_COLUMNS, traffic_columns

# A member of a vmapped batch against the same run alone: the same operations in a batched
# order agree to round-off, which the adaptive controller may amplify a little (the
# networked law's batch equals its single runs to 1e-9 rad over 2 s, test_networked_
# strategies); the final error moves by no more than the states (Lipschitz ~1).
FINAL_ERROR_ATOL = 1e-8
THRESHOLDS = (0.002, 0.02)


def text(threshold=0.01, leader=None, neighbours='send = "continuous"', t1=1.0):
    leader = leader or (f'send = "event"\nthreshold = {threshold}\nmin_interval = 0.01\n'
                        'predictor = "first-order"')
    body = scenario_text(leader, neighbours)
    assert "t1 = 2.01" in body
    return body.replace("t1 = 2.01", f"t1 = {t1}")


def scenario(**kw):
    return load_scenario(tomllib.loads(text(**kw)))


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "net"
    varies = [parse_vary("control.leader.threshold=0.002,0.02"),
              parse_vary("agents.q0=perturb(0.01)")]
    summary = run_sweep(scenario(), varies, out, runs=2, chunk_size=2, workers=1, progress=False)
    return out, varies, summary, pd.read_parquet(out / "runs.parquet")


def test_rows_carry_the_traffic_and_a_smaller_threshold_sends_more(sweep):
    _, _, summary, table = sweep
    assert summary["n_runs"] == 4 and set(table["status"]) == {"ok"}
    assert set(TRAFFIC_COLUMNS) <= set(table.columns)
    assert table["control.leader.threshold"].tolist() == [0.002, 0.002, 0.02, 0.02]
    small, large = (table[table["control.leader.threshold"] == th] for th in THRESHOLDS)
    assert small["leader_sent"].min() > large["leader_sent"].max()
    # Leader messages: 3 channels, at most one per min_interval (0.01 s) after message 0.
    assert np.all(table["leader_sent"] <= 3 * (1 + 100))
    np.testing.assert_allclose(table["leader_traffic"], table["leader_sent"] / 3 / 1000.0)
    # The neighbours stream: 4 edges at the reference rate over 1 s, nothing lost.
    np.testing.assert_allclose(table["neighbour_sent"], 4 * 1000.0)
    np.testing.assert_allclose(table["neighbour_traffic"], 1.0)
    assert np.all(table[["leader_lost", "neighbour_lost"]].to_numpy() == 0)


def test_a_member_equals_its_single_run(sweep):
    _, _, _, table = sweep
    for r in (0, 3):
        row = table.iloc[r]
        single = scenario(threshold=row["control.leader.threshold"])
        q0 = np.array([[row[f"agents[{i}].q0[{j}]"] for j in (1, 2)] for i in (1, 2, 3)])
        assert not np.array_equal(q0, single.q0)  # perturbed
        result = run_scenario(single.replace({"agents.q0": q0}))
        assert result.status.code == row["status"] == "ok"
        lead = result.communication.summary()["leader"]
        assert row["leader_sent"] == lead["sent"]
        assert row["leader_traffic"] == pytest.approx(lead["traffic_mean"], rel=1e-12)
        alone = compute_metrics(result, settle_time=single.settle_time)["overall"]
        assert row["final_error"] == pytest.approx(alone["final_error"], rel=0,
                                                   abs=FINAL_ERROR_ATOL)


def test_a_resumed_sweep_keeps_its_columns(sweep):
    out, varies, _, table = sweep
    sc = scenario()
    (out / "chunks" / "chunk-00001.parquet").unlink()
    again = run_sweep(sc, varies, out, runs=2, chunk_size=2, workers=1, progress=False)
    assert again["chunks_run"] == 1
    resumed = pd.read_parquet(out / "runs.parquet")
    timing = ["compile_s", "chunk_run_s"]
    pd.testing.assert_frame_equal(table.drop(columns=timing), resumed.drop(columns=timing))
    # A chunk rewritten behind the sweep's back (here without its traffic columns) no longer
    # matches its record in sweep.json: it is rerun, and the table keeps one schema.
    first = out / "chunks" / "chunk-00000.parquet"
    pd.read_parquet(first).drop(columns=list(TRAFFIC_COLUMNS)).to_parquet(first, index=False)
    lines = []
    again = run_sweep(sc, varies, out, runs=2, chunk_size=2, workers=1, progress=False,
                      log=lines.append)
    assert again["chunks_run"] == 1
    assert any("chunk-00000" in line and "schema" in line for line in lines), lines
    rerun = pd.read_parquet(out / "runs.parquet")
    pd.testing.assert_frame_equal(table.drop(columns=timing), rerun.drop(columns=timing))


def test_laws_without_a_log_add_no_columns():
    assert traffic_columns(None) == {} and traffic_columns([None, None]) == {}


def test_the_values_reach_the_law_and_a_constant_delay_stays_constant():
    sc = scenario(leader='send = "periodic"\nperiod = 0.05\ndelay = 0.01')
    plan = plan_sweep(sc, [parse_vary("control.leader.delay=0.02,0.05"),
                           parse_vary("control.leader.loss=uniform(0, 0.5)")], runs=3)
    law = plan.variation.law
    np.testing.assert_array_equal(law["leader.link.delay"], [0.02] * 3 + [0.05] * 3)
    np.testing.assert_array_equal(law["leader.link.delay_max"], law["leader.link.delay"])
    assert np.all((law["leader.link.loss"] >= 0) & (law["leader.link.loss"] < 0.5))
    np.testing.assert_array_equal(plan.columns["control.leader.loss"], law["leader.link.loss"])
    plan = plan_sweep(scenario(neighbours='send = "periodic"\nperiod = 0.02'),
                      [parse_vary("control.neighbours.period=0.01,0.03")])
    assert plan.variation.law == {"neighbours.link.period": pytest.approx([0.01, 0.03])}


@pytest.mark.parametrize("base, vary, match", [
    ("paper-fig4", "control.leader.threshold=0.01,0.02",
     r"control.leader.threshold=0.01,0.02'.*law = 'networked'.*the scenario's law is "
     "'intermittent'"),
    (None, "control.leader.threshold=-0.01,0.02",
     r"control.leader.threshold=-0.01,0.02'.*threshold = -0.01: expected >= 0"),
    (None, "control.leader.loss=0.5,1.5",
     r"control.leader.loss=0.5,1.5'.*loss = 1.5: expected in \[0, 1\]"),
    (None, "control.leader.period=0,0.1", r"control.leader.period=0,0.1'.*expected > 0"),
    (None, "control.leader.quantum=linspace(-1, 1, 3)", r"quantum = -1: expected >= 0"),
    (None, "control.leader.loss=normal(0.1, 0.01)", r"loss=normal.*normal\(M, S\) is unbounded"),
    (None, "control.leader.min_interval=uniform(0, 0.1)", r"min_interval = 0: expected > 0"),
    ('send = "periodic"\nperiod = 0.05', "control.leader.threshold=0.01,0.02",
     r"control.leader.threshold=0.01,0.02'.*send = 'periodic' does not use threshold; it "
     "uses period, delay"),
    ('send = "continuous"', "control.leader.delay=0.01",
     r"send = 'continuous' does not use delay; it streams the exact value"),
    (None, "control.leader.delay=0.005,0.02",
     r"control.leader.delay=0.005,0.02'.*delay 0.02 s: longer than the least time between "
     r"messages of control.leader \(min_interval = 0.01 s\)"),
    ('send = "periodic"\nperiod = 0.05\ndelay = 0.02',
     "control.leader.period=0.1,0.01", r"control.leader.period=0.1,0.01'.*delay 0.02 s.*"
     r"\(period = 0.01 s\)"),
    ('send = "periodic"\nperiod = 0.05\ndelay = 0.02\ndelay_max = 0.04',
     "control.leader.delay_max=0.03,0.01", r"delay_max = 0.01 s with delay = 0.02 s"),
    (None, "control.leader.offset=0.1", r"control.leader.offset cannot be varied; expected "
     "control.leader.NAME with NAME one of threshold"),
])
def test_bad_channel_variations_name_the_argument(base, vary, match):
    sc = load_scenario(base) if base and "send" not in base else scenario(leader=base)
    with pytest.raises(ScenarioError, match=match):
        plan_sweep(sc, [parse_vary(vary)])
