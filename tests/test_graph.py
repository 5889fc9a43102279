"""Tests of armsync.graph: the paper's Fig. 2 graph, constructors, validation, analysis."""

import time

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings

from armsync.errors import GraphError
from armsync.graph import Digraph, paper_graph, random_spanning_digraph
from armsync.report.reproduce import PAPER_LAPLACIAN as PAPER_L  # the paper's L_A, as printed

from graph_strategies import digraphs


# Laplacian row sums of random weighted graphs: each row adds at most N-1 weights in [0.1, 10]
# and the diagonal, so the float error is a few ulps of the row's absolute sum.
ROW_SUM_RTOL = 1e-13

# "Fast" for N = 10,000 agents (build + degrees + spanning tree + pinning order): the
# operations are O(E log E) in NumPy/scipy and take ~10 ms; the limit leaves room for a busy CI.
N_LARGE = 10_000
LARGE_TIME_LIMIT_S = 2.0


# ------------------------------------------------------------------ the paper's graph


def test_paper_laplacian_is_exactly_L_A():
    assert np.array_equal(paper_graph().laplacian(), PAPER_L)


def test_paper_degree_differences():
    g = paper_graph()
    assert g.degree_difference().tolist() == [2, 1, 0, 0, -1, -2]
    assert g.in_degree().tolist() == [0, 0, 1, 1, 3, 2]
    assert g.out_degree().tolist() == [2, 1, 1, 1, 2, 0]


def test_paper_graph_has_no_spanning_tree():
    g = paper_graph()
    assert not g.has_spanning_tree()
    assert g.roots().size == 0


def test_paper_pinning_order_and_pins():
    g = paper_graph()
    assert (g.pinning_order() + 1).tolist() == [1, 2, 3, 4, 5, 6]
    assert g.pin(5).tolist() == [True] * 5 + [False]
    assert g.pin(3).tolist() == [True] * 3 + [False] * 3
    assert g.pin(6).all()


def test_pin_too_few_names_the_zero_in_degree_agents():
    with pytest.raises(GraphError, match=r"agents 1, 2 have zero in-degree"):
        paper_graph().pin(1)


@pytest.mark.parametrize("count", [0, 7, -1, 2.5, True])
def test_pin_count_out_of_range(count):
    with pytest.raises(GraphError, match=r"pin_count = .* 1\.\.6"):
        paper_graph().pin(count)


def test_paper_summary_is_one_based():
    s = paper_graph().summary()
    assert s["n_agents"] == 6 and s["n_edges"] == 7
    assert s["pinning_order"] == [1, 2, 3, 4, 5, 6]
    assert s["roots"] == [] and s["has_spanning_tree"] is False
    assert s["degree_difference"] == [2, 1, 0, 0, -1, -2]


def test_paper_laplacian_from_the_matrix_gives_the_same_graph():
    assert Digraph.from_laplacian(PAPER_L) == paper_graph()


# ------------------------------------------------------------------ invariants (hypothesis)


@settings(max_examples=200, deadline=None)
@given(digraphs())
def test_laplacian_rows_sum_to_zero(g):
    L = g.laplacian()
    scale = np.abs(L).sum(axis=1) + 1.0
    assert np.all(np.abs(L.sum(axis=1)) <= ROW_SUM_RTOL * scale)
    assert np.allclose(np.diag(L), g.in_degree(), rtol=0, atol=0)
    # Off-diagonal entries are -a_ij with a_ij > 0 exactly on the edges.
    assert np.array_equal(L - np.diag(np.diag(L)), -g.adjacency())


@settings(max_examples=200, deadline=None)
@given(digraphs())
def test_degree_difference_sums_to_zero(g):
    # Every edge adds its weight to one out-degree and one in-degree.
    assert abs(g.degree_difference().sum()) <= ROW_SUM_RTOL * (g.weights.sum() + 1.0) * g.n_agents


@settings(max_examples=200, deadline=None)
@given(digraphs())
def test_round_trip_edges_adjacency_laplacian_networkx(g):
    g1 = Digraph.from_adjacency(g.adjacency())
    g2 = Digraph.from_laplacian(g1.laplacian())
    g3 = Digraph.from_networkx(g2.to_networkx())
    g4 = Digraph.from_edges(g3.edges(), g3.n_agents)
    for h in (g1, g2, g3, g4):
        assert h == g
    assert sorted(g4.edges()) == sorted(g.edges())


@settings(max_examples=200, deadline=None)
@given(digraphs())
def test_spanning_tree_agrees_with_networkx_reachability(g):
    G = g.to_networkx()
    roots = sorted(u - 1 for u in G if len(nx.descendants(G, u)) == g.n_agents - 1)
    assert g.roots().tolist() == roots
    assert g.has_spanning_tree() == bool(roots)


@settings(max_examples=200, deadline=None)
@given(digraphs())
def test_pinning_order_follows_remark_4_1(g):
    order = g.pinning_order()
    assert sorted(order.tolist()) == list(range(g.n_agents))
    zero_in = g.in_degree()[order] == 0
    # Zero in-degree agents first, then the rest.
    assert not np.any(~zero_in[:-1] & zero_in[1:])
    dd = g.degree_difference()[order]
    for group in (zero_in, ~zero_in):
        d, idx = dd[group], order[group]
        assert np.all(np.diff(d) <= 0)
        ties = np.diff(d) == 0
        assert np.all(np.diff(idx)[ties] > 0)


# ------------------------------------------------------------------ constructors


def test_from_edges_accepts_tuples_and_mappings():
    a = Digraph.from_edges([(1, 2), (2, 3, 0.5)], 3)
    b = Digraph.from_edges([{"from": 1, "to": 2}, {"from": 2, "to": 3, "weight": 0.5}], 3)
    assert a == b
    assert a.adjacency()[1, 0] == 1.0  # agent 2 receives from agent 1
    assert a.adjacency()[2, 1] == 0.5


def test_from_edges_numpy_array_fast_path_matches_list():
    edges = [(1, 2, 1.5), (3, 2, 2.0), (2, 4, 1.0)]
    assert Digraph.from_edges(np.array(edges), 4) == Digraph.from_edges(edges, 4)


def test_from_networkx_node_labels():
    G = nx.DiGraph()
    G.add_edge("b", "a", weight=2.0)  # sorted: a -> agent 1, b -> agent 2
    g = Digraph.from_networkx(G)
    assert g.edges() == [(2, 1, 2.0)]
    H = nx.DiGraph([(0, 1), (1, 2)])  # 0-based labels
    assert Digraph.from_networkx(H) == Digraph.from_edges([(1, 2), (2, 3)], 3)


def test_digraph_is_immutable():
    g = paper_graph()
    with pytest.raises(ValueError):
        g.weights[0] = 5.0


@pytest.mark.parametrize(
    "edges, match",
    [
        ([(1, 2), (2, 7)], r"graph\.edges\[2\]: 'to' = 7 is out of range 1\.\.6"),
        ([(0, 2)], r"graph\.edges\[1\]: 'from' = 0 is out of range 1\.\.6"),
        ([(3, 3)], r"graph\.edges\[1\]: self-loop 3 -> 3"),
        ([(1, 2, -1.0)], r"graph\.edges\[1\]: 'weight' = -1\.0"),
        ([(1, 2, 0.0)], r"graph\.edges\[1\]: 'weight' = 0\.0"),
        ([(1, 2, float("nan"))], r"graph\.edges\[1\]: 'weight' = nan"),
        ([(1, 2, float("inf"))], r"graph\.edges\[1\]: 'weight' = inf"),
        ([(1, 2), (3, 4), (1, 2, 2.0)], r"graph\.edges\[3\]: edge 1 -> 2 duplicates graph\.edges\[1\]"),
        ([(1, 2, 3, 4)], r"graph\.edges\[1\] = \[1, 2, 3, 4\]"),
        ([{"from": 1, "to": 2, "w": 1}], r"graph\.edges\[1\]: unknown key\(s\) \['w'\]"),
        ([{"from": 1}], r"graph\.edges\[1\]: missing 'to'"),
        ([("a", 2)], r"graph\.edges\[1\]: 'from' = 'a'"),
    ],
)
def test_bad_edges_rejected_with_field(edges, match):
    with pytest.raises(GraphError, match=match):
        Digraph.from_edges(edges, 6)


@pytest.mark.parametrize(
    "edges, match",
    [
        (np.array([[1, 7]]), r"net\.edges\[1\]: 'to' = 7 is out of range 1\.\.6"),
        (np.array([[2, 2]]), r"net\.edges\[1\]: self-loop 2 -> 2"),
        (np.array([[1, 2, -0.5]]), r"net\.edges\[1\]: 'weight' = -0\.5"),
        (np.array([[1, 2], [1, 2]]), r"net\.edges\[2\] \(1 -> 2\) duplicates edges\[1\]"),
    ],
)
def test_bad_edge_array_rejected_with_custom_field(edges, match):
    with pytest.raises(GraphError, match=match):
        Digraph.from_edges(edges, 6, field="net.edges")


def test_bad_laplacian_row_sum_names_the_row():
    L = PAPER_L.copy()
    L[4, 4] = 2.0
    with pytest.raises(GraphError, match=r"graph\.laplacian: row 5 sums to -1\.0"):
        Digraph.from_laplacian(L)


def test_laplacian_row_sum_tolerance_accepts_rounding():
    L = PAPER_L * 0.1
    L[4, 4] = 0.1 + 0.1 + 0.1  # 0.30000000000000004, not 3 * 0.1 exactly
    assert Digraph.from_laplacian(L).n_edges == 7


@pytest.mark.parametrize(
    "fix, match",
    [
        (lambda L: L.__setitem__((2, 0), 0.5), r"off-diagonal entry \(row 3, column 1\) = 0\.5"),
        (lambda L: L.__setitem__((2, 0), np.nan), r"entry \(row 3, column 1\) = nan"),
    ],
)
def test_bad_laplacian_entries(fix, match):
    L = PAPER_L.copy()
    fix(L)
    with pytest.raises(GraphError, match=match):
        Digraph.from_laplacian(L)


def test_bad_adjacency_rejected():
    with pytest.raises(GraphError, match=r"graph\.adjacency: must be a non-empty square"):
        Digraph.from_adjacency(np.ones((2, 3)))
    with pytest.raises(GraphError, match=r"\(row 1, column 2\) = -1\.0"):
        Digraph.from_adjacency([[0, -1], [0, 0]])
    with pytest.raises(GraphError, match=r"diagonal entry \(row 2, column 2\) = 1\.0"):
        Digraph.from_adjacency([[0, 1], [0, 1]])


def test_bad_networkx_rejected():
    with pytest.raises(GraphError, match="expected a networkx.DiGraph"):
        Digraph.from_networkx(nx.Graph([(0, 1)]))
    G = nx.DiGraph()
    G.add_edge(0, 1, weight=-2)
    with pytest.raises(GraphError, match=r"edge 0 -> 1 has weight -2"):
        Digraph.from_networkx(G)


def test_direct_constructor_validates():
    with pytest.raises(GraphError, match=r"edges\[2\] \(2 -> 2\) is a self-loop"):
        Digraph(3, [0, 1], [1, 1], [1.0, 1.0])
    with pytest.raises(GraphError, match=r"receiver agent 4 is out of range 1\.\.3"):
        Digraph(3, [0], [3], [1.0])
    with pytest.raises(GraphError, match="one length"):
        Digraph(3, [0, 1], [1], [1.0])
    with pytest.raises(GraphError, match=r"n_agents = 0"):
        Digraph(0, [], [], [])


# ------------------------------------------------------------------ spanning trees


def test_chain_has_spanning_tree_rooted_at_the_head():
    g = Digraph.from_edges([(k, k + 1) for k in range(1, 6)], 6)
    assert g.has_spanning_tree()
    assert g.roots().tolist() == [0]


def test_reversed_chain_is_rooted_at_the_tail():
    g = Digraph.from_edges([(k + 1, k) for k in range(1, 6)], 6)
    assert g.roots().tolist() == [5]


def test_out_star_has_spanning_tree_in_star_has_not():
    out_star = Digraph.from_edges([(1, k) for k in range(2, 7)], 6)
    in_star = Digraph.from_edges([(k, 1) for k in range(2, 7)], 6)
    assert out_star.has_spanning_tree() and out_star.roots().tolist() == [0]
    assert not in_star.has_spanning_tree()


def test_two_roots_no_spanning_tree():
    g = Digraph.from_edges([(1, 3), (2, 3), (3, 4)], 4)
    assert not g.has_spanning_tree()
    assert g.pin(2).tolist() == [True, True, False, False]
    with pytest.raises(GraphError, match="agents 1, 2"):
        g.pin(1)


def test_cycle_every_agent_is_a_root():
    g = Digraph.from_edges([(1, 2), (2, 3), (3, 1), (3, 4)], 4)
    assert g.roots().tolist() == [0, 1, 2]


def test_single_agent_is_its_own_spanning_tree():
    g = Digraph.from_edges([], 1)
    assert g.has_spanning_tree() and g.roots().tolist() == [0]


# ------------------------------------------------------------------ random graphs


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("n", [1, 2, 5, 50])
def test_random_spanning_digraph_has_spanning_tree(seed, n):
    g = random_spanning_digraph(n, 3.0, seed, weighted=bool(seed % 2))
    assert g.has_spanning_tree()
    assert g.n_edges == min(3 * n, n * (n - 1))


def test_random_spanning_digraph_is_seed_deterministic():
    a, b = random_spanning_digraph(200, 4.0, 7, weighted=True), random_spanning_digraph(200, 4.0, 7, weighted=True)
    assert a == b and np.array_equal(a.senders, b.senders)
    assert a != random_spanning_digraph(200, 4.0, 8, weighted=True)


def test_large_graph_is_fast():
    t = time.perf_counter()
    g = random_spanning_digraph(N_LARGE, 5.0, 0)
    assert g.has_spanning_tree()
    order = g.pinning_order()
    dd = g.degree_difference()
    elapsed = time.perf_counter() - t
    assert elapsed < LARGE_TIME_LIMIT_S, elapsed
    assert order.size == N_LARGE and dd.sum() == 0
    assert g.n_edges == 5 * N_LARGE


def test_degrees_on_100k_agents_from_the_edge_list():
    g = random_spanning_digraph(100_000, 3.0, 1, weighted=True)
    assert g.in_degree().shape == (100_000,)
    assert np.isclose(g.in_degree().sum(), g.weights.sum())
    assert g.pin(10).sum() == 10  # a spanning tree has at most one zero in-degree agent
