"""Sweeps: many runs of one scenario (Monte Carlo, gain maps, schedule seeds), chunked,
resumable, one Parquet row per run."""

from armsync.sweep.run import chunk_metrics, plan_sweep, run_sweep
from armsync.sweep.spec import Vary, parse_vary

__all__ = ["Vary", "chunk_metrics", "parse_vary", "plan_sweep", "run_sweep"]
