"""The HTML report of a sweep folder (``armsync batch ... --out DIR``).

:func:`sweep_context` reads DIR/sweep.json (what ran) and the table of one row per run
(DIR/runs.parquet, or the chunks written so far of a sweep that has not finished), for
``templates/sweep.html.j2``: what varied, status counts, histograms and quantiles of the
main metrics, the main metric against each varied value, and the worst runs.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.ticker import MaxNLocator

from armsync.errors import ArmsyncError
from armsync.plots import blank_figure
from armsync.report.html_common import figure_entry, figure_uri, number
from armsync.sweep import TRAFFIC_COLUMNS

# The metrics of a run's row (armsync.sweep.chunk_metrics), in the order shown; traffic
# columns follow where the law logs them.
METRICS = (("max_error_after_t0", "max error after T0 [m]"),
           ("rms_error_after_t0", "RMS error after T0 [m]"),
           ("final_error", "final error [m]"),
           ("control_effort", "control effort"),
           ("min_manipulability", "min |det J|"),
           ("passages", "singular passages"),
           ("t_end", "t at the end [s]"),
           ("num_steps", "solver steps"))
# Columns of every row that are neither a varied value nor a metric.
BOOKKEEPING = {"run", "status", "status_message", "stop_agent", "worst_agent_after_t0",
               "compile_s", "chunk_run_s"}
QUANTILES = (0.0, 0.05, 0.25, 0.5, 0.75, 0.95, 1.0)
WORST = 10            # rows of the worst-runs table
SCATTER_PANELS = 6    # at most this many varied values against the main metric
# A positive metric spanning more than this ratio is binned on a log axis.
LOG_SPAN = 1e3


def sweep_context(folder: Path) -> dict:
    """The template context of a sweep report: ``title``, ``facts`` (what ran), ``varied``
    (one row per varied column), ``statuses`` (counts), ``quantiles``, ``worst`` (a table),
    ``figures`` (histograms, metric against varied values) and ``partial`` (a note when
    the sweep has not finished)."""
    folder = Path(folder)
    try:
        manifest = json.loads((folder / "sweep.json").read_text())
    except json.JSONDecodeError as exc:
        raise ArmsyncError(f"{str(folder / 'sweep.json')!r} is not valid JSON: {exc}") from None
    table, partial = _table(folder, manifest)
    metrics = [(k, label) for k, label in METRICS if k in table.columns]
    metrics += [(k, k.replace("_", " ")) for k in TRAFFIC_COLUMNS if k in table.columns]
    varied = [c for c in table.columns if c not in BOOKKEEPING and c not in dict(metrics)
              and c not in TRAFFIC_COLUMNS]
    spread = [(k, label) for k, label in metrics if np.unique(_finite(table[k])).size > 1]
    constant = [f"{label} {_constant(table[k])}" for k, label in metrics
                if (k, label) not in spread]
    figures = []
    if spread:
        figures.append(figure_entry(
            "distributions", figure_uri(histograms(table, spread)),
            "histograms of the main metrics over the runs (stacked by status; non-finite "
            "values left out, counted in the quantile table)"
            + (f"; the same in every run: {', '.join(constant)}" if constant else "")))
    main = "max_error_after_t0" if "max_error_after_t0" in table.columns else metrics[0][0]
    if varied:
        figures.append(figure_entry(
            "against the varied values",
            figure_uri(scatter(table, varied[:SCATTER_PANELS], main, dict(metrics)[main])),
            f"{dict(metrics)[main]} of each run against each varied value"
            + (f" (the first {SCATTER_PANELS})" if len(varied) > SCATTER_PANELS else "")))
    counts = table["status"].value_counts()
    return dict(
        kind="sweep",
        title=f"sweep of {manifest.get('scenario', '?')}",
        facts=_facts(manifest, len(table)),
        varies=manifest.get("varies", []),
        varied=[_varied_row(table[c], c) for c in varied],
        statuses=[[str(k), str(int(v)), f"{100 * v / len(table):.3g} %"]
                  for k, v in counts.items()],
        all_ok=bool((table["status"] == "ok").all()),
        quantile_header=["metric", "finite"] + [f"{100 * q:g} %" for q in QUANTILES]
        + ["mean"],
        quantiles=[quantile_row(table[k], label) for k, label in metrics],
        worst_header=["run", "status"] + varied + [label for _, label in metrics[:4]]
        + ["why it stopped"],
        worst=worst_rows(table, varied, [k for k, _ in metrics[:4]], main),
        figures=figures,
        partial=partial,
        versions=manifest.get("versions") or {},
    )


def _table(folder: Path, manifest: dict):
    """(the runs table, a note or None): runs.parquet, else the chunks so far."""
    import pandas as pd

    joined = folder / "runs.parquet"
    if joined.is_file():
        return _read(joined, "rewrite it from the chunks"), None
    chunks = sorted((folder / "chunks").glob("chunk-*.parquet"))
    if not chunks:
        raise ArmsyncError(f"{str(folder)!r}: sweep.json but no runs.parquet and no chunks: "
                           "the sweep has not run a chunk yet; rerun `armsync batch` with "
                           "the same --out to resume")
    table = pd.concat([_read(p, "run that chunk again") for p in chunks], ignore_index=True)
    return table, (f"unfinished sweep: {len(table)} of {manifest.get('n_runs', '?')} runs "
                   f"({len(chunks)} of {manifest.get('n_chunks', '?')} chunks); rerun "
                   "`armsync batch` with the same --out to finish it")


def _read(path: Path, repair: str):
    """A Parquet table of the sweep, or ArmsyncError naming the file where it is cut short
    (a copy or a disk that filled up) or not Parquet: ``repair`` says what rerunning the
    sweep does about it."""
    import pandas as pd
    import pyarrow as pa

    try:
        return pd.read_parquet(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise ArmsyncError(
            f"{str(path)!r} ({path.stat().st_size:,} bytes) is not a readable Parquet table "
            f"(truncated or damaged: {exc}); expected the table `armsync batch` writes; "
            f"rerun `armsync batch` with the same scenario, --vary and --out to {repair}"
        ) from None


def _facts(manifest: dict, rows: int) -> list[dict]:
    rows_out = []

    def add(label, value):
        rows_out.append(dict(label=label, value=value))

    add("scenario", f"{manifest.get('scenario')} ({manifest.get('source')})")
    add("runs", f"{rows} ({manifest.get('runs_per_point', 1)} per grid point)")
    add("seed", str(manifest.get("seed")))
    add("mode, chunks", f"{manifest.get('mode')}, {manifest.get('n_chunks')} of "
        f"{manifest.get('chunk_size')} runs, {manifest.get('workers', 1)} worker(s)")
    if manifest.get("redrawn_starts"):
        add("initial angles redrawn (too close to singular)", str(manifest["redrawn_starts"]))
    if manifest.get("wall_s") is not None:
        add("wall time", f"{number(manifest['wall_s'], 3)} s")
    solver = manifest.get("solver") or {}
    if solver:
        add("solver", ", ".join(f"{k} {v}" for k, v in solver.items() if v is not None))
    return rows_out


def _constant(column) -> str:
    """'= value' of a column whose finite values are all equal ('n/a' if none is)."""
    finite = _finite(column)
    return f"= {number(finite[0])}" if finite.size else "n/a"


def _varied_row(column, name: str) -> list[str]:
    values = np.asarray(column, dtype=float)
    return [name, str(np.unique(values).size), number(np.nanmin(values)),
            number(np.nanmax(values))]


def quantile_row(column, label: str) -> list[str]:
    """label, finite count, the :data:`QUANTILES` and the mean of a metric's column."""
    values = np.asarray(column, dtype=float)
    finite = values[np.isfinite(values)]
    if not finite.size:
        return [label, f"0 of {values.size}"] + ["n/a"] * (len(QUANTILES) + 1)
    return ([label, f"{finite.size} of {values.size}"]
            + [number(v) for v in np.quantile(finite, QUANTILES)] + [number(finite.mean())])


def worst_rows(table, varied: list[str], shown: list[str], main: str) -> list[list[str]]:
    """The :data:`WORST` worst runs: stopped runs first (earliest stop first), then by
    ``main`` (largest first; a missing value counts as the worst)."""
    ok = (table["status"] == "ok").to_numpy()
    score = np.nan_to_num(np.asarray(table[main], dtype=float), nan=np.inf)
    t_end = np.asarray(table["t_end"], dtype=float) if "t_end" in table else np.zeros(len(ok))
    order = np.lexsort((-score, np.where(ok, np.inf, t_end), ok))[:WORST]
    rows = []
    for i in order:
        row = table.iloc[int(i)]
        rows.append([str(int(row["run"])), str(row["status"])]
                    + [number(row[c]) for c in varied] + [number(row[c]) for c in shown]
                    + ["" if row["status"] == "ok" else str(row.get("status_message", ""))])
    return rows


def _finite(values) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    return values[np.isfinite(values)]


def histograms(table, metrics: list[tuple[str, str]]):
    """A Figure with one histogram per metric, runs stacked by status."""
    count = len(metrics)
    ncols = min(count, 3)
    nrows = -(-count // ncols)
    fig = blank_figure(figsize=(4.2 * ncols, 3.0 * nrows + 0.4))
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    statuses = list(table["status"].value_counts().index)
    colors = {s: ("C0" if s == "ok" else f"C{k + 3}") for k, s in enumerate(statuses)}
    for ax, (key, label) in zip(axes, metrics):
        everything = _finite(table[key])
        groups = [_finite(table.loc[table["status"] == s, key]) for s in statuses]
        log = (everything.size and everything.min() > 0
               and everything.max() / everything.min() > LOG_SPAN)
        if not everything.size:
            ax.text(0.5, 0.5, "no finite value", ha="center", va="center",
                    transform=ax.transAxes)
        else:
            lo, hi = everything.min(), everything.max()
            if hi == lo:
                lo, hi = lo - 0.5 * max(abs(lo), 1e-12), hi + 0.5 * max(abs(hi), 1e-12)
            bins = (np.geomspace(lo, hi, 21) if log else np.linspace(lo, hi, 21))
            ax.hist(groups, bins=bins, stacked=True, color=[colors[s] for s in statuses],
                    label=statuses)
            if log:
                ax.set_xscale("log")
            else:
                ax.xaxis.set_major_locator(MaxNLocator(5))
                ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4))
        ax.set(xlabel=label, ylabel="runs")
        ax.grid(True, alpha=0.3)
    for ax in axes[count:]:
        ax.set_visible(False)
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside upper center", ncols=len(labels),
                   fontsize="small", title="status")
    return fig


def scatter(table, varied: list[str], key: str, label: str):
    """A Figure of ``key`` against each varied column, one panel each, stopped runs red."""
    count = len(varied)
    ncols = min(count, 3)
    nrows = -(-count // ncols)
    fig = blank_figure(figsize=(4.2 * ncols, 3.2 * nrows))
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    ok = (table["status"] == "ok").to_numpy()
    y = np.asarray(table[key], dtype=float)
    for ax, name in zip(axes, varied):
        x = np.asarray(table[name], dtype=float)
        ax.plot(x[ok], y[ok], "o", ms=4, color="C0", label="ok")
        if (~ok).any():
            ax.plot(x[~ok], y[~ok], "x", ms=6, color="C3", label="stopped")
        ax.set(xlabel=name, ylabel=label)
        ax.grid(True, alpha=0.3)
    for ax in axes[count:]:
        ax.set_visible(False)
    axes[0].legend(fontsize="small")
    return fig
