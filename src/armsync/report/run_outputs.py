"""Write the outputs of one run into a folder: result.nc, metrics.json and, on request,
result.csv (long), result-wide.csv (wide) and result.mat."""

from __future__ import annotations

from pathlib import Path

from armsync.io import write_json
from armsync.metrics import compute_metrics
from armsync.result import Result


def format_passages(passages: list[dict], total: int | None = None, *, limit: int = 8) -> str:
    """One line per passage through det J = 0 that nothing watched (``Result.passages``)."""
    if not passages:
        return "no passage through a singular configuration"
    total = len(passages) if total is None else int(total)
    lines = [f"{total} passage(s) through a singular configuration (det J = 0) where the "
             "law did not use J^-1 or the watch was off; not stopped:"]
    for p in passages[:limit]:
        where = "work time" if p["work"] else "rest time"
        use = ", J^-1 in use (watch off)" if p["inverse_in_use"] else ""
        lines.append(f"  agent {p['agent']} at t = {p['t']:.6g} s ({where}{use}): det J "
                     f"{'+' if p['branch_before'] > 0 else '-'} -> "
                     f"{'+' if p['branch_after'] > 0 else '-'}")
    if total > min(limit, len(passages)):
        lines.append(f"  ... {total - min(limit, len(passages))} more (metrics.json, result.nc)")
    return "\n".join(lines)


# How the kinds of channel are named in what armsync prints.
KIND_LABELS = {"leader": "leader", "neighbour": "neighbours"}


def format_rate(rate: float) -> str:
    """1000 -> '1 kHz', 250 -> '250 Hz'."""
    return f"{rate / 1000:g} kHz" if rate >= 1000 else f"{rate:g} Hz"


def format_count(value) -> str:
    """A message count: whole messages as an integer; a streamed channel's message
    equivalents (rate x seconds, maybe fractional) rounded."""
    return "n/a" if value is None else f"{float(value):.0f}"


def format_percent(share) -> str:
    """A traffic share in percent, three significant digits, no exponent: 0.0204 -> '2.04',
    0.62 -> '62', 12.3 -> '1230'."""
    if share is None:
        return "n/a"
    value = 100 * float(share)
    return f"{value:.0f}" if abs(value) >= 100 else f"{value:.3g}"


def format_traffic(summary: dict | None) -> str:
    """The ``traffic:`` line of ``armsync run`` from a communication summary
    (:meth:`armsync.communication.log.CommunicationLog.summary`): the mean traffic share of
    each kind of channel, its messages and its losses."""
    if summary is None:
        return "traffic: not logged by this law"
    parts, rate_said = [], False
    for kind, label in KIND_LABELS.items():
        k = summary.get(kind) or {}
        if not k.get("channels"):
            parts.append(f"{label}: no channel")
            continue
        text = f"{label} {format_percent(k['traffic_mean'])} %"
        if not rate_said:
            text += f" of the {format_rate(summary['rate'])} stream"
            rate_said = True
        parts.append(f"{text} ({format_count(k['sent'])} messages, "
                     f"{format_count(k['lost'])} lost)")
    line = "traffic: " + ", ".join(parts)
    if not summary.get("complete", True):
        line += " (the message log is incomplete: counts are exact, the list is cut)"
    return line


def write_run(result: Result, out_dir, *, settle_time: float, csv: bool = False,
              wide_csv: bool = False, mat: bool = False, stem: str = "result") -> dict:
    """Save a run and its metrics into ``out_dir``; returns the metrics dict (with timings,
    solver, stats and ``files``: the path of every data file written, by kind: netcdf, csv,
    wide_csv, mat; metrics.json is where the dict itself goes).

    Always ``{stem}.nc`` (:meth:`Result.save_netcdf`) and ``metrics.json``
    (``{stem}-metrics.json`` for another stem); ``csv``: the long table ``{stem}.csv``,
    ``wide_csv``: the wide table ``{stem}-wide.csv`` (:meth:`Result.save_csv`); ``mat``:
    ``{stem}.mat`` (:meth:`Result.save_mat`). The tables need the trajectory: a
    metrics-only run raises SimulationError for them.
    """
    out = Path(out_dir)
    metrics = compute_metrics(result, settle_time=settle_time)
    metrics["timings"] = dict(result.timings)
    metrics["solver"] = dict(result.solver)
    metrics["stats"] = dict(result.stats)
    metrics["scenario"] = result.metadata.get("scenario")
    metrics["inverse"] = result.metadata.get("inverse")
    files = {"netcdf": str(result.save_netcdf(out / f"{stem}.nc"))}
    if csv:
        files["csv"] = str(result.save_csv(out / f"{stem}.csv"))
    if wide_csv:
        files["wide_csv"] = str(result.save_csv(out / f"{stem}-wide.csv", wide=True))
    if mat:
        files["mat"] = str(result.save_mat(out / f"{stem}.mat"))
    name = "metrics.json" if stem == "result" else f"{stem}-metrics.json"
    metrics["files"] = files
    write_json(out / name, metrics)
    return metrics
