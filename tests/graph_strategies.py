"""Hypothesis strategies shared by the graph and coupling tests."""

from hypothesis import strategies as st

from armsync.graph import Digraph


@st.composite
def digraphs(draw, max_agents=10):
    """Weighted digraphs of 1..max_agents agents, any subset of the possible edges, weights
    in [0.1, 10]."""
    n = draw(st.integers(1, max_agents))
    pairs = [(j, i) for j in range(1, n + 1) for i in range(1, n + 1) if i != j]
    chosen = draw(st.lists(st.sampled_from(pairs), unique=True, max_size=len(pairs))) if pairs else []
    weights = draw(st.lists(st.floats(0.1, 10.0), min_size=len(chosen), max_size=len(chosen)))
    return Digraph.from_edges([(j, i, w) for (j, i), w in zip(chosen, weights)], n)
