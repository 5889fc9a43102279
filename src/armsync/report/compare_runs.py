"""``armsync compare RUN_A RUN_B ...``: saved runs side by side, read from their folders.

Nothing is rerun: each folder's ``result.nc`` is read back (:func:`armsync.result_io.load_result`)
and its scenario rebuilt from the TOML text the file carries (for the schedule of its
streamed channels). Every run's metrics are recomputed at one common T0, so the differences
compare like with like; the first run is the reference of the differences. Writes
``compare.json``, ``compare.md`` (the table) and ``compare.png``/``compare.pdf`` (the worst
agent's error and the cumulative messages of every run, on a shared time axis).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from armsync.errors import ArmsyncError
from armsync.io import write_json, write_text_atomic
from armsync.plots import plot_compare
from armsync.report.compare import common_settle_time, compare_row, cumulative_messages

RESULT_FILE = "result.nc"
# The quantities whose differences are tabled: (row key, label, unit), traffic per kind.
DIFFERENCES = (
    ("max_error_after_t0", "max error after T0", "m"),
    ("final_error", "final error", "m"),
    ("control_effort", "control effort", "N2 m2 s"),
    ("traffic.leader", "leader traffic", "share of the stream"),
    ("traffic.neighbour", "neighbour traffic", "share of the stream"),
    ("messages_sent", "messages sent", "1"),
    ("status_t", "end of the run", "s"),
)


def is_run_folder(path) -> bool:
    """True for a folder holding a run's ``result.nc`` (what ``armsync run`` writes)."""
    return (Path(path) / RESULT_FILE).is_file()


def compare_runs(folders: Sequence, out_dir, *, settle_time: float | None = None) -> dict:
    """Read every run folder, recompute the metrics at one T0, write the comparison into
    ``out_dir``; returns the report: ``settle_time``, ``note``, ``runs`` (one row each, as
    in ``armsync compare`` of scenarios), ``differences`` (each quantity of
    :data:`DIFFERENCES`: its value per run, and run - first and run / first) and ``files``."""
    from armsync.result_io import load_result, scenario_from_result

    if len(folders) < 2:
        raise ArmsyncError(f"compare: {len(folders)} run folder given; expected at least 2")
    loaded = []
    for folder in folders:
        if not is_run_folder(folder):
            raise ArmsyncError(f"compare: {str(folder)!r} is not a run folder (no {RESULT_FILE})")
        result = load_result(folder)
        loaded.append((result, scenario_from_result(result)))
    # The rebuilt scenarios hold each run's own T0 and horizon: the same rule as a
    # comparison of scenarios.
    t0, note = common_settle_time([sc for _, sc in loaded], settle_time)
    labels = _labels(folders)
    rows = []
    for label, folder, (result, scenario) in zip(labels, folders, loaded):
        row = compare_row(label, scenario, result, t0)
        row["folder"] = str(folder)
        row["status_t"] = float(result.status.t)
        rows.append(row)
    out = Path(out_dir)
    items = [(label, result, cumulative_messages(scenario, result))
             for label, (result, scenario) in zip(labels, loaded)]
    figures = [plot_compare(items, out / f"compare.{fmt}", settle_time=t0)
               for fmt in ("png", "pdf")]
    report = dict(settle_time=t0, note=note, runs=rows, differences=differences(rows),
                  files=dict(json=str(out / "compare.json"), table=str(out / "compare.md"),
                             figures=", ".join(str(f) for f in figures)))
    write_text_atomic(out / "compare.md", format_differences(report) + "\n")
    write_json(out / "compare.json", report)
    return report


def _labels(folders: Sequence) -> list[str]:
    """Folder names, a repeated one numbered (``name #2``)."""
    seen: dict[str, int] = {}
    out = []
    for folder in folders:
        name = Path(folder).resolve().name
        seen[name] = seen.get(name, 0) + 1
        out.append(name if seen[name] == 1 else f"{name} #{seen[name]}")
    return out


def _value(row: dict, key: str):
    if key.startswith("traffic."):
        return (row["traffic"] or {}).get(key.split(".", 1)[1])
    return row.get(key)


def differences(rows: list[dict]) -> list[dict]:
    """Each quantity of :data:`DIFFERENCES`: ``values`` per run, ``minus_first`` (run -
    first) and ``over_first`` (run / first; None where the first is 0 or a value is
    missing)."""
    table = []
    for key, label, unit in DIFFERENCES:
        values = [_value(r, key) for r in rows]
        ref = values[0]
        known = ref is not None and math.isfinite(ref)
        table.append(dict(
            quantity=key, label=label, unit=unit, values=values,
            minus_first=[None if v is None or not known else v - ref for v in values],
            over_first=[None if v is None or not known or ref == 0 else v / ref
                        for v in values]))
    return table


def _num(value) -> str:
    return "n/a" if value is None or not math.isfinite(value) else f"{value:.4g}"


def format_differences(report: dict) -> str:
    """A Markdown table: one row per quantity, per run its value and (after the first) its
    ratio to the first run; the runs' status line under it."""
    runs = report["runs"]
    header = ["quantity", "unit"] + [
        r["name"] if k == 0 else f"{r['name']} (/ {runs[0]['name']})"
        for k, r in enumerate(runs)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for d in report["differences"]:
        cells = [d["label"], d["unit"]]
        for k, (v, ratio) in enumerate(zip(d["values"], d["over_first"])):
            ratio_text = "" if ratio is None or not math.isfinite(ratio) else f" ({ratio:.4g}x)"
            cells.append(_num(v) if k == 0 else _num(v) + ratio_text)
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(f"T0 = {report['settle_time']:g} s for every run"
                 + (f"; note: {report['note']}" if report.get("note") else ""))
    for r in runs:
        lines.append(f"- {r['name']} ({r['folder']}): {r['scenario']}, {r['law']} law, "
                     f"{r['inverse']} inverse, status {r['status']}"
                     + ("" if r["status"] == "ok" else f" at t = {r['status_t']:.6g} s: "
                                                       f"{r['status_message']}"))
    return "\n".join(lines)
