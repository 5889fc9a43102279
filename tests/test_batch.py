"""Batched runs (armsync.engine.simulate_batch) and sweeps (armsync.sweep): same answers as single runs,
per-run statuses, chunked and resumable output."""

import dataclasses
import os

import numpy as np
import pandas as pd
import pytest

from armsync.engine import Variation, clear_compiled, jacobian_measures, simulate_batch
from armsync.errors import ScenarioError, SimulationError
from armsync.scenario import build_control, build_network, load_scenario, run_scenario
from armsync.metrics import compute_metrics
from armsync.sweep import chunk_metrics, parse_vary, plan_sweep, run_sweep

# A member of a batch takes its own adaptive steps, like a single run; the same
# floating-point operations in a different (batched) order agree to round-off, which the
# adaptive controller can amplify over a run. 1e-9 m over 0.3 s is far below tolerance.
BATCH_VS_SINGLE_ATOL = 1e-9
# The same round-off can tip one accept/reject decision of the step-size controller: member
# and single run then differ by a step or two (measured: 421 against 423 rejected-step
# pairs apart). The members' own counts (about 420, 290, 170 here) differ by far more, so
# this still shows that each member takes its own steps.
STEP_COUNT_SLACK = 2
# Metrics of a sweep row against those of the same run alone: one computation
# (armsync.metrics.run_summary) on states that agree to BATCH_VS_SINGLE_ATOL; errors and
# |det J| move by no more than the states (Lipschitz constants ~1 here), the effort
# (~1e3 N^2 m^2 s) by a relative 1e-9 of itself.
METRICS_ATOL, EFFORT_RTOL = 1e-8, 1e-7


def short(name, t1=0.3, inverse=None):
    sc = load_scenario(name)
    if inverse:
        sc = sc.with_inverse(inverse)
    return sc.replace({"simulation.t0": 0.0, "simulation.t1": t1, "output.settle_time": 0.0})


def batch(sc, variation, **kw):
    return simulate_batch(build_network(sc), build_control(sc), sc.schedule, sc.desired,
                          sc.t_span, variation, q0=sc.q0, dq0=sc.dq0, solver=sc.solver,
                          save_dt=sc.save_dt, **kw)


def test_members_equal_single_runs():
    sc = short("paper-fig4", inverse="damped")
    rng = np.random.default_rng(1)
    q0 = sc.q0[None] + rng.normal(scale=0.03, size=(3, 6, 2))
    k = np.where(sc.control.pinned, 1.0, 0.0) * np.array([335.0, 200.0, 100.0])[:, None]
    variation = Variation(q0=q0, k=k, lam=np.array([37.0, 30.0, 25.0]))
    res = batch(sc, variation)
    rows = chunk_metrics(sc, res, dataclasses.replace(
        variation, desired_params=np.tile(np.asarray(sc.desired.params), (3, 1))))
    for r in range(3):
        raw = dict(sc.raw)
        single = sc.replace({"agents.q0": q0[r], "control.k": k[r],
                             "control.lambda": [37.0, 30.0, 25.0][r]})
        ref = run_scenario(single)
        np.testing.assert_allclose(res.q[r], ref.q, atol=BATCH_VS_SINGLE_ATOL)
        assert res.status[r].code == ref.status.code == "ok"
        assert abs(res.num_steps[r] - ref.stats["num_steps"]) <= STEP_COUNT_SLACK
        alone = compute_metrics(ref, settle_time=sc.settle_time)["overall"]
        for key in ("max_error_after_t0", "rms_error_after_t0", "final_error",
                    "min_manipulability"):
            assert rows[key][r] == pytest.approx(alone[key], rel=0, abs=METRICS_ATOL), key
        assert rows["control_effort"][r] == pytest.approx(alone["control_effort"],
                                                          rel=EFFORT_RTOL)
        assert rows["worst_agent_after_t0"][r] == alone["worst_agent_after_t0"]
        del raw


def test_one_singular_member_does_not_spoil_the_others():
    # Exact inverse, singular watch on, to 1.16 s. Member 1 runs the paper's schedule: its
    # arms pass det J = 0 in the rest (0.6, 1.15) s, which is legal, and it completes.
    # Member 2 works on [0, 1.1] s: there unpinned agent 6, coupled, is driven to a singular
    # configuration at 0.7202 s, in work time.
    sc = short("paper-fig4", t1=1.16)
    starts, ends = (np.asarray(a) for a in sc.schedule.as_arrays(*sc.t_span))
    stretched = ends.copy()
    stretched[0] = 1.1
    res = batch(sc, Variation(work_starts=np.stack([starts, starts]),
                              work_ends=np.stack([ends, stretched])))
    assert res.status[0].code == "ok" and res.t_end[0] == pytest.approx(1.16)
    assert res.status[1].code == "singular" and res.status[1].agent == 6
    assert np.isnan(res.q[1][-1]).all() and np.isfinite(res.q[0]).all()
    ok = run_scenario(sc)
    np.testing.assert_allclose(res.q[0], ok.q, atol=BATCH_VS_SINGLE_ATOL)

    alone = run_scenario(sc.replace({"schedule": {"kind": "explicit",
                                                "work": [[0.0, 1.1], [1.15, 1.8]]}}))
    assert alone.status.code == "singular" and alone.status.agent == 6
    assert res.t_end[1] == pytest.approx(alone.status.t, abs=1e-9)


def test_stack_mode_matches_vmap_to_tolerance():
    sc = short("paper-continuous", t1=0.2, inverse="damped")
    q0 = sc.q0[None] + np.random.default_rng(2).normal(scale=0.02, size=(3, 6, 2))
    a = batch(sc, Variation(q0=q0), mode="vmap")
    b = batch(sc, Variation(q0=q0), mode="stack")
    # different step sequences, each within rtol 1e-11: agree far below 1e-7 rad
    np.testing.assert_allclose(a.q, b.q, atol=1e-7)
    with pytest.raises(SimulationError, match="mode 'stack' needs the same lam"):
        batch(sc, Variation(q0=q0, lam=np.array([30.0, 31.0, 32.0])), mode="stack")


def test_variation_shapes_are_checked():
    sc = short("paper-fig4", inverse="damped")
    with pytest.raises(SimulationError, match=r"variation.k has shape \(2, 5\)"):
        batch(sc, Variation(k=np.ones((2, 5))))
    with pytest.raises(SimulationError, match="different run counts"):
        batch(sc, Variation(k=np.ones((2, 6)), lam=np.ones(3)))


@pytest.mark.parametrize("text, match", [
    ("control.k", "expected FIELD=SPEC"),
    ("control.kk=1,2", "unknown field"),
    ("control.k=uniform(3, 1)", "needs B > A"),
    ("control.k=linspace(1, 2, 0.5)", "integer N"),
    ("agents.q0=1,2", "give a distribution"),
    ("control.c=perturb(0.1)", "initial conditions"),
    ("control.lambda=foo", "not a list of numbers"),
])
def test_bad_vary_specs(text, match):
    with pytest.raises(ScenarioError, match=match):
        parse_vary(text)


def test_plan_grid_times_runs_and_redraws_singular_starts():
    sc = short("paper-fig4")
    plan = plan_sweep(sc, [parse_vary("control.k=100,200"),
                           parse_vary("agents.q0=uniform(-3.14159, 3.14159)")], runs=50, seed=3)
    assert plan.n_runs == 100
    np.testing.assert_array_equal(np.unique(plan.columns["control.k"]), [100.0, 200.0])
    k = plan.variation.k
    assert np.all(k[:, ~sc.control.pinned] == 0)
    arms = build_network(sc).arms
    dets = np.stack([np.abs(np.asarray(jacobian_measures(arms, q))) for q in plan.variation.q0])
    assert dets.min() > 10 * sc.solver.singular_threshold
    with pytest.raises(ScenarioError, match="agent 6 is not pinned"):
        plan_sweep(sc, [parse_vary("control.k[6]=1,2")])


def test_sweep_writes_parquet_and_resumes(tmp_path):
    sc = short("paper-fig4", t1=0.2, inverse="damped")
    varies = [parse_vary("control.k=200,335"), parse_vary("agents[2].q0[1]=perturb(0.01)")]
    out = tmp_path / "sweep"
    s1 = run_sweep(sc, varies, out, runs=2, chunk_size=2, workers=1, progress=False)
    table = pd.read_parquet(out / "runs.parquet")
    assert len(table) == 4 and s1["n_chunks"] == 2
    assert set(table["status"]) == {"ok"}
    assert {"control.k", "agents[2].q0[1]", "max_error_after_t0", "final_error",
            "num_steps", "control_effort"} <= set(table.columns)
    # interrupted: one chunk lost; the rerun computes only that one, with the same rows
    (out / "chunks" / "chunk-00001.parquet").unlink()
    s2 = run_sweep(sc, varies, out, runs=2, chunk_size=2, workers=1, progress=False)
    assert s2["chunks_run"] == 1
    again = pd.read_parquet(out / "runs.parquet")
    pd.testing.assert_frame_equal(table.drop(columns=["compile_s", "chunk_run_s"]),
                                  again.drop(columns=["compile_s", "chunk_run_s"]))
    with pytest.raises(ScenarioError, match="holds a different sweep"):
        run_sweep(sc, [parse_vary("control.k=1,2")], out, workers=1, progress=False)


@pytest.mark.slow  # a LocalCluster of 2 workers, each compiling: ~16-20 s on 2 cores
@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="needs CPU affinity (Linux)")
def test_sweep_workers_are_pinned_one_core_each_and_agree_with_one_process(tmp_path):
    sc = short("paper-fig4", t1=0.1, inverse="damped")
    varies = [parse_vary("control.k=200,335,300,250")]
    one = run_sweep(sc, varies, tmp_path / "one", chunk_size=2, workers=1, progress=False)
    # The default chunk (256 runs) would hold all 4: the layout gives each worker a chunk.
    two = run_sweep(sc, varies, tmp_path / "two", workers=2, progress=False)
    assert two["chunks_run"] == two["n_chunks"] == 2 and two["chunk_size"] == 2
    assert all(len(c) == 1 for c in two["worker_cores"])
    assert one["worker_cores"] == [sorted(os.sched_getaffinity(0))] * 2  # in process: not pinned
    a, b = (pd.read_parquet(tmp_path / d / "runs.parquet").drop(columns=["compile_s",
                                                                          "chunk_run_s"])
            for d in ("one", "two"))
    pd.testing.assert_frame_equal(a, b)


def test_cli_batch(tmp_path, capsys):
    from armsync.cli import main

    out = tmp_path / "b"
    rc = main(["batch", "paper-continuous", "--inverse", "damped", "--vary",
               "control.k=100,335", "--out", str(out), "--quiet"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "2 runs of paper-continuous" in printed and "ok 2" in printed
    table = pd.read_parquet(out / "runs.parquet")
    assert table["control.k"].tolist() == [100.0, 335.0]
    assert main(["batch", "paper-fig4", "--out", str(out)]) == 2  # no --vary


def test_error_norm_from_toml_reaches_the_solver():
    sc = load_scenario("paper-fig4")
    raw = dict(sc.raw)
    raw["solver"] = {"error_norm": "max"}
    from armsync.scenario import scenario_from_dict

    s2 = scenario_from_dict(raw)
    assert s2.solver.error_norm == "max"
    short_ = s2.with_inverse("damped").replace({"simulation.t0": 0.0, "simulation.t1": 0.2,
                                                "output.settle_time": 0.0})
    rms = run_scenario(short_.replace({"solver.error_norm": "rms"}))
    mx = run_scenario(short_)
    # the max norm is the stricter one: at least as many steps
    assert mx.stats["num_steps"] >= rms.stats["num_steps"]
    assert mx.solver["error_norm"] == "max"


@pytest.mark.parametrize("mode", ["vmap", "stack"])
def test_metrics_only_batch_gives_the_metrics_of_the_states(mode):
    """Sweeps save only the error, |det J| and effort; their rows must equal those computed
    from the saved joint angles. The members stop singular at 1.1669 s (exact inverse, after
    the rest) and at other times, so the masking of unreached instants is covered too."""
    from armsync.sweep.run import chunk_metrics

    sc = short("paper-fig4", t1=1.3)
    params = np.broadcast_to(np.asarray(sc.desired.params), (2, *np.shape(sc.desired.params)))
    if mode == "vmap":
        var = Variation(c=np.array([8.0, 0.0]), desired_params=params.copy())
    else:
        var = Variation(q0=sc.q0[None] + np.array([0.0, 0.02])[:, None, None],
                        desired_params=params.copy())
    full = batch(sc, var, mode=mode)
    reduced = batch(sc, var, mode=mode, save="metrics")
    assert reduced.q is None and reduced.error.shape == reduced.effort.shape
    a, b = chunk_metrics(sc, full, var), chunk_metrics(sc, reduced, var)
    assert list(a) == list(b)
    for key in a:
        if a[key].dtype.kind == "f":
            np.testing.assert_allclose(b[key], a[key], rtol=1e-12, atol=1e-13, err_msg=key)
        else:
            np.testing.assert_array_equal(b[key], a[key], err_msg=key)


@pytest.mark.parametrize("mode", ["vmap", "stack"])
def test_a_second_batch_of_the_same_shape_reuses_the_compiled_solve(mode):
    """A sweep worker's later chunks: same shapes, new values -> no compile, and the results
    of a solve compiled afresh."""
    clear_compiled()  # earlier tests may have compiled this shape
    sc = short("paper-fig4", t1=0.2, inverse="damped")
    rng = np.random.default_rng(5)
    first = batch(sc, Variation(q0=sc.q0[None] + rng.normal(scale=0.03, size=(2, 6, 2))),
                  mode=mode)
    q0 = sc.q0[None] + rng.normal(scale=0.03, size=(2, 6, 2))
    second = batch(sc, Variation(q0=q0), mode=mode)
    assert second.timings["compile_s"] < 0.1 < first.timings["compile_s"]
    clear_compiled()
    fresh = batch(sc, Variation(q0=q0), mode=mode)
    np.testing.assert_array_equal(second.q, fresh.q)
