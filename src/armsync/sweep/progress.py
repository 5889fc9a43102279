"""What a sweep tells while it runs and when it ends.

:class:`SweepProgress` counts runs done (this call and before), running and failed (a status
other than ``ok``) as tasks finish, and the rate over the runs solved in this call only:
resumed chunks count as done but not as work, so a resume never reports millions of runs
per second. :func:`sweep_statistics` gives the end summary: the quantiles of the main
metrics, the worst runs and the status counts; :func:`format_summary` prints it.
"""

from __future__ import annotations

import time

import numpy as np

# The metrics summarised by quantiles, in the order printed.
SUMMARY_METRICS = ("max_error_after_t0", "rms_error_after_t0", "final_error",
                   "control_effort", "min_manipulability", "num_steps", "t_end")
QUANTILES = (0.0, 0.05, 0.5, 0.95, 1.0)
WORST_RUNS = 10
WORST_BY = "max_error_after_t0"


class SweepProgress:
    """A tqdm bar over the sweep's runs, fed as tasks finish (:meth:`finished`).

    The postfix shows the runs running (tasks started, not finished, times their size),
    failed (done with a status other than ``ok``) and the runs per second of this call's own
    work; ``log`` gets a line instead where the bar is off (``enabled=False``), at most
    every ``log_every`` seconds."""

    def __init__(self, total: int, *, resumed: int = 0, resumed_failed: int = 0,
                 enabled: bool = True, log=None, log_every: float = 10.0):
        from tqdm import tqdm

        from armsync.engine.progress import progress_stream

        self.total, self.resumed = int(total), int(resumed)
        self.done, self.failed, self.running = self.resumed, int(resumed_failed), 0
        self.start = time.perf_counter()
        self.log, self.log_every, self.last_log = log, log_every, self.start
        self.bar = tqdm(total=self.total, initial=self.resumed, unit="run", disable=not enabled,
                        file=progress_stream(),
                        desc="armsync batch",
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} "
                                   "[{elapsed}<{remaining}{postfix}]")
        self.bar.set_postfix_str(self.postfix(), refresh=False)

    @property
    def solved(self) -> int:
        """Runs solved in this call."""
        return self.done - self.resumed

    def rate(self) -> float:
        """Runs per second of this call's work (0 before any)."""
        elapsed = time.perf_counter() - self.start
        return self.solved / elapsed if elapsed > 0 and self.solved else 0.0

    def postfix(self) -> str:
        return f"running {self.running}, failed {self.failed}, {self.rate():.3g} runs/s"

    def finished(self, runs: int, failed: int, running: int) -> None:
        """A task ended with ``runs`` rows done, ``failed`` of them not ``ok``;
        ``running`` runs are in tasks still under way."""
        self.done += runs
        self.failed += failed
        self.running = running
        self.bar.set_postfix_str(self.postfix(), refresh=False)
        self.bar.update(runs)
        now = time.perf_counter()
        if self.log is not None and self.bar.disable and now - self.last_log >= self.log_every:
            self.last_log = now
            self.log(self.line())

    def line(self) -> str:
        return (f"{self.done}/{self.total} runs done ({self.resumed} resumed), running "
                f"{self.running}, failed {self.failed}, {self.rate():.3g} runs/s")

    def close(self) -> dict:
        """Close the bar; returns this call's work: runs_solved, runs_resumed, work_s,
        runs_per_s (None when nothing was solved)."""
        self.bar.close()
        wall = time.perf_counter() - self.start
        return dict(runs_solved=self.solved, runs_resumed=self.resumed, work_s=wall,
                    runs_per_s=self.solved / wall if self.solved and wall > 0 else None)


def sweep_statistics(table, varied: list[str]) -> dict:
    """The end summary of a sweep's table (one row per run): ``status_counts``,
    ``quantiles`` {metric: {"0%": .., "5%": .., "50%": .., "95%": .., "100%": ..}} of the
    :data:`SUMMARY_METRICS` over the runs where they are finite (with ``n`` of them), and
    ``worst_runs``: the :data:`WORST_RUNS` runs of largest ``max_error_after_t0``, each with
    its run index, status, metrics and the ``varied`` columns."""
    counts = {str(k): int(v) for k, v in table["status"].value_counts().items()}
    quantiles = {}
    for name in SUMMARY_METRICS:
        if name not in table:
            continue
        values = table[name].to_numpy(dtype=float)
        values = values[np.isfinite(values)]
        if values.size == 0:
            quantiles[name] = dict(n=0)
            continue
        qs = np.quantile(values, QUANTILES)
        quantiles[name] = dict(n=int(values.size), **{f"{q * 100:g}%": float(v)
                                                       for q, v in zip(QUANTILES, qs)})
    keys = [c for c in ("run", "status", WORST_BY, "final_error", "t_end") if c in table]
    keys += [c for c in varied if c in table and c not in keys]
    order = table[WORST_BY].fillna(-np.inf).sort_values(ascending=False, kind="stable")
    worst = table.loc[order.index[:WORST_RUNS], keys]
    worst_runs = [{k: (v.item() if hasattr(v, "item") else v) for k, v in row.items()}
                  for row in worst.to_dict(orient="records")]
    return dict(status_counts=counts, quantiles=quantiles, worst_runs=worst_runs)


def format_summary(summary: dict) -> str:
    """The summary of :func:`armsync.sweep.run_sweep` as text for a terminal: the work of
    this call, the status counts, a table of quantiles and the worst runs."""
    lines = []
    n, work = summary.get("n_runs"), summary.get("work", {})
    solved, resumed = work.get("runs_solved", 0), work.get("runs_resumed", 0)
    rate = work.get("runs_per_s")
    head = f"{n} runs of {summary.get('scenario')}: {solved} solved in {work.get('work_s', 0):.2f} s"
    head += f" ({rate:,.3g} runs/s)" if rate else ""
    if resumed:
        head += f", {resumed} resumed from the folder"
    lines.append(head)
    workers = summary.get("n_workers")
    lines.append(f"{summary.get('n_chunks')} chunks of {summary.get('chunk_size')} runs on "
                 f"{workers} worker(s)" + (f"; dashboard {summary['dashboard']}"
                                           if summary.get("dashboard") else ""))
    strag = summary.get("stragglers") or {}
    if strag.get("requeued"):
        lines.append(f"stragglers: {strag['requeued']} re-queued with the full budget "
                     f"(first pass {strag.get('first_pass_steps')} steps)")
    lines.append("status: " + ", ".join(f"{k} {v}" for k, v in
                                        summary.get("status_counts", {}).items()))
    quant = summary.get("quantiles") or {}
    if quant:
        cols = [f"{q * 100:g}%" for q in QUANTILES]
        lines.append(f"{'metric':<20}" + "".join(f"{c:>12}" for c in cols))
        for name, qs in quant.items():
            cells = "".join(f"{qs[c]:>12.4g}" if c in qs else f"{'-':>12}" for c in cols)
            lines.append(f"{name:<20}{cells}")
    worst = summary.get("worst_runs") or []
    if worst:
        lines.append(f"worst runs by {WORST_BY}:")
        for row in worst:
            rest = ", ".join(f"{k} {_short(v)}" for k, v in row.items()
                             if k not in ("run", "status", WORST_BY))
            lines.append(f"  run {row['run']:>7}  {row['status']:<10} "
                         f"{_short(row.get(WORST_BY))}" + (f"  ({rest})" if rest else ""))
    return "\n".join(lines)


def _short(value) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)
