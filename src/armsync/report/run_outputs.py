"""Write the outputs of one run into a folder: result.nc, metrics.json, result.csv."""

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


def write_run(result: Result, out_dir, *, settle_time: float, csv: bool = False,
              stem: str = "result") -> dict:
    """Save a run and its metrics; returns the metrics dict (with timings and paths)."""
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
    metrics["files"] = files
    name = "metrics.json" if stem == "result" else f"{stem}-metrics.json"
    write_json(out / name, metrics)
    return metrics
