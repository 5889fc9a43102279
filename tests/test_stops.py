"""Bad but finite inputs stop at once, with the status and agent of the documented rule
(armsync.engine.status), in single runs and in batches."""


import jax.numpy as jnp
import numpy as np
import pytest

from armsync.engine import Variation, closed_loop, simulate_batch
from armsync.engine.closed_loop import Problem
from armsync.scenario import build_control, build_network, run_scenario
from armsync.scenario.run import replace_solver
from armsync.scenario.schema import scenario_from_dict

from test_watch import PROMPT_STEPS, paper

# Where a margin already fails at t0, nothing is integrated: the status is at t0, 0 steps.
BAD_STARTS = [
    ("dq0-huge", {"agents[1].dq0": [1e300, 0.0]}, "diverged", 1),
    ("dq0-over-the-limit", {"agents[1].dq0": [2e4, 0.0]}, "diverged", 1),
    ("desired-huge", {"desired.x": ["1e300*sin(t)", "cos(2*t + 6)"]}, "desired", None),
]


@pytest.mark.parametrize("changes, code, agent", [c[1:] for c in BAD_STARTS],
                         ids=[c[0] for c in BAD_STARTS])
def test_bad_but_finite_starts_stop_at_t0(changes, code, agent):
    run = run_scenario(scenario_from_dict(paper(**changes)))
    assert (run.status.code, run.status.agent) == (code, agent), run.status.message
    assert run.status.t == 0.0 and run.stats["num_steps"] == 0
    assert run.t.tolist() == [0.0]


def test_a_pole_of_the_desired_trajectory_stops_the_run_before_it():
    """1/(t - 0.7001) loads (finite on the load-time check points) but explodes at run time:
    x_d'' = 2/(t - 0.7001)^3 reaches the limit 1e6 at t = 0.7001 - (2e-6)^(1/3)."""
    sc = scenario_from_dict(paper(**{"desired.x": ["1/(t - 0.7001)", "cos(2*t + 6)"],
                                     "control.inverse": "damped"}))
    run = run_scenario(sc)
    assert run.status.code == "desired" and run.status.agent is None
    assert run.status.t == pytest.approx(0.7001 - 2e-6 ** (1 / 3), abs=1e-8)
    assert "x_d''[1]" in run.status.message and "1/(t - 0.7001)" in run.status.message
    assert run.stats["num_steps"] < 50_000


def test_a_speed_over_the_limit_stops_as_a_level_not_a_crossing():
    """dq0 above the limit is caught at t0 (not when the speed comes back down through it);
    within the run the limit is crossed upwards and located on the interpolant."""
    sc = replace_solver(scenario_from_dict(paper()), speed_limit=2.0)
    run = run_scenario(sc)
    assert run.status.code == "diverged"
    assert np.abs(run.dq[-1]).max() == pytest.approx(2.0, rel=1e-8)
    assert run.status.agent == int(np.argmax(np.abs(run.dq[-1]).max(axis=1))) + 1


def test_max_steps_blames_the_agent_that_accelerates_fastest():
    sc = replace_solver(scenario_from_dict(paper()), max_steps=40)
    run = run_scenario(sc)
    assert run.status.code == "max_steps" and run.stats["num_steps"] == 40
    problem = Problem(network=build_network(sc), control=build_control(sc),
                      desired=sc.desired, starts=jnp.asarray(
                          sc.schedule.as_arrays(*sc.t_span)[0]),
                      ends=jnp.asarray(sc.schedule.as_arrays(*sc.t_span)[1]))
    y = (jnp.asarray(run.q[-1]), jnp.asarray(run.dq[-1]), jnp.zeros(6))
    ddq = np.asarray(closed_loop(jnp.asarray(run.t[-1]), y, problem)[0][1])
    assert run.status.agent == int(np.argmax(np.abs(ddq).max(axis=1))) + 1


def test_a_stalled_member_does_not_hold_its_batch():
    """Watch off: member 1 (the paper's run) meets the pole at 1.1669 s and stalls within a
    few thousand steps; member 2 (c = 0, a short first rest) completes. Each as alone."""
    sc = replace_solver(scenario_from_dict(paper(**{"simulation.t1": 1.3,
                                                     "output.settle_time": 0.0})),
                        singular_threshold=None)
    starts, ends = (np.asarray(a) for a in sc.schedule.as_arrays(*sc.t_span))
    ends2 = ends.copy()
    ends2[0] = 1.12
    res = simulate_batch(build_network(sc), build_control(sc), sc.schedule, sc.desired,
                         sc.t_span, Variation(c=np.array([8.0, 0.0]),
                                              work_starts=np.stack([starts, starts]),
                                              work_ends=np.stack([ends, ends2])),
                         q0=sc.q0, dq0=sc.dq0, solver=sc.solver, save_dt=sc.save_dt)
    assert [s.code for s in res.status] == ["stalled", "ok"]
    assert res.status[0].agent == 3 and 1.166 < res.status[0].t < 1.168
    assert np.all(res.num_steps < PROMPT_STEPS)
    alone = run_scenario(sc)
    # Where the step size collapses depends on round-off (the batch computes in another
    # order), within a hair of the pole: a microsecond.
    assert (alone.status.code, alone.status.agent) == ("stalled", 3)
    assert alone.status.t == pytest.approx(res.status[0].t, abs=1e-6)


def test_batch_members_stop_by_the_single_run_rule():
    """The watch and the passages of a batch member are those of the same run alone."""
    sc = scenario_from_dict(paper(**{"simulation.t1": 1.3, "output.settle_time": 0.0}))
    res = simulate_batch(build_network(sc), build_control(sc), sc.schedule, sc.desired,
                         sc.t_span, Variation(c=np.array([8.0, 0.0])), q0=sc.q0, dq0=sc.dq0,
                         solver=sc.solver, save_dt=sc.save_dt)
    for r, c in enumerate((8.0, 0.0)):
        alone = run_scenario(sc.replace({"control.c": c}))
        assert res.status[r].code == alone.status.code == "singular"
        assert res.status[r].agent == alone.status.agent
        assert res.status[r].t == pytest.approx(alone.status.t, abs=1e-9)
        assert [p["agent"] for p in res.passages[r]] == [p["agent"] for p in alone.passages]
        np.testing.assert_allclose([p["t"] for p in res.passages[r]],
                                   [p["t"] for p in alone.passages], atol=1e-9)
        assert res.passage_counts[r].tolist() == alone.passage_counts.tolist()


def test_a_tiny_first_step_that_grows_is_not_a_collapse():
    """A step below dt_min that the controller then enlarges is a start, not a collapse: a
    stiff start's starting-step estimate can be 3e-14 s (B2's block-diagonal chunk of 256
    random starts, max norm, where the effort E_i starts at 0 and grows at |u|^2 ~ 1e11)."""
    sc = scenario_from_dict(paper(**{"control.inverse": "damped", "simulation.t1": 0.05,
                                     "output.settle_time": 0.0}))
    run = run_scenario(replace_solver(sc, dt0=1e-14))
    assert run.status.code == "ok", run.status.message
