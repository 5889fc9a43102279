"""A run's summary in a few lines: what ``repr(result)`` prints and a notebook shows
(:meth:`armsync.result.Result._repr_html_`), instead of its arrays."""

from __future__ import annotations

import html

import numpy as np

__all__ = ["html_table", "rows", "text"]


def rows(result) -> list[tuple[str, str]]:
    """(label, text) rows: status, horizon with the saved instants, agents and their robots,
    the arrays' shapes and units, the worst error after T0 (when the metadata give
    settle_time; a pose task's position and orientation errors apart; the worst estimation
    error too for a run with a per-agent reference) and the traffic (when the law logs
    it)."""
    m = result.metadata
    out = [("status", f"{result.status.code}: {result.status.message} "
                      f"(t = {result.status.t:.6g} s)"),
           ("horizon", f"[{result.t_span[0]:g}, {result.t_span[1]:g}] s, {result.t.size} "
                       f"saved instants"),
           ("agents", f"{result.n_agents}" + (f" ({', '.join(map(str, m['robots']))})"
                                              if m.get("robots") else ""))]
    if result.has_trajectory:
        n_dof, task = result.q.shape[-1], result.x.shape[-1]
        joints = sorted(set(np.asarray(result.joint_units).reshape(-1).tolist()))
        out.append(("arrays", f"q, dq, u, coupling (T, N, n) = {result.q.shape} "
                              f"[{' or '.join(joints)} per joint]; x (T, N, m) = "
                              f"{result.x.shape} [{', '.join(result.task_units)}]"
                              if n_dof and task else f"{result.q.shape}"))
    else:
        out.append(("arrays", f"metrics only: error, manipulability, effort (T, N) = "
                              f"{result.manipulability.shape}"))
    settle = m.get("settle_time")
    if settle is not None:
        after = result.t >= settle
        if after.any():
            split = result.error_position is not None
            worst = ([("worst position error after T0", result.error_position, "m"),
                      ("worst orientation error after T0", result.error_orientation, "rad")]
                     if split else [("worst error after T0", result.error, "m")])
            if result.estimation_error is not None:
                worst.append(("worst estimation error after T0", result.estimation_error,
                              "m"))
            for label, values, unit in worst:
                err = values[after]
                agent = int(np.unravel_index(np.argmax(err), err.shape)[1]) + 1
                out.append((label, f"{float(np.max(err)):.4g} {unit} (agent {agent}, "
                                   f"t >= {settle:g} s)"))
        else:
            out.append(("worst error after T0", f"none: the run stopped before "
                                                f"T0 = {settle:g} s"))
    if result.communication is not None:
        summary = result.communication.summary()
        parts = [f"{kind}: {100 * summary[kind]['traffic_mean']:.3g} % of the "
                 f"{summary['rate']:g} Hz stream, {summary[kind]['sent']:.0f} messages "
                 f"({summary[kind]['lost']:.0f} lost)"
                 for kind in ("leader", "neighbour") if summary[kind]["channels"]]
        out.append(("traffic", "; ".join(parts) or "no channel"))
    if result.joint_limits:
        out.append(("joint limits", f"{len(result.joint_limits)} joint(s) left their limits, "
                                    f"first at t = {result.joint_limits[0]['t']:.9g} s"))
    return out


def title(result) -> str:
    m = result.metadata
    return str(m.get("label", m.get("scenario", "armsync run")))


def text(result) -> str:
    """``Result(title)`` and one line per row."""
    lines = [f"Result({title(result)})"]
    lines += [f"  {label}: {value}" for label, value in rows(result)]
    return "\n".join(lines)


def html_table(result) -> str:
    """The rows as an HTML table (every text escaped)."""
    body = "".join(f"<tr><th style='text-align:left'>{html.escape(k)}</th>"
                   f"<td style='text-align:left'>{html.escape(v)}</td></tr>"
                   for k, v in rows(result))
    return (f"<div><strong>Result: {html.escape(title(result))}</strong><table>{body}"
            f"</table></div>")
