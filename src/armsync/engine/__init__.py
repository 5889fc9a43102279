"""The engine: the closed loop on the fast row layout, the segmented compiled solve, the
stop conditions and statuses, single runs and batches."""

from armsync.engine.batch import MODES, VARIABLE_FIELDS, BatchResult, Variation, simulate_batch
from armsync.engine.closed_loop import (Network, Problem, closed_loop, jacobian_measures,
                                        metric_signals)
from armsync.engine.options import ERROR_NORMS, METHODS, SAVE_MODES, SOLVERS, SolverOptions
from armsync.engine.single import save_times, simulate, singular_start
from armsync.engine.solve import clear_compiled, compile_once

__all__ = [
    "BatchResult",
    "ERROR_NORMS",
    "MODES",
    "VARIABLE_FIELDS",
    "Variation",
    "simulate_batch",
    "Network",
    "Problem",
    "SAVE_MODES",
    "METHODS",
    "SOLVERS",
    "SolverOptions",
    "clear_compiled",
    "closed_loop",
    "compile_once",
    "jacobian_measures",
    "metric_signals",
    "save_times",
    "simulate",
    "singular_start",
]
