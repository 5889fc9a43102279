"""Write the outputs of one run into a folder: result.nc, metrics.json, result.csv."""

from __future__ import annotations

import json
from pathlib import Path

from armsync.metrics import compute_metrics, json_safe
from armsync.result import Result, write_text_atomic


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
    write_text_atomic(out / name, json.dumps(json_safe(metrics), indent=2) + "\n")
    return metrics
