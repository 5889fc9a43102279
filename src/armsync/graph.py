"""Communication digraphs of the agents (paper Section 2.2) and the pinning choice (Remark 4.1).

Convention (paper): ``a_ij > 0`` means agent ``i`` **receives** information from agent ``j``.
Users write an edge as the information flow ``{from = j, to = i}``. Agents are numbered from 1
for users (messages, :meth:`Digraph.summary`, :meth:`Digraph.to_networkx`) and from 0 inside
(arrays, :meth:`Digraph.pinning_order`, :meth:`Digraph.roots`). Positions in an edge list
in messages are 1-based too: ``graph.edges[1]`` is the first edge.

A :class:`Digraph` is an edge list (``senders[k] = j``, ``receivers[k] = i``,
``weights[k] = a_ij``), which is what the simulation's segment sums need; the dense
:meth:`Digraph.adjacency` and :meth:`Digraph.laplacian` are for analysis of small networks.
Degrees, spanning-tree detection and the pinning order are computed from the edge list and
work for ``N = 100,000`` agents.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import networkx as nx
import numpy as np
import scipy.sparse
import scipy.sparse.csgraph

from armsync.errors import GraphError
from armsync.validate import is_integral, is_real, shown

# Relative tolerance on a Laplacian's row sums in `from_laplacian`: rows are compared with
# 1e-9 times the row's absolute sum, loose enough for a Laplacian written with rounded decimal
# weights or computed in float64, tight enough to catch a wrong diagonal entry.
LAPLACIAN_ROW_SUM_RTOL = 1e-9

_EDGE_KEYS = ("from", "to", "weight")


@dataclass(frozen=True, eq=False)
class Digraph:
    """A weighted directed graph given by its edge list.

    Attributes:
        n_agents: number of agents ``N``.
        senders: ``(E,)`` int64, 0-based ``j`` of each edge (the agent that sends).
        receivers: ``(E,)`` int64, 0-based ``i`` of each edge (the agent that receives).
        weights: ``(E,)`` float64, ``a_ij > 0``.

    The arrays are stored read-only. Two digraphs are equal when they have the same agents
    and the same weighted edges, in any order.
    """

    n_agents: int
    senders: np.ndarray
    receivers: np.ndarray
    weights: np.ndarray

    def __post_init__(self):
        n = self.n_agents
        if not is_integral(n) or int(n) < 1:
            raise GraphError(f"Digraph: n_agents = {shown(n)} must be an integer >= 1")
        n = int(n)
        arrays = {}
        for name, dtype in (("senders", np.int64), ("receivers", np.int64), ("weights", np.float64)):
            raw = np.asarray(getattr(self, name))
            if raw.ndim != 1:
                raise GraphError(f"Digraph: {name} must be 1-D, got shape {raw.shape}")
            if dtype is np.int64 and raw.size and not np.issubdtype(raw.dtype, np.integer):
                if not (np.issubdtype(raw.dtype, np.floating) and np.all(np.mod(raw, 1) == 0)):
                    raise GraphError(f"Digraph: {name} must hold integers, got dtype {raw.dtype}")
            arr = np.array(raw, dtype=dtype)  # a private copy
            arr.setflags(write=False)
            arrays[name] = arr
        s, r, w = arrays["senders"], arrays["receivers"], arrays["weights"]
        if not (s.shape == r.shape == w.shape):
            raise GraphError(
                f"Digraph: senders, receivers and weights must have one length, got "
                f"{s.shape[0]}, {r.shape[0]} and {w.shape[0]}"
            )

        def edge(k):
            return f"edges[{k + 1}] ({s[k] + 1} -> {r[k] + 1})"

        for name, idx in (("sender", s), ("receiver", r)):
            bad = np.flatnonzero((idx < 0) | (idx >= n))
            if bad.size:
                k = bad[0]
                raise GraphError(
                    f"Digraph: edges[{k + 1}]: {name} agent {idx[k] + 1} is out of range 1..{n}"
                )
        bad = np.flatnonzero(s == r)
        if bad.size:
            raise GraphError(f"Digraph: {edge(bad[0])} is a self-loop (a_ii must be 0)")
        bad = np.flatnonzero(~(np.isfinite(w) & (w > 0)))
        if bad.size:
            k = bad[0]
            raise GraphError(f"Digraph: {edge(k)} has weight {shown(w[k])}; weights must be finite and > 0")
        if s.size > 1:
            key = r * n + s  # n <= ~3e9 keeps this inside int64
            order = np.argsort(key, kind="stable")
            dup = np.flatnonzero(key[order][1:] == key[order][:-1])
            if dup.size:
                first, second = sorted((order[dup[0]], order[dup[0] + 1]))
                raise GraphError(
                    f"Digraph: {edge(second)} duplicates edges[{first + 1}]; give each edge once "
                    f"(add the weights if both are meant)"
                )
        object.__setattr__(self, "n_agents", n)
        for name, arr in arrays.items():
            object.__setattr__(self, name, arr)

    # ---------------------------------------------------------------- equality

    def _canonical(self):
        order = np.lexsort((self.senders, self.receivers))
        return self.receivers[order], self.senders[order], self.weights[order]

    def __eq__(self, other):
        if not isinstance(other, Digraph):
            return NotImplemented
        if self.n_agents != other.n_agents or self.n_edges != other.n_edges:
            return False
        return all(np.array_equal(a, b) for a, b in zip(self._canonical(), other._canonical()))

    def __hash__(self):
        r, s, w = self._canonical()
        return hash((self.n_agents, r.tobytes(), s.tobytes(), w.tobytes()))

    def __repr__(self):
        return f"Digraph(n_agents={self.n_agents}, n_edges={self.n_edges})"

    # ---------------------------------------------------------------- constructors

    @classmethod
    def from_edges(cls, edges, n_agents: int, *, field: str = "graph.edges") -> Digraph:
        """Build from information-flow edges with 1-based agent numbers.

        Each edge is ``(from, to)``, ``(from, to, weight)`` or a mapping
        ``{"from": j, "to": i, "weight": w}`` (weight optional, default 1.0), meaning agent
        ``i`` receives from agent ``j`` with ``a_ij = w``. An ``(E, 2)`` or ``(E, 3)`` NumPy
        array is taken as a whole (fast for large graphs). Errors name ``field[k]``, k 1-based.
        """
        if not is_integral(n_agents) or int(n_agents) < 1:
            raise GraphError(f"{field}: n_agents = {shown(n_agents)} must be an integer >= 1")
        n = int(n_agents)
        if isinstance(edges, np.ndarray) and edges.ndim == 2 and edges.shape[1] in (2, 3):
            return cls._from_edge_array(edges, n, field)
        if isinstance(edges, str | bytes | Mapping) or not isinstance(edges, Sequence | np.ndarray):
            raise GraphError(f"{field}: expected a list of edges, got {type(edges).__name__}")
        senders, receivers, weights = [], [], []
        seen: dict[tuple[int, int], int] = {}
        for k, e in enumerate(edges):
            where = f"{field}[{k + 1}]"
            if isinstance(e, Mapping):
                unknown = sorted(set(map(str, e)) - set(_EDGE_KEYS))
                if unknown:
                    raise GraphError(
                        f"{where}: unknown key(s) {unknown}; allowed: 'from', 'to', 'weight'"
                    )
                for key in ("from", "to"):
                    if key not in e:
                        raise GraphError(f"{where}: missing '{key}' (an edge is {{from = j, to = i}})")
                j, i, w = e["from"], e["to"], e.get("weight", 1.0)
            elif isinstance(e, Sequence | np.ndarray) and not isinstance(e, str | bytes):
                if len(e) not in (2, 3):
                    raise GraphError(
                        f"{where} = {shown(e)}: an edge is (from, to) or (from, to, weight)"
                    )
                j, i = e[0], e[1]
                w = e[2] if len(e) == 3 else 1.0
            else:
                raise GraphError(
                    f"{where} = {shown(e)}: an edge is (from, to), (from, to, weight) or "
                    f"{{from = j, to = i, weight = w}}"
                )
            for key, v in (("from", j), ("to", i)):
                if not is_integral(v):
                    raise GraphError(f"{where}: '{key}' = {shown(v)} must be an agent number 1..{n}")
                if not 1 <= int(v) <= n:
                    raise GraphError(f"{where}: '{key}' = {int(v)} is out of range 1..{n}")
            j, i = int(j), int(i)
            if i == j:
                raise GraphError(f"{where}: self-loop {j} -> {i} (an agent does not receive from itself)")
            if not is_real(w) or not (np.isfinite(w) and w > 0):
                raise GraphError(f"{where}: 'weight' = {shown(w)} must be a finite number > 0")
            if (j, i) in seen:
                raise GraphError(
                    f"{where}: edge {j} -> {i} duplicates {field}[{seen[(j, i)] + 1}]; give each edge once"
                )
            seen[(j, i)] = k
            senders.append(j - 1)
            receivers.append(i - 1)
            weights.append(float(w))
        return cls(
            n,
            np.array(senders, dtype=np.int64),
            np.array(receivers, dtype=np.int64),
            np.array(weights, dtype=np.float64),
        )

    @classmethod
    def _from_edge_array(cls, edges: np.ndarray, n: int, field: str) -> Digraph:
        e = np.asarray(edges, dtype=np.float64)
        j, i = e[:, 0], e[:, 1]
        w = e[:, 2] if e.shape[1] == 3 else np.ones(e.shape[0])
        for key, v in (("from", j), ("to", i)):
            bad = np.flatnonzero(~(np.isfinite(v) & (np.mod(v, 1) == 0)))
            if bad.size:
                raise GraphError(f"{field}[{bad[0] + 1}]: '{key}' = {shown(v[bad[0]])} must be an agent number 1..{n}")
            bad = np.flatnonzero((v < 1) | (v > n))
            if bad.size:
                raise GraphError(f"{field}[{bad[0] + 1}]: '{key}' = {int(v[bad[0]])} is out of range 1..{n}")
        bad = np.flatnonzero(i == j)
        if bad.size:
            k = bad[0]
            raise GraphError(f"{field}[{k + 1}]: self-loop {int(j[k])} -> {int(i[k])}")
        bad = np.flatnonzero(~(np.isfinite(w) & (w > 0)))
        if bad.size:
            raise GraphError(f"{field}[{bad[0] + 1}]: 'weight' = {shown(w[bad[0]])} must be a finite number > 0")
        try:
            return cls(n, j.astype(np.int64) - 1, i.astype(np.int64) - 1, w)
        except GraphError as err:  # duplicates: same message with the field in front
            raise GraphError(str(err).replace("Digraph: edges", field, 1)) from None

    @classmethod
    def from_adjacency(cls, A, *, field: str = "graph.adjacency") -> Digraph:
        """Build from a dense adjacency matrix, ``A[i, j] > 0``: agent i receives from agent j.

        ``A`` must be square, finite, non-negative, with a zero diagonal. Row/column numbers
        in messages are 1-based agent numbers.
        """
        A = np.asarray(A, dtype=np.float64)
        if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] < 1:
            raise GraphError(f"{field}: must be a non-empty square matrix, got shape {A.shape}")
        bad = np.argwhere(~np.isfinite(A) | (A < 0))
        if bad.size:
            i, j = bad[0]
            raise GraphError(
                f"{field}: entry (row {i + 1}, column {j + 1}) = {shown(A[i, j])} must be finite and >= 0"
            )
        diag = np.flatnonzero(np.diag(A) != 0)
        if diag.size:
            i = diag[0]
            raise GraphError(
                f"{field}: diagonal entry (row {i + 1}, column {i + 1}) = {shown(A[i, i])} must be 0 "
                f"(no self-loops)"
            )
        i, j = np.nonzero(A)
        return cls(A.shape[0], j, i, A[i, j])

    @classmethod
    def from_laplacian(cls, L, *, field: str = "graph.laplacian") -> Digraph:
        """Build from a Laplacian ``L = D_in - A`` (``l_ij = -a_ij``, rows summing to zero).

        Off-diagonal entries must be ``<= 0``; each row must sum to zero within
        ``LAPLACIAN_ROW_SUM_RTOL`` times the row's absolute sum. The diagonal is implied by
        the off-diagonal entries and only checked through the row sums.
        """
        L = np.asarray(L, dtype=np.float64)
        if L.ndim != 2 or L.shape[0] != L.shape[1] or L.shape[0] < 1:
            raise GraphError(f"{field}: must be a non-empty square matrix, got shape {L.shape}")
        bad = np.argwhere(~np.isfinite(L))
        if bad.size:
            i, j = bad[0]
            raise GraphError(f"{field}: entry (row {i + 1}, column {j + 1}) = {shown(L[i, j])} must be finite")
        off = L - np.diag(np.diag(L))
        bad = np.argwhere(off > 0)
        if bad.size:
            i, j = bad[0]
            raise GraphError(
                f"{field}: off-diagonal entry (row {i + 1}, column {j + 1}) = {shown(L[i, j])} must be "
                f"<= 0 (l_ij = -a_ij)"
            )
        sums = L.sum(axis=1)
        tol = LAPLACIAN_ROW_SUM_RTOL * np.abs(L).sum(axis=1)
        bad = np.flatnonzero(np.abs(sums) > tol)
        if bad.size:
            i = bad[0]
            raise GraphError(
                f"{field}: row {i + 1} sums to {shown(sums[i])}, expected 0 (l_ii = in-degree = "
                f"{shown(-off[i].sum())})"
            )
        return cls.from_adjacency(-off, field=field)

    @classmethod
    def from_networkx(cls, G, *, field: str = "graph") -> Digraph:
        """Build from a ``networkx.DiGraph``: an edge ``u -> v`` means v receives from u.

        Edge attribute ``weight`` (default 1). Agent numbering: the nodes in sorted order,
        so nodes ``0..N-1`` or ``1..N`` map to agents ``1..N`` in order, and any other
        sortable labels map by their order; labels that cannot be sorted (mixed types) are
        taken in the graph's insertion order.
        """
        if not isinstance(G, nx.DiGraph) or isinstance(G, nx.MultiDiGraph):
            raise GraphError(
                f"{field}: expected a networkx.DiGraph, got {type(G).__name__} (convert an "
                f"undirected graph with G.to_directed())"
            )
        nodes = list(G.nodes)
        if not nodes:
            raise GraphError(f"{field}: the graph has no nodes")
        try:
            nodes = sorted(nodes)
        except TypeError:
            pass
        index = {u: k for k, u in enumerate(nodes)}
        senders, receivers, weights = [], [], []
        for u, v, data in G.edges(data=True):
            w = data.get("weight", 1.0)
            if u == v:
                raise GraphError(f"{field}: self-loop on node {u!r}")
            if not is_real(w) or not (np.isfinite(w) and w > 0):
                raise GraphError(f"{field}: edge {u!r} -> {v!r} has weight {shown(w)}; must be finite and > 0")
            senders.append(index[u])
            receivers.append(index[v])
            weights.append(float(w))
        return cls(len(nodes), np.array(senders, np.int64), np.array(receivers, np.int64),
                   np.array(weights, np.float64))

    # ---------------------------------------------------------------- views

    @property
    def n_edges(self) -> int:
        return int(self.senders.shape[0])

    def edges(self) -> list[tuple[int, int, float]]:
        """The edges as ``(from, to, weight)`` with 1-based agents, for printing and round trips."""
        return [(int(j) + 1, int(i) + 1, float(w))
                for j, i, w in zip(self.senders, self.receivers, self.weights)]

    def adjacency(self) -> np.ndarray:
        """Dense ``(N, N)`` adjacency, ``A[i, j] = a_ij`` (i receives from j). Small N only."""
        A = np.zeros((self.n_agents, self.n_agents))
        A[self.receivers, self.senders] = self.weights
        return A

    def laplacian(self) -> np.ndarray:
        """Dense ``(N, N)`` Laplacian: ``l_ij = -a_ij``, ``l_ii = sum_j a_ij`` (in-degree).

        Rows sum to zero. (The paper's text writes ``l_ii`` as a column sum; its example
        matrix, and the coupling of eq. (8), use the row sum implemented here.)
        """
        L = -self.adjacency()
        L[np.diag_indices(self.n_agents)] = self.in_degree()
        return L

    def in_degree(self) -> np.ndarray:
        """``(N,)`` weighted in-degree ``deg_in(i) = sum_j a_ij``."""
        return np.bincount(self.receivers, weights=self.weights, minlength=self.n_agents)

    def out_degree(self) -> np.ndarray:
        """``(N,)`` weighted out-degree ``deg_out(i) = sum_j a_ji``."""
        return np.bincount(self.senders, weights=self.weights, minlength=self.n_agents)

    def degree_difference(self) -> np.ndarray:
        """``(N,)`` out-degree minus in-degree (the paper's degree difference, ref. [27])."""
        return self.out_degree() - self.in_degree()

    def _n_in_edges(self) -> np.ndarray:
        # Counts, not weights: "zero in-degree" must not depend on rounding of weight sums.
        return np.bincount(self.receivers, minlength=self.n_agents)

    def _sccs(self) -> tuple[int, np.ndarray]:
        # Strongly connected components of the information flow j -> i, linear time (scipy).
        g = scipy.sparse.csr_matrix(
            (np.ones(self.n_edges), (self.senders, self.receivers)),
            shape=(self.n_agents, self.n_agents),
        )
        return scipy.sparse.csgraph.connected_components(g, directed=True, connection="strong")

    def roots(self) -> np.ndarray:
        """0-based agents from which information reaches every agent (sorted); empty if none.

        These are the members of the only source component of the condensation, when there
        is exactly one; any of them can be the root of a directed spanning tree.
        """
        n_comp, label = self._sccs()
        # A component is a source when no edge enters it from another component.
        entered = np.zeros(n_comp, dtype=bool)
        cross = label[self.senders] != label[self.receivers]
        entered[label[self.receivers[cross]]] = True
        sources = np.flatnonzero(~entered)
        if sources.size != 1:
            return np.zeros(0, dtype=np.int64)
        return np.flatnonzero(label == sources[0]).astype(np.int64)

    def has_spanning_tree(self) -> bool:
        """Whether the digraph contains a directed spanning tree (information flow j -> i)."""
        return self.roots().size > 0

    def unreached_from(self, sources) -> np.ndarray:
        """0-based agents (sorted) that no path j -> i reaches from the 0-based ``sources``."""
        g = scipy.sparse.csr_matrix((np.ones(self.n_edges), (self.senders, self.receivers)),
                                    shape=(self.n_agents, self.n_agents))
        seen = np.zeros(self.n_agents, dtype=bool)
        for s in np.asarray(sources, dtype=np.int64).reshape(-1):
            seen[scipy.sparse.csgraph.breadth_first_order(g, int(s),
                                                          return_predecessors=False)] = True
        return np.flatnonzero(~seen).astype(np.int64)

    def zero_in_degree(self) -> np.ndarray:
        """0-based agents that receive from nobody (they must be pinned, Remark 4.1)."""
        return np.flatnonzero(self._n_in_edges() == 0).astype(np.int64)

    def pinning_order(self) -> np.ndarray:
        """0-based agents in the order to pin them (Remark 4.1).

        Agents with zero in-degree first (they must be pinned), then the others; within each
        group by descending degree difference (out - in), ties by smaller index.
        """
        has_in = self._n_in_edges() > 0
        return np.lexsort((np.arange(self.n_agents), -self.degree_difference(), has_in)).astype(np.int64)

    def pin(self, pin_count: int, *, field: str = "pin_count") -> np.ndarray:
        """``(N,)`` bool mask of the first ``pin_count`` agents of :meth:`pinning_order`."""
        n = self.n_agents
        if not is_integral(pin_count) or not 1 <= int(pin_count) <= n:
            raise GraphError(f"{field} = {shown(pin_count)} must be an integer in 1..{n}")
        pin_count = int(pin_count)
        must = self.zero_in_degree()
        if pin_count < must.size:
            names = ", ".join(str(k + 1) for k in must)
            raise GraphError(
                f"{field} = {pin_count}: agents {names} have zero in-degree and must all be "
                f"pinned (Remark 4.1), so pin_count must be >= {must.size}"
            )
        mask = np.zeros(n, dtype=bool)
        mask[self.pinning_order()[:pin_count]] = True
        return mask

    def to_networkx(self) -> nx.DiGraph:
        """A ``networkx.DiGraph`` with nodes ``1..N`` (agent numbers) and edges ``j -> i``
        (information flow) carrying ``weight``."""
        G = nx.DiGraph()
        G.add_nodes_from(range(1, self.n_agents + 1))
        G.add_weighted_edges_from(self.edges())
        return G

    def summary(self) -> dict:
        """A plain dict for printing; agent numbers are 1-based."""
        return {
            "n_agents": self.n_agents,
            "n_edges": self.n_edges,
            "in_degree": self.in_degree().tolist(),
            "out_degree": self.out_degree().tolist(),
            "degree_difference": self.degree_difference().tolist(),
            "has_spanning_tree": self.has_spanning_tree(),
            "roots": (self.roots() + 1).tolist(),
            "pinning_order": (self.pinning_order() + 1).tolist(),
        }


def random_spanning_digraph(
    n_agents: int, mean_degree: float = 3.0, seed: int = 0, *, weighted: bool = False
) -> Digraph:
    """A random sparse digraph that contains a directed spanning tree.

    A random recursive tree (each agent after the first receives from a uniformly chosen
    earlier one) under a random relabelling, so the root is a random agent, plus extra
    random edges up to about ``mean_degree * n_agents`` edges in all (mean in-degree
    ``mean_degree``; fewer when the graph would be complete). Weights are 1, or uniform in
    [0.5, 2] when ``weighted``. Deterministic for a seed; O(N + E log E) time.
    """
    if not is_integral(n_agents) or int(n_agents) < 1:
        raise GraphError(f"n_agents = {shown(n_agents)} must be an integer >= 1")
    if not is_real(mean_degree) or not (np.isfinite(mean_degree) and mean_degree >= 0):
        raise GraphError(f"mean_degree = {shown(mean_degree)} must be a finite number >= 0")
    n = int(n_agents)
    rng = np.random.default_rng(seed)
    perm = rng.permutation(n)
    child = np.arange(1, n)
    parent = np.floor(rng.random(n - 1) * child).astype(np.int64)  # uniform in 0..child-1
    senders, receivers = perm[parent], perm[child]
    n_target = min(int(round(mean_degree * n)), n * (n - 1))
    n_extra = n_target - senders.size
    if n_extra > 0:
        tree_keys = receivers * n + senders
        keys = tree_keys
        # Draw with some surplus, drop self-loops and duplicates, keep the first n_extra new.
        for _ in range(64):
            m = 2 * n_extra + 16
            s, r = rng.integers(0, n, m), rng.integers(0, n, m)
            cand = (r * n + s)[s != r]
            cand, first = np.unique(cand, return_index=True)
            cand = cand[np.argsort(first)]  # keep draw order, so the result is seed-stable
            cand = cand[~np.isin(cand, keys)]
            keys = np.concatenate([keys, cand[: n_target - keys.size]])
            if keys.size >= n_target:
                break
        senders, receivers = keys % n, keys // n
    weights = rng.uniform(0.5, 2.0, senders.size) if weighted else np.ones(senders.size)
    return Digraph(n, senders, receivers, weights)


def paper_graph() -> Digraph:
    """The six-agent graph of the paper's Fig. 2 (no directed spanning tree).

    Its Laplacian is the paper's ``L_A``; degree differences 2, 1, 0, 0, -1, -2.
    """
    return Digraph.from_edges(
        [(5, 3), (1, 4), (1, 5), (2, 5), (4, 5), (3, 6), (5, 6)], 6, field="paper_graph"
    )
