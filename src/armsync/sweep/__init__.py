"""Sweeps: many runs of one scenario (Monte Carlo, gain maps, schedule seeds, channel
parameters of the networked law), chunked, resumable, one Parquet row per run."""

from armsync.sweep.run import TRAFFIC_COLUMNS, chunk_metrics, plan_sweep, run_sweep, traffic_columns
from armsync.sweep.spec import CHANNEL_PARAMS, Vary, parse_vary

__all__ = ["CHANNEL_PARAMS", "TRAFFIC_COLUMNS", "Vary", "chunk_metrics", "parse_vary",
           "plan_sweep", "run_sweep", "traffic_columns"]
