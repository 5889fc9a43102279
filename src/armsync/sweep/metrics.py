"""The row of each run of a chunk: its metrics, from a batch solved with
``save="metrics"`` (what sweeps use) or from its saved states."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from armsync.engine import Variation, jacobian_measures
from armsync.metrics import run_summary
from armsync.scenario import build_network
from armsync.scenario.schema import Scenario

# Per-run columns from the communication log (batches whose law gives one): traffic_mean
# (share of the reference stream), messages sent and lost, of each kind of channel, and the
# traffic of all channels together.
TRAFFIC_COLUMNS = ("leader_traffic", "neighbour_traffic", "leader_sent", "leader_lost",
                   "neighbour_sent", "neighbour_lost", "total_traffic")


def chunk_metrics(scenario: Scenario, batch, variation: Variation) -> dict[str, np.ndarray]:
    """One value per run: errors after T0, final error, effort, min |det J|, status, by the
    same computation as a single run's overall metrics (:func:`armsync.metrics.run_summary`),
    and, where the batch has communication logs, the :data:`TRAFFIC_COLUMNS`.

    From a batch saved with ``save="metrics"`` (what sweeps use) or, recomputing the errors
    from the joint angles, with ``save="trajectory"``. A run counts the saved instants up to
    where it stopped."""
    if batch.error is not None:
        err, det = np.asarray(batch.error), np.asarray(batch.manipulability)
    else:
        err, det = _errors_from_states(scenario, batch, variation)
    t = np.asarray(batch.t, dtype=float)
    reached = t[None, :] <= np.asarray(batch.t_end, dtype=float)[:, None]
    last = np.maximum(reached.sum(axis=1) - 1, 0)
    effort_end = np.asarray(batch.effort)[np.arange(err.shape[0]), last]
    summary = run_summary(t, err, det, effort_end, scenario.settle_time, reached)
    rows = dict(
        status=np.array([s.code for s in batch.status]),
        status_message=np.array([s.message for s in batch.status]),
        stop_agent=np.array([-1 if s.agent is None else s.agent for s in batch.status]),
        t_end=batch.t_end, num_steps=batch.num_steps,
        max_error_after_t0=summary["max_error_after_t0"],
        worst_agent_after_t0=summary["worst_agent_after_t0"],
        rms_error_after_t0=summary["rms_error_after_t0"],
        final_error=summary["final_error"], control_effort=summary["control_effort"],
        min_manipulability=summary["min_manipulability"],
        passages=np.asarray(batch.passage_counts).sum(axis=1),
    )
    rows.update(traffic_columns(batch.communication))
    return rows


def traffic_columns(communication) -> dict[str, np.ndarray]:
    """The :data:`TRAFFIC_COLUMNS` of a batch's per-run logs (``BatchResult.communication``);
    {} where there are none (mode "stack", a law that gives no log), so a sweep's columns
    depend on its law and mode only, never on a chunk's runs."""
    if not communication or all(c is None for c in communication):
        return {}
    runs = [None if c is None else c.summary() for c in communication]

    def column(kind, key):
        return np.array([np.nan if s is None else s[kind][key] for s in runs], dtype=float)

    return dict(leader_traffic=column("leader", "traffic_mean"),
                neighbour_traffic=column("neighbour", "traffic_mean"),
                leader_sent=column("leader", "sent"), leader_lost=column("leader", "lost"),
                neighbour_sent=column("neighbour", "sent"),
                neighbour_lost=column("neighbour", "lost"),
                total_traffic=column("total", "traffic"))


def _errors_from_states(scenario: Scenario, batch, variation: Variation):
    arms = build_network(scenario).arms
    desired = scenario.desired
    t = jnp.asarray(batch.t)

    def per_run(q, params):
        x = jax.vmap(lambda qt: jax.vmap(lambda arm, qi: arm.position(qi))(arms, qt))(q)
        d = eqx.tree_at(lambda tr: tr.params, desired, params)
        xd = jax.vmap(d.position)(t)
        det = jax.vmap(lambda qt: jnp.abs(jacobian_measures(
            arms, qt, scenario.solver.singular_length)))(q)
        return jnp.linalg.norm(x - xd[:, None, :], axis=-1), det

    err, det = jax.jit(jax.vmap(per_run))(jnp.nan_to_num(jnp.asarray(batch.q)),
                                          jnp.asarray(variation.desired_params))
    return np.asarray(err), np.asarray(det)

