"""Closed-form solves and determinants of the small matrices of the hot path.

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
        return jnp.sum(a[..., 0, :] * _cofactor_row0(a), axis=-1)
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
        det = jnp.sum(a[..., 0, :] * adj[..., :, 0], axis=-1)
        return jnp.einsum("...ij,...j->...i", adj, b) / det[..., None]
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
