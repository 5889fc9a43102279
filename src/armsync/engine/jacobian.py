"""The closed loop's Jacobian df/dv for the stiff path, from the network's structure.

For a law with :attr:`armsync.control.base.AbstractLaw.EDGE_COUPLED` and no state of its
own (law (9)/(28)), agent i reads another agent j only through s_j on an edge j -> i, and
only through z_i = sum_j a_ij s_j (eq. (8)): its field is f_i(v_i, z_i), affine in z_i.
With v_i agent i's entries of the flat state (its q, dq and effort), the Jacobian is

    df_i/dv_i = B_i      the block with the heard s_j held at their values,
    df_i/dv_j = sum over the edges e = (j -> i) of a_ij G_i S_j,   j != i,

    G_i = df_i/dz_i  ((2n + 1) x n),    S_j = ds_j/dv_j  (n x 2n).

With the heard values held the field is block diagonal over agents, so perturbing joint
coordinate k of every agent at once gives column k of every B_i (and of every S_j) in one
Jacobian-vector product: 2n products for B and S. Perturbing what every edge delivers of
joint l by 1 / d_i (d_i the receiver's in-degree) moves every z_i by 1 in joint l: n
products for G (cheaper ones: their tangents start at the coupling sum). One more product
in t gives df/dt (the held part, plus sum_e a_ij G_i ds_j/dt), and the first pass's primal
is f itself. So 3n + 1 forward-mode products in two batched passes, for any N and any
graph, give (f, df/dt, df/dv), where the column by column Jacobian takes (2n + 1) N products
and f and df/dt one more: 22 against 91 for six 7-joint Pandas. The
effort's columns are zero (nothing reads E). The neighbours' s_j are held by
:attr:`armsync.control.base.LawInputs.held`.

Everything else (a law with a state, one that reads neighbours otherwise) gets the column
by column Jacobian (:func:`dense_linearisation`). The two agree to rounding
(tests/test_stiff_path.py).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from armsync.engine.closed_loop import flat_field, flat_field_and_s


def dense_linearisation(t, v, segment):
    """(f, df/dt, df/dv) at (t, v): one forward-mode product in t, one per state entry."""
    def field(tt, y):
        return flat_field(tt, y, segment)

    f0, f_t = jax.jvp(lambda tt: field(tt, v), (t,), (jnp.ones_like(t),))
    return f0, f_t, jax.jacfwd(lambda y: field(t, y))(v)


def is_structured(segment) -> bool:
    """True when :func:`closed_loop_linearisation` uses the edge structure for ``segment``
    (static: the law's class and the state's layout decide)."""
    problem = segment.problem
    law = problem.control
    return bool(type(law).EDGE_COUPLED) and law.state_size(problem.network) == 0


def closed_loop_linearisation(terms, t, v, segment):
    """(f, df/dt, df/dv) of the closed loop at (t, v): from the structure (module
    docstring) where the law allows it, else column by column. ``terms`` (diffrax's) is
    unused: the field is the engine's own, :func:`armsync.engine.closed_loop.flat_field`."""
    del terms
    if not is_structured(segment):
        return dense_linearisation(t, v, segment)
    return edge_linearisation(t, v, segment)


def edge_linearisation(t, v, segment):
    """(f, df/dt, df/dv) by the structure of the module docstring (df/dv dense, (D, D))."""
    network = segment.problem.network
    n_agents, n_dof = network.n_agents, network.n_dof
    coupling = network.coupling
    size = v.shape[-1]
    rows_per_agent = 2 * n_dof + 1
    senders, receivers = coupling.senders, coupling.receivers
    edges = senders.shape[0]

    def field(tt, vv, held):
        out, s = flat_field_and_s(tt, vv, segment, held=held)
        return out, jnp.stack(s)

    zero_held = [jnp.zeros((edges,), v.dtype) for _ in range(n_dof)]

    # Pass 1, one product per seed: q_1..q_n, dq_1..dq_n of every agent at once (B and S),
    # and t (df/dt and ds/dt with the neighbours held); its primal is f.
    coords = jnp.arange(2 * n_dof)
    count = 2 * n_dof + 1
    dv = (jnp.arange(size)[None, :] // n_agents == jnp.arange(count)[:, None]).astype(v.dtype)
    dv = dv.at[-1].set(0.0)
    dt = jnp.zeros((count,), v.dtype).at[-1].set(1.0)

    def along_state(dt_k, dv_k):
        return jax.jvp(lambda tt, vv: field(tt, vv, zero_held), (t, v), (dt_k, dv_k))

    (f0, _), (df, ds) = jax.vmap(along_state, out_axes=((None, None), 0))(dt, dv)
    df_b, ds_b = df[:-1], ds[:-1]                     # (2n, D), (2n, n, N)
    f_t_held, ds_t = df[-1], ds[-1]                   # (D,), (n, N)

    # Pass 2: what every edge delivers of joint l moved by 1 / d_receiver, so that every
    # z_i moves by 1 (G). Only the field below the coupling sum carries these tangents.
    per_edge = 1.0 / jnp.maximum(coupling.in_degree[receivers], 1e-300)

    def along_heard(l):
        tangent = [jnp.where(l == j, per_edge, 0.0).astype(v.dtype) for j in range(n_dof)]
        return jax.jvp(lambda h: field(t, v, h)[0], (zero_held,), (tangent,))[1]

    df_g = jax.vmap(along_heard)(jnp.arange(n_dof))  # (n, D)

    # B: row r of agent a(r) = r mod N reads column k N + a(r).
    agent_of_row = jnp.arange(size) % n_agents
    cols_b = coords[:, None] * n_agents + agent_of_row[None, :]
    rows_b = jnp.broadcast_to(jnp.arange(size)[None, :], cols_b.shape)
    jac = jnp.zeros((size, size), v.dtype).at[rows_b, cols_b].set(df_b)

    # The edges: a_ij G_i S_j into rows of i, columns of j; a_ij G_i ds_j/dt into df/dt.
    g = jnp.transpose(df_g.reshape(n_dof, rows_per_agent, n_agents), (2, 1, 0))  # (N, 2n+1, n)
    s = jnp.transpose(ds_b, (2, 1, 0))                                           # (N, n, 2n)
    g_edges = coupling.weights[:, None, None] * g[receivers]                     # (E, 2n+1, n)
    blocks = jnp.einsum("eml,elk->emk", g_edges, s[senders])
    rows_e = (jnp.arange(rows_per_agent)[None, :, None] * n_agents
              + receivers[:, None, None])
    cols_e = coords[None, None, :] * n_agents + senders[:, None, None]
    rows_e, cols_e = jnp.broadcast_arrays(rows_e, cols_e)
    jac = jac.at[rows_e, cols_e].add(blocks)
    heard_rate = jnp.einsum("eml,el->em", g_edges, ds_t.T[senders])              # (E, 2n+1)
    rows_t = jnp.arange(rows_per_agent)[None, :] * n_agents + receivers[:, None]
    f_t = f_t_held.at[rows_t].add(heard_rate)
    return f0, f_t, jac
