"""The benchmark baseline (benchmarks/baseline.py) against armsync's engine."""

import copy
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

from armsync.control.pinning import EdgeCoupling, PinningControl
from armsync.desired import paper_trajectory
from armsync.robots import paper_arms, stack_arms
from armsync.scenario import build_control, build_network, load_scenario, run_scenario
from armsync.scenario.schema import scenario_from_dict
from armsync.engine import Network, Problem, closed_loop

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from baseline import (  # noqa: E402
    BaselineProblem, paper_desired, random_network_arrays, reference_solution,
    simulate_baseline,
)

# Same formulas in float64 on O(1e3) values; the closed-form 2x2 inverses round differently
# from armsync's LU solves: measured <= 7e-15 relative to the largest entry, so 1e-12.
RHS_RTOL = 1e-12
# Baseline at DOP853 1e-12 and engine at its Dopri8 1e-11 defaults: differences near 1e-9 m
# over 0.8 s (test_simulate's figure), so 1e-7 m leaves two decades.
X_AGREEMENT = 1e-7


def engine_rhs(network, control, desired):
    """armsync's closed loop as rhs(t, y_flat, work) -> dy_flat, jitted."""
    n = network.n_agents
    args = Problem(network=network, control=control, desired=desired, starts=jnp.zeros(0),
                   ends=jnp.zeros(0))
    _, unravel = ravel_pytree((jnp.zeros((n, 2)), jnp.zeros((n, 2)), jnp.zeros(n)))

    @jax.jit
    def flat(t, y, work):
        return ravel_pytree(closed_loop(t, unravel(y), args, work=work)[0])[0]

    return lambda t, y, work: np.asarray(flat(t, y, float(work)))


def engine_rhs_for(scenario):
    return engine_rhs(build_network(scenario), build_control(scenario), scenario.desired)


def random_states(rng, n, count):
    for _ in range(count):
        q = np.stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(0.2, np.pi - 0.2, n)], 1)
        yield rng.uniform(0, 10), np.concatenate(
            [q.ravel(), rng.uniform(-2, 2, 2 * n), rng.uniform(0, 5, n)])


def assert_rhs_close(got, want):
    np.testing.assert_allclose(got, want, rtol=RHS_RTOL, atol=RHS_RTOL * np.abs(want).max())


@pytest.mark.parametrize("name, inverse", [("paper-fig4", "exact"), ("paper-fig4", "damped"),
                                           ("paper-continuous", "exact")])
def test_rhs_matches_engine(name, inverse):
    scenario = load_scenario(name).with_inverse(inverse)
    problem = BaselineProblem.from_scenario(scenario)
    assert problem.desired is paper_desired
    engine = engine_rhs_for(scenario)
    rng = np.random.default_rng(1)
    for t, y in random_states(rng, scenario.n_agents, 10):
        for work in (True, False):
            want = engine(t, y, work)
            got = problem.rhs(t, y, work)
            assert_rhs_close(got, want)
            # rest time: no control, no coupling, no effort; work time has them
            assert np.all(got[-6:] == 0) != work


def test_rhs_with_a_non_paper_trajectory():
    """x_d other than the paper's goes through armsync's Trajectory (the jitted fallback)."""
    data = copy.deepcopy(load_scenario("paper-fig4").raw)
    data["desired"]["x"] = ["1.5 + 0.2*cos(t)", "0.9 + 0.2*sin(t)"]
    scenario = scenario_from_dict(data).with_inverse("damped")
    problem = BaselineProblem.from_scenario(scenario)
    assert problem.desired is not paper_desired
    engine = engine_rhs_for(scenario)
    for t, y in random_states(np.random.default_rng(3), 6, 3):
        assert_rhs_close(problem.rhs(t, y, True), engine(t, y, True))


def test_pieces_follow_the_schedule():
    scenario = load_scenario("paper-continuous")
    problem = BaselineProblem.from_scenario(scenario)
    assert problem.pieces(0.0, 5.0) == [(0.0, 5.0, True)]
    fig4 = BaselineProblem.from_scenario(load_scenario("paper-fig4"))
    assert fig4.pieces(0.0, 1.2) == [(0.0, 0.6, True), (0.6, 1.15, False), (1.15, 1.2, True)]


def short_damped_case(t1):
    data = copy.deepcopy(load_scenario("paper-fig4").raw)
    data["simulation"]["t1"] = t1
    data["output"].pop("settle_time", None)
    data["output"]["save_dt"] = 0.01
    return scenario_from_dict(data).with_inverse("damped")


def test_integration_matches_engine_across_a_switch():
    scenario = short_damped_case(0.8)  # first switch at 0.6 s
    result = run_scenario(scenario)
    assert result.status.code == "ok", result.status.message
    problem = BaselineProblem.from_scenario(scenario)
    t, q, dq, effort, stats = reference_solution(problem, result.t)
    assert stats["success"] and stats["n_pieces"] == 2 and stats["nfev"] > 0
    assert np.max(np.abs(problem.positions(q) - result.x)) < X_AGREEMENT
    np.testing.assert_allclose(effort[-1], result.effort[-1], rtol=1e-7)
    # A loose run of the same baseline misses by ~1e-6 m: the check above can fail.
    _, q_loose, _, _, loose = simulate_baseline(problem, result.t, rtol=1e-6, atol=1e-8)
    assert loose["nfev"] < stats["nfev"]
    assert X_AGREEMENT < np.max(np.abs(problem.positions(q_loose) - result.x)) < 1e-4


def test_bad_t_eval_is_rejected():
    problem = BaselineProblem.from_scenario(load_scenario("paper-fig4"))
    with pytest.raises(ValueError, match="1-dimensional"):
        simulate_baseline(problem, np.zeros((2, 2)))
    with pytest.raises(ValueError, match="sorted"):
        simulate_baseline(problem, [0.2, 0.1])


def test_thousand_agent_network_matches_engine():
    arrays = random_network_arrays(1000, seed=0)
    graph = arrays.pop("graph")
    problem = BaselineProblem.build(**arrays, inverse="damped", damping=0.05)
    first, second = paper_arms()
    network = Network(arms=stack_arms([first if i % 2 == 0 else second for i in range(1000)]),
                      coupling=EdgeCoupling.from_digraph(graph))
    control = PinningControl.build(k=arrays["k"], pinned=arrays["pinned"], lam=arrays["lam"],
                                   c=arrays["c"], inverse="damped", damping=0.05)
    engine = engine_rhs(network, control, paper_trajectory())
    # Initial arms are on the elbow branch, 0.3 m from x_d(0).
    assert np.all((problem.q0[:, 1] > 0) & (problem.q0[:, 1] < np.pi))
    assert np.allclose(np.linalg.norm(problem.positions(problem.q0) - paper_desired(0)[0],
                                      axis=1), 0.3)
    rng = np.random.default_rng(2)
    y = problem.y0()
    y[2000:4000] = rng.uniform(-1, 1, 2000)
    for work in (True, False):
        got = problem.rhs(0.37, y, work)
        assert np.all(np.isfinite(got))
        assert_rhs_close(got, engine(0.37, y, work))
