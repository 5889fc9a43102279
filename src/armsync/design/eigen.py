"""The left side of condition (A1) of Theorem 4.1: ``lambda_min(c L^S + K)``.

(A1) asks ``lambda_min(c L^S + K - eps/2 I) >= Mbar xi1 / 2``; with the caller's
``target = Mbar xi1 / 2 + eps / 2`` it reads

    lambda_min(c L^S + K) >= target,   L^S = (L + L^T) / 2,   K = diag(k_1..k_N),

with ``k_i = 0`` for unpinned agents, ``L`` the digraph Laplacian (zero row sums,
``l_ii`` = in-degree, eq. (8)/(11)).

:func:`sym_laplacian` builds ``L^S`` (dense up to DENSE_MAX_AGENTS agents, sparse above);
:func:`lambda_min` and :class:`LaplacianEigen` compute the smallest eigenvalue of
``c L^S + K`` and its eigenvector, by LAPACK on a dense ``L^S`` and by ARPACK on a sparse
one (the constants below say why the cut is where it is).

Agents are 1-based in messages; arrays are 0-based.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from armsync.design.checks import check_real
from armsync.errors import DesignError
from armsync.graph import Digraph

__all__ = [
    "DENSE_MAX_AGENTS",
    "SPARSE_EIG_TOL",
    "LaplacianEigen",
    "lambda_min",
    "submatrix_lambda_min",
    "sym_laplacian",
]

# Largest N for which L^S is dense and lambda_min uses LAPACK (scipy.linalg.eigh, one
# eigenvalue); above it, ARPACK on a sparse L^S. Measured on this project's 2-core machine
# (ms per eigenvalue, warm ARPACK in brackets): single-threaded BLAS, dense 0.3 / 0.9 / 8 /
# 70 at N = 100 / 200 / 500 / 1000 (ARPACK 1.1 / 1.6 / 2.3 / 6); with the default two BLAS
# threads and one core busy elsewhere, dense took 8-40 ms already from N = 64 (threads
# waiting for a scheduler tick) while ARPACK stayed at 1-2 ms. Below N ~ 60 LAPACK does not
# thread and is fastest, so the cut is there: ARPACK is never far from the best and never
# pathological.
DENSE_MAX_AGENTS = 60

# ARPACK tolerance. eigsh stops when the residual bound of the Ritz value is <= tol times
# the Ritz value; we shift the matrix by twice a Gershgorin bound of its norm so the Ritz
# value is in [sigma, 3 sigma], which makes the error <= 3e-10 ||M|| in absolute terms, the
# same order as the 1e-10 relative accuracy the searches (searches.py) ask for, and 1e-6 of
# the 1e-4 agreement with the SDP the tests ask for. eigsh (Lanczos) rather than lobpcg: on
# these matrices it was 2-10x faster warm-started, and its stopping rule is a residual bound.
SPARSE_EIG_TOL = 1e-10


def sym_laplacian(graph_or_L, *, sparse: bool | None = None):
    """``L^S = (L + L^T) / 2`` of a digraph's Laplacian (Section 2.1, used in (A1)).

    Args:
        graph_or_L: a :class:`~armsync.graph.Digraph` (built from its edge list, no dense
            N x N for large N), or a Laplacian as a dense array or scipy sparse matrix.
        sparse: ``None`` picks dense for ``N <= DENSE_MAX_AGENTS`` (Digraph input) or keeps
            the input's kind; True/False force it.

    Returns:
        ``(N, N)`` symmetric ``np.ndarray`` or ``scipy.sparse.csr_array``; diagonal
        ``l_ii`` = in-degree, off-diagonal ``-(a_ij + a_ji) / 2``.
    """
    if isinstance(graph_or_L, Digraph):
        g = graph_or_L
        n = g.n_agents
        use_sparse = n > DENSE_MAX_AGENTS if sparse is None else bool(sparse)
        half = -0.5 * g.weights
        diag = np.arange(n)
        rows = np.concatenate([g.receivers, g.senders, diag])
        cols = np.concatenate([g.senders, g.receivers, diag])
        data = np.concatenate([half, half, g.in_degree()])
        if use_sparse:
            return scipy.sparse.csr_array(
                scipy.sparse.coo_array((data, (rows, cols)), shape=(n, n))
            )  # duplicates (edges both ways, the diagonal) are summed
        LS = np.zeros((n, n))
        np.add.at(LS, (rows, cols), data)
        return LS
    if scipy.sparse.issparse(graph_or_L):
        L = scipy.sparse.csr_array(graph_or_L, dtype=float)
        if L.ndim != 2 or L.shape[0] != L.shape[1]:
            raise DesignError(f"laplacian has shape {L.shape}: expected a square (N, N) matrix")
        LS = scipy.sparse.csr_array(0.5 * (L + L.T))
        return LS.toarray() if sparse is False else LS
    L = np.asarray(graph_or_L, dtype=float)
    if L.ndim != 2 or L.shape[0] != L.shape[1] or L.shape[0] < 1:
        raise DesignError(f"laplacian has shape {L.shape}: expected a square (N, N) matrix")
    if not np.all(np.isfinite(L)):
        raise DesignError("laplacian has non-finite entries: expected finite numbers")
    LS = 0.5 * (L + L.T)
    return scipy.sparse.csr_array(LS) if sparse else LS


class LaplacianEigen:
    """lambda_min(c L^S + diag(k)) and its eigenvector for one L^S, warm-started (sparse).

    Calling it with ``(c, k)`` returns ``(lambda_min, unit eigenvector)``; ``count`` is the
    number of eigenvalue computations made so far, ``kind`` "dense" or "sparse".
    """

    def __init__(self, LS):
        self.sparse = scipy.sparse.issparse(LS)
        if self.sparse:
            LS = scipy.sparse.csr_array(LS, dtype=float)
            self.diag = LS.diagonal()
            self.radius = np.asarray(abs(LS).sum(axis=1)).ravel() - np.abs(self.diag)
        else:
            LS = np.asarray(LS, dtype=float)
            self.diag = np.diag(LS).copy()
            self.radius = np.abs(LS).sum(axis=1) - np.abs(self.diag)
        self.LS = LS
        self.n = LS.shape[0]
        self.count = 0
        self._v = None
        self._rng = np.random.default_rng(0)

    @property
    def kind(self) -> str:
        return "sparse" if self.sparse else "dense"

    def __call__(self, c: float, k: np.ndarray, v0=None) -> tuple[float, np.ndarray]:
        self.count += 1
        n = self.n
        if not self.sparse or n < 3:
            LS = self.LS.toarray() if self.sparse else self.LS
            M = c * LS
            M[np.diag_indices(n)] += k
            w, V = scipy.linalg.eigh(M, subset_by_index=[0, 0], driver="evr", check_finite=False)
            return float(w[0]), V[:, 0]
        # Shift so the Ritz value is >= sigma > 0: ARPACK's test is relative to |Ritz value|.
        sigma = 2.0 * float(np.max(np.abs(c * self.diag + k) + abs(c) * self.radius)) + 1e-300
        M = c * self.LS + scipy.sparse.diags_array(k + sigma, format="csr")
        start = v0 if v0 is not None else self._v
        if start is not None:
            # A little noise so a warm start is never blind to the wanted eigenvector.
            noise = self._rng.standard_normal(n)
            start = start / np.linalg.norm(start) + 1e-3 * noise / np.linalg.norm(noise)
        ncv = min(n - 1, 24)
        try:
            w, V = scipy.sparse.linalg.eigsh(M, k=1, which="SA", tol=SPARSE_EIG_TOL, v0=start,
                                             ncv=ncv, maxiter=50 * n)
        except scipy.sparse.linalg.ArpackNoConvergence:
            w, V = scipy.sparse.linalg.eigsh(M, k=1, which="SA", tol=SPARSE_EIG_TOL,
                                             ncv=min(n - 1, 96), maxiter=200 * n)
        v = V[:, 0] / np.linalg.norm(V[:, 0])
        self._v = v
        return float(w[0]) - sigma, v


def lambda_min(LS, c: float, k, *, return_vector: bool = False, v0=None):
    """``lambda_min(c L^S + K)``, the left side of (A1) (without the ``-eps/2``).

    Args:
        LS: ``(N, N)`` symmetric matrix from :func:`sym_laplacian`. Dense: LAPACK
            ``scipy.linalg.eigh`` for the smallest eigenvalue only (exact to rounding).
            scipy sparse: ARPACK ``eigsh(which="SA")`` on the matrix shifted to positive
            definite, absolute accuracy ~``3 SPARSE_EIG_TOL ||M||`` (see the constant).
        c: coupling strength. k: scalar (``K = k I``) or ``(N,)`` diagonal of ``K``.
        return_vector: also return the unit eigenvector ``v``; ``v_i^2`` is the
            supergradient of ``lambda_min`` with respect to ``k_i``, ``v^T L^S v`` with
            respect to ``c``.
        v0: starting vector for the sparse solver (e.g. the vector of a nearby matrix).
    """
    n = LS.shape[0]
    if LS.ndim != 2 or LS.shape != (n, n):
        raise DesignError(f"LS has shape {LS.shape}: expected a square (N, N) matrix")
    c = check_real(c, "c")
    k = np.asarray(k, dtype=float)
    if k.ndim == 0:
        k = np.full(n, float(k))
    if k.shape != (n,):
        raise DesignError(f"k has shape {k.shape}: expected a scalar or ({n},)")
    if not np.all(np.isfinite(k)):
        raise DesignError("k has non-finite entries: expected finite gains")
    lam, v = LaplacianEigen(LS)(c, k, v0=v0)
    return (lam, v) if return_vector else lam


def submatrix_lambda_min(LS, idx: np.ndarray) -> tuple[float, np.ndarray]:
    """``lambda_min`` of the principal submatrix ``L^S[idx, idx]`` and its eigenvector.

    With ``idx`` the unpinned agents U this is ``lambda_min(L^S_UU)``, the interlacing bound
    ``lambda_min(c L^S + K) <= c lambda_min(L^S_UU)``. A sparse submatrix of at most
    DENSE_MAX_AGENTS rows is made dense (LAPACK), like :func:`sym_laplacian` does.
    """
    sub = LS[idx][:, idx] if scipy.sparse.issparse(LS) else LS[np.ix_(idx, idx)]
    if scipy.sparse.issparse(sub) and idx.size <= DENSE_MAX_AGENTS:
        sub = sub.toarray()
    return LaplacianEigen(sub)(1.0, np.zeros(idx.size))
