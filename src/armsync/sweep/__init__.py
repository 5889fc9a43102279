"""Sweeps: many runs of one scenario (Monte Carlo, gain maps, schedule seeds, channel
parameters of the networked law), chunked, on Dask distributed or in this process,
resumable from checked chunk files, one Parquet row per run."""

from armsync.sweep.metrics import TRAFFIC_COLUMNS, chunk_metrics, traffic_columns
from armsync.sweep.plan import SweepPlan, plan_sweep
from armsync.sweep.progress import format_summary, sweep_statistics
from armsync.sweep.rows import scenario_of_row
from armsync.sweep.run import DEFAULT_CHUNK, FIRST_PASS_STEPS, chunk_layout, run_sweep
from armsync.sweep.spec import CHANNEL_PARAMS, Vary, parse_vary
from armsync.sweep.tasks import run_chunk

__all__ = ["CHANNEL_PARAMS", "DEFAULT_CHUNK", "FIRST_PASS_STEPS", "TRAFFIC_COLUMNS",
           "SweepPlan", "Vary", "chunk_layout", "chunk_metrics", "format_summary",
           "parse_vary", "plan_sweep", "run_chunk", "run_sweep", "scenario_of_row",
           "sweep_statistics", "traffic_columns"]
