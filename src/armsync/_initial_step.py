"""The first step size of an adaptive solve.

diffrax 0.7 estimates it only when the term it is handed is a bare ``ODETerm``; inside
``diffeqsolve`` the term is wrapped first, so with ``dt0 = None`` every armsync run started
at 0.01 s, which for these stiff closed loops (accelerations up to 1e6 rad/s^2 at the start
of a random run) overflows and is rejected a few times before the controller finds its
scale. This is the standard starting-step algorithm of Hairer, Norsett & Wanner, *Solving
Ordinary Differential Equations I*, 2nd ed., Sec. II.4 (the one diffrax and scipy use):

    d0 = ||y0 / sc||,  d1 = ||f(t0, y0) / sc||,  sc = atol + rtol |y0|
    h0 = 0.01 d0 / d1                        (1e-6 if d0 or d1 < 1e-5)
    d2 = ||(f(t0 + h0, y0 + h0 f0) - f0) / sc|| / h0
    h1 = (0.01 / max(d1, d2))^(1 / order)    (max(1e-6, 1e-3 h0) if both <= 1e-15)
    h  = min(100 h0, h1)

with ``order`` the local order of the error estimate (p + 1 for a pair of orders p, p + 1).
Two evaluations of the field, made by one loop body: the field is traced and compiled once
rather than twice (a field compiled twice costs about 0.3 s more per solver configuration).
A trial state that overflows gives d2 = inf or NaN; then h0, the explicit-Euler scale, is
used.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def initial_step(field, t0, y0, args, *, order, rtol, atol, norm, t_end):
    """(first step size [s] for ``field(t, y, args)`` from (t0, y0), at most t_end - t0,
    and f(t0, y0)). The engine reads the field at t0 for its own checks too, so it is
    returned rather than evaluated (and traced) a third time."""
    sc = atol + rtol * jnp.abs(y0)
    d0 = norm(y0 / sc)

    def explicit_euler_scale(f0):
        d1 = norm(f0 / sc)
        small = (d0 < 1e-5) | (d1 < 1e-5)
        return d1, jnp.where(small, 1e-6, 0.01 * d0 / jnp.where(small, 1.0, d1))

    def evaluate(i, carry):
        # i = 0: f0 = f(t0, y0); i = 1: f1 = f(t0 + h0, y0 + h0 f0).
        f0, _ = carry
        h0 = explicit_euler_scale(f0)[1]
        first = i == 0
        f = field(jnp.where(first, t0, t0 + h0), jnp.where(first, y0, y0 + h0 * f0), args)
        return jnp.where(first, f, f0), f

    zero = jnp.zeros_like(y0)
    f0, f1 = jax.lax.fori_loop(0, 2, evaluate, (zero, zero))
    d1, h0 = explicit_euler_scale(f0)
    d2 = norm((f1 - f0) / sc) / h0
    max_d = jnp.maximum(d1, d2)
    h1 = jnp.where(max_d <= 1e-15, jnp.maximum(1e-6, 1e-3 * h0), (0.01 / max_d) ** (1.0 / order))
    h = jnp.minimum(100.0 * h0, h1)
    h = jnp.where(jnp.isfinite(h) & (h > 0), h, h0)
    return jnp.minimum(h, t_end - t0), f0
