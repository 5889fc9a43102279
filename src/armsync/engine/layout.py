"""The solver's state: one flat vector per run, joint-major.

    [q_1 of every agent, ..., q_n, dq_1, ..., dq_n, E]

with E_i = int |u_i|^2 dt the running control effort (integrated with the state so that the
effort metric is exact across switches). Each joint of all agents is one contiguous slice,
which the right-hand side reads as a row without any gather or transpose.
"""

from __future__ import annotations

import jax.numpy as jnp


def flatten(y) -> jnp.ndarray:
    """(q, dq, effort), q and dq of shape (..., N, n) -> one vector per leading index."""
    q, dq, effort = y
    lead = q.shape[:-2]
    return jnp.concatenate([jnp.swapaxes(q, -1, -2).reshape(*lead, -1),
                            jnp.swapaxes(dq, -1, -2).reshape(*lead, -1), effort], axis=-1)


def unflatten(v: jnp.ndarray, n_agents: int, n_dof: int):
    """The inverse of :func:`flatten`, along the last axis (leading axes kept)."""
    m = n_agents * n_dof
    lead = v.shape[:-1]
    return (jnp.swapaxes(v[..., :m].reshape(*lead, n_dof, n_agents), -1, -2),
            jnp.swapaxes(v[..., m:2 * m].reshape(*lead, n_dof, n_agents), -1, -2),
            v[..., 2 * m:])


def state_rows(v: jnp.ndarray, n_agents: int, n_dof: int):
    """(q rows, dq rows, effort) of the flat state: slices, no copies."""
    def row(k):
        return v[..., k * n_agents:(k + 1) * n_agents]
    return ([row(a) for a in range(n_dof)], [row(n_dof + a) for a in range(n_dof)],
            row(2 * n_dof))


def joint_matrix(rows) -> jnp.ndarray:
    """n rows of shape (N,) -> (N, n)."""
    return jnp.stack(rows, axis=-1)
