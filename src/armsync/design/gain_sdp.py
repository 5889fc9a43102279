"""``method="sdp"`` of :func:`armsync.design.gains.synthesize_gains`: the LMI by cvxpy.

(A1) ``lambda_min(c L^S + K) >= target`` is the linear matrix inequality
``c L^S + K - target I >= 0`` in ``(c, k)``; the smallest c, sum(k) or ``w_c c + w_k sum(k)``
is an SDP, solved by CLARABEL (interior point) or SCS (first order), stage-wise for the
lexicographic objectives, in units of target (lambda_min is positively homogeneous). The
answer is verified afterwards by an independent eigenvalue computation
(:func:`armsync.design.gains.synthesize_gains`).
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import scipy.sparse

from armsync.design.gain_problem import (
    SECOND_STAGE_ATOL,
    SECOND_STAGE_RTOL,
    GainProblem,
)

__all__ = ["CLARABEL_OPTIONS", "SCS_OPTIONS", "solve_sdp"]

# CLARABEL tolerances tightened from its 1e-8 defaults: the second stage of a lexicographic
# objective is sensitive to the first stage's optimum (dk/dc can reach 1e3-1e4 when c is at
# its bound), and 1e-10 costs one or two interior-point iterations.
CLARABEL_OPTIONS = dict(tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)

# SCS accuracy: eps_abs = eps_rel = 1e-6. On the N = 50 benchmark problem 1e-7 took
# 12-34 s (up to 73k iterations), 1e-6 5-7 s, 1e-5 once hit max_iters with an answer 57 %
# off; at 1e-6 the first stage's optimum is within ~1e-5 of CLARABEL's.
SCS_OPTIONS = dict(eps_abs=1e-6, eps_rel=1e-6, max_iters=100_000)


def solve_sdp(prob: GainProblem):
    """Stage-wise cvxpy solve in units of target (lambda_min is homogeneous); (c, k, ...)."""
    import cvxpy  # the design layer's only cvxpy use; imported when needed

    n, P = prob.n, prob.pinned
    s = prob.target if prob.target > 0 else 1.0
    idx = np.flatnonzero(P)
    n_pinned = idx.size
    LS = prob.LS
    if prob.c_free:
        c_var = cvxpy.Variable(nonneg=True, name="c")
        c_expr = c_var
    else:
        c_var, c_expr = None, prob.c_fixed / s
    if prob.k_free:
        if prob.uniform_k:
            k_var = cvxpy.Variable(nonneg=True, name="k")
            k_diag = k_var * P.astype(float)
            sum_k = n_pinned * k_var
        else:
            k_var = cvxpy.Variable(n_pinned, nonneg=True, name="k")
            S = scipy.sparse.csr_array((np.ones(n_pinned), (idx, np.arange(n_pinned))),
                                       shape=(n, n_pinned))
            k_diag = S @ k_var
            sum_k = cvxpy.sum(k_var)
    else:
        k_var, k_diag, sum_k = None, prob.k_fixed / s, float(prob.k_fixed.sum()) / s
    M = c_expr * LS + cvxpy.diag(k_diag)
    cons = [M - (prob.target / s) * scipy.sparse.eye_array(n) >> 0] if scipy.sparse.issparse(LS) \
        else [M - (prob.target / s) * np.eye(n) >> 0]
    if c_var is not None and prob.c_max is not None:
        cons.append(c_var <= prob.c_max / s)
    if k_var is not None and prob.k_max is not None:
        cons.append(k_var <= prob.k_max / s)
    delta = SECOND_STAGE_RTOL[prob.solver]
    opts = {**(SCS_OPTIONS if prob.solver == "SCS" else CLARABEL_OPTIONS), **prob.solver_options}
    stages, notes = [], []

    def solve(what, expr, extra):
        problem = cvxpy.Problem(cvxpy.Minimize(expr), cons + extra)
        t0 = time.perf_counter()
        # CLARABEL: the tightened tolerances first, its defaults if it fails with them (it
        # can stall short of 1e-10 on degenerate second stages). SCS: one attempt.
        attempts = [opts]
        if prob.solver == "CLARABEL" and opts != prob.solver_options:
            attempts.append(prob.solver_options)
        for attempt in attempts:
            try:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    problem.solve(solver=prob.solver, **attempt)
                status = problem.status
                notes.extend(f"stage {len(stages) + 1} ({prob.solver}): {w.message}"
                             for w in caught)
            except cvxpy.error.SolverError as err:
                status = f"solver error: {err}"
            if status in ("optimal", "optimal_inaccurate"):
                break
            if attempt is not attempts[-1]:
                notes.append(f"stage {len(stages) + 1} ({prob.solver}): {status} with "
                             f"{attempt}; retried with the solver's default tolerances")
        wall = time.perf_counter() - t0
        stats = problem.solver_stats if status in ("optimal", "optimal_inaccurate") else None
        solve_s = getattr(stats, "solve_time", None) if stats else None
        stages.append(dict(stage=len(stages) + 1, minimise=what, status=status,
                           value=None if problem.value is None else float(problem.value) * s,
                           solve_s=solve_s, wall_s=wall,
                           iterations=getattr(stats, "num_iters", None) if stats else None))
        return status in ("optimal", "optimal_inaccurate")

    def values():
        c = float(c_var.value) * s if c_var is not None else prob.c_fixed
        if k_var is None:
            k = prob.k_fixed.copy()
        else:
            kv = np.maximum(np.atleast_1d(np.asarray(k_var.value, dtype=float)) * s, 0.0)
            k = np.zeros(n)
            k[idx] = kv if kv.size == n_pinned else kv[0]
        return max(c, 0.0), k

    obj = prob.objective
    if prob.target == 0 and prob.c_free and prob.k_free:
        stages.append(dict(stage=1, minimise="-", status="optimal", value=0.0, solve_s=0.0,
                           wall_s=0.0, iterations=0))
        return 0.0, np.zeros(n), stages, "ok", ["target 0: c = 0, k = 0 (no solve)"]
    if obj == "mix":
        ok = solve("mix", prob.weights[0] * c_expr + prob.weights[1] * sum_k, [])
    else:
        first, second = (c_var, sum_k) if obj == "c" else (sum_k, c_var)
        first_free = (c_var is not None) if obj == "c" else (k_var is not None)
        second_free = (k_var is not None) if obj == "c" else (c_var is not None)
        extra = []
        ok = True
        if first_free:
            ok = solve(obj, first, [])
            if ok and second_free:
                bound = max(float(stages[-1]["value"]) / s, 0.0) * (1 + delta) + SECOND_STAGE_ATOL
                extra = [first <= bound]
        if ok and second_free:
            kept = values() if first_free else None
            ok2 = solve("k" if obj == "c" else "c", second, extra)
            if not ok2 and kept is not None:
                notes.append(f"second stage: {stages[-1]['status']}; the first stage's "
                             f"solution is returned")
                return kept[0], kept[1], stages, "ok", notes
            ok = ok2
    if not ok:
        return None, None, stages, "failed", [f"{prob.solver}: {stages[-1]['status']}"]
    if any(stage["status"] == "optimal_inaccurate" for stage in stages):
        notes.append(f"{prob.solver} stopped short of its tolerances (optimal_inaccurate): "
                     f"the verified gains meet (A1) but may not be the smallest")
    c, k = values()
    return c, k, stages, "ok", notes
