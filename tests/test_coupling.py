"""The hot-path coupling sum_j a_ij (s_j - s_i) = -(L s)_i of eq. (8), from the edge list."""

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armsync.control.pinning import EdgeCoupling
from armsync.graph import random_spanning_digraph

from graph_strategies import digraphs

# -(L s) against the dense Laplacian: each entry sums at most N - 1 products of weights in
# [0.1, 10] and s in [-1, 1], so a few ulps of 10 N.
COUPLING_ATOL = 1e-12


@settings(max_examples=40, deadline=None)
@given(digraphs(), st.integers(0, 2**31 - 1))
def test_consensus_is_minus_the_laplacian_times_s(graph, seed):
    s = np.random.default_rng(seed).uniform(-1, 1, (graph.n_agents, 2))
    got = np.asarray(EdgeCoupling.from_digraph(graph).consensus(jnp.asarray(s)))
    np.testing.assert_allclose(got, -graph.laplacian() @ s, rtol=0, atol=COUPLING_ATOL)


def test_edges_of_a_random_digraph_arrive_unsorted_and_are_sorted():
    g = random_spanning_digraph(50, 3.0, seed=0)
    assert np.any(np.diff(g.receivers) < 0)
    c = EdgeCoupling.from_digraph(g)
    assert np.all(np.diff(np.asarray(c.receivers)) >= 0)
    np.testing.assert_array_equal(np.asarray(c.in_degree), np.diag(g.laplacian()))


def test_duplicate_edges_add_up():
    c = EdgeCoupling.from_edges([0, 0], [1, 1], [1.5, 2.0], 2)
    s = jnp.asarray([[1.0, 0.0], [0.0, 1.0]])
    np.testing.assert_allclose(np.asarray(c.consensus(s)), [[0.0, 0.0], [3.5, -3.5]])


def test_unsorted_receivers_are_refused():
    with pytest.raises(ValueError, match="receivers must be sorted"):
        EdgeCoupling(senders=jnp.array([0, 1]), receivers=jnp.array([1, 0]),
                     weights=jnp.ones(2), in_degree=jnp.ones(2), out_degree=jnp.ones(2),
                     n_agents=2)
