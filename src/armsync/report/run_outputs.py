"""Write the outputs of one run into a folder: result.nc, metrics.json and, on request,
result.csv (long), result-wide.csv (wide) and result.mat; :func:`write_run_folder` writes
them, and the figures, as one unit with a manifest."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

from armsync.io import clean_leftovers, staged_folder, write_json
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
    total = summary.get("total")
    if total and total.get("channels"):
        line += (f"; all {total['channels']} channels together "
                 f"{format_percent(total['traffic'])} %")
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

    Each file is replaced atomically, one after the other, beside whatever else the folder
    holds (several runs share a reproduction's folder through ``stem``); for a folder that
    is one run, written as one unit, see :func:`write_run_folder`.
    """
    out = Path(out_dir)
    metrics = run_metrics(result, settle_time=settle_time)
    files = write_data_files(result, out, csv=csv, wide_csv=wide_csv, mat=mat, stem=stem)
    metrics["files"] = {kind: str(path) for kind, path in files.items()}
    write_json(out / metrics_name(stem), metrics)
    return metrics


def metrics_name(stem: str) -> str:
    """The metrics file of a run saved under ``stem``: metrics.json or STEM-metrics.json."""
    return "metrics.json" if stem == "result" else f"{stem}-metrics.json"


def run_metrics(result: Result, *, settle_time: float) -> dict:
    """The content of metrics.json but ``files``: :func:`armsync.metrics.compute_metrics`
    plus the run's timings, solver, stats, scenario name and inverse."""
    metrics = compute_metrics(result, settle_time=settle_time)
    metrics["timings"] = dict(result.timings)
    metrics["solver"] = dict(result.solver)
    metrics["stats"] = dict(result.stats)
    metrics["scenario"] = result.metadata.get("scenario")
    metrics["inverse"] = result.metadata.get("inverse")
    return metrics


def write_data_files(result: Result, out: Path, *, csv: bool, wide_csv: bool, mat: bool,
                     stem: str = "result") -> dict[str, Path]:
    """Write ``{stem}.nc`` and the tables asked for into ``out`` (:func:`write_run`);
    returns their paths by kind (netcdf, csv, wide_csv, mat)."""
    files = {"netcdf": result.save_netcdf(out / f"{stem}.nc")}
    if csv:
        files["csv"] = result.save_csv(out / f"{stem}.csv")
    if wide_csv:
        files["wide_csv"] = result.save_csv(out / f"{stem}-wide.csv", wide=True)
    if mat:
        files["mat"] = result.save_mat(out / f"{stem}.mat")
    return files


def write_run_folder(result: Result, out_dir, *, settle_time: float, csv: bool = False,
                     wide_csv: bool = False, mat: bool = False,
                     extra: Callable[[Path], object] | None = None,
                     log: Callable[[str], object] | None = None) -> dict:
    """Write a run's folder ``out_dir`` as one unit: :func:`write_run`'s files (and what
    ``extra(folder)`` writes into the folder it is given, e.g. the figures) are made in a
    temporary sibling ``.OUT.tmp-XXXX``, listed in ``manifest.json`` (every file, its size
    and SHA-256) and swapped in whole (:func:`armsync.io.staged_folder`): a reader, or a
    kill at any point, finds the previous folder whole or the new one whole, and no file of
    the previous run stays beside the new ones.

    What a killed earlier write of ``out_dir`` left (temporary folders and files) is removed
    first, and said through ``log``. Returns :func:`write_run`'s metrics dict, its
    ``files`` naming the paths in ``out_dir`` (plus ``manifest``).
    """
    out = Path(out_dir)
    removed = clean_leftovers(out)
    if removed and log is not None:
        log(f"removed what an interrupted earlier write left: "
            f"{', '.join(str(p) for p in removed)}")
    metrics = run_metrics(result, settle_time=settle_time)
    with staged_folder(out) as staging:
        files = write_data_files(result, staging, csv=csv, wide_csv=wide_csv, mat=mat)
        # the paths the files will have once the folder is swapped in
        metrics["files"] = {kind: str(out / path.name) for kind, path in files.items()}
        write_json(staging / metrics_name("result"), metrics)
        if extra is not None:
            extra(staging)
    return metrics


# The per-agent float64 series of result.nc at each saved instant, besides the joint and
# task vectors: the error, the effort and |det J| (the "metrics" save keeps only these).
PER_AGENT_SCALARS = 3


def estimate_result_bytes(*, t_span: tuple[float, float], save_dt: float, n_agents: int,
                          n_dof: int, task_dim: int, save: str = "trajectory") -> int:
    """The size of a run's result.nc in bytes, estimated as saved instants x agents x
    variables x 8 bytes (float64), without compression or the small per-run tables.

    Variables of an agent at an instant: ``PER_AGENT_SCALARS`` (error, effort, |det J|),
    plus, for ``save = "trajectory"``, q, dq, u and the coupling (``n_dof`` each) and x
    (``task_dim``); each instant also holds t and x_d. The estimate matched the files of
    the built-ins within a few percent (h5netcdf writes float64 uncompressed).
    """
    t0, t1 = t_span
    instants = math.floor((t1 - t0) / save_dt) + 2  # the grid, t1 and a stop instant
    per_agent = PER_AGENT_SCALARS + (4 * n_dof + task_dim if save == "trajectory" else 0)
    per_instant = n_agents * per_agent + (task_dim + 1 if save == "trajectory" else 1)
    return 8 * instants * per_instant


# The other files of a run folder as multiples of result.nc's estimate, measured on
# paper-fig5 (damped, 2001 instants: result.nc 1.36 MB, result.csv 1.30, result-wide.csv
# 2.13, result.mat 0.92 for an estimate of 1.30) and rounded up: text grows with the digits
# of each float, so the ratios carry a margin.
FILE_RATIOS = {"csv": 1.5, "wide_csv": 2.5, "mat": 1.0}
# What every folder holds besides (metrics.json, manifest.json: 20 kB for the built-ins)
# and what --figures adds
# (PNG figures and arms.png: 1-3 MB for the built-ins) [bytes], and the margin on the sum.
FOLDER_EXTRA_BYTES, FIGURES_BYTES, SPACE_MARGIN = 1e5, 1e7, 1.2


def estimate_folder_bytes(result_bytes: float, *, csv: bool = False, wide_csv: bool = False,
                          mat: bool = False, figures: bool = False) -> float:
    """The bytes a run folder needs on disk, from result.nc's estimate
    (:func:`estimate_result_bytes`) and the files asked for (``FILE_RATIOS``), with
    ``SPACE_MARGIN``: compared with the free space before simulating."""
    asked = dict(csv=csv, wide_csv=wide_csv, mat=mat)
    total = result_bytes * (1 + sum(FILE_RATIOS[k] for k, on in asked.items() if on))
    return SPACE_MARGIN * (total + FOLDER_EXTRA_BYTES + (FIGURES_BYTES if figures else 0))


def format_bytes(size: float) -> str:
    """A size in bytes for a message: 6.1e9 -> '6.1 GB', 2048 -> '2 kB' (powers of 1000)."""
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if size >= scale:
            return f"{size / scale:.3g} {unit}"
    return f"{size:.0f} B"
