"""A sweep's row as a scenario: :func:`scenario_of_row` rebuilds the scenario one run of a
sweep solved, from the sweep's folder alone, so that it can be rerun, inspected or changed
like any other (``armsync run``, :meth:`Scenario.replace`).

Every varied column of ``runs.parquet`` is named by the dotted TOML path of the value it
holds (``control.k``, ``control.k[2]``, ``control.lambda``, ``desired.params.a``,
``agents[1].q0[2]``, ``schedule.seed``, ``control.leader.threshold``), and holds the value
the run used, so the row's scenario is the sweep's (``sweep.json``'s ``sweep.scenario``,
the table every worker rebuilt it from) with each varied column set through
:meth:`Scenario.replace`, validated as a file is.
"""

from __future__ import annotations

import json
from pathlib import Path

from armsync.errors import ArmsyncError, ScenarioError
from armsync.scenario.schema import Scenario, scenario_from_dict
from armsync.sweep.chunks import SWEEP_FILE

__all__ = ["row_changes", "scenario_of_row"]


def row_changes(row: dict, *, max_steps: int) -> dict:
    """The :meth:`Scenario.replace` changes that make the sweep's scenario the one of
    ``row`` (a runs.parquet row as a dict): every varied column (a column whose name is a
    dotted path) at its value, ``schedule.seed`` as the integer the run used (the nearest
    to a drawn value), and ``solver.max_steps``: the sweep's budget ``max_steps``, or the
    row's ``step_budget`` where the run spent it (status ``max_steps``: a straggler
    re-queued with a time budget stops where that budget did)."""
    changes = {}
    for column, value in row.items():
        if "." not in column:  # run, status, the metrics: no path
            continue
        value = value.item() if hasattr(value, "item") else value
        changes[column] = int(round(value)) if column == "schedule.seed" else value
    budget = max_steps
    if row.get("status") == "max_steps" and row.get("step_budget") is not None:
        budget = int(row["step_budget"])
    changes["solver.max_steps"] = int(budget)
    return changes


def scenario_of_row(folder, run: int) -> Scenario:
    """The scenario that run ``run`` (the ``run`` column, from 0) of the sweep in ``folder``
    solved. Solved as the sweep solved it (a member of a batch of its chunk's width, with
    ``save = "metrics"`` and the row's ``step_budget``) it gives the row's values bit for
    bit; alone (:func:`armsync.scenario.run_scenario`) it is the same run up to the
    round-off by which a vmapped solve differs from a single one (states within 1e-9,
    tests/test_batch.py). ``mode = "stack"`` solves a chunk as one system (shared steps),
    so its rows are not each a run alone. The row comes from ``runs.parquet``, or from the
    chunks of a sweep that has not finished (a straggler's re-run row over its first
    pass's). Raises ArmsyncError for a folder that is not a sweep's, or a run it does not
    hold."""
    import pandas as pd

    folder = Path(folder)
    try:
        manifest = json.loads((folder / SWEEP_FILE).read_text())
        identity = manifest["sweep"]
        raw, source = identity["scenario"], identity.get("source")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ArmsyncError(f"{str(folder)!r}: not a sweep's folder with a readable "
                           f"{SWEEP_FILE} ({type(exc).__name__}: {exc}); expected the --out "
                           "folder of `armsync batch`") from None
    table = folder / "runs.parquet"
    parts = [table] if table.is_file() else sorted((folder / "chunks").glob("*.parquet"))
    try:
        rows = pd.concat([pd.read_parquet(p) for p in parts], ignore_index=True) \
            if parts else pd.DataFrame({"run": []})
    except Exception as exc:  # pyarrow's errors for a cut or damaged file
        raise ArmsyncError(f"{str(folder)!r}: its runs table cannot be read "
                           f"({type(exc).__name__}: {exc}); rerun `armsync batch` with the "
                           "same --out to rewrite it") from None
    # a straggler's re-run row (requeued) replaces its chunk's first-pass row
    if "requeued" in rows:
        rows = rows.sort_values("requeued", kind="stable")
    match = rows[rows["run"] == run]
    if match.empty:
        raise ScenarioError(f"run {run!r}: the sweep in {str(folder)!r} has no such run; "
                            f"expected one of 0..{len(set(rows['run'])) - 1}")
    row = match.iloc[-1].to_dict()
    base = scenario_from_dict(raw, source_name=str(source or "<dict>"))
    return base.replace(row_changes(row, max_steps=int(identity["max_steps"])))
