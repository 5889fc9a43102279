"""Metrics of a run: tracking error after a settling time, effort, communication.

All maxima and RMS values are over the saved instants (``save_dt`` apart); the effort
int |u_i|^2 dt is integrated with the state and exact to solver tolerance. The paper's
claim ||x_i - x_d|| <= 0.03 "for t >= T0" is what ``max_error_after_t0`` measures.
"""

from __future__ import annotations

import numpy as np

from armsync.result import Result


def _max_or_none(values: np.ndarray):
    return float(np.max(values)) if values.size else None


def compute_metrics(result: Result, *, settle_time: float | None = None) -> dict:
    """Per-agent and overall metrics as a plain dict (Python numbers; a diverged run may
    leave NaN or inf in it: :func:`armsync.io.write_json` writes those as null).

    Args:
        result: a simulation result.
        settle_time: T0 [s]; errors "after T0" use saved instants t >= T0. Defaults to half
            the horizon.
    Returns:
        ``{"status", "status_message", "settle_time", "transmission_fraction", "overall",
        "agents": [{...} per agent, numbered from 1], "singular_passages": [...]}``. Values
        that need instants after T0 are None when the run stopped before T0.
        ``singular_passages`` lists the passages through det J_i = 0 where nothing watched
        them (:attr:`armsync.result.Result.passages`); ``passages`` per agent counts all.
    """
    t0, t1 = result.t_span
    if settle_time is None:
        settle_time = t0 + 0.5 * (t1 - t0)
    err = result.error
    after = result.t >= settle_time
    work_after = after & result.work
    rest_after = after & ~result.work
    effort = result.effort[-1]
    counts = (np.zeros(result.n_agents, dtype=int) if result.passage_counts is None
              else np.asarray(result.passage_counts))
    per_agent = []
    for i in range(result.n_agents):
        e = err[:, i]
        per_agent.append(
            dict(
                agent=i + 1,
                max_error_after_t0=_max_or_none(e[after]),
                max_error_after_t0_work=_max_or_none(e[work_after]),
                max_error_after_t0_rest=_max_or_none(e[rest_after]),
                final_error=float(e[-1]),
                rms_error=float(np.sqrt(np.mean(e**2))),
                rms_error_after_t0=(
                    float(np.sqrt(np.mean(e[after] ** 2))) if after.any() else None
                ),
                control_effort=float(effort[i]),
                min_manipulability=float(np.min(result.manipulability[:, i])),
                passages=int(counts[i]),
            )
        )

    def worst(key):
        vals = [a[key] for a in per_agent if a[key] is not None]
        # np.max, not max(): a NaN (a diverged agent) must win whatever the agent order.
        return float(np.max(vals)) if vals else None

    overall = dict(
        max_error_after_t0=worst("max_error_after_t0"),
        max_error_after_t0_work=worst("max_error_after_t0_work"),
        max_error_after_t0_rest=worst("max_error_after_t0_rest"),
        final_error=worst("final_error"),
        rms_error=float(np.sqrt(np.mean(err**2))),
        rms_error_after_t0=(float(np.sqrt(np.mean(err[after] ** 2))) if after.any() else None),
        control_effort=float(np.sum(effort)),
        min_manipulability=float(np.min(result.manipulability)),
        min_manipulability_agent=int(np.argmin(np.min(result.manipulability, axis=0))) + 1,
        passages=int(np.sum(counts)),
    )
    return dict(
        status=result.status.code,
        status_message=result.status.message,
        status_t=result.status.t,
        status_agent=result.status.agent,
        settle_time=float(settle_time),
        horizon=[float(t0), float(t1)],
        transmission_fraction=float(result.work_fraction),
        overall=overall,
        agents=per_agent,
        singular_passages=[dict(p) for p in result.passages],
    )
