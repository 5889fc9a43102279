"""``armsync compare``: run several scenarios and set them side by side.

One table (a row per scenario: law, status, the worst tracking error after one common T0
and its agent, the traffic of the leader's and the neighbours' channels as a share of the
reference stream, messages sent and lost, control effort), ``compare.json`` with the same
rows and each run's metrics, and ``compare.png``: the worst agent's error over time (log
axis) and the cumulative messages over time of every scenario, on a shared time axis.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from armsync.errors import ArmsyncError
from armsync.io import file_component, path_inside, write_json
from armsync.plots import plot_compare, plot_messages
from armsync.metrics import compute_metrics
from armsync.report.run_outputs import KIND_LABELS, format_count, format_percent, format_rate

# Settle times closer than this [s] are the same T0 (they come from TOML decimals).
SETTLE_TIME_ATOL = 1e-12
# A streamed channel whose streamed seconds equal the work time to this relative tolerance
# streamed in work time (law (9)); otherwise it is drawn as streaming at a constant rate.
STREAM_MATCH_RTOL = 1e-9


def load_scenarios(sources: Sequence[str], *, inverse: str | None = None) -> list:
    """Every scenario (file or built-in name), loaded and validated before anything runs:
    a bad one raises its ScenarioError at once."""
    from armsync.scenario import load_scenario

    if not sources:
        raise ArmsyncError("compare: give at least one scenario")
    scenarios = []
    for source in sources:
        s = load_scenario(source)
        scenarios.append(s.with_inverse(inverse) if inverse else s)
    return scenarios


def common_settle_time(scenarios, settle_time: float | None = None) -> tuple[float, str | None]:
    """The one T0 of a comparison and a note on how it was chosen (None: nothing to say).

    ``settle_time`` (``--settle-time``) wins; else the scenarios' own ``output.settle_time``
    when they agree, else the largest of them (said in the note). T0 must lie in every
    scenario's horizon."""
    note = None
    if settle_time is None:
        own = [float(s.settle_time) for s in scenarios]
        t0 = max(own)
        if max(own) - min(own) > SETTLE_TIME_ATOL:
            listed = ", ".join(f"{s.name} {v:g} s" for s, v in zip(scenarios, own))
            note = (f"the scenarios' settle times differ ({listed}): using the largest, "
                    f"T0 = {t0:g} s, for all")
        how = "the largest of the scenarios' output.settle_time"
    else:
        t0 = float(settle_time)
        how = "--settle-time"
    if not math.isfinite(t0):
        raise ArmsyncError(f"--settle-time {t0:g}: expected a finite time")
    for s in scenarios:
        a, b = s.t_span
        if not a <= t0 <= b:
            raise ArmsyncError(f"T0 = {t0:g} s, {how}, lies outside {s.name}'s horizon "
                               f"[{a:g}, {b:g}] s; give a --settle-time inside every horizon")
    return t0, note


def _labels(scenarios) -> list[str]:
    """Scenario names, a repeated one numbered (``name #2``)."""
    seen: dict[str, int] = {}
    out = []
    for s in scenarios:
        seen[s.name] = seen.get(s.name, 0) + 1
        out.append(s.name if seen[s.name] == 1 else f"{s.name} #{seen[s.name]}")
    return out


def compare_row(label: str, scenario, result, settle_time: float) -> dict:
    """One row of the table (plain numbers; None where a value does not exist) and the run's
    full metrics under ``metrics``."""
    metrics = compute_metrics(result, settle_time=settle_time)
    o = metrics["overall"]
    comm = metrics.get("communication")
    summary = None if comm is None else comm["summary"]
    row = dict(
        name=label,
        scenario=scenario.name,
        source=scenario.source,
        law=scenario.control.law,
        inverse=scenario.control.inverse,
        n_agents=scenario.n_agents,
        horizon=[float(v) for v in scenario.t_span],
        status=result.status.code,
        status_message=result.status.message,
        max_error_after_t0=o["max_error_after_t0"],
        worst_agent_after_t0=o["worst_agent_after_t0"],
        final_error=o["final_error"],
        control_effort=o["control_effort"],
        traffic=None, messages_sent=None, messages_lost=None, rate=None,
        log_complete=None,
    )
    if summary is not None:
        row.update(
            traffic={kind: (summary[kind]["traffic_mean"] if summary[kind]["channels"]
                            else None) for kind in KIND_LABELS},
            messages_sent=sum(summary[kind]["sent"] for kind in KIND_LABELS),
            messages_lost=sum(summary[kind]["lost"] for kind in KIND_LABELS),
            rate=summary["rate"],
            log_complete=summary["complete"],
        )
    row["metrics"] = metrics
    return row


def _work_time_until(intervals: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Work time in [t_start, t] of the (K, 2) work ``intervals``, at each t."""
    if not intervals.size:
        return np.zeros_like(t)
    a, b = intervals[:, 0], intervals[:, 1]
    return np.clip(t[:, None] - a[None, :], 0.0, (b - a)[None, :]).sum(axis=1)


def cumulative_messages(scenario, result) -> tuple[np.ndarray, np.ndarray] | None:
    """(t, messages sent up to t) from the run's communication log, or None without one.

    Channels that send messages count them one by one (message 0 of each, at t0, which the
    log counts but does not list, included); a streamed channel adds ``rate`` messages a
    second while it streams: in work time when its streamed seconds are the schedule's work
    time (law (9)), else at a constant rate over the run. A log that kept fewer messages than
    were sent (``complete`` False) undercounts the listed part."""
    log = result.communication
    if log is None:
        return None
    t_start, t_end = float(log.t0), float(log.t0 + log.duration)
    sent = np.sort(np.asarray(log.messages["sent"], dtype=float))
    t = np.unique(np.concatenate([np.asarray(result.t, dtype=float), sent, [t_start, t_end]]))
    t = t[(t >= t_start) & (t <= t_end)]
    streamed = np.asarray(log.streamed, dtype=float)
    is_stream = streamed > 0
    listed = np.bincount(np.asarray(log.messages["channel"], dtype=int),
                         minlength=len(log.channels))
    # Message 0 of each message channel, sent at t0: counted by the log, not listed.
    unlisted = np.clip(np.asarray(log.sent, dtype=float) - listed, 0.0, 1.0)
    initial = float(np.sum(np.where(is_stream, 0.0, unlisted)))
    counts = initial + np.searchsorted(sent, t, side="right").astype(float)
    if is_stream.any() and t_end > t_start:
        work = _work_time_until(scenario.schedule.work_intervals(t_start, t_end), t)
        work_end = work[-1] if work.size else 0.0
        for seconds in streamed[is_stream]:
            if work_end > 0 and abs(seconds - work_end) <= STREAM_MATCH_RTOL * work_end:
                counts += log.rate * work
            else:
                counts += log.rate * seconds * (t - t_start) / (t_end - t_start)
    return t, counts


def compare_scenarios(sources: Sequence[str], out_dir, *, settle_time: float | None = None,
                      inverse: str | None = None,
                      log: Callable[[str], None] | None = None) -> dict:
    """Load every scenario, fix T0, run each, write compare.json and compare.png in
    ``out_dir``; returns the report (``settle_time``, ``note``, ``rows``, ``files``)."""
    from armsync.scenario import run_scenario

    scenarios = load_scenarios(sources, inverse=inverse)
    t0, note = common_settle_time(scenarios, settle_time)
    labels = _labels(scenarios)
    items, rows = [], []
    for label, scenario in zip(labels, scenarios):
        if log:
            a, b = scenario.t_span
            log(f"armsync compare: running {label} ({scenario.n_agents} agents, "
                f"{scenario.control.law} law, t in [{a:g}, {b:g}] s)")
        result = run_scenario(scenario)
        items.append((label, scenario, result))
        rows.append(compare_row(label, scenario, result, t0))
    out = Path(out_dir)
    figure = plot_compare([(label, result, cumulative_messages(scenario, result))
                           for label, scenario, result in items], out / "compare.png",
                          settle_time=t0)
    messages = []
    for label, _, result in items:
        if result.communication is not None and len(result.communication.messages["sent"]):
            # the label is user text (a scenario's name): one safe file-name component
            path = path_inside(out, f"{file_component(label)}-messages.png")
            messages.append(str(plot_messages(result, path, title=label)))
    report = dict(
        settle_time=t0,
        settle_time_source="--settle-time" if settle_time is not None else "scenarios",
        note=note,
        rows=rows,
        files=dict(json=str(out / "compare.json"), figure=str(figure), messages=messages),
    )
    write_json(out / "compare.json", report)
    return report


def _num(value, fmt: str) -> str:
    return "n/a" if value is None or not math.isfinite(value) else format(value, fmt)


def table_rows(report: dict) -> list[list[str]]:
    """The table as strings: a header row, then one row per scenario."""
    rates = {r["rate"] for r in report["rows"] if r["rate"] is not None}
    unit = f"% of {format_rate(rates.pop())}" if len(rates) == 1 else "% of own rate"
    header = ["scenario", "law", "status", f"max err t>={report['settle_time']:g} s [m]",
              "worst", f"leader [{unit}]", f"neighbours [{unit}]", "sent", "lost", "effort"]
    lines = [header]
    for r in report["rows"]:
        traffic = r["traffic"] or {}
        lines.append([
            r["name"], r["law"], r["status"], _num(r["max_error_after_t0"], ".4g"),
            "n/a" if r["worst_agent_after_t0"] is None else str(r["worst_agent_after_t0"]),
            format_percent(traffic.get("leader")), format_percent(traffic.get("neighbour")),
            format_count(r["messages_sent"]), format_count(r["messages_lost"]),
            _num(r["control_effort"], ".4g"),
        ])
    return lines


def format_table(report: dict) -> str:
    """The comparison as an aligned text table (text columns left, numbers right), with the
    note on T0 below it when there is one."""
    lines = table_rows(report)
    widths = [max(len(row[k]) for row in lines) for k in range(len(lines[0]))]
    left = {0, 1, 2}

    def fmt(row):
        return "  ".join(c.ljust(w) if k in left else c.rjust(w)
                         for k, (c, w) in enumerate(zip(row, widths))).rstrip()

    out = [fmt(lines[0]), "  ".join("-" * w for w in widths)]
    out += [fmt(row) for row in lines[1:]]
    if report.get("note"):
        out.append(f"note: {report['note']}")
    if any(r["log_complete"] is False for r in report["rows"]):
        out.append("note: a message log is incomplete (solver.event_log): counts are exact, "
                   "the cumulative curve undercounts")
    return "\n".join(out)
