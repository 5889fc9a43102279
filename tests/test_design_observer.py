"""The distributed observer's convergence analysis (armsync.design.observer) and `armsync
design` on an observer scenario."""

import json
import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.optimize

from observer_example import example_text

from armsync.cli import main
from armsync.design.observer import (
    DECAY_LEVEL,
    analyse_observer,
    exosystem_gain,
    observer_analysis_of,
    observer_matrix,
    unforced_estimate_error,
)
from armsync.graph import Digraph, paper_graph, random_spanning_digraph

# Eigenvalues and H^-1 A of small integer matrices: LAPACK's round-off, well below this.
EIG_TOL = 1e-9
# A Jordan block's eigenvalues split by about sqrt(eps) in floating point.
JORDAN_TOL = 1e-6
# solve_ivp DOP853 at rtol 1e-12 against the matrix exponential (unit-size states).
IVP_TOL = 1e-8
# The decay time is found by bisection to ~1e-15 relative; the hand value by brentq.
DECAY_TOL = 1e-8

ROTATION = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 2.0], [0.0, -2.0, 0.0]])  # const + 2 rad/s
C3 = np.array([[1.7, 0.2, 0.0], [0.9, 0.0, 0.2]])


def path_graph():
    return Digraph.from_edges([(1, 2)], 2)


# --- rate, condition, Jordan blocks --------------------------------------------------------
def test_path_graph_rate_jordan_block_and_decay_time():
    """1 -> 2, leader channel to agent 1, mu = 2: H = [[1, 0], [-1, 1]], a Jordan block, so
    expm(-2 H t) = e^{-2t} [[1, 0], [2t, 1]] and its norm e^{-2t} (a + sqrt(a^2 + 4)) / 2,
    a = 2t."""
    a = analyse_observer(path_graph(), [0], 1.0, 2.0, ROTATION, C3, neighbour_threshold=0.1)
    assert a.converges and a.unreached == ()
    np.testing.assert_allclose(a.eigenvalues.real, [1.0, 1.0], atol=JORDAN_TOL)
    assert a.min_re_eig_H == pytest.approx(1.0, abs=JORDAN_TOL)
    assert a.max_re_eig_S == pytest.approx(0.0, abs=EIG_TOL)
    assert a.rate == pytest.approx(2.0, abs=2 * JORDAN_TOL)
    assert not a.diagonalizable
    assert [(alg, geo) for _, alg, geo in a.repeated] == [(2, 1)]
    assert a.kappa_S == 1.0 and a.kappa_S_label.startswith("exact")

    def norm(t):
        s = 2 * t
        return math.exp(-2 * t) * (s + math.sqrt(s * s + 4)) / 2 - DECAY_LEVEL

    by_hand = scipy.optimize.brentq(norm, 0.1, 20.0, xtol=1e-14)
    assert a.decay_time == pytest.approx(by_hand, rel=DECAY_TOL)
    # H^-1 = [[1, 0], [1, 1]], A = [[0, 0], [1, 0]]: H^-1 A = [[0, 0], [1, 0]]
    np.testing.assert_allclose(a.H_inv_A_row_sums, [0.0, 1.0], atol=EIG_TOL)
    np.testing.assert_allclose(a.bound.w_error, [0.0, 0.1], atol=EIG_TOL)
    np.testing.assert_allclose(a.bound.x_error, np.linalg.norm(C3, 2) * np.array([0.0, 0.1]),
                               atol=EIG_TOL)


def test_two_cycle_rate_with_a_decaying_exosystem_mode():
    """1 <-> 2, leader to agent 1 only: H = [[2, -1], [-1, 1]], eigenvalues (3 -+ sqrt 5)/2
    (diagonalizable); S = [[-0.5]] adds 0.5 to the rate."""
    g = Digraph.from_edges([(1, 2), (2, 1)], 2)
    a = analyse_observer(g, [0], 1.0, 3.0, [[-0.5]], [[1.0]])
    lam = (3 - math.sqrt(5)) / 2
    np.testing.assert_allclose(a.eigenvalues.real, [lam, (3 + math.sqrt(5)) / 2], atol=EIG_TOL)
    assert a.diagonalizable and a.repeated == ()
    assert a.rate == pytest.approx(3.0 * lam + 0.5, abs=EIG_TOL)
    assert a.kappa_S == 1.0  # a 1x1 S is normal
    assert a.bound is None and "no static event rule" in a.bound_reason


def test_leader_weight_scales_H():
    """b = 2 on agent 1 of 1 -> 2: H = [[2, 0], [-1, 1]], min eigenvalue 1 (agent 2's
    in-degree); b = 0.5: 0.5."""
    for w, lam in ((2.0, 1.0), (0.5, 0.5)):
        a = analyse_observer(path_graph(), [0], w, 1.0, ROTATION, C3)
        assert a.min_re_eig_H == pytest.approx(lam, abs=EIG_TOL)
    np.testing.assert_allclose(observer_matrix(path_graph(), [2.0, 0.0]),
                               [[2.0, 0.0], [-1.0, 1.0]])


def test_refusal_names_the_unreached_agents():
    """Agents 3 and 4 (3 -> 4) hear neither the leader nor agent 1 or 2."""
    g = Digraph.from_edges([(1, 2), (3, 4)], 4)
    a = analyse_observer(g, [0], 1.0, 1.0, ROTATION, C3, neighbour_threshold=0.01)
    assert not a.converges
    assert a.unreached == (3, 4)
    assert "agents 3, 4 are not reachable" in a.reason
    assert a.bound is None and "agents 3, 4" in a.bound_reason
    assert a.decay_time is None
    assert a.min_re_eig_H == pytest.approx(0.0, abs=EIG_TOL)
    d = a.to_dict()
    assert d["condition"] == dict(holds=False, unreached=[3, 4], statement=d["condition"][
        "statement"])
    json.dumps(d)  # JSON-ready


@pytest.mark.parametrize("seed", range(6))
def test_reachability_is_the_eigenvalue_condition(seed):
    """Every eigenvalue of H has Re > 0 exactly when every agent is reachable from a
    leader-connected agent (random digraphs, random leader sets, some unreached)."""
    rng = np.random.default_rng(seed)
    g = random_spanning_digraph(7, mean_degree=1.2, seed=seed)
    # drop some edges so that some leader sets leave agents unreached
    keep = rng.random(g.n_edges) < 0.7
    g = Digraph(7, g.senders[keep], g.receivers[keep], g.weights[keep])
    leaders = rng.choice(7, size=rng.integers(1, 4), replace=False)
    a = analyse_observer(g, leaders, 1.0, 1.0, ROTATION, C3)
    eig_min = np.min(np.linalg.eigvals(observer_matrix(g, a.leader_weight)).real)
    assert (len(a.unreached) == 0) == (eig_min > EIG_TOL)
    assert a.converges == (len(a.unreached) == 0)


def test_paper_fig2_graph_with_leader_channels_to_agents_1_to_5():
    """The Fig. 2 graph is acyclic, so H is triangular in a topological order: its
    eigenvalues are its diagonal, in-degree + b = 1, 1, 2, 2, 4, 2; agents 3 -> 6 both
    have 2 on the diagonal and 6 hears 3, so the eigenvalue 2 has one eigenvector."""
    a = analyse_observer(paper_graph(), range(5), 1.0, 1.0, ROTATION, C3,
                         neighbour_threshold=1.0)
    np.testing.assert_allclose(np.sort(a.eigenvalues.real), [1, 1, 2, 2, 2, 4], atol=1e-4)
    assert a.rate == pytest.approx(1.0, abs=JORDAN_TOL)
    assert not a.diagonalizable
    mults = {round(v.real): (alg, geo) for v, alg, geo in a.repeated}
    assert mults == {1: (2, 2), 2: (3, 1)}
    H = observer_matrix(paper_graph(), [1, 1, 1, 1, 1, 0])
    np.testing.assert_allclose(a.H_inv_A_row_sums,
                               np.linalg.solve(H, paper_graph().adjacency()).sum(axis=1))
    # agents 1, 2 hear only the exact leader; H^-1 b = 1 since H 1 = b
    np.testing.assert_allclose(a.bound.w_error[:2], 0.0, atol=EIG_TOL)
    np.testing.assert_allclose(np.linalg.solve(H, [1, 1, 1, 1, 1, 0]), 1.0, atol=EIG_TOL)


def test_kappa_of_a_non_normal_exosystem_is_labelled_a_bound():
    S = np.array([[-1.0, 5.0], [0.0, -2.0]])
    kappa, label = exosystem_gain(S)
    assert label.startswith("bound")
    sampled = max(np.linalg.norm(scipy.linalg.expm(S * t), 2) for t in np.linspace(0, 5, 201))
    assert 1.0 < sampled <= kappa
    defective = np.array([[-1.0, 1.0], [0.0, -1.0]])
    assert exosystem_gain(defective)[0] is None


# --- the unforced solution -----------------------------------------------------------------
def test_unforced_solution_matches_direct_integration():
    """(expm(-mu H t) kron expm(S t)) w~(0) against solve_ivp of the stacked system
    w~' = (I kron S - mu H kron I) w~."""
    g = random_spanning_digraph(4, mean_degree=1.5, seed=3, weighted=True)
    b = np.array([1.5, 0.0, 0.7, 0.0])
    leaders = np.flatnonzero(b)
    assert g.unreached_from(leaders).size == 0
    mu, k = 1.5, 3
    H = observer_matrix(g, b)
    M = np.kron(np.eye(4), ROTATION) - mu * np.kron(H, np.eye(k))
    e0 = np.random.default_rng(0).normal(size=(4, k))
    ts = [0.3, 1.1, 2.5]
    sol = scipy.integrate.solve_ivp(lambda t, y: M @ y, (0.0, ts[-1]), e0.reshape(-1),
                                    method="DOP853", rtol=1e-12, atol=1e-14, t_eval=ts)
    for i, t in enumerate(ts):
        exact = unforced_estimate_error(g, b, mu, ROTATION, e0, t)
        np.testing.assert_allclose(exact.reshape(-1), sol.y[:, i], atol=IVP_TOL)


# --- the event-triggered bound ---------------------------------------------------------------
def simulate_event_observer(graph, b, mu, S, w0, error0, theta, theta0, t1, h):
    """The linear observer with a static event rule on every w_j (receivers run the model
    w^' = S w^, reset to w_j when ||w_j - w^_j|| > theta) and on the leader's w (receivers
    hold it, reset when ||w - w^_0|| > theta0), checked every step h; the flow between
    checks exact (expm). Returns ts, the errors W - w (T, N, k) and the largest prediction
    errors seen, per sender and for the leader."""
    n, k = graph.n_agents, S.shape[0]
    A = graph.adjacency()
    deg = A.sum(axis=1)
    # z = (w, W_1..W_N, Wh_1..Wh_N, w0h), each a k-vector
    size = k * (2 * n + 2)
    M = np.zeros((size, size))

    def blk(i, j, m):
        M[i * k:(i + 1) * k, j * k:(j + 1) * k] += m

    eye = np.eye(k)
    blk(0, 0, S)
    for i in range(n):
        blk(1 + i, 1 + i, S - mu * (deg[i] + b[i]) * eye)
        for j in range(n):
            if A[i, j]:
                blk(1 + i, 1 + n + j, mu * A[i, j] * eye)
        blk(1 + i, 1 + 2 * n, mu * b[i] * eye)
        blk(1 + n + i, 1 + n + i, S)
    step = scipy.linalg.expm(M * h)
    W0 = w0 + error0
    z = np.concatenate([w0, W0.reshape(-1), W0.reshape(-1), w0])  # message 0 at t0
    steps = int(round(t1 / h))
    errors = np.empty((steps + 1, n, k))
    worst, worst0 = np.zeros(n), 0.0
    for s in range(steps + 1):
        Z = z.reshape(-1, k)
        w, W, Wh = Z[0], Z[1:1 + n], Z[1 + n:1 + 2 * n]
        errors[s] = W - w
        gap = np.linalg.norm(W - Wh, axis=1)
        worst = np.maximum(worst, gap)
        worst0 = max(worst0, float(np.linalg.norm(w - Z[-1])))
        Z[1 + n:1 + 2 * n][gap > theta] = W[gap > theta]
        if np.linalg.norm(w - Z[-1]) > theta0:
            Z[-1] = w
        z = step @ Z.reshape(-1)
    return np.arange(steps + 1) * h, errors, worst, worst0


def test_ultimate_bound_holds_for_a_simulated_event_triggered_observer():
    """||w_i(t) - w(t)|| <= kappa_S (expm(-mu H t) ||w~(0)||)_i + the bound, at every t, with
    the prediction errors the run actually kept (the rule, checked every h, overshoots its
    threshold by O(h)); and in the limit, within the bound at the nominal thresholds plus
    that overshoot."""
    g = Digraph.from_edges([(1, 2), (2, 3), (1, 3), (3, 4), (4, 2)], 4)
    b = np.array([1.0, 0.0, 0.0, 0.0])
    mu, theta, theta0, h, t1 = 3.0, 0.05, 0.02, 1e-3, 8.0
    w0 = np.array([1.0, 0.0, 1.0])
    error0 = np.random.default_rng(1).normal(scale=0.5, size=(4, 3))
    ts, errors, worst, worst0 = simulate_event_observer(g, b, mu, ROTATION, w0, error0,
                                                        theta, theta0, t1, h)
    assert np.all(worst <= theta * 1.1) and worst0 <= theta0 * 1.1  # the rule held
    assert np.all(worst > 0.5 * theta)  # and fired: the bound is exercised
    a = analyse_observer(g, [0], 1.0, mu, ROTATION, C3, neighbour_threshold=worst,
                         leader_threshold=worst0)
    H = observer_matrix(g, b)
    size0 = np.linalg.norm(error0, axis=1)
    norms = np.linalg.norm(errors, axis=2)
    for s in range(0, len(ts), 100):
        transient = a.kappa_S * scipy.linalg.expm(-mu * H * ts[s]) @ size0
        assert np.all(norms[s] <= transient + a.bound.w_error + 1e-12)
    late = ts >= t1 / 2
    nominal = analyse_observer(g, [0], 1.0, mu, ROTATION, C3, neighbour_threshold=theta * 1.1,
                               leader_threshold=theta0 * 1.1)
    assert np.all(norms[late].max(axis=0) <= nominal.bound.w_error)
    # the bound is not vacuous: the worst agent's error reaches a sizeable part of it
    assert np.max(norms[late].max(axis=0) / nominal.bound.w_error) > 0.1


def test_bound_does_not_depend_on_mu():
    g = Digraph.from_edges([(1, 2), (2, 3), (3, 1)], 3)
    bounds = [analyse_observer(g, [0], 1.0, mu, ROTATION, C3, neighbour_threshold=0.01,
                               leader_threshold=0.003).bound.w_error for mu in (0.5, 7.0)]
    np.testing.assert_allclose(bounds[0], bounds[1], rtol=1e-12)


def test_relative_term_solves_the_fixed_point_or_refuses():
    # 1 -> 2 <-> 3: H^-1 A = [[0, 0, 0], [1, 1, 1], [1, 2, 1]], spectral radius 1 + sqrt 2
    g = Digraph.from_edges([(1, 2), (2, 3), (3, 2)], 3)
    H, A = observer_matrix(g, [1, 0, 0]), g.adjacency()
    theta, r, W = 0.01, 0.02, 1.5
    a = analyse_observer(g, [0], 1.0, 1.0, ROTATION, C3, neighbour_threshold=theta,
                         neighbour_relative=r, w_sup=W)
    e = a.bound.w_error
    np.testing.assert_allclose(e, np.linalg.solve(H, A @ (theta + r * (W + e))), atol=1e-12)
    np.testing.assert_allclose(a.bound.delta, theta + r * (W + e))
    assert a.bound.spectral_radius == pytest.approx(r * (1 + math.sqrt(2)), rel=1e-9)
    no_w = analyse_observer(g, [0], 1.0, 1.0, ROTATION, C3, neighbour_threshold=theta,
                            neighbour_relative=r)
    assert no_w.bound is None and "w_sup" in no_w.bound_reason
    big = analyse_observer(g, [0], 1.0, 1.0, ROTATION, C3, neighbour_threshold=theta,
                           neighbour_relative=0.5, w_sup=W)  # radius 1.207
    assert big.bound is None and "spectral radius" in big.bound_reason


# --- a scenario, and `armsync design` ----------------------------------------------------------
OBSERVER_TOML = example_text(t1=2.0)


@pytest.fixture(scope="module")
def observer_file(tmp_path_factory):
    pytest.importorskip("armsync.control.observer")
    path = tmp_path_factory.mktemp("observer") / "observer.toml"
    path.write_text(OBSERVER_TOML)
    return path


def test_observer_analysis_of_a_scenario(observer_file):
    from armsync.scenario import load_scenario

    a = observer_analysis_of(load_scenario(str(observer_file)))
    assert a.leader_agents == (1,) and a.mu == 4.0
    # H = [[1, 0, 0], [-1, 1, 0], [-1, -1, 2]]: eigenvalues 1, 1, 2
    assert a.rate == pytest.approx(4.0, abs=4 * JORDAN_TOL)
    assert a.converges and not a.diagonalizable
    # the leader's model predictor is exact: delta0 = 0; H^-1 A 1 = (0, 1, 1.5)
    assert a.bound.delta0 == 0.0
    np.testing.assert_allclose(a.bound.w_error, [0.0, 0.02, 0.03], atol=EIG_TOL)


def test_cli_design_prints_the_rate_and_the_condition(observer_file, tmp_path, capsys):
    rc = main(["design", str(observer_file), "--no-simulate", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0
    assert "Theorem 4.1 does not apply to the observer law" in out
    assert "## Distributed observer (law = observer)" in out
    assert "rate alpha = mu min Re eig(H) - max Re eig(S) = 4 x 1" in out
    assert "from an agent with a leader channel: holds" in out
    saved = json.loads((tmp_path / "design.json").read_text())
    assert saved["observer"]["condition"]["holds"] is True
    assert saved["observer"]["rate"] == pytest.approx(4.0, abs=1e-5)
    assert "theorem_scope" in saved
    assert "Distributed observer" in (tmp_path / "design.md").read_text()


def test_cli_design_refuses_synthesis_for_the_observer(observer_file, tmp_path, capsys):
    rc = main(["design", str(observer_file), "--no-simulate", "--synthesize", "k",
               "--out", str(tmp_path)])
    assert rc != 0
    assert "not for law = 'observer'" in capsys.readouterr().err


@pytest.mark.slow
def test_a_run_of_the_observer_law_is_within_its_bound(observer_file):
    """The engine's observer law (event-triggered neighbours, exact leader model) against
    the bound plus the transient from the initial estimates, on a 1 s run."""

    from armsync.design.observer_run import (initial_estimate_error,
                                             measured_estimation_error)
    from armsync.scenario import load_scenario, run_scenario

    sc = load_scenario(str(observer_file))
    sc = sc.replace({"simulation.t0": 0.0, "simulation.t1": 1.0, "output.settle_time": 0.5})
    a = observer_analysis_of(sc)
    result = run_scenario(sc)
    assert result.status.ok
    measured = measured_estimation_error(
        result, 0.2, a, graph=sc.graph, error0=initial_estimate_error(sc, result.x[0]))
    assert measured["within_bound"], measured
    assert 0 < measured["worst_ratio"] <= 1.0
