"""Stragglers of a sweep (armsync.sweep.run_sweep): a member that needs far more steps than
its chunk's others spends the first pass's budget, is re-queued alone with the full budget
and ends ``max_steps`` there, while its chunk's other members finish ``ok``; and the chunk
layout that gives every worker work."""


import pandas as pd
import pytest

from armsync.scenario import load_scenario
from armsync.sweep import chunk_layout, format_summary, parse_vary, run_sweep
from armsync.sweep.chunks import chunk_path, retry_name

# paper-fig4 (damped inverse) over 0.1 s: k = 200 and 335 take about 100-150 steps; k = 1e7
# makes the closed loop stiff (k/M ~ 1e7 1/s against Dopri8's stability interval), so an
# explicit solver needs tens of thousands of steps: the straggler.
GAINS = "control.k=200,335,1e7"
STRAGGLER = 2
FIRST_PASS = 1000      # well above the others' steps, far below the straggler's
FULL_BUDGET = 3000


def scenario():
    sc = load_scenario("paper-fig4").with_inverse("damped")
    return sc.replace({"simulation.t0": 0.0, "simulation.t1": 0.1, "output.settle_time": 0.0})


@pytest.fixture(scope="module")
def straggler_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("stragglers") / "sweep"
    lines = []
    summary = run_sweep(scenario(), [parse_vary(GAINS)], out, chunk_size=3, workers=1,
                        max_steps=FULL_BUDGET, first_pass_steps=FIRST_PASS, progress=False,
                        log=lines.append)
    return out, summary, pd.read_parquet(out / "runs.parquet"), lines


def test_the_straggler_ends_max_steps_and_its_chunk_mates_finish_ok(straggler_sweep):
    out, summary, table, lines = straggler_sweep
    assert summary["n_chunks"] == 1                     # all three in one chunk
    slow = table.iloc[STRAGGLER]
    assert slow["status"] == "max_steps" and bool(slow["requeued"])
    assert slow["num_steps"] == slow["step_budget"] == FULL_BUDGET
    assert f"{FULL_BUDGET} steps" in slow["status_message"]
    others = table.drop(index=STRAGGLER)
    assert set(others["status"]) == {"ok"} and not others["requeued"].any()
    assert (others["num_steps"] < FIRST_PASS).all() and (others["step_budget"] == FIRST_PASS).all()
    assert summary["status_counts"] == {"ok": 2, "max_steps": 1}
    assert summary["stragglers"]["runs"] == [STRAGGLER]
    assert chunk_path(out, retry_name(STRAGGLER)).exists()
    assert any("re-queued" in line for line in lines), lines
    text = format_summary(summary)
    assert "stragglers: 1 re-queued" in text and "max_steps 1" in text


def test_a_lost_retry_file_is_rerun_alone(straggler_sweep):
    out, _, table, _ = straggler_sweep
    chunk_path(out, retry_name(STRAGGLER)).unlink()
    lines = []
    again = run_sweep(scenario(), [parse_vary(GAINS)], out, chunk_size=3, workers=1,
                      max_steps=FULL_BUDGET, first_pass_steps=FIRST_PASS, progress=False,
                      log=lines.append)
    assert again["chunks_run"] == 0 and again["work"]["runs_solved"] == 1
    assert any(retry_name(STRAGGLER) in line and "missing" in line for line in lines), lines
    timing = ["compile_s", "chunk_run_s"]
    pd.testing.assert_frame_equal(table.drop(columns=timing),
                                  pd.read_parquet(out / "runs.parquet").drop(columns=timing))


def test_a_time_budget_that_buys_no_more_steps_keeps_the_first_pass_row(tmp_path):
    # 1 microsecond buys no step at any machine's speed: the straggler is not re-queued.
    lines = []
    summary = run_sweep(scenario(), [parse_vary(GAINS)], tmp_path / "s", chunk_size=3,
                        workers=1, max_steps=FULL_BUDGET, first_pass_steps=FIRST_PASS,
                        time_budget=1e-6, progress=False, log=lines.append)
    table = pd.read_parquet(tmp_path / "s" / "runs.parquet")
    slow = table.iloc[STRAGGLER]
    assert slow["status"] == "max_steps" and slow["num_steps"] == FIRST_PASS
    assert not slow["requeued"] and summary["stragglers"]["requeued"] == 0
    assert any(f"run {STRAGGLER}" in line and "time budget" in line for line in lines), lines
    assert set(table.drop(index=STRAGGLER)["status"]) == {"ok"}


@pytest.mark.parametrize("runs, chunk, workers, expected", [
    (200, 256, 2, (100, 2)),     # the case: was one chunk on one core
    (1000, 256, 2, (250, 4)),    # 4 even chunks, not 256 x 3 + 232
    (600, 256, 2, (150, 4)),     # 3 chunks rounded up to a multiple of the workers
    (5, 256, 16, (1, 5)),        # fewer runs than workers: one run a chunk
    (4, 2, 1, (2, 2)),
    (10_000, 256, 2, (250, 40)),
])
def test_chunk_layout_gives_every_worker_work(runs, chunk, workers, expected):
    size, count = chunk_layout(runs, chunk, workers)
    assert (size, count) == expected
    assert size <= chunk and size * count >= runs > size * (count - 1)
    assert count >= min(runs, workers)


def test_first_pass_budget_follows_the_scenarios_own_run(monkeypatch):
    # The default first pass is PILOT_FACTOR x the steps of the scenario's own run, at least
    # FIRST_PASS_STEPS, at most the full budget; chunks of one member and stacked chunks
    # get the full budget (nobody waits for them / one shared step sequence).
    from armsync.sweep import run as sweep_run

    calls = []

    def pilot(scenario):
        calls.append(scenario)
        return 54_000  # net-periodic's runs: more than FIRST_PASS_STEPS each

    monkeypatch.setattr(sweep_run, "pilot_steps", pilot)
    quiet = dict(log=lambda *_: None)
    full = 2_000_000
    assert sweep_run.first_pass_budget("s", full, 8, None, **quiet) == 5 * 54_000
    assert sweep_run.first_pass_budget("s", 100_000, 8, None, **quiet) == 100_000
    assert sweep_run.first_pass_budget("s", full, 1, None, **quiet) == full
    assert sweep_run.first_pass_budget("s", full, 8, None, mode="stack", **quiet) == full
    assert sweep_run.first_pass_budget("s", full, 8, 3_000, **quiet) == 3_000
    assert len(calls) == 2  # the pilot runs only where it decides the budget
    monkeypatch.setattr(sweep_run, "pilot_steps", lambda scenario: 1_000)
    assert sweep_run.first_pass_budget("s", full, 8, None, **quiet) \
        == sweep_run.FIRST_PASS_STEPS
    monkeypatch.setattr(sweep_run, "pilot_steps", lambda scenario: None)  # pilot stopped
    assert sweep_run.first_pass_budget("s", full, 8, None, **quiet) \
        == sweep_run.FIRST_PASS_STEPS
