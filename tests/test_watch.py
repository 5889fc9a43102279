"""When a run stops, and why: the singular watch follows the law's use of J^{-1}, passages
through singular configurations where nothing watches are recorded, and bad but finite
inputs stop at once with the right status and agent (docs/scenarios.md, "When a run
stops")."""

import copy

import jax
import numpy as np
import pytest

from armsync.scenario import load_scenario, run_scenario
from armsync.scenario.run import replace_solver
from armsync.scenario.schema import scenario_from_dict

from paper_reference import PaperNetwork, integrate_with_watch

# Both integrations run at ~1e-12 local tolerance; over about a second of the closed loop the
# end-effectors agree near 1e-9 m, so 1e-7 m leaves two decades.
X_AGREEMENT = 1e-7
# Stop and passage times: scipy locates events on DOP853's dense output (to round-off), the
# engine by bisection (1e-10 s) on its interpolant, or on a cubic Hermite of det J over one
# step for a passage (O(h^4), h <= 1e-2 s: below 1e-7 s here). 1e-6 s leaves a decade.
T_AGREEMENT = 1e-6
# A stop against a pole must come within a few thousand steps, not the budget of 2e6.
PROMPT_STEPS = 5_000


def paper(name="paper-fig4", **changes):
    data = copy.deepcopy(load_scenario(name).raw)
    for path, value in changes.items():
        table, _, key = path.rpartition(".")
        target = data
        for part in table.split(".") if table else []:
            target = target.setdefault(part, {}) if not part.startswith("agents[") else \
                target["agents"][int(part[7:-1]) - 1]
        if value is None:
            target.pop(key, None)
        else:
            target[key] = value
    return data


def desired_in_numpy(fn):
    """x_d or x_d' as a NumPy function of t, compiled once (eagerly it costs ~1 ms a call,
    most of the reference's right-hand side)."""
    compiled = jax.jit(lambda t: fn(t))
    return lambda t: np.asarray(compiled(t))


def reference(scenario) -> PaperNetwork:
    robots = []
    for arm in scenario.arms:
        l1, l2 = np.asarray(arm.link_lengths)
        m1, m2 = np.asarray(arm.link_masses)
        lc1, lc2 = np.asarray(arm.com_distances)
        robots.append((l1, l2, m1, m2, lc1, lc2))
    spec, traj = scenario.control, scenario.desired
    return PaperNetwork(
        robots, scenario.graph.laplacian(), k=spec.k, pinned=spec.pinned, lam=spec.lam,
        c=spec.c, xd=desired_in_numpy(traj.position), dxd=desired_in_numpy(traj.velocity),
        damping=spec.damping if spec.inverse == "damped" else None)


def watched_reference(scenario):
    net = reference(scenario)
    t0, t1 = scenario.t_span
    return net, integrate_with_watch(net, scenario.q0, scenario.dq0,
                                     scenario.schedule.work_intervals(t0, t1), t0, t1,
                                     threshold=scenario.solver.singular_threshold or 0.0)


def positions(net, y):
    return net.kinematics(y[: 2 * net.n].reshape(net.n, 2))[0]


# --- the watch follows the law ------------------------------------------------------------
def test_coasting_through_singular_configurations_in_rest_time_is_legal():
    """paper-fig4 until just before work resumes its damage: every arm passes det J = 0 in
    the first rest (0.6, 1.15) s. The run is ok, equal to the run with the watch off, and
    the arms' motion is the independent implementation's, passages included."""
    sc = scenario_from_dict(paper(**{"simulation.t1": 1.16, "output.settle_time": 0.0}))
    on = run_scenario(sc)
    off = run_scenario(replace_solver(sc, singular_threshold=None))
    assert on.status.code == off.status.code == "ok", on.status.message
    assert np.max(np.abs(on.x - off.x)) <= 1e-9
    assert sorted(p["agent"] for p in on.passages) == [1, 2, 3, 4, 5, 6]
    assert all(0.6 < p["t"] < 1.15 and not p["work"] for p in on.passages)
    net, ref = watched_reference(sc)
    assert ref["stopped_agent"] is None
    np.testing.assert_allclose(on.x[-1], positions(net, ref["y_end"]), atol=X_AGREEMENT)
    got = [(p["t"], p["agent"] - 1, p["branch_before"]) for p in on.passages]
    assert len(got) == len(ref["passages"])
    for (t, agent, before), (t_ref, agent_ref, before_ref) in zip(got, ref["passages"]):
        assert (agent, before) == (agent_ref, before_ref)
        assert t == pytest.approx(t_ref, abs=T_AGREEMENT)
    assert on.passage_counts.tolist() == [1] * 6


def test_a_pinned_agent_is_stopped_where_work_time_drives_it_singular():
    """paper-fig4: work resumes at 1.15 s with arms on the other elbow branch, and law (9)
    drives agent 3 (pinned) to |det J| = 1e-3 at 1.1669 s; the stop time and agent are the
    independent implementation's."""
    sc = scenario_from_dict(paper(**{"simulation.t1": 1.3, "output.settle_time": 0.0}))
    run = run_scenario(sc)
    net, ref = watched_reference(sc)
    assert run.status.code == "singular" and run.status.agent == ref["stopped_agent"] + 1 == 3
    assert run.status.t == pytest.approx(ref["t_end"], abs=T_AGREEMENT)
    assert 1.15 < run.status.t < 1.17
    np.testing.assert_allclose(run.x[-1], positions(net, ref["y_end"]), atol=1e-6)


def test_an_unpinned_coupled_agent_is_watched_in_work_time():
    """With the first work interval stretched to [0, 1.1] s, unpinned agent 6 (in-edges from
    3 and 5) meets a singular configuration in work time at 0.7202 s: caught."""
    sc = scenario_from_dict(paper(**{
        "schedule": {"kind": "explicit", "work": [[0.0, 1.1], [1.15, 1.8]]},
        "simulation.t1": 1.3, "output.settle_time": 0.0}))
    run = run_scenario(sc)
    net, ref = watched_reference(sc)
    assert not sc.control.pinned[5]
    assert run.status.code == "singular" and run.status.agent == ref["stopped_agent"] + 1 == 6
    assert run.status.t == pytest.approx(ref["t_end"], abs=T_AGREEMENT)
    assert "work time" in run.status.message


def two_arms(*, solver=None, t1=0.3):
    """Law (28) on two arms without edges: agent 1 pinned with negligible gains, agent 2
    unpinned; both coast through det J = 0 (q2 = 0) in work time."""
    arm = {"link_lengths": [1.5, 1.2], "link_masses": [2.2, 1.8], "com_distances": [0.6, 0.5]}
    return scenario_from_dict({
        "robots": {"arm": arm},
        "agents": [{"robot": "arm", "q0": [0.3, 0.4], "dq0": [0.0, -5.0]},
                   {"robot": "arm", "q0": [-0.2, 0.3], "dq0": [0.0, -4.0]}],
        "graph": {"edges": []},
        "desired": {"x": ["1.5 + 0.2*cos(t)", "0.9 + 0.2*sin(t)"]},
        "control": {"law": "continuous", "lambda": 1e-9, "c": 0.0, "k": 1e-9, "pinned": [1]},
        "simulation": {"t1": t1}, "output": {"save_dt": 0.01},
        "solver": solver or {},
    })


def test_a_pole_stepped_over_within_one_step_is_caught():
    """At rtol 1e-6 the solver crosses agent 1's det J = 0 in one step of ~0.02 s (the arm
    spends 2e-4 s within |det J| <= 1e-3 m^2): only the sign of det J shows it, and the stop
    is located at the threshold crossing. The time is the tight independent one's."""
    sc = two_arms(solver={"rtol": 1e-6, "atol": 1e-8})
    run = run_scenario(sc)
    assert run.status.code == "singular" and run.status.agent == 1
    assert run.stats["num_accepted_steps"] <= 5
    assert run.manipulability[-1, 0] == pytest.approx(1e-3, rel=1e-6)
    net, ref = watched_reference(two_arms())
    assert ref["stopped_agent"] == 0
    assert run.status.t == pytest.approx(ref["t_end"], abs=1e-6)


def test_an_isolated_unpinned_agent_passes_det_zero_in_work_time():
    # Agent 1 (pinned: its J^-1 is in use and watched) starts at rest away from det J = 0
    # and stays there under its negligible gains; agent 2, unpinned and without edges,
    # coasts through det J = 0 unwatched.
    sc = two_arms().replace({"agents[1].dq0": [0.0, 0.0]})
    run = run_scenario(sc)
    assert run.status.code == "ok", run.status.message
    assert {p["agent"] for p in run.passages} == {2}
    assert all(p["work"] and not p["inverse_in_use"] for p in run.passages)
    net, ref = watched_reference(sc)
    for p, (t_ref, agent, before) in zip(run.passages, ref["passages"]):
        assert (p["agent"] - 1, p["branch_before"]) == (agent, before)
        assert p["t"] == pytest.approx(t_ref, abs=T_AGREEMENT)


# --- watch off: a pole stops promptly -----------------------------------------------------
def test_a_watch_off_run_against_a_pole_stalls_promptly_with_a_diagnosis():
    """paper-fig4 with the watch off: at 1.1669 s law (9) divides by det J_3 -> 0. The step
    size collapses; the run stops there within a few thousand steps (it spent the whole
    budget of 2e6 before), naming the agent, its |det J| and the step size."""
    sc = replace_solver(scenario_from_dict(paper(**{"simulation.t1": 1.3,
                                                     "output.settle_time": 0.0})),
                        singular_threshold=None)
    run = run_scenario(sc)
    assert run.status.code == "stalled", run.status.message
    assert run.stats["num_steps"] < PROMPT_STEPS
    assert 1.166 < run.status.t < 1.168
    assert run.status.agent == 3
    message = run.status.message
    assert "step size collapsed" in message and "agent 3" in message and "|det J|" in message
