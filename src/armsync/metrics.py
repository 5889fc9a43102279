"""Metrics of a run: tracking error after a settling time, effort, communication, and the
estimation error of a law whose agents track their own estimate of x_d (observer law).

All maxima and RMS values are over the saved instants (``save_dt`` apart); the effort
int |u_i|^2 dt is integrated with the state and exact to solver tolerance. The paper's
claim ||x_i - x_d|| <= 0.03 "for t >= T0" is what ``max_error_after_t0`` measures.
"""

from __future__ import annotations

import math

import numpy as np

from armsync.result import Result


def _max_or_none(values: np.ndarray):
    return float(np.max(values)) if values.size else None


def run_summary(t, error, manipulability, effort_end, settle_time: float,
                reached=None) -> dict[str, np.ndarray]:
    """The overall metrics of B runs at once, the one computation behind single runs
    (:func:`compute_metrics`) and sweeps (:func:`armsync.sweep.chunk_metrics`).

    Args:
        t: (T,) saved instants [s]; error, manipulability: (B, T, N) ||x_i - x_d|| [m] and
            |det J_i|; effort_end: (B, N) E_i where each run ended.
        settle_time: T0 [s]; "after T0" means saved instants t >= T0.
        reached: (B, T) the instants each run reached (default: all). Values at reached
            instants are taken as they are: a non-finite error (a diverged agent) makes the
            run's maxima non-finite rather than being skipped.
    Returns:
        (B,) arrays: max_error_after_t0 and its worst_agent_after_t0 (1-based; NaN/-1 when
        no reached instant is after T0), rms_error_after_t0, rms_error, final_error (the last
        reached instant, worst agent), control_effort (sum over agents),
        min_manipulability and its agent.
    """
    error = np.asarray(error, dtype=float)
    manipulability = np.asarray(manipulability, dtype=float)
    t = np.asarray(t, dtype=float)
    b, n_t, _ = error.shape
    reached = np.ones((b, n_t), bool) if reached is None else np.asarray(reached, bool)
    after = reached & (t >= settle_time)[None, :]
    has_after = after.any(axis=1)
    runs = np.arange(b)
    # -inf where not counted, so the maxima skip those instants but keep a NaN that was
    # counted (np.max propagates NaN; np.nanmax would hide a diverged agent).
    err_after = np.where(after[..., None], error, -np.inf)
    per_agent_after = err_after.max(axis=1)                       # (B, N)
    worst = np.where(np.isnan(per_agent_after).any(axis=1),
                     np.argmax(np.isnan(per_agent_after), axis=1),
                     np.argmax(per_agent_after, axis=1)) + 1
    with np.errstate(invalid="ignore", divide="ignore"):
        count_after = after.sum(axis=1) * error.shape[2]
        rms_after = np.sqrt(np.where(after[..., None], error**2, 0.0).sum(axis=(1, 2))
                            / np.maximum(count_after, 1))
        count = reached.sum(axis=1) * error.shape[2]
        rms = np.sqrt(np.where(reached[..., None], error**2, 0.0).sum(axis=(1, 2))
                      / np.maximum(count, 1))
    last = np.maximum(reached.sum(axis=1) - 1, 0)
    manip = np.where(reached[..., None], manipulability, np.inf).min(axis=1)  # (B, N)
    return dict(
        max_error_after_t0=np.where(has_after, per_agent_after.max(axis=1), np.nan),
        worst_agent_after_t0=np.where(has_after, worst, -1),
        rms_error_after_t0=np.where(has_after, rms_after, np.nan),
        rms_error=rms,
        final_error=error[runs, last].max(axis=1),
        control_effort=np.asarray(effort_end, dtype=float).sum(axis=1),
        min_manipulability=manip.min(axis=1),
        min_manipulability_agent=np.argmin(manip, axis=1) + 1,
    )


def transmission_fraction(result: Result) -> float | None:
    """The fraction of the simulated time [t0, t_end] in work time (t_end: where integration
    stopped, ``result.t[-1]``), exact: the schedule's work intervals
    (``metadata["work_intervals"]``, :func:`armsync.scenario.run.run_metadata`) cut at
    t_end, not the saved work flags. Without those intervals it is known only for a run that
    reached t1 (the horizon's ``work_fraction``); None otherwise, and for a run that stopped
    at t0."""
    t0, t1 = result.t_span
    t_end = float(result.t[-1])
    if not t_end > t0:
        return None
    intervals = result.metadata.get("work_intervals")
    if intervals is None:
        return float(result.work_fraction) if t_end >= t1 else None
    iv = np.clip(np.asarray(intervals, dtype=float).reshape(-1, 2), t0, t_end)
    return math.fsum(np.maximum(iv[:, 1] - iv[:, 0], 0.0).tolist()) / (t_end - t0)


def compute_metrics(result: Result, *, settle_time: float | None = None) -> dict:
    """Per-agent and overall metrics as a plain dict (Python numbers; a diverged run may
    leave NaN or inf in it: :func:`armsync.io.write_json` writes those as null).

    Args:
        result: a simulation result.
        settle_time: T0 [s]; errors "after T0" use saved instants t >= T0. Defaults to half
            the horizon.
    Returns:
        ``{"status", "status_message", "settle_time", "transmission_fraction",
        "transmission_fraction_horizon", "overall", "agents": [{...} per agent, numbered
        from 1], "singular_passages": [...]}``, plus ``"communication": {"summary",
        "channels"}`` when the law logs what crossed the network. ``transmission_fraction``
        is the schedule's work fraction of the time simulated, [t0, t_end]
        (:func:`transmission_fraction`; ``t_end`` is in the dict), and
        ``transmission_fraction_horizon`` that of the horizon [t0, t1] (what
        ``transmission_fraction`` was before; equal for a run that reached t1). Values
        that need instants after T0 are None when the run stopped before T0.
        ``singular_passages`` lists the passages through det J_i = 0 where nothing watched
        them (:attr:`armsync.result.Result.passages`); ``passages`` per agent counts all.
        A run with a per-agent reference (:attr:`armsync.result.Result.reference`) adds
        :func:`estimation_metrics` to each agent and to ``overall``; a pose task (task
        coordinates in m and rad) adds :func:`pose_error_metrics` (its ``error`` metrics
        mix m and rad); other runs have exactly the keys above.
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

    summary = {k: v[0].item() for k, v in run_summary(
        result.t, err[None], result.manipulability[None], effort[None], settle_time).items()}
    after_t0 = summary["max_error_after_t0"] if after.any() else None
    overall = dict(
        max_error_after_t0=after_t0,
        worst_agent_after_t0=summary["worst_agent_after_t0"] if after.any() else None,
        max_error_after_t0_work=worst("max_error_after_t0_work"),
        max_error_after_t0_rest=worst("max_error_after_t0_rest"),
        final_error=summary["final_error"],
        rms_error=summary["rms_error"],
        rms_error_after_t0=summary["rms_error_after_t0"] if after.any() else None,
        control_effort=summary["control_effort"],
        min_manipulability=summary["min_manipulability"],
        min_manipulability_agent=summary["min_manipulability_agent"],
        passages=int(np.sum(counts)),
    )
    out = dict(
        status=result.status.code,
        status_message=result.status.message,
        status_t=result.status.t,
        status_agent=result.status.agent,
        settle_time=float(settle_time),
        horizon=[float(t0), float(t1)],
        t_end=float(result.t[-1]),
        transmission_fraction=transmission_fraction(result),
        transmission_fraction_horizon=float(result.work_fraction),
        overall=overall,
        agents=per_agent,
        singular_passages=[dict(p) for p in result.passages],
        joint_limits=[dict(c) for c in result.joint_limits],
    )
    if result.error_position is not None:
        per, total = pose_error_metrics(result.error_position, result.error_orientation,
                                        after)
        for agent, extra in zip(per_agent, per, strict=True):
            agent.update(extra)
        overall.update(total)
    estimation = result.estimation_error
    if estimation is not None:
        per, total = estimation_metrics(estimation, after)
        for agent, extra in zip(per_agent, per, strict=True):
            agent.update(extra)
        overall.update(total)
    if result.communication is not None:
        out["communication"] = communication_metrics(result.communication)
    return out


def pose_error_metrics(position: np.ndarray, orientation: np.ndarray, after: np.ndarray):
    """A pose task's errors apart: per agent and overall (the largest over agents)
    ``max_position_error_after_t0`` [m], ``max_orientation_error_after_t0`` [rad] (None
    when no saved instant is after T0), ``final_position_error`` [m] and
    ``final_orientation_error`` [rad]. ``position``, ``orientation``: (T, N)
    (:attr:`armsync.result.Result.error_position`, ``error_orientation``)."""
    per = []
    for i in range(position.shape[1]):
        per.append(dict(max_position_error_after_t0=_max_or_none(position[after, i]),
                        max_orientation_error_after_t0=_max_or_none(orientation[after, i]),
                        final_position_error=float(position[-1, i]),
                        final_orientation_error=float(orientation[-1, i])))
    total = {key: (None if any(a[key] is None for a in per)
                   else float(np.max([a[key] for a in per]))) for key in per[0]}
    return per, total


def estimation_metrics(estimation_error: np.ndarray, after: np.ndarray):
    """The estimation-error metrics of a run whose agents track their own x_d,i (the
    observer law's C w_i): per agent ``max_estimation_error_after_t0`` (the largest
    ||x_d,i - x_d|| [m] over saved instants t >= T0; None when none is) and
    ``final_estimation_error`` (at the last saved instant); overall the same two over all
    agents and ``worst_estimation_agent_after_t0`` (1-based). A NaN (a diverged estimate)
    wins every maximum. Returns (list of per-agent dicts, overall dict).

    Args:
        estimation_error: (T, N) ||x_d,i(t) - x_d(t)|| [m]
            (:attr:`armsync.result.Result.estimation_error`).
        after: (T,) True at the saved instants t >= T0.
    """
    e = np.asarray(estimation_error, dtype=float)
    after = np.asarray(after, dtype=bool)
    per = [dict(max_estimation_error_after_t0=_max_or_none(e[after, i]),
                final_estimation_error=float(e[-1, i])) for i in range(e.shape[1])]
    total = dict(max_estimation_error_after_t0=None, worst_estimation_agent_after_t0=None,
                 final_estimation_error=float(np.max(e[-1])))
    if after.any():
        worst = e[after].max(axis=0)  # (N,), NaN for an agent whose estimate diverged
        agent = int(np.argmax(np.isnan(worst)) if np.isnan(worst).any() else np.argmax(worst))
        total.update(max_estimation_error_after_t0=float(np.max(worst)),
                     worst_estimation_agent_after_t0=agent + 1)
    return per, total


def communication_metrics(log) -> dict:
    """What crossed the network (:class:`armsync.communication.log.CommunicationLog`):
    ``{"summary": log.summary(), "channels": log.per_channel()}``."""
    return dict(summary=log.summary(), channels=log.per_channel())
