"""Arithmetic of the hot path: closed-form small solves and determinants, sin/cos, short sums.

The per-agent systems are 2x2 or 3x3 (M_i, J_i, J_i J_i^T). Batched LAPACK calls
(``jnp.linalg.solve``/``det``) cost more in dispatch than in arithmetic at these sizes on the
CPU, so for n <= 3 the solve is Cramer's rule / the adjugate, which for such matrices is as
accurate as pivoted LU up to the conditioning of the matrix; larger n fall back to LAPACK.
"""

from __future__ import annotations

import jax.numpy as jnp


def det_small(a: jnp.ndarray) -> jnp.ndarray:
    """det of (..., n, n); closed form for n <= 3."""
    n = a.shape[-1]
    if n == 1:
        return a[..., 0, 0]
    if n == 2:
        return a[..., 0, 0] * a[..., 1, 1] - a[..., 0, 1] * a[..., 1, 0]
    if n == 3:
        return small_sum(a[..., 0, :] * _cofactor_row0(a), axis=-1)
    return jnp.linalg.det(a)


def solve_small(a: jnp.ndarray, b: jnp.ndarray) -> jnp.ndarray:
    """x with a x = b for a (..., n, n) and b (..., n); closed form for n <= 3."""
    n = a.shape[-1]
    if n == 1:
        return b / a[..., 0, :]
    if n == 2:
        det = det_small(a)
        x0 = a[..., 1, 1] * b[..., 0] - a[..., 0, 1] * b[..., 1]
        x1 = a[..., 0, 0] * b[..., 1] - a[..., 1, 0] * b[..., 0]
        return jnp.stack([x0, x1], axis=-1) / det[..., None]
    if n == 3:
        adj = _adjugate3(a)
        det = small_sum(a[..., 0, :] * adj[..., :, 0], axis=-1)
        return small_sum(adj * b[..., None, :], axis=-1) / det[..., None]
    return jnp.linalg.solve(a, b[..., None])[..., 0]


def _cofactor_row0(a):
    return jnp.stack([
        a[..., 1, 1] * a[..., 2, 2] - a[..., 1, 2] * a[..., 2, 1],
        a[..., 1, 2] * a[..., 2, 0] - a[..., 1, 0] * a[..., 2, 2],
        a[..., 1, 0] * a[..., 2, 1] - a[..., 1, 1] * a[..., 2, 0],
    ], axis=-1)


def _adjugate3(a):
    """adj(a) = cofactor matrix transposed, so a adj(a) = det(a) I."""
    def c(i, j):
        r = [k for k in range(3) if k != i]
        s = [k for k in range(3) if k != j]
        minor = a[..., r[0], s[0]] * a[..., r[1], s[1]] - a[..., r[0], s[1]] * a[..., r[1], s[0]]
        return minor if (i + j) % 2 == 0 else -minor
    return jnp.stack([jnp.stack([c(j, i) for j in range(3)], axis=-1) for i in range(3)],
                     axis=-2)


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


def small_sum(x: jnp.ndarray, axis: int) -> jnp.ndarray:
    """Sum over a short static axis as explicit adds of slices: XLA fuses those with the
    elementwise code around them, where a reduce becomes a kernel (and a library call) of
    its own."""
    axis = axis % x.ndim
    parts = [jnp.take(x, i, axis=axis) for i in range(x.shape[axis])]
    out = parts[0]
    for p in parts[1:]:
        out = out + p
    return out
