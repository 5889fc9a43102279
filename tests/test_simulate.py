"""The closed loop against an independent implementation, invariants and failure handling."""

import copy

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import xarray as xr

from armsync.control.pinning import PinningControl
from armsync.errors import SimulationError
from armsync.report.run_outputs import write_run
from armsync.robots import stack_arms
from armsync.scenario import build_control, build_network, load_scenario, run_scenario
from armsync.scenario.run import replace_solver
from armsync.scenario.schema import scenario_from_dict
from armsync.schedules import AlwaysOn
from armsync.engine import Problem, SolverOptions, clear_compiled, closed_loop, simulate

from paper_reference import PaperNetwork, integrate_piecewise

# Engine and reference both integrate to ~1e-11 local error; over a few seconds of this
# moderately stiff loop (k/M ~ 1e3 1/s) the global difference in x stays near 1e-9 m, so
# 1e-7 m (the figure) leaves two decades of margin.
X_AGREEMENT = 1e-7
# Pointwise right-hand sides: the same formulas in float64, O(1e3) values -> ~1e-12 relative.
RHS_RTOL = 1e-10
# Kinetic energy of the uncontrolled arms (conserved exactly; Dopri8 at 1e-12 tolerances).
ENERGY_RTOL = 1e-7

TIGHT = dict(method="dopri8", rtol=1e-11, atol=1e-12)


def paper_dict(**changes):
    data = copy.deepcopy(load_scenario("paper-fig4").raw)
    for path, value in changes.items():
        table, _, key = path.rpartition(".")
        target = data
        for part in table.split(".") if table else []:
            target = target.setdefault(part, {})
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


def reference_for(scenario):
    robots = []
    for arm in scenario.arms:
        l1, l2 = np.asarray(arm.link_lengths)
        m1, m2 = np.asarray(arm.link_masses)
        lc1, lc2 = np.asarray(arm.com_distances)
        robots.append((l1, l2, m1, m2, lc1, lc2))
    spec = scenario.control
    traj = scenario.desired
    return PaperNetwork(
        robots, scenario.graph.laplacian(), k=spec.k, pinned=spec.pinned, lam=spec.lam,
        c=spec.c, xd=desired_in_numpy(traj.position), dxd=desired_in_numpy(traj.velocity),
        damping=spec.damping if spec.inverse == "damped" else None,
    )


SLOW_CIRCLE = ["1.5 + 0.2*cos(t)", "0.9 + 0.2*sin(t)"]


@pytest.mark.parametrize("inverse", ["exact", "damped"])
def test_right_hand_side_matches_paper_formulas(inverse):
    scenario = scenario_from_dict(paper_dict(**{"control.inverse": inverse}))
    ref = reference_for(scenario)
    args = Problem(network=build_network(scenario), control=build_control(scenario),
                   desired=scenario.desired, starts=jnp.zeros(0), ends=jnp.zeros(0))
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, (6, 2))
        dq = rng.uniform(-2, 2, (6, 2))
        t = rng.uniform(0, 10)
        for work in (0.0, 1.0):
            dy, _ = closed_loop(jnp.asarray(t), (jnp.asarray(q), jnp.asarray(dq), jnp.zeros(6)),
                                args, work=jnp.asarray(work))
            got = np.concatenate([np.ravel(dy[0]), np.ravel(dy[1]), np.ravel(dy[2])])
            want = ref.rhs(t, np.concatenate([q.ravel(), dq.ravel(), np.zeros(6)]), work)
            np.testing.assert_allclose(got, want, rtol=RHS_RTOL, atol=RHS_RTOL * np.abs(want).max())


def jax_rhs_for(scenario):
    """The engine's own right-hand side as a NumPy function rhs(t, y, work), for scipy."""
    import jax
    from jax.flatten_util import ravel_pytree

    args = Problem(network=build_network(scenario), control=build_control(scenario),
                   desired=scenario.desired, starts=jnp.zeros(0), ends=jnp.zeros(0))
    n = scenario.n_agents
    template = (jnp.zeros((n, 2)), jnp.zeros((n, 2)), jnp.zeros(n))
    _, unravel = ravel_pytree(template)

    @jax.jit
    def flat(t, y, work):
        return ravel_pytree(closed_loop(t, unravel(y), args, work=work)[0])[0]

    return lambda t, y, work: np.asarray(flat(t, y, work))


def x_of_states(scenario, ys):
    n = scenario.n_agents
    return np.stack([[np.asarray(a.position(y[2 * i: 2 * i + 2]))
                      for i, a in enumerate(scenario.arms)] for y in ys[:, : 2 * n]])


def compare_with_scipy(scenario, result, t_eval, rhs):
    y0 = np.concatenate([scenario.q0.ravel(), scenario.dq0.ravel(), np.zeros(scenario.n_agents)])
    ys = integrate_piecewise(rhs, y0, scenario.schedule.work_intervals(*scenario.t_span),
                             t_eval)
    return x_of_states(scenario, ys)


def switching_case(t1):
    """Paper network, gains and schedule; a slow desired circle keeps every arm regular, so
    the comparison runs across the switching instants."""
    data = paper_dict(**{"desired.x": SLOW_CIRCLE, "simulation.t1": t1,
                         "output.settle_time": None, "output.save_dt": 0.05})
    return replace_solver(scenario_from_dict(data), **TIGHT)


def test_engine_matches_scipy_across_switches():
    scenario = switching_case(2.5)
    result = run_scenario(scenario)
    assert result.status.code == "ok", result.status.message
    assert scenario.schedule.switch_times(*scenario.t_span).size == 4
    xs = compare_with_scipy(scenario, result, result.t, jax_rhs_for(scenario))
    assert np.max(np.abs(result.x - xs)) < X_AGREEMENT


def test_engine_matches_scipy_on_paper_fig4_until_it_stops():
    scenario = replace_solver(load_scenario("paper-fig4"), **TIGHT)
    result = run_scenario(scenario)
    assert result.status.code == "singular"
    keep = result.t <= result.status.t - 1e-3  # the last 1 ms is too ill-conditioned to compare
    xs = compare_with_scipy(scenario, result, result.t[keep], jax_rhs_for(scenario))
    assert np.max(np.abs(result.x[keep] - xs)) < X_AGREEMENT


@pytest.mark.slow
@pytest.mark.parametrize("case", ["switching", "paper-fig4"])
def test_engine_matches_independent_numpy_implementation(case):
    """The paper's formulas re-implemented in NumPy (no shared code), DOP853 at 1e-12."""
    if case == "switching":
        scenario = switching_case(4.5)
    else:
        scenario = replace_solver(load_scenario("paper-fig4"), **TIGHT)
    result = run_scenario(scenario)
    keep = result.t <= result.status.t - (0 if result.status.ok else 1e-3)
    xs = reference_for(scenario).integrate(
        scenario.q0, scenario.dq0, scenario.schedule.work_intervals(*scenario.t_span),
        result.t[keep])
    assert np.max(np.abs(result.x[keep] - xs)) < X_AGREEMENT


def test_kinetic_energy_conserved_without_control():
    scenario = load_scenario("paper-fig4")
    arms = stack_arms(scenario.arms)
    network = build_network(scenario)
    off = PinningControl.build(k=0.0, pinned=np.zeros(6), lam=1.0, c=0.0)
    dq0 = np.random.default_rng(1).uniform(-2, 2, (6, 2))
    result = simulate(network, off, AlwaysOn(), scenario.desired, (0.0, 10.0),
                      q0=scenario.q0, dq0=dq0, save_dt=0.1,
                      solver=SolverOptions(singular_threshold=None, **TIGHT))
    assert result.status.ok

    def energy(q, dq):
        return np.array([0.5 * dq[i] @ np.asarray(a.mass_matrix(q[i])) @ dq[i]
                         for i, a in enumerate(scenario.arms)])

    e0 = energy(result.q[0], result.dq[0])
    drift = max(np.max(np.abs(energy(q, dq) - e0) / e0) for q, dq in zip(result.q, result.dq))
    assert drift < ENERGY_RTOL
    assert arms.n_dof == 2


def test_constant_target_is_reached_by_continuous_law():
    """With x_d constant and every agent pinned, e = 0, dq = 0 is the equilibrium of law (28)."""
    data = paper_dict(**{"desired.x": ["1.6", "0.9"], "control.law": "continuous",
                         "schedule": None, "control.pin_count": None,
                         "control.pinned": [1, 2, 3, 4, 5, 6]})
    result = run_scenario(scenario_from_dict(data))
    assert result.status.ok
    assert result.error[-1].max() < 1e-6
    assert result.error[0].max() > 0.25  # it did start away from the target


def test_singular_run_stops_with_status_and_keeps_partial_result(tmp_path):
    scenario = load_scenario("paper-fig4")
    result = run_scenario(scenario)
    assert result.status.code == "singular"
    assert 0 < result.status.t < scenario.t_span[1]
    assert result.status.agent in range(1, 7)
    assert result.t[-1] == pytest.approx(result.status.t)
    agent = result.status.agent - 1
    # root-found on the interpolant: |det J| is at the threshold when the run stops
    assert result.manipulability[-1, agent] == pytest.approx(1e-3, rel=1e-4)
    assert np.all(result.manipulability[:-1] > 1e-3)
    metrics = write_run(result, tmp_path, settle_time=scenario.settle_time)
    assert metrics["status"] == "singular"
    ds = xr.open_dataset(tmp_path / "result.nc")
    assert ds.attrs["status"] == "singular"
    assert ds.sizes["time"] == result.t.size
    assert float(ds.time[-1]) == pytest.approx(result.status.t)
    ds.close()


def test_step_budget_and_divergence_are_statuses_not_exceptions():
    scenario = replace_solver(load_scenario("paper-fig4"), max_steps=40)
    result = run_scenario(scenario)
    assert result.status.code == "max_steps"
    assert 0 < result.t[-1] < 10
    assert np.all(np.isfinite(result.x))

    scenario = replace_solver(load_scenario("paper-fig4"), speed_limit=2.0)
    result = run_scenario(scenario)
    assert result.status.code == "diverged"
    assert "2 rad/s" in result.status.message
    assert np.abs(result.dq[-1]).max() == pytest.approx(2.0, rel=0.05) or np.abs(
        result.dq[-1]).max() > 2.0


def test_saved_work_mask_follows_schedule():
    scenario = scenario_from_dict(paper_dict(**{"desired.x": SLOW_CIRCLE, "simulation.t1": 4.5, "output.settle_time": None}))
    result = run_scenario(scenario)
    np.testing.assert_array_equal(result.work, scenario.schedule.is_work(result.t))
    # u vanishes in rest time, and the unpinned agent never has u
    assert np.all(result.u[~result.work] == 0)
    assert np.all(result.u[:, 5] == 0)
    assert np.any(result.u[result.work][:, :5] != 0)


def test_desired_trajectory_from_a_python_callable():
    """The API takes any JAX-traceable callable for x_d; it must match the same expression."""
    from armsync.desired import Trajectory

    scenario = switching_case(1.0)
    by_expr = run_scenario(scenario)
    fn = Trajectory.from_callable(
        lambda t: jnp.stack([1.5 + 0.2 * jnp.cos(t), 0.9 + 0.2 * jnp.sin(t)]), 2)
    by_fn = simulate(build_network(scenario), build_control(scenario), scenario.schedule, fn,
                     scenario.t_span, q0=scenario.q0, dq0=scenario.dq0,
                     solver=scenario.solver, save_dt=scenario.save_dt)
    assert by_fn.status.ok
    np.testing.assert_allclose(by_fn.x, by_expr.x, rtol=0, atol=1e-12)


# A random start of benchmarks/B2 (run 868 of seed 0) where the closed loop accelerates at
# 8e5 rad/s^2 at t0: diffrax's first trial step (0.01 s) overflows, and before the NaN-safe
# error norm every later step was rejected at t = 0 until the budget was spent.
OVERFLOWING_START = [[-1.0067082606269682, 2.3247403024043907],
                     [-2.495006889567297, 0.965389650616947],
                     [1.63398862147654, 0.2948964733731727],
                     [0.49637658577833177, 2.992997923879649],
                     [0.5994297383732614, -0.3374993874929646],
                     [2.179435230395767, -1.9144108320750084]]


@pytest.mark.parametrize("dt0", [None, 0.01])
def test_a_first_step_that_overflows_is_shrunk_not_stuck(dt0):
    """dt0 = 0.01 s was diffrax's start before armsync estimated its own: that trial step
    overflows here, and the NaN-safe error norm must shrink it. The estimate (None) starts
    below the overflow."""
    data = copy.deepcopy(load_scenario("paper-continuous").raw)
    data["control"].pop("pin_count")
    data["control"]["pinned"] = [1, 2, 3, 4, 5, 6]
    data["control"]["inverse"] = "damped"
    for agent, q0 in zip(data["agents"], OVERFLOWING_START, strict=True):
        agent["q0"] = q0
    data["simulation"]["t1"] = 0.05
    data["output"]["settle_time"] = 0.0
    scenario = replace_solver(scenario_from_dict(data), rtol=1e-9, atol=1e-11, max_steps=5000,
                              dt0=dt0)
    result = run_scenario(scenario)
    assert result.status.code == "ok", result.status
    assert result.stats["num_steps"] < 1000


def test_error_norm_reads_nan_as_infinite():

    from armsync.engine.solve import error_norm

    norm = error_norm("rms")
    assert float(norm(jnp.array([1.0, np.nan]))) == np.inf
    assert float(norm(jnp.array([3.0, 4.0]))) == pytest.approx(np.sqrt(12.5))


@pytest.mark.parametrize("name, inverse", [("paper-fig4", "exact"), ("paper-fig5", "damped")])
def test_metrics_only_run_gives_the_metrics_of_the_full_run(name, inverse):
    """fig4 exact stops singular between two saved instants (the stop state is appended);
    fig5 damped crosses switches. Same solve, so the figures agree to round-off."""
    from armsync.metrics import compute_metrics

    scenario = load_scenario(name).with_inverse(inverse)
    if inverse == "damped":
        scenario = scenario.replace({"simulation.t1": 3.0, "output.settle_time": 1.5})
    full = run_scenario(scenario)
    reduced = run_scenario(scenario.replace({"output.save": "metrics"}))
    assert reduced.q is None and reduced.x is None and not reduced.has_trajectory
    np.testing.assert_array_equal(reduced.t, full.t)
    np.testing.assert_allclose(reduced.error, full.error, rtol=0, atol=1e-13)
    np.testing.assert_array_equal(reduced.work, full.work)
    assert reduced.status == full.status
    a = compute_metrics(full, settle_time=scenario.settle_time)
    b = compute_metrics(reduced, settle_time=scenario.settle_time)
    for key, value in a["overall"].items():
        if value is None:
            assert b["overall"][key] is None
        else:
            assert b["overall"][key] == pytest.approx(value, rel=1e-12, abs=1e-13), key
    with pytest.raises(SimulationError, match="needs the trajectory"):
        reduced.save_csv("unused.csv")


def test_a_second_run_of_the_same_shape_reuses_the_compiled_solve_with_its_own_values():
    """The in-process executable cache: same configuration and shapes -> no new compile,
    and the reused executable computes with the new run's values (gain and start), as a
    solve compiled afresh does."""
    clear_compiled()
    base = load_scenario("paper-fig4").with_inverse("damped").replace(
        {"simulation.t1": 0.5, "output.settle_time": 0.0})
    first = run_scenario(base)
    raw = copy.deepcopy(base.raw)
    raw["control"]["k"] = 200.0
    raw["agents"][0]["q0"] = [0.3, 1.1]
    raw["simulation"]["t1"] = 0.5
    raw["output"]["settle_time"] = 0.0
    raw["control"]["inverse"] = "damped"
    other = scenario_from_dict(raw)
    second = run_scenario(other)
    assert second.timings["compile_reused"] is True
    assert second.timings["compile_s"] < 0.1
    clear_compiled()
    fresh = run_scenario(other)
    assert fresh.timings["compile_reused"] is False
    np.testing.assert_array_equal(second.q, fresh.q)
    assert not np.allclose(second.q[-1], first.q[-1])


def test_a_run_of_another_shape_compiles_anew():
    clear_compiled()  # earlier tests may have compiled these shapes
    base = load_scenario("paper-fig4").with_inverse("damped").replace(
        {"simulation.t1": 0.2, "output.settle_time": 0.0})
    run_scenario(base)
    longer = run_scenario(base.replace({"simulation.t1": 0.3}))  # more saved instants
    assert longer.timings["compile_reused"] is False


def test_other_tolerances_and_limits_reuse_the_compiled_solve():
    """Tolerances, the step budget and the stop limits are values of one compiled program
    (a sweep over them compiles once); only the solver, the error norm and whether the watch
    is on shape it. The reused program computes as one compiled afresh."""
    clear_compiled()
    base = load_scenario("paper-fig4").with_inverse("damped").replace(
        {"simulation.t1": 0.3, "output.settle_time": 0.0})
    run_scenario(base)
    other = replace_solver(base, rtol=1e-9, atol=1e-11, speed_limit=50.0, max_steps=10_000,
                           dt_min=1e-11, desired_limit=1e5)
    second = run_scenario(other)
    assert second.timings["compile_reused"] is True
    clear_compiled()
    fresh = run_scenario(other)
    assert fresh.timings["compile_reused"] is False
    np.testing.assert_array_equal(second.q, fresh.q)
    assert second.stats == fresh.stats
