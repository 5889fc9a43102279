"""The solver's state: one flat vector per run, joint-major.

    [q_1 of every agent, ..., q_n, dq_1, ..., dq_n, E, w]

with E_i = int |u_i|^2 dt the running control effort (integrated with the state so that the
effort metric is exact across switches) and w the control law's own state
(:attr:`armsync.control.base.AbstractLaw.state_size` numbers; none for the paper's law). Each joint of all agents is one contiguous slice,
which the right-hand side reads as a row without any gather or transpose.
"""

from __future__ import annotations

import jax.numpy as jnp


def flatten(y, law_state=None) -> jnp.ndarray:
    """(q, dq, effort), q and dq of shape (..., N, n), and the law's state (..., S) ->
    one vector per leading index."""
    q, dq, effort = y
    lead = q.shape[:-2]
    parts = [jnp.swapaxes(q, -1, -2).reshape(*lead, -1),
             jnp.swapaxes(dq, -1, -2).reshape(*lead, -1), effort]
    if law_state is not None:
        parts.append(law_state)
    return jnp.concatenate(parts, axis=-1)


def unflatten(v: jnp.ndarray, n_agents: int, n_dof: int):
    """The inverse of :func:`flatten`, along the last axis (leading axes kept)."""
    m = n_agents * n_dof
    lead = v.shape[:-1]
    return (jnp.swapaxes(v[..., :m].reshape(*lead, n_dof, n_agents), -1, -2),
            jnp.swapaxes(v[..., m:2 * m].reshape(*lead, n_dof, n_agents), -1, -2),
            v[..., 2 * m:2 * m + n_agents])


def law_state_of(v: jnp.ndarray, n_agents: int, n_dof: int) -> jnp.ndarray:
    """The control law's own state: the entries after the effort."""
    return v[..., (2 * n_dof + 1) * n_agents:]


def state_rows(v: jnp.ndarray, n_agents: int, n_dof: int):
    """(q rows, dq rows, effort) of the flat state: slices, no copies."""
    def row(k):
        return v[..., k * n_agents:(k + 1) * n_agents]
    return ([row(a) for a in range(n_dof)], [row(n_dof + a) for a in range(n_dof)],
            row(2 * n_dof))


def joint_matrix(rows) -> jnp.ndarray:
    """n rows of shape (N,) -> (N, n)."""
    return jnp.stack(rows, axis=-1)
