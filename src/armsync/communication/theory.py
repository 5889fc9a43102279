"""What the theory guarantees for the leader's channels, beside what a run measures.

For a receiver that predicts x_d by a Taylor polynomial of order p from the last message
(``hold`` p = 0, ``first-order`` p = 1, ``second-order`` p = 2;
:mod:`armsync.communication.predictors`), Taylor's theorem with the Lagrange remainder
bounds the prediction error a time tau after the message:

    |x_d(t_s + tau) - x^(t_s + tau)| <= D_{p+1} tau^(p+1) / (p+1)!,
    D_{p+1} = sup_t |x_d^(p+1)(t)|                                      (Euclidean norm)

and its derivative by D_{p+1} tau^p / p!. Hence:

- **event rule** (static threshold a, relative r): no send before the error reaches
  a + r |x_d| >= a, so the time between two sends is at least
  tau_min = max(min_interval, ((p+1)! a / D_{p+1})^(1/(p+1))): a minimum inter-event time
  that holds for every t, not only the one simulated. Between sends the error is at most
  a + r sup|x_d| (the threshold), except while the minimum interval holds a send back,
  when it is at most the Taylor bound at min_interval.
- **periodic rule** (period h): the error is at most D_{p+1} h^(p+1) / (p+1)!.
- a delay d adds nothing to the position bound's form (the predictor uses the time stamp):
  the error is the Taylor bound at tau + d.
- ``model`` with the leader's own exosystem: the prediction is exact; no event follows
  message 0.

D_{p+1} is taken over the horizon by sampling x_d^(p+1) on a fine grid and adding
D_{p+2} h_grid / 2, the most it can exceed the samples between grid points, with D_{p+2}
itself sampled: an estimate, labelled as one, that a smooth x_d makes tight. This module
does not bound the tracking error: that needs an input-to-state gain of the closed loop
(28) from the prediction error to e_i, which neither the paper nor this tool derives; the
measured error is reported beside the bounds.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from armsync.communication.predictors import ORDER

GRID = 20_001


def derivative_sup(desired, order: int, t0: float, t1: float, *, n: int = GRID) -> float:
    """sup over [t0, t1] of |x_d^(order)| (Euclidean), sampled on ``n`` points plus the
    next derivative's sampled sup times half the grid step."""
    def derivative(k):
        f = desired.position
        for _ in range(k):
            f = jax.jacfwd(f)
        return f

    ts = jnp.linspace(t0, t1, n)
    values = [np.max(np.linalg.norm(np.asarray(jax.vmap(derivative(k))(ts)), axis=-1))
              for k in (order, order + 1)]
    return float(values[0] + values[1] * (t1 - t0) / (n - 1) / 2)


def leader_guarantees(link, desired, t_span) -> dict | None:
    """The bounds of the module docstring for a leader link (None for a stream)."""
    t0, t1 = t_span
    rule, predictor = link.rule, link.predictor
    if rule in ("continuous", "schedule"):
        return None
    if predictor == "model":
        return dict(rule=rule, predictor=predictor, exact_model=True,
                    note="the receivers run the leader's exosystem: the prediction is exact "
                         "and an event rule sends nothing after message 0")
    p = ORDER[predictor]
    sup = derivative_sup(desired, p + 1, t0, t1)
    fact = math.factorial(p + 1)
    out = dict(rule=rule, predictor=predictor, order=p, derivative_sup=sup,
               derivative_sup_is="sampled estimate (grid plus a next-derivative margin)")
    delay = float(link.delay_max)
    if rule == "event":
        a, tau = float(link.threshold), float(link.min_interval)
        taylor = (fact * a / sup) ** (1 / (p + 1)) if sup > 0 and a > 0 else (
            math.inf if sup == 0 else 0.0)
        out.update(min_interval_guaranteed=max(tau, taylor), min_interval_taylor=taylor,
                   prediction_error_bound=max(a + float(link.relative) * derivative_sup(
                       desired, 0, t0, t1), sup * (tau + delay) ** (p + 1) / fact))
    elif rule == "periodic":
        h = float(link.period)
        out.update(min_interval_guaranteed=h,
                   prediction_error_bound=sup * (h + delay) ** (p + 1) / fact)
    else:  # random
        h = float(link.max_interval)
        out.update(min_interval_guaranteed=float(link.min_interval),
                   prediction_error_bound=sup * (h + delay) ** (p + 1) / fact)
    return out
