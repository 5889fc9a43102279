"""Theorem 4.1 as numbers (armsync.design.theorem), against hand computations."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armsync.design.theorem import (
    ModelBounds,
    a1_matrix,
    check_theorem,
    design_xi,
    error_bound,
    longest_rest,
    paper_printed_bounds,
    xi2_lower_bound,
)
from armsync.errors import DesignError
from armsync.graph import paper_graph, random_spanning_digraph
from armsync.report.reproduce import PAPER_LAPLACIAN as L_PAPER  # the paper's L_A, as printed

FIG4 = dict(c=8.0, lam=37.0, omega1=0.6, omega2=1.15, eps=10.0)
PINNED5 = np.array([1, 1, 1, 1, 1, 0], bool)
K5 = np.where(PINNED5, 335.0, 0.0)


def test_paper_arithmetic_with_printed_bounds():
    ch = check_theorem(paper_graph(), pinned=PINNED5, k=K5, bounds=paper_printed_bounds(),
                       xi1=74.0, xi2=80.0, **FIG4)
    # xi2 >= (4 eps + Jbar^2) / (4 Mlow) = (40 + 7.84) / 0.6 = 79.733 ("79.7")
    assert ch.xi2_terms[0] == pytest.approx(47.84 / 0.6, rel=1e-12)
    # with xi2 = 80: xi1 > 80 * 0.55 / 0.6 = 73.333 ("73.3")
    assert ch.xi1_low == pytest.approx(80 * 0.55 / 0.6, rel=1e-12)
    assert ch.a2_rhs == pytest.approx(37.0)            # lambda >= xi1 / 2 = 37
    assert ch.a1_rhs == pytest.approx(8.8 * 74 / 2)    # 325.6
    assert ch.rho == pytest.approx(74 * 0.6 - 80 * 0.55)
    # (A1) with k_6 = 0 as the paper states: 10.9033, not 326.8.
    assert ch.a1_lhs == pytest.approx(10.903275414648, abs=1e-9)
    assert not ch.holds and not ch.a1_holds and ch.a2_holds and ch.rho_holds
    assert any("agent 6 (unpinned" in r for r in ch.reasons)


def test_paper_a1_figure_is_all_six_agents_pinned():
    ch = check_theorem(L_PAPER, pinned=np.ones(6, bool), k=np.full(6, 335.0),
                       bounds=paper_printed_bounds(), xi1=74.0, xi2=80.0, **FIG4)
    assert ch.a1_lhs == pytest.approx(326.870121, abs=1e-6)  # printed: 326.8
    assert ch.holds


def test_a1_eigenvalues_match_an_independent_matrix():
    LS = (L_PAPER + L_PAPER.T) / 2
    mat = 8 * LS + np.diag(K5) - 5 * np.eye(6)
    ch = check_theorem(L_PAPER, pinned=PINNED5, k=K5, bounds=paper_printed_bounds(), **FIG4)
    np.testing.assert_allclose(ch.eigenvalues, np.sort(np.linalg.eigvals(mat).real), atol=1e-10)
    np.testing.assert_allclose(a1_matrix(L_PAPER, 8, K5, 10), mat, atol=0)


def test_error_bound_matches_the_formula():
    delta, eps, lam, xi1, xi2, w1, w2 = 3.0, 2.0, 5.0, 9.0, 10.0, 1.0, 1.5
    b = delta**2 / (2 * eps)
    v0 = b * ((1 / xi1 + 1 / xi2) * math.exp(xi2 * (w2 - w1)) - 1 / xi2)
    rho = xi1 * w1 - xi2 * (w2 - w1)
    expected = math.sqrt(2 / lam * (v0 / (1 - math.exp(-rho)) + b / xi1))
    got_v0, got = error_bound(delta, eps, lam, xi1, xi2, w1, w2)
    assert got_v0 == pytest.approx(v0, rel=1e-14)
    assert got == pytest.approx(expected, rel=1e-14)
    with pytest.raises(DesignError, match="rho"):
        error_bound(delta, eps, lam, 1.0, xi2, w1, w2)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.01, 0.99), st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_default_xi_choice_gives_the_smallest_bound(u, v, w):
    """Among admissible (xi1, xi2), the default (xi1 max, xi2 min) minimises eps_*."""
    bounds = ModelBounds(Mbar=2.0, Mlow=0.5, Jbar=1.0, delta=1.0)
    args = dict(pinned=np.ones(4, bool), k=np.full(4, 40.0), c=1.0, lam=5.0, omega1=1.0,
                omega2=1.0 + 0.3 * u, eps=1.0, bounds=bounds)
    L = random_spanning_digraph(4, 2.0, seed=3).laplacian()
    best = check_theorem(L, **args)
    if not best.holds:
        return
    xi2 = best.xi2_min * (1 + v)
    lo, hi = xi2 * (args["omega2"] - 1.0), min(best.xi1_high_a1, best.xi1_high_a2)
    if hi <= lo:
        return
    xi1 = lo + (hi - lo) * max(w, 1e-3)
    other = check_theorem(L, xi1=xi1, xi2=xi2, **args)
    assert other.holds
    assert best.eps_star <= other.eps_star * (1 + 1e-12)


@settings(max_examples=30, deadline=None)
@given(st.floats(1.0, 5.0), st.floats(1.0, 1e4), st.floats(0.0, 1e3), st.floats(0.1, 1e3))
def test_no_gains_certify_rest_as_long_as_work(ratio, k, c, lam):
    """xi1 <= 2 lambda <= xi2 makes rho <= 0 whenever omega2 >= 2 omega1."""
    L = random_spanning_digraph(5, 2.0, seed=1).laplacian()
    ch = check_theorem(L, pinned=np.ones(5, bool), k=np.full(5, k), c=c, lam=lam, omega1=1.0,
                       omega2=1.0 + ratio, eps=1.0, bounds=paper_printed_bounds())
    assert not ch.feasible and not ch.holds
    assert "beyond" in ch.schedule_limit


def test_longest_rest_is_the_rho_boundary():
    L = random_spanning_digraph(6, 2.0, seed=2).laplacian()
    args = dict(pinned=np.ones(6, bool), k=np.full(6, 500.0), c=2.0, lam=40.0, omega1=0.6,
                eps=10.0, bounds=paper_printed_bounds())
    ch = check_theorem(L, omega2=0.7, **args)
    rest = longest_rest(ch, period=2.0)
    r = rest["rest_given_omega1"]
    assert check_theorem(L, omega2=0.6 + r * (1 - 1e-9), **args).holds
    assert not check_theorem(L, omega2=0.6 + r * (1 + 1e-9), **args).holds
    # Periodic of period T: work T - r, rest r, omega2 = T.
    rp = rest["rest_given_period"]
    T = 2.0
    assert check_theorem(L, **{**args, "omega1": T - rp * (1 - 1e-9)}, omega2=T).holds
    assert not check_theorem(L, **{**args, "omega1": T - rp * (1 + 1e-9)}, omega2=T).holds


def test_design_xi_gains_at_the_target_satisfy_the_theorem():
    bounds = paper_printed_bounds()
    d = design_xi(10.0, None, 0.6, 1.15, bounds, rho=1.0)
    assert d["rho"] == pytest.approx(1.0)
    assert d["xi2"] == pytest.approx(xi2_lower_bound(10.0, d["lam"], bounds)[0])
    # All agents pinned with k = target and c = 0: lambda_min(K) = target exactly.
    ch = check_theorem(L_PAPER, pinned=np.ones(6, bool), k=np.full(6, d["target"] * (1 + 1e-12)),
                       c=0.0, lam=d["lam"], omega1=0.6, omega2=1.15, eps=10.0, bounds=bounds,
                       xi1=d["xi1"], xi2=d["xi2"])
    assert ch.holds and ch.rho == pytest.approx(1.0)
    with pytest.raises(DesignError, match=r"\(A2\)"):
        design_xi(10.0, 25.0, 0.6, 1.15, bounds)  # Fig. 5's lambda = 25 is too small


def test_continuous_control_needs_no_rho():
    bounds = paper_printed_bounds().with_delta(2.0)
    ch = check_theorem(L_PAPER, pinned=np.ones(6, bool), k=np.full(6, 335.0), c=8.0, lam=37.0,
                       omega1=math.inf, omega2=math.inf, eps=10.0, bounds=bounds)
    assert ch.holds and ch.max_rest is None
    xi1 = min(ch.xi1_high_a1, 74.0)
    assert ch.xi1 == pytest.approx(xi1)
    assert ch.eps_star == pytest.approx(math.sqrt(2 / 37 * 4 / (2 * 10 * xi1)))


@pytest.mark.parametrize("kwargs, match", [
    (dict(k=np.full(5, 1.0)), r"k has shape \(5,\)"),
    (dict(k=np.full(6, 1.0), pinned=np.array([1, 1, 1, 1, 1, 0], bool)), "unpinned agents"),
    (dict(eps=-1.0), "eps = -1.0"),
    (dict(omega2=0.5), "omega2 = 0.5"),
    (dict(c=float("nan")), "c = nan"),
    (dict(xi1=0.0), "xi1 = 0.0"),
])
def test_bad_input_names_the_field(kwargs, match):
    args = dict(pinned=np.ones(6, bool), k=np.full(6, 1.0), c=1.0, lam=1.0, omega1=0.6,
                omega2=1.15, eps=1.0, bounds=paper_printed_bounds())
    args.update(kwargs)
    with pytest.raises(DesignError, match=match):
        check_theorem(L_PAPER, **args)


def test_bounds_validate():
    with pytest.raises(DesignError, match="Mlow"):
        ModelBounds(Mbar=1.0, Mlow=2.0, Jbar=1.0)
    with pytest.raises(DesignError, match="bounds.Jbar"):
        ModelBounds(Mbar=1.0, Mlow=0.5, Jbar=0.0)
