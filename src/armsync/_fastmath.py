"""Arithmetic of the hot path: closed-form small solves and determinants, sin/cos, and
computing a value once.

The per-agent systems are 2x2 or 3x3 (M_i, J_i, J_i J_i^T). Batched LAPACK calls
(``jnp.linalg.solve``/``det``) cost more in dispatch than in arithmetic at these sizes on the
CPU, so for n <= 3 the solve is Cramer's rule / the adjugate, which for such matrices is as
accurate as pivoted LU up to the conditioning of the matrix; larger n fall back to LAPACK.
"""

from __future__ import annotations

import jax.numpy as jnp


def det_small(a: jnp.ndarray) -> jnp.ndarray:
    """det of (..., n, n); closed form for n <= 3."""
    if a.shape[-1] > 3:
        return jnp.linalg.det(a)
    return det_rows(matrix_rows(a))


def solve_small(a: jnp.ndarray, b: jnp.ndarray) -> jnp.ndarray:
    """x with a x = b for a (..., n, n) and b (..., n); closed form for n <= 3."""
    n = a.shape[-1]
    if n > 3:
        return jnp.linalg.solve(a, b[..., None])[..., 0]
    return jnp.stack(solve_rows(matrix_rows(a), [b[..., i] for i in range(n)]), axis=-1)


# --- the same on rows --------------------------------------------------------------------
# The hot path keeps each entry of the per-agent vectors and matrices as its own array over
# agents ("rows": a vector is a list of arrays, a matrix a list of lists), so that every
# kernel XLA makes runs over contiguous agent-long arrays instead of interleaved (N, n, n)
# blocks (benchmarks/README.md, B3).

def matrix_rows(a: jnp.ndarray) -> list[list[jnp.ndarray]]:
    """(..., m, n) -> m lists of n arrays of shape (...)."""
    return [[a[..., i, j] for j in range(a.shape[-1])] for i in range(a.shape[-2])]


def stack_matrix(a: list[list[jnp.ndarray]]) -> jnp.ndarray:
    """The inverse of :func:`matrix_rows`."""
    return jnp.stack([jnp.stack(row, axis=-1) for row in a], axis=-2)


def dot_rows(a: list[jnp.ndarray], b: list[jnp.ndarray]) -> jnp.ndarray:
    """sum_k a[k] b[k] of two vectors given as rows."""
    out = a[0] * b[0]
    for ai, bi in zip(a[1:], b[1:], strict=True):
        out = out + ai * bi
    return out


def matvec_rows(a: list[list[jnp.ndarray]], x: list[jnp.ndarray]) -> list[jnp.ndarray]:
    """a x on rows."""
    return [dot_rows(row, x) for row in a]


def transpose_times_rows(a: list[list[jnp.ndarray]], w: list[jnp.ndarray]) -> list[jnp.ndarray]:
    """a^T w on rows."""
    return [dot_rows([row[j] for row in a], w) for j in range(len(a[0]))]


def gram_rows(a: list[list[jnp.ndarray]]) -> list[list[jnp.ndarray]]:
    """a a^T on rows."""
    return [[dot_rows(ai, aj) for aj in a] for ai in a]


def det_rows(a: list[list[jnp.ndarray]]) -> jnp.ndarray:
    """det of an n x n matrix given as rows; closed form for n <= 3."""
    n = len(a)
    if n == 1:
        return a[0][0]
    if n == 2:
        return a[0][0] * a[1][1] - a[0][1] * a[1][0]
    if n == 3:
        cof = _cofactor_row0(a)
        return a[0][0] * cof[0] + a[0][1] * cof[1] + a[0][2] * cof[2]
    return jnp.linalg.det(stack_matrix(a))


def solve_rows(a: list[list[jnp.ndarray]], b: list[jnp.ndarray]) -> list[jnp.ndarray]:
    """x with a x = b, a as rows and b as a list; closed form for n <= 3 (Cramer's rule,
    the adjugate), LAPACK beyond."""
    n = len(a)
    if n == 1:
        return [b[0] / a[0][0]]
    if n == 2:
        det = det_rows(a)
        return [(a[1][1] * b[0] - a[0][1] * b[1]) / det,
                (a[0][0] * b[1] - a[1][0] * b[0]) / det]
    if n == 3:
        adj = _adjugate3(a)
        det = a[0][0] * adj[0][0] + a[0][1] * adj[1][0] + a[0][2] * adj[2][0]
        return [(adj[i][0] * b[0] + adj[i][1] * b[1] + adj[i][2] * b[2]) / det
                for i in range(3)]
    x = jnp.linalg.solve(stack_matrix(a), jnp.stack(b, axis=-1)[..., None])[..., 0]
    return [x[..., i] for i in range(n)]


def solve_spd_rows(a: list[list[jnp.ndarray]], b: list[jnp.ndarray]) -> list[jnp.ndarray]:
    """x with a x = b for a symmetric positive definite a (a mass matrix, J J^T), as rows:
    :func:`solve_rows`'s closed forms for n <= 3, an unrolled Cholesky factorisation and two
    triangular solves beyond (elementwise over the rows' shape, so it fuses with the rest of
    the closed loop instead of calling LAPACK per agent)."""
    n = len(a)
    if n <= 3:
        return solve_rows(a, b)
    low = [[None] * n for _ in range(n)]
    for j in range(n):
        diag = a[j][j] - sum(low[j][k] ** 2 for k in range(j))
        low[j][j] = jnp.sqrt(diag)
        inv = 1.0 / low[j][j]
        for i in range(j + 1, n):
            low[i][j] = (a[i][j] - sum(low[i][k] * low[j][k] for k in range(j))) * inv
    y = [None] * n
    for i in range(n):
        y[i] = (b[i] - sum(low[i][k] * y[k] for k in range(i))) / low[i][i]
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum(low[k][i] * x[k] for k in range(i + 1, n))) / low[i][i]
    return x


def _cofactor_row0(a):
    return [a[1][1] * a[2][2] - a[1][2] * a[2][1],
            a[1][2] * a[2][0] - a[1][0] * a[2][2],
            a[1][0] * a[2][1] - a[1][1] * a[2][0]]


def _adjugate3(a):
    """adj(a) = cofactor matrix transposed, so a adj(a) = det(a) I."""
    def c(i, j):
        r = [k for k in range(3) if k != i]
        s = [k for k in range(3) if k != j]
        minor = a[r[0]][s[0]] * a[r[1]][s[1]] - a[r[0]][s[1]] * a[r[1]][s[0]]
        return minor if (i + j) % 2 == 0 else -minor
    return [[c(j, i) for j in range(3)] for i in range(3)]


# --- computing a value once ---------------------------------------------------------------
def unit_like(t) -> jnp.ndarray:
    """1.0 for every real ``t`` (NaN for a NaN ``t``): a one that XLA cannot fold away."""
    return jnp.where(jnp.isnan(t), jnp.nan, 1.0)


def materialize(x: jnp.ndarray, unit: jnp.ndarray) -> jnp.ndarray:
    """``x``, computed in one kernel and stored, instead of recomputed by every kernel that
    reads it.

    XLA:CPU fuses cheap elementwise producers into each of their consumers, duplicating
    them: sin/cos and the sliding variable s were recomputed in up to five kernels of the
    right-hand side, s once per edge in the coupling's gather. Its fusion heuristics never
    duplicate a floating-point division, so ``x / unit``, with a ``unit`` from
    :func:`unit_like` that the compiler cannot fold, is computed once. Dividing by exactly
    1.0 is exact in IEEE arithmetic. (``optimization_barrier`` does not do this: the CPU
    pipeline removes it before fusion.)
    """
    return x / unit


# --- sin and cos together, for the hot path ------------------------------------------------
# XLA's CPU sin/cos of float64 are scalar library calls (about 6 ns each here) and were most
# of the right-hand side at large N. This is fdlibm's algorithm in plain arithmetic, which XLA
# vectorises: Cody-Waite reduction by pi/2 in three parts, then the __kernel_sin/__kernel_cos
# minimax polynomials on [-pi/4, pi/4]. Absolute error <= 2.3e-16 for |x| <= 1e5 (tests);
# beyond, the reduction loses about log10(|x|/1e5) digits (1.3e-15 at 1e6) -- a joint angle
# of 1e5 rad is a runaway run, which the speed watch stops long before.
_PIO2 = (1.57079632673412561417e+00, 6.07710050650619224932e-11, 2.02226624879595063154e-21)
_SIN = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
        2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_COS = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
        -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)
_TWO_OVER_PI = 0.63661977236758134308


def sincos(x):
    """(sin x, cos x) of float64 ``x`` to 2.3e-16 absolute for |x| <= 1e5."""
    n = jnp.round(x * _TWO_OVER_PI)
    r = ((x - n * _PIO2[0]) - n * _PIO2[1]) - n * _PIO2[2]
    z = r * r
    s1, s2, s3, s4, s5, s6 = _SIN
    c1, c2, c3, c4, c5, c6 = _COS
    s = r + r * z * (s1 + z * (s2 + z * (s3 + z * (s4 + z * (s5 + z * s6)))))
    c = 1.0 - 0.5 * z + z * z * (c1 + z * (c2 + z * (c3 + z * (c4 + z * (c5 + z * c6)))))
    quadrant = n.astype(jnp.int32) & 3
    sin = jnp.where(quadrant == 0, s, jnp.where(quadrant == 1, c,
                                                 jnp.where(quadrant == 2, -s, -c)))
    cos = jnp.where(quadrant == 0, c, jnp.where(quadrant == 1, -s,
                                                 jnp.where(quadrant == 2, -c, s)))
    return sin, cos
