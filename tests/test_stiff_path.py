"""The stiff path (armsync.engine.rosenbrock) and ``solver.method = "auto"``.

- the methods' orders and L-stability on problems with known solutions;
- the engine's stiff path on a stiff hybrid closed loop (paper-fig4 with k twenty times
  the paper's: spectral radius 1.5e4 1/s; switches and the singular watch's stop) against
  the independent NumPy implementation integrated by scipy's Radau;
- what "auto" chooses, and that it says so;
- a stiff batch equal to its runs alone.
"""

from __future__ import annotations

import copy

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from armsync.engine.rosenbrock import Rodas4, Rodas5P, Ros34PW2
from armsync.engine.stiffness import STIFF_METHOD, STIFF_RTOL_MIN, STIFF_STEP
from armsync.scenario import load_scenario, run_scenario
from armsync.scenario.run import replace_solver
from armsync.scenario.schema import scenario_from_dict

from paper_reference import integrate_with_watch
from test_watch import positions, reference

jax.config.update("jax_enable_x64", True)

# Constant-step convergence: the observed rate over a halving of h is within 0.3 of the
# order once the error is well above round-off (the errors here are 1e-5..1e-11).
RATE_SLACK = 0.3
# The stiff path at rtol 1e-10 against Radau at 1e-12 over 1.6 s: their end-effectors
# agree near 1e-9 m; 1e-7 m (the explicit cross-checks' X_AGREEMENT) leaves two decades.
X_AGREEMENT = 1e-7
# Stop times: both locate the stop on their dense output (bisection to 1e-10 s here).
T_AGREEMENT = 1e-6


def _rates(solver, field, y0, t1, exact, ns=(20, 40, 80)):
    # One compiled solve for every h (dt0 is a value): a compile per h cost 1 s each.
    @jax.jit
    def end(dt0):
        sol = diffrax.diffeqsolve(diffrax.ODETerm(field), solver, 0.0, t1, dt0,
                                  jnp.asarray(y0), max_steps=1000,
                                  stepsize_controller=diffrax.ConstantStepSize())
        return sol.ys[-1]

    errs = [float(np.max(np.abs(np.asarray(end(t1 / n)) - exact))) for n in ns]
    return np.log2(np.array(errs[:-1]) / np.array(errs[1:]))


def _decay(t, y, args):
    # y1' = -(1 + sin(t)/2) y1, y2' = cos(t) y1 (a non-autonomous pair with a closed form).
    return jnp.stack([-(1 + 0.5 * jnp.sin(t)) * y[0], jnp.cos(t) * y[0]])


def _decay_exact(t1):
    from scipy.integrate import quad
    y1 = lambda t: np.exp(-t + 0.5 * (np.cos(t) - 1.0))  # noqa: E731
    return np.array([y1(t1), quad(lambda t: np.cos(t) * y1(t), 0.0, t1, epsabs=1e-14)[0]])


# ROS34PW2 with a fresh J every step, and with the J of t = 0 for the whole run: a W-method
# keeps its order whatever matrix it is given. (A refresh every few steps mixes the two
# within one run: each error is O(h^3) but the refresh instants move with h, so a rate
# measured from two runs is not the order.)
@pytest.mark.parametrize("solver, order", [(Rodas4(), 4), (Rodas5P(), 5),
                                           (Ros34PW2(jacobian_age=1), 3),
                                           (Ros34PW2(jacobian_age=10**9), 3)])
def test_order_on_a_smooth_problem(solver, order):
    rates = _rates(solver, _decay, [1.0, 0.0], 2.0, _decay_exact(2.0))
    assert np.all(rates >= order - RATE_SLACK), rates


@pytest.mark.parametrize("solver", [Rodas4(), Rodas5P(), Ros34PW2()])
def test_l_stable_one_step_damps_a_stiff_mode(solver):
    """y' = lambda (y - cos t) - sin t, y(0) = 2 (exact: cos t + e^{lambda t}): one step of
    h = 0.1 with h lambda = -1e7 leaves the fast mode's 1 at (almost) 0 (R(inf) = 0), where
    an explicit method blows it up and a merely A-stable one keeps it (|R(inf)| = 1, the
    trapezoidal rule: y1 - cos(0.1) = -1). What is left, ~1e-6, is the slow part's local
    error at this h (the stage order of the methods)."""
    lam = -1e8

    def field(t, y, args):
        return lam * (y - jnp.cos(t)) - jnp.sin(t)

    sol = diffrax.diffeqsolve(diffrax.ODETerm(field), solver, 0.0, 0.1, 0.1,
                              jnp.array([2.0]), stepsize_controller=diffrax.ConstantStepSize())
    assert abs(float(sol.ys[-1][0]) - np.cos(0.1)) < 1e-4


def stiff_paper(t1=1.6):
    data = copy.deepcopy(load_scenario("paper-fig4").raw)
    data["control"]["k"] = 20 * 335
    data["simulation"]["t1"] = t1
    data.setdefault("output", {})["settle_time"] = 0.0
    return scenario_from_dict(data)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["ros34pw2", "rodas5p"])
def test_stiff_path_matches_radau_through_switches_and_the_stop(method):
    sc = stiff_paper()
    run = run_scenario(replace_solver(sc, method=method, rtol=1e-10, atol=1e-12))
    net = reference(sc)
    t0, t1 = sc.t_span
    ref = integrate_with_watch(net, sc.q0, sc.dq0, sc.schedule.work_intervals(t0, t1), t0, t1,
                               threshold=sc.solver.singular_threshold or 0.0, method="Radau")
    if ref["stopped_agent"] is None:
        assert run.status.code == "ok", run.status.message
    else:
        assert run.status.code == "singular", run.status.message
        assert run.status.agent == ref["stopped_agent"] + 1
        assert abs(run.status.t - ref["t_end"]) <= T_AGREEMENT
    np.testing.assert_allclose(run.x[-1], positions(net, ref["y_end"]), atol=X_AGREEMENT)


def test_auto_takes_the_stiff_path_where_stability_would_bound_the_step():
    run = run_scenario(replace_solver(stiff_paper(t1=0.3), rtol=1e-6, atol=1e-8))
    choice = run.solver["choice"]
    assert run.solver["method_requested"] == "auto"
    assert run.solver["method"] == STIFF_METHOD == choice["method"]
    # The field's spectral radius: k / the smallest eigenvalue of M at q0, about 1.5e4 1/s.
    assert 1e4 < choice["spectral_radius"] < 3e4
    assert choice["stability_step"] < STIFF_STEP
    assert "stiff" in choice["reason"]
    tight = run_scenario(replace_solver(stiff_paper(t1=0.05), rtol=0.1 * STIFF_RTOL_MIN))
    assert tight.solver["method"] == "dopri8"


def test_auto_keeps_the_paper_explicit():
    run = run_scenario(replace_solver(load_scenario("paper-fig4"), rtol=1e-6, atol=1e-8))
    assert run.solver["method"] == "dopri8"
    assert run.solver["choice"]["reason"].startswith("not stiff")
    assert 700 < run.solver["choice"]["spectral_radius"] < 760  # k / lambda_min(M) = 731
    run = run_scenario(load_scenario("paper-fig4"))
    assert run.solver["method"] == "dopri8"
    assert run.solver["choice"]["spectral_radius"] is None  # rtol 1e-11: not estimated
    # and the stop it is known for (docs, README: 1.1669 s) is unchanged
    assert abs(run.status.t - 1.1669) < 5e-4


def test_a_named_method_is_run_as_named():
    run = run_scenario(replace_solver(stiff_paper(t1=0.05), method="dopri5"))
    assert run.solver["method"] == "dopri5" and "choice" not in run.solver


@pytest.mark.slow  # 27 s on 2 cores: the vmapped Rodas5P program compiles slowly
def test_stiff_batch_equals_its_runs():
    from armsync.engine.batch import Variation, simulate_batch
    from armsync.scenario.schema import build_control, build_network
    sc = replace_solver(stiff_paper(t1=0.05), method="rodas5p", rtol=1e-8, atol=1e-10)
    q0 = np.stack([sc.q0, sc.q0 + 0.01])
    batch = simulate_batch(build_network(sc), build_control(sc), sc.schedule, sc.desired,
                           sc.t_span, Variation(q0=q0), q0=sc.q0, dq0=sc.dq0,
                           solver=sc.solver, save_dt=sc.save_dt)
    assert batch.solver["method"] == "rodas5p"
    for r in range(2):
        alone = run_scenario(sc.replace({"agents.q0": q0[r]}))
        # one program for both members: their steps differ, so agree to the tolerance
        np.testing.assert_allclose(batch.q[r, -1], alone.q[-1], atol=1e-6)



def _segment_at(sc, work: float, seed: int = 0):
    """(t, a perturbed flat state, the Segment) of scenario ``sc`` with the work flag
    ``work``: the inputs of the stiff path's Jacobian away from any special point."""
    from armsync.engine.closed_loop import Problem, Segment
    from armsync.engine.layout import flatten
    from armsync.engine.single import initial_law_state
    from armsync.scenario.schema import build_control, build_network
    network, control = build_network(sc), build_control(sc)
    t0, t1 = sc.t_span
    starts, ends = sc.schedule.as_arrays(t0, t1)
    problem = Problem(network=network, control=control, desired=sc.desired, starts=starts,
                      ends=ends)
    rng = np.random.default_rng(seed)
    q0 = np.asarray(sc.q0) + rng.uniform(-0.2, 0.2, np.shape(sc.q0))
    dq0 = rng.uniform(-0.5, 0.5, np.shape(sc.q0))
    n = network.n_agents
    v = flatten((jnp.asarray(q0), jnp.asarray(dq0), jnp.asarray(rng.uniform(0, 1, n))),
                initial_law_state(problem, t0, q0, dq0))
    segment = Segment(problem=problem, work=jnp.asarray(work), in_use=jnp.ones(n, bool),
                      watched=jnp.zeros(n, bool), sign=jnp.ones(n))
    return jnp.asarray(t0 + 0.37 * (t1 - t0)), v, segment


# The structured linearisation sums the same products in another order: agreement to a
# few hundred ulps of the largest entry.
JACOBIAN_AGREEMENT = 1e-13


def _check_structured_jacobian(sc, work):
    from armsync.engine.jacobian import dense_linearisation, edge_linearisation, is_structured
    t, v, segment = _segment_at(sc, work)
    assert is_structured(segment)
    *exact, dense = (np.asarray(a) for a in jax.jit(dense_linearisation)(t, v, segment))
    *ours, structured = (np.asarray(a) for a in jax.jit(edge_linearisation)(t, v, segment))
    assert np.max(np.abs(structured - dense)) <= JACOBIAN_AGREEMENT * np.max(np.abs(dense))
    for mine, theirs in zip(ours, exact, strict=True):  # f and df/dt
        assert np.max(np.abs(mine - theirs)) <= JACOBIAN_AGREEMENT * np.max(np.abs(theirs))
    n = segment.problem.network.n_agents
    coupled = [(r, c) for r, c in zip(*np.nonzero(dense), strict=True) if r % n != c % n]
    if work:  # the coupling's blocks are there, not only the block diagonal
        assert coupled and np.all(structured[tuple(np.transpose(coupled))] != 0)
    else:  # in rest time law (9) applies nothing: no agent reads another
        assert not coupled


@pytest.mark.parametrize("name", ["paper-fig4", "paper-continuous"])
@pytest.mark.parametrize("work", [0.0, 1.0])
def test_structured_jacobian_equals_the_dense_one(name, work):
    sc = load_scenario(name)
    if work == 0.0 and sc.schedule.work_fraction(*sc.t_span) == 1:
        pytest.skip("always working: no rest segment")
    _check_structured_jacobian(sc, work)


@pytest.mark.slow  # six Pandas: the column-by-column Jacobian compiles in ~10 s
def test_structured_jacobian_equals_the_dense_one_on_pandas():
    _check_structured_jacobian(load_scenario("panda-fig4"), 1.0)


def test_a_law_with_a_state_gets_the_dense_jacobian():
    from armsync.engine.jacobian import is_structured
    _, _, segment = _segment_at(load_scenario("net-event"), 1.0)
    assert not is_structured(segment)
