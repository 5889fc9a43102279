"""Tests of armsync.design (eigen, gains, pinning): (A1) gain synthesis and minimal pinning.

The paper's Section 5 numbers; SDP (cvxpy + CLARABEL) against the eigenvalue searches on
random digraphs; per-agent gains against uniform ones; infeasibility reasons; minimal pinning
against a brute force written here with numpy only; a 1,000-agent network.
"""

import itertools
import json
import time

import numpy as np
import pytest
import scipy.optimize

from armsync.design import gain_problem, gains
from armsync.design.eigen import DENSE_MAX_AGENTS, lambda_min, sym_laplacian
from armsync.design.gains import DesignError, synthesize_gains
from armsync.design.pinning import minimal_pinning, reachable_lambda_min
from armsync.errors import ArmsyncError
from armsync.graph import Digraph, paper_graph, random_spanning_digraph

# The paper's example (Section 5): c = 8, k_i = 335 on agents 1-5, eps = 10.
PAPER_C, PAPER_K, PAPER_EPS = 8.0, 335.0, 10.0
# lambda_min(c L^S + K) - eps/2, computed here to 4 decimals (the paper prints 326.8, which
# is what K = 335 I_6 gives, i.e. all six agents pinned; with agent 6 unpinned it is 10.90).
PAPER_A1_FIVE_PINNED = 10.9033
PAPER_A1_ALL_PINNED = 326.8701
PAPER_ATOL = 1e-4

# SDP (CLARABEL at 1e-10) vs eigenvalue searches (brackets to 1e-10): the brief's 1e-4
# relative agreement; in practice they agree to ~1e-6 (the second stage is the loosest,
# dk/dc being large where c sits at its optimum).
AGREE_RTOL = 1e-4
# An SDP solution is accepted when lambda_min >= target within this relative tolerance
# (the solver's feasibility tolerance; the design nudges it to >= target exactly).
FEAS_RTOL = 1e-9
# Per-agent gains relax uniform ones; both optima come from solvers accurate to ~1e-8.
RELAX_RTOL = 1e-6
# Where the target is lambda_min at the paper's c itself, the least c is that c up to the
# eigenvalue's round-off, eps ||c L^S + K|| / (d lambda_min / dc) ~ 1e-14 relative (seen:
# 8.000000000000048 with numpy 2.4.6 / scipy 1.17.1's LAPACK).
ROUND_OFF_RTOL = 1e-12


def _graph(n, seed):
    return random_spanning_digraph(n, mean_degree=2.5, seed=seed, weighted=True)


def _eigmin(LS, c, k):
    """Independent check: numpy's full symmetric eigen-decomposition."""
    LS = LS.toarray() if hasattr(LS, "toarray") else LS
    return float(np.linalg.eigvalsh(c * LS + np.diag(np.broadcast_to(k, LS.shape[:1])))[0])


def _best_reachable(LS, k, c_max):
    """max over c in [0, c_max] of lambda_min(c L^S + K): a grid, then a bounded refinement."""
    grid = np.linspace(0.0, c_max, 401)
    vals = [_eigmin(LS, c, k) for c in grid]
    i = int(np.argmax(vals))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    res = scipy.optimize.minimize_scalar(lambda c: -_eigmin(LS, c, k), bounds=(lo, hi),
                                         method="bounded", options=dict(xatol=1e-10))
    return max(-res.fun, vals[i])


# ---------------------------------------------------------------------------- paper example


def test_paper_example_lambda_min():
    g = paper_graph()
    LS = sym_laplacian(g)
    five = np.array([PAPER_K] * 5 + [0.0])
    assert lambda_min(LS, PAPER_C, five) - PAPER_EPS / 2 == pytest.approx(
        PAPER_A1_FIVE_PINNED, abs=PAPER_ATOL)
    assert lambda_min(LS, PAPER_C, PAPER_K) - PAPER_EPS / 2 == pytest.approx(
        PAPER_A1_ALL_PINNED, abs=PAPER_ATOL)
    # The sparse solver gives the same numbers.
    LSs = sym_laplacian(g, sparse=True)
    assert lambda_min(LSs, PAPER_C, five) == pytest.approx(lambda_min(LS, PAPER_C, five), abs=1e-8)


def test_sym_laplacian_matches_dense_laplacian():
    g = _graph(40, 3)
    L = g.laplacian()
    LS = sym_laplacian(g)
    np.testing.assert_allclose(LS, (L + L.T) / 2, atol=1e-15)
    np.testing.assert_allclose(sym_laplacian(g, sparse=True).toarray(), LS, atol=1e-15)
    np.testing.assert_allclose(sym_laplacian(L), LS, atol=1e-15)
    np.testing.assert_allclose(np.diag(LS), g.in_degree())
    # 1^T L^S 1 = 0 (the bound lambda_min <= sum(k)/N used for the pinning lower bound).
    assert abs(LS.sum()) < 1e-12
    big = random_spanning_digraph(DENSE_MAX_AGENTS + 1, 3, 0)
    assert hasattr(sym_laplacian(big), "tocsr")  # sparse above the dense limit


def test_sparse_lambda_min_matches_dense():
    g = random_spanning_digraph(600, 3, 1, weighted=True)
    LS = sym_laplacian(g)  # sparse (N > DENSE_MAX_AGENTS)
    rng = np.random.default_rng(0)
    k = np.where(rng.random(600) < 0.1, 20.0, 0.0)
    for c in (0.0, 0.7, 5.0):
        lam, v = lambda_min(LS, c, k, return_vector=True)
        ref = _eigmin(LS, c, k)
        # SPARSE_EIG_TOL = 1e-10 relative to ~3 ||M||; ||M|| <= 2 (c max deg + k) ~ 1e3 here.
        assert lam == pytest.approx(ref, abs=1e-6)
        assert np.linalg.norm(v) == pytest.approx(1.0)


# ---------------------------------------------------------------------------- SDP vs bisection


def _cases(n, seed):
    """Bisection-solvable problems (a)-(d) and 'mix' on one random digraph."""
    g = _graph(n, seed)
    P = g.pin(max(len(g.zero_in_degree()), int(np.ceil(0.3 * n))))
    LS = sym_laplacian(g)
    c_max, k_max = 10.0, 10.0
    best = _best_reachable(LS, k_max * P, c_max)
    target = 0.5 * best
    # A c at which k_max is enough: the argmax over a grid.
    grid = np.linspace(0, c_max, 201)
    c_at = grid[int(np.argmax([_eigmin(LS, c, k_max * P) for c in grid]))]
    return g, P, target, [
        ("a", dict(k_fixed=k_max, c_max=c_max)),
        ("b", dict(c_fixed=float(c_at), uniform_k=True)),
        ("c", dict(objective="c", uniform_k=True, k_max=k_max)),
        ("d", dict(objective="k", uniform_k=True, c_max=c_max)),
        ("mix", dict(objective="mix", uniform_k=True, weights=(1.0, 0.5))),
    ]


@pytest.mark.parametrize("n,seed", [(5, 0), (5, 1), (12, 0), (12, 2), (25, 1), (50, 0)])
def test_sdp_and_bisection_agree(n, seed):
    g, P, target, cases = _cases(n, seed)
    LS = sym_laplacian(g)
    for name, kw in cases:
        sdp = synthesize_gains(g, P, target, method="sdp", **kw)
        bis = synthesize_gains(g, P, target, method="bisection", **kw)
        assert sdp.ok and bis.ok, (name, sdp.reason, bis.reason)
        for d in (sdp, bis):
            assert _eigmin(LS, d.c, d.k) >= target * (1 - FEAS_RTOL), name
            assert np.all(d.k[~P] == 0)
        assert sdp.c == pytest.approx(bis.c, rel=AGREE_RTOL, abs=1e-9), name
        np.testing.assert_allclose(sdp.k, bis.k, rtol=AGREE_RTOL, atol=1e-9, err_msg=name)
        assert sdp.objective_value == pytest.approx(bis.objective_value, rel=AGREE_RTOL)


def test_sparse_path_sdp_and_bisection_agree():
    """Above DENSE_MAX_AGENTS both work on the sparse L^S (cvxpy with a sparse constant,
    ARPACK in the searches); the verification is LAPACK on a dense copy."""
    n = 2 * DENSE_MAX_AGENTS
    g, P, target, cases = _cases(n, 3)
    assert hasattr(sym_laplacian(g), "tocsr")
    kw = dict(cases)["c"]
    sdp = synthesize_gains(g, P, target, method="sdp", **kw)
    bis = synthesize_gains(g, P, target, method="bisection", **kw)
    assert sdp.ok and bis.ok and bis.eigen_solver == "sparse"
    assert sdp.c == pytest.approx(bis.c, rel=AGREE_RTOL)
    np.testing.assert_allclose(sdp.k, bis.k, rtol=AGREE_RTOL)
    assert _eigmin(sym_laplacian(g), bis.c, bis.k) >= target * (1 - FEAS_RTOL)


@pytest.mark.parametrize("n,seed", [(8, 0), (20, 1), (40, 2)])
def test_per_agent_sdp_relaxes_uniform(n, seed):
    g, P, target, _ = _cases(n, seed)
    LS = sym_laplacian(g)
    for kw in (dict(objective="c", k_max=10.0), dict(objective="k", c_max=10.0)):
        per = synthesize_gains(g, P, target, **kw)
        uni = synthesize_gains(g, P, target, uniform_k=True, method="bisection", **kw)
        assert per.ok and uni.ok
        assert per.objective_value <= uni.objective_value * (1 + RELAX_RTOL)
        assert _eigmin(LS, per.c, per.k) >= target * (1 - FEAS_RTOL)
        assert per.lambda_min >= target  # after the nudge, exactly
        assert np.all(per.k[~P] == 0) and np.all(per.k <= 10.0 * (1 + 1e-12))
        assert per.solver == "CLARABEL" and per.stages[0]["status"].startswith("optimal")


def test_scs_solves_the_paper_problem():
    g = paper_graph()
    P = np.array([1, 1, 1, 1, 1, 0], dtype=bool)
    kw = dict(uniform_k=True, k_max=PAPER_K)
    scs = synthesize_gains(g, P, 15.9, solver="SCS", **kw)
    ref = synthesize_gains(g, P, 15.9, method="bisection", **kw)
    assert scs.ok and scs.solver == "SCS"
    assert scs.c == pytest.approx(ref.c, rel=1e-4)  # SCS: first order, ~1e-6 here
    assert scs.lambda_min >= 15.9


def test_paper_gains_from_synthesis():
    """Section 5 pins agents 1-5 with c = 8; the least uniform k at c = 8 for the printed
    (A1) value 15.9033 (= 10.9033 + eps/2) is k = 335, to the printed precision."""
    g = paper_graph()
    P = np.array([1, 1, 1, 1, 1, 0], dtype=bool)
    # Unrounded: dk/d(target) is ~60 here, so the 4-decimal value would move k by 0.08.
    target = lambda_min(sym_laplacian(g), PAPER_C, PAPER_K * P)
    assert target - PAPER_EPS / 2 == pytest.approx(PAPER_A1_FIVE_PINNED, abs=PAPER_ATOL)
    for method in ("sdp", "bisection"):
        d = synthesize_gains(g, P, target, c_fixed=PAPER_C, uniform_k=True, method=method)
        assert d.ok
        assert d.k[0] == pytest.approx(PAPER_K, rel=1e-6)
    # And with k = 335 fixed, the least c is 8 (just below, or above by round-off).
    d = synthesize_gains(g, P, target, k_fixed=PAPER_K, method="bisection")
    assert d.ok and 7.99 < d.c <= PAPER_C * (1 + ROUND_OFF_RTOL)


def test_reachable_lambda_min_paper():
    g = paper_graph()
    P = np.array([1, 1, 1, 1, 1, 0], dtype=bool)
    lam, c = reachable_lambda_min(g, P, k_max=PAPER_K, c_max=PAPER_C)
    # lambda_min still rises at c = 8 (the paper's c is the cap).
    assert c == pytest.approx(PAPER_C) and lam - PAPER_EPS / 2 == pytest.approx(
        PAPER_A1_FIVE_PINNED, abs=PAPER_ATOL)
    lam_free, c_free = reachable_lambda_min(g, P, k_max=PAPER_K)
    LS = sym_laplacian(g)
    assert c_free > PAPER_C and lam_free == pytest.approx(
        _best_reachable(LS, PAPER_K * P, 2 * c_free), rel=1e-8)


def test_sdp_answer_short_of_target_is_scaled_up():
    """The verification step: gains 1e-9 short of (A1) are scaled by the least 1 + 10^-j."""
    g = _graph(12, 0)
    P = g.pin(4)
    prob = gain_problem.validate_gain_problem(g, P, 1.0, "mix", (1.0, 1.0), False, None, None,
                                              None, None, "sdp", "CLARABEL")
    d = synthesize_gains(g, P, 1.0, objective="mix")
    c, k = d.c * (1 - 1e-9), d.k * (1 - 1e-9)
    c2, k2, lam, nudge, status, notes = gains._verify(prob, c, k, "ok")
    assert status == "ok" and lam >= 1.0 and 0 < nudge <= 1e-8
    assert c2 == pytest.approx(c * (1 + nudge)) and "scaled by" in notes[0]
    # Far short: reported, not patched.
    *_, status, notes = gains._verify(prob, 0.5 * d.c, 0.5 * d.k, "ok")
    assert status == "inaccurate" and "below target" in notes[-1]
    # Gains over a cap (a first-order solver's iterate) are clipped and reported.
    capped = gain_problem.validate_gain_problem(g, P, 1.0, "c", (1.0, 1.0), False, None, 5.0,
                                                None, None, "sdp", "SCS")
    c2, k2, lam, _, status, notes = gains._verify(capped, 10.0, 7.0 * P, "ok")
    assert np.all(k2 <= 5.0) and "exceed a cap" in notes[0]
    assert lam == pytest.approx(_eigmin(sym_laplacian(g), 10.0, 5.0 * P))


def test_target_zero_and_fixed_sides():
    g = paper_graph()
    P = np.array([1, 1, 1, 1, 1, 0], dtype=bool)
    d = synthesize_gains(g, P, 0.0, objective="mix")
    assert d.ok and d.c == pytest.approx(0, abs=1e-8) and np.allclose(d.k, 0, atol=1e-8)
    # k fixed per agent, SDP vs bisection.
    k = np.array([300.0, 320.0, 340.0, 335.0, 310.0, 0.0])
    a = synthesize_gains(g, P, 15.0, k_fixed=k)
    b = synthesize_gains(g, P, 15.0, k_fixed=k, method="bisection")
    assert a.ok and b.ok and a.c == pytest.approx(b.c, rel=AGREE_RTOL)
    np.testing.assert_array_equal(a.k, k)
    # c fixed, per-agent k by SDP: no more than the uniform answer.
    per = synthesize_gains(g, P, 15.0, c_fixed=8.0)
    uni = synthesize_gains(g, P, 15.0, c_fixed=8.0, uniform_k=True, method="bisection")
    assert per.ok and per.c == 8.0 and per.k.sum() <= uni.k.sum() * (1 + RELAX_RTOL)


# ---------------------------------------------------------------------------- infeasible


@pytest.mark.parametrize("method", ["sdp", "bisection"])
def test_infeasible_reasons(method):
    g = paper_graph()
    five = np.array([1, 1, 1, 1, 1, 0], dtype=bool)
    uni = dict(uniform_k=True, method=method)
    # Agent 2 has zero in-degree and is not pinned.
    d = synthesize_gains(g, np.array([1, 0, 1, 1, 1, 1], bool), 1.0, k_max=10.0, **uni)
    assert d.status == "infeasible" and d.agent == 2
    assert "agent 2 has zero in-degree and is not pinned" in d.reason
    assert "c*l_22 = 0 < target" in d.reason
    # Caps too small: the paper's target 330.6 (= 325.6 + eps/2) with agent 6 unpinned.
    d = synthesize_gains(g, five, 330.6, k_max=PAPER_K, **uni)
    assert d.status == "infeasible"
    assert "best lambda_min within the caps" in d.reason
    assert d.lambda_min < 330.6
    assert d.lambda_min == pytest.approx(_eigmin(sym_laplacian(g), d.c, d.k))
    # c_max too small for unpinned agent 6 (l_66 = 2).
    d = synthesize_gains(g, five, 15.9, c_max=1.0, k_max=PAPER_K, **uni)
    assert d.status == "infeasible" and d.agent == 6 and "agent 6 is not pinned" in d.reason
    # A pinned agent whose cap cannot reach target (agent 1: l_11 = 0, so k_1 <= k_max).
    d = synthesize_gains(g, np.ones(6, bool), 15.9, k_max=1.0, c_max=1.0, **uni)
    assert d.status == "infeasible" and d.agent == 1 and "agent 1 is pinned" in d.reason
    # Nobody pinned.
    d = synthesize_gains(g, np.zeros(6, bool), 1.0, k_max=1.0, **uni)
    assert d.status == "infeasible" and "no agent is pinned" in d.reason
    # Two unpinned agents that hear only each other: lambda_min(L^S_UU) = 0.
    g2 = Digraph.from_edges([(1, 2), (3, 4), (4, 3)], 4)
    d = synthesize_gains(g2, np.array([1, 1, 0, 0], bool), 1.0, objective="mix", **uni)
    assert d.status == "infeasible" and "unpinned agents 3, 4" in d.reason
    # k uncapped, every unpinned agent has c_max*l_ii >= target, but c_max*lambda_min(L^S_UU)
    # = 1.05 * 0.87 < target (unpinned agents 4, 5, 6).
    d = synthesize_gains(g, np.array([1, 1, 1, 0, 0, 0], bool), 1.0, objective="k",
                         c_max=1.05, **uni)
    assert d.status == "infeasible" and "lambda_min(L^S on the unpinned agents)" in d.reason
    assert d.to_dict()["status"] == "infeasible"


def test_bad_inputs_name_argument_and_value():
    g = paper_graph()
    P = np.ones(6, bool)
    with pytest.raises(DesignError, match=r"target = -1\.0"):
        synthesize_gains(g, P, -1.0, k_max=1.0)
    with pytest.raises(DesignError, match=r"pinned has shape \(5,\).*\(6,\)"):
        synthesize_gains(g, P[:5], 1.0, k_max=1.0)
    with pytest.raises(DesignError, match=r"c_max = 0\.0.*> 0"):
        synthesize_gains(g, P, 1.0, c_max=0.0, k_max=1.0)
    with pytest.raises(DesignError, match=r"objective = 'z'.*'c', 'k', 'mix'"):
        synthesize_gains(g, P, 1.0, objective="z")
    with pytest.raises(DesignError, match=r"method = 'newton'"):
        synthesize_gains(g, P, 1.0, k_max=1.0, method="newton")
    with pytest.raises(DesignError, match=r"solver = 'MOSEK'"):
        synthesize_gains(g, P, 1.0, k_max=1.0, solver="MOSEK")
    with pytest.raises(DesignError, match=r"bisection.*per-agent k"):
        synthesize_gains(g, P, 1.0, k_max=1.0, method="bisection")
    with pytest.raises(DesignError, match=r"objective='c' with k free needs k_max"):
        synthesize_gains(g, np.array([1, 1, 1, 1, 1, 0], bool), 1.0)
    with pytest.raises(DesignError, match=r"objective='k' with c free needs c_max"):
        synthesize_gains(g, P, 1.0, objective="k")
    with pytest.raises(DesignError, match=r"k_fixed\[6\] = 1\.0 but agent 6 is not pinned"):
        synthesize_gains(g, np.array([1, 1, 1, 1, 1, 0], bool), 1.0, k_fixed=np.ones(6))
    with pytest.raises(DesignError, match=r"c_fixed and k_fixed"):
        synthesize_gains(g, P, 1.0, k_fixed=1.0, c_fixed=1.0)
    with pytest.raises(DesignError, match=r"expected an armsync.graph.Digraph"):
        synthesize_gains(np.eye(6), P, 1.0)
    with pytest.raises(DesignError, match=r"method='exact'.*N = 20 > max_exact_agents = 14"):
        minimal_pinning(_graph(20, 0), 1.0, c_max=1.0, k_max=1.0)
    with pytest.raises(DesignError, match=r"k_max = -2"):
        minimal_pinning(g, 1.0, c_max=1.0, k_max=-2)
    err = DesignError("x")
    assert isinstance(err, ValueError) and isinstance(err, ArmsyncError)


def test_design_to_dict_is_json():
    g = paper_graph()
    P = np.array([1, 1, 1, 1, 1, 0], dtype=bool)
    d = synthesize_gains(g, P, 15.9, k_max=PAPER_K)
    out = json.loads(json.dumps(d.to_dict()))
    assert out["pinned_agents"] == [1, 2, 3, 4, 5]
    assert out["status"] == "ok" and len(out["k"]) == 6 and out["k"][5] == 0
    assert out["lambda_min"] >= 15.9
    p = minimal_pinning(g, 15.9, c_max=PAPER_C, k_max=PAPER_K)
    out = json.loads(json.dumps(p.to_dict()))
    assert out["forced_agents"][:2] == [1, 2]


# ---------------------------------------------------------------------------- minimal pinning


def _brute_force(g, target, c_max, k_max):
    """Minimal size and the feasible sets of that size, numpy eigvalsh over every subset."""
    LS = g.laplacian()
    LS = (LS + LS.T) / 2
    n = g.n_agents
    values = {}
    for size in range(1, n + 1):
        for combo in itertools.combinations(range(n), size):
            mask = np.zeros(n)
            mask[list(combo)] = 1
            values[combo] = _best_reachable(LS, k_max * mask, c_max)
    return values


@pytest.mark.parametrize("n,seed", [(5, 0), (6, 1), (7, 2), (7, 5)])
def test_exact_pinning_matches_brute_force(n, seed):
    g = _graph(n, seed)
    c_max, k_max = 5.0, 5.0
    values = _brute_force(g, None, c_max, k_max)
    # A target far (relative 1e-3) from every subset's best value, around the middle.
    vals = np.unique(np.round([v for v in values.values() if v > 0], 6))
    gaps = [(b - a, (a + b) / 2) for a, b in zip(vals[:-1], vals[1:]) if b - a > 1e-3 * b]
    gaps = gaps[len(gaps) // 2:]
    target = max(gaps)[1] if gaps else vals[-1] / 2
    feasible = [s for s, v in values.items() if v >= target]
    size = min(len(s) for s in feasible)
    minimal = sorted(s for s in feasible if len(s) == size)
    ex = minimal_pinning(g, target, c_max=c_max, k_max=k_max, method="exact")
    assert ex.ok and ex.size == size
    assert tuple(ex.agents) in minimal
    assert ex.n_minimal_sets == len(minimal)
    assert ex.lambda_min == pytest.approx(max(values[s] for s in minimal), rel=1e-6)
    for method in ("greedy", "remark"):
        d = minimal_pinning(g, target, c_max=c_max, k_max=k_max, method=method)
        assert d.ok and d.size >= ex.size
        assert values[tuple(d.agents)] >= target


def test_minimal_pinning_paper_graph(capsys):
    g = paper_graph()
    out = {}
    # What c = 8, k = 335 on agents 1-5 give (the printed design: 10.9033 + eps/2,
    # unrounded), and the printed target Mbar xi1 / 2 + eps / 2 = 325.6 + 5.
    five = PAPER_K * np.array([1, 1, 1, 1, 1, 0])
    printed_design = lambda_min(sym_laplacian(g), PAPER_C, five)
    for target in (printed_design, 325.6 + PAPER_EPS / 2):
        for method in ("exact", "greedy", "remark"):
            d = minimal_pinning(g, target, c_max=PAPER_C, k_max=PAPER_K, method=method)
            out[target, method] = d
            assert d.ok
            assert list(d.forced[:2]) == [0, 1]  # zero in-degree: always pinned
            assert d.pinned[0] and d.pinned[1]
            assert _eigmin(sym_laplacian(g), d.c, PAPER_K * d.pinned) >= target * (1 - 1e-12)
        assert out[target, "greedy"].size >= out[target, "exact"].size
        assert out[target, "remark"].size >= out[target, "exact"].size
    # Remark 4.1 order gives the paper's set 1-5 (reached at c = c_max = 8); pinning 6
    # instead of 5 does better.
    assert list(out[printed_design, "remark"].agents + 1) == [1, 2, 3, 4, 5]
    assert out[printed_design, "remark"].c == pytest.approx(PAPER_C)
    assert out[printed_design, "exact"].size == 5
    with capsys.disabled():
        for (target, method), d in out.items():
            print(f"\npaper graph, target {target:.4f}, c_max 8, k_max 335, {method}: agents "
                  f"{(d.agents + 1).tolist()}, lambda_min {d.lambda_min:.4f} at c = {d.c:.4f}")
    # The printed design pins five agents, but (A1) at the printed target needs all six.
    assert out[325.6 + PAPER_EPS / 2, "exact"].size == 6


def test_minimal_pinning_infeasible():
    g = paper_graph()
    d = minimal_pinning(g, 400.0, c_max=PAPER_C, k_max=PAPER_K, method="greedy")
    assert d.status == "infeasible" and "agent" in d.reason and d.size == 0
    d = minimal_pinning(g, 330.0, c_max=0.1, k_max=300.0, method="remark")
    assert d.status == "infeasible" and "even when pinned" in d.reason


# ---------------------------------------------------------------------------- 1,000 agents


def test_thousand_agents_bisection_and_greedy(capsys):
    g = random_spanning_digraph(1000, mean_degree=3, seed=0)
    P = g.pin(100)  # Remark 4.1 order, first 10 %
    LS = sym_laplacian(g)
    assert hasattr(LS, "tocsr")
    target, c_max, k_max = 0.05, 20.0, 20.0
    times = {}
    t0 = time.perf_counter()
    dk = synthesize_gains(g, P, target, objective="k", uniform_k=True, c_max=c_max,
                          method="bisection")
    times["bisection objective=k"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    dc = synthesize_gains(g, P, target, objective="c", uniform_k=True, k_max=k_max,
                          method="bisection")
    times["bisection objective=c"] = time.perf_counter() - t0
    LSd = LS.toarray()
    for d in (dk, dc):
        assert d.ok and d.eigen_solver == "sparse"
        assert _eigmin(LSd, d.c, d.k) >= target * (1 - 1e-8)  # independent dense check
    t0 = time.perf_counter()
    pin = minimal_pinning(g, target, c_max=c_max, k_max=k_max, method="greedy")
    times["minimal_pinning greedy"] = time.perf_counter() - t0
    assert pin.ok and pin.size >= pin.size_lower_bound
    assert _eigmin(LSd, pin.c, k_max * pin.pinned) >= target * (1 - 1e-8)
    rem = minimal_pinning(g, target, c_max=c_max, k_max=k_max, method="remark")
    with capsys.disabled():
        print("\nN = 1000: " + ", ".join(f"{k} {v:.2f} s" for k, v in times.items())
              + f"; greedy pins {pin.size}, Remark 4.1 prefix {rem.size}")
