"""What a receiver uses between messages: its prediction of the sender's value.

A message sent at t_s carries a payload p and its time stamp t_s. With tau = t - t_s:

- ``hold``: x^(t) = x(t_s), x^'(t) = 0 (payload x);
- ``first-order``: x^(t) = x(t_s) + x'(t_s) tau, x^'(t) = x'(t_s) (payload x, x');
- ``second-order``: x^(t) = x(t_s) + x'(t_s) tau + x''(t_s) tau^2 / 2,
  x^'(t) = x'(t_s) + x''(t_s) tau (payload x, x', x'');
- ``model`` (the leader's x_d only): the receiver runs the exosystem w' = S w from the w(t_s)
  it received and uses x^ = C w, x^' = C S w (:mod:`armsync.exosystem`); its copy of w is
  integrated with the state (``state_rate``).

The sender runs the same predictor on what it last sent, so it knows what a receiver that
got that message believes (with losses or delays it does not know more: there are no
acknowledgements).
"""

from __future__ import annotations

import jax.numpy as jnp

PREDICTORS = ("hold", "first-order", "second-order", "model")
# How many derivatives of the value a message carries.
ORDER = {"hold": 0, "first-order": 1, "second-order": 2}


def payload_size(predictor: str, dim: int, model_dim: int = 0) -> int:
    """Numbers per message for a value of ``dim`` numbers."""
    if predictor == "model":
        return model_dim
    return dim * (ORDER[predictor] + 1)


def payload(predictor: str, derivatives, model_state=None) -> jnp.ndarray:
    """The payload from (x, x', x'') (each (..., dim)) or the exosystem's w (model)."""
    if predictor == "model":
        return model_state
    return jnp.concatenate(derivatives[:ORDER[predictor] + 1], axis=-1)


def predict(predictor: str, copy, sent_at, t, dim: int, S=None, C=None):
    """(x^, x^') at t from the payload ``copy`` (..., P) sent at ``sent_at`` (...,).
    For ``model`` the copy is w already carried to t by :func:`copy_rate`."""
    if predictor == "model":
        return copy @ C.T, copy @ (C @ S).T
    tau = (t - sent_at)[..., None]
    x = copy[..., :dim]
    if predictor == "hold":
        return x, jnp.zeros_like(x)
    v = copy[..., dim:2 * dim]
    if predictor == "first-order":
        return x + v * tau, v
    a = copy[..., 2 * dim:3 * dim]
    return x + v * tau + 0.5 * a * tau**2, v + a * tau


def copy_rate(predictor: str, copy, S=None):
    """d copy / dt between messages: the exosystem's S w for ``model``, else 0 (held)."""
    if predictor == "model":
        return copy @ S.T
    return jnp.zeros_like(copy)
