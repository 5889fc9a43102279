"""Would an implicit method take fewer steps on B3's networks? scipy's Radau and BDF (with
the sparsity pattern of the Jacobian, so its finite differences are cheap) against DOP853,
on the N = 100 network of B3 (designed c, damped inverse, law (28)), 10 s.

    python benchmarks/b3_implicit_steps.py            # about 2 minutes here

If the runs were bound by stability (k / lambda_min(M) ~ 2,400 1/s), an A-stable method
would take far fewer steps than an explicit one at the same accuracy. Steps are counted as
the points of the dense solution; errors are max ||x_i - x_d|| differences against DOP853
at rtol 1e-12 on the saved 0.1 s grid.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).resolve().parent))

import baseline as bl  # noqa: E402
from b3_scale import designed_c  # noqa: E402


def jacobian_sparsity(problem: bl.BaselineProblem) -> sp.csr_array:
    """Pattern of d(dy)/dy for y = (q (2N), dq (2N), effort (N)): agent i's rows depend on
    its own and its in-neighbours' q and dq (through s_j), never on the efforts."""
    n = problem.n_agents
    a = ((problem.adjacency != 0).astype(int) + sp.eye_array(n, dtype=int)).tocsr()
    pair = sp.kron(a, np.ones((2, 2), int))
    row = sp.kron(a, np.ones((1, 2), int))
    zero = sp.csr_array((2 * n, n), dtype=int)
    return sp.block_array([[pair, pair, zero], [pair, pair, zero],
                           [row, row, sp.csr_array((n, n), dtype=int)]]).tocsr()


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=100)
    p.add_argument("--horizon", type=float, default=10.0)
    args = p.parse_args()
    prob = bl.random_problem(args.n, seed=0, c=designed_c(args.n))
    t_eval = np.round(np.arange(0.0, args.horizon + 1e-9, 0.1), 12)
    x_ref = prob.positions(bl.reference_solution(prob, t_eval)[1])
    sparsity = jacobian_sparsity(prob)
    print(f"N = {args.n}, {args.horizon:g} s; atol = rtol / 100")
    print("| method | rtol | steps | RHS calls | Jacobians | LU | wall [s] | error [m] |")
    print("|---|---|---|---|---|---|---|---|")
    for method, rtol in (("DOP853", 1e-7), ("DOP853", 1e-9), ("Radau", 1e-6), ("Radau", 1e-8),
                         ("BDF", 1e-6), ("BDF", 1e-8)):
        kw = {} if method == "DOP853" else dict(jac_sparsity=sparsity)
        start = time.perf_counter()
        # The effort columns of the Jacobian are zero (nothing depends on E_i), so scipy's
        # finite-difference step factor for them grows until it overflows: harmless noise.
        with np.errstate(over="ignore", invalid="ignore"):
            sol = solve_ivp(lambda t, y: prob.rhs(t, y, True), (0.0, args.horizon),
                            prob.y0(), method=method, rtol=rtol, atol=rtol * 1e-2,
                            dense_output=True, **kw)
        wall = time.perf_counter() - start
        q = np.stack([sol.sol(t)[: 2 * args.n].reshape(args.n, 2) for t in t_eval])
        err = np.max(np.linalg.norm(prob.positions(q) - x_ref, axis=-1))
        print(f"| {method} | {rtol:g} | {sol.t.size - 1} | {sol.nfev} | {sol.njev} | "
              f"{sol.nlu} | {wall:.1f} | {err:.1e} |", flush=True)


if __name__ == "__main__":
    main()
