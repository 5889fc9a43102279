"""A sweep's folder: chunk files, the manifest that vouches for them, and the joined table.

Every task of a sweep writes its rows to one Parquet file under ``OUT/chunks/``
(``chunk-NNNNN.parquet`` for a chunk of runs, ``retry-NNNNNNN.parquet`` for a straggler
re-run alone) and returns a *record* of it: row count, schema (column names and Arrow
types), size and sha256 of the file's bytes. The driver keeps the records in ``sweep.json``
(``"chunks"``), with the sweep's identity (:func:`sweep_identity`). A resumed sweep trusts a
file only if it matches its record (:func:`check_file`); anything else is rerun, and a
folder that holds a different sweep is refused naming what differs
(:func:`sweep_differences`).
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np

from armsync.errors import ArmsyncError
from armsync.io import (MANIFEST, TEMP_SUFFIX, atomic_write, file_digest, folder_entries,
                        read_manifest, write_json)

CHUNK_DIR = "chunks"
SWEEP_FILE = "sweep.json"
# What marks a sweep.json as armsync's own: a folder is used for a sweep only when it is
# new, empty, or holds a sweep.json with this schema (sweep_folder_problems).
SWEEP_SCHEMA = "armsync/sweep-folder"
# The temporary files armsync.io.atomic_write leaves when killed (armsync.io.TEMPORARY),
# for the names a sweep writes: the only files a sweep removes (clean_sweep_leftovers).
SWEEP_TEMPORARY = re.compile(r"\.(sweep\.json|runs\.parquet|(chunk-\d{5}|retry-\d{7})"
                             r"\.(parquet|json))\.[a-z0-9_]{8}" + re.escape(TEMP_SUFFIX))
# Columns that describe how a row was computed, not the run: left out of comparisons.
TIMING_COLUMNS = ("compile_s", "chunk_run_s")


def sweep_folder_problems(out) -> list[str]:
    """Why the folder ``out`` cannot hold a sweep: an empty list where it does not exist,
    holds no file (empty folders only), or holds armsync's ``sweep.json`` (with
    ``"schema": SWEEP_SCHEMA``; whether it is *this* sweep is checked against its identity
    later). Otherwise one phrase a problem, naming what is there: a folder of someone
    else's files must never receive chunk files or lose its ``*.tmp`` files, and a run
    folder (``armsync run``) is not a sweep's."""
    out = Path(out)
    if not out.is_dir() or out.is_symlink():
        return [] if not out.exists() and not out.is_symlink() else [f"{out} is not a folder"]
    files, others = folder_entries(out)
    if not files and not others:
        return []
    if SWEEP_FILE in files:
        try:
            record = json.loads((out / SWEEP_FILE).read_text())
        except (OSError, UnicodeDecodeError, ValueError) as err:
            return [f"its sweep.json cannot be read ({err})"]
        if isinstance(record, dict) and record.get("schema") == SWEEP_SCHEMA:
            return []
        return [f"its sweep.json is not armsync's (no \"schema\": \"{SWEEP_SCHEMA}\"; an "
                "older armsync's sweep cannot be resumed)"]
    if MANIFEST in files and read_manifest(out) is not None:
        return ["it is the folder of a run (`armsync run`), not of a sweep"]
    shown = [*files, *others]
    return ["no sweep.json", f"it holds {', '.join(shown[:6])}"
            + (f" and {len(shown) - 6} more" if len(shown) > 6 else "")]


def clean_sweep_leftovers(out) -> list[Path]:
    """Remove the temporary files a killed write of a sweep left in ``out`` and
    ``out/chunks`` (names matching SWEEP_TEMPORARY only: nothing else is touched); returns
    the paths removed."""
    removed = []
    for folder in (Path(out), Path(out) / CHUNK_DIR):
        if not folder.is_dir():
            continue
        for entry in os.scandir(folder):
            if SWEEP_TEMPORARY.fullmatch(entry.name) and entry.is_file(follow_symlinks=False):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
    return removed


def chunk_name(index: int) -> str:
    """The name of chunk ``index`` (its file is ``chunks/NAME.parquet``)."""
    return f"chunk-{index:05d}"


def retry_name(run: int) -> str:
    """The name of the task that re-runs straggler ``run`` alone with the full budget."""
    return f"retry-{run:07d}"


def chunk_path(out, name: str) -> Path:
    """``OUT/chunks/NAME.parquet``."""
    return Path(out) / CHUNK_DIR / f"{name}.parquet"


def frame_schema(path) -> list[list[str]]:
    """[[column, Arrow type], ...] of a Parquet file (raises ``pyarrow.ArrowInvalid`` if
    it is not one)."""
    import pyarrow.parquet as pq

    return [[field.name, str(field.type)] for field in pq.read_schema(path)]


def write_rows(out, name: str, frame) -> dict:
    """Write ``frame`` (a pandas DataFrame, one row per run) to ``chunks/NAME.parquet``
    atomically; returns its record: ``file`` (relative to OUT), ``rows``, ``schema``,
    ``bytes`` and ``sha256`` of exactly the bytes that were renamed into place."""
    record = {}

    def write(tmp):
        frame.to_parquet(tmp, index=False)
        record.update(rows=int(len(frame)), schema=frame_schema(tmp),
                      bytes=os.path.getsize(tmp), sha256=file_digest(tmp))

    path = atomic_write(chunk_path(out, name), write)
    return dict(file=str(path.relative_to(Path(out))), **record)


def record_path(out, name: str) -> Path:
    """The record written beside ``chunks/NAME.parquet`` by the task that wrote it."""
    return chunk_path(out, name).with_suffix(".json")


def write_record(out, name: str, record: dict) -> Path:
    """Write a task's record of its file (:func:`write_rows`'s, with the task's counts)
    beside the file, atomically, right after the file: a client killed before it updated
    sweep.json leaves, for each file done, the record that lets the next run trust it."""
    return write_json(record_path(out, name), record)


def read_record(out, name: str) -> dict | None:
    """The record beside ``chunks/NAME.parquet``, or None if there is none or it does not
    parse (then the file is run again)."""
    path = record_path(out, name)
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None


def check_file(out, record: dict | None, name: str) -> str | None:
    """Why ``chunks/NAME.parquet`` cannot be trusted, or None if it matches ``record``.

    Checked in this order, so that the reason is the most specific one: the file exists;
    the manifest has a record of it; Parquet can read its footer (else: truncated, where it
    is shorter than recorded, or unreadable, with Arrow's message); its row count; its
    schema; its sha256 (any other change of its bytes)."""
    import pyarrow as pa

    path = chunk_path(out, name)
    if not path.exists():
        return "missing"
    if record is None:
        return "not in the manifest (written after the last manifest update)"
    size = path.stat().st_size
    try:
        import pyarrow.parquet as pq

        rows = pq.read_metadata(path).num_rows
        schema = frame_schema(path)
    except (pa.ArrowInvalid, OSError) as exc:
        cause = f"{type(exc).__name__}: {exc}"
        if size < record["bytes"]:
            return f"truncated ({size:,} of {record['bytes']:,} bytes; {cause})"
        return f"unreadable ({cause})"
    if rows != record["rows"]:
        return f"wrong row count ({rows} rows, the manifest says {record['rows']})"
    if schema != record["schema"]:
        mine, theirs = dict(map(tuple, schema)), dict(map(tuple, record["schema"]))
        changed = sorted(set(mine.items()) ^ set(theirs.items()))
        return f"wrong schema (differs in {', '.join(sorted({c for c, _ in changed}))})"
    if file_digest(path) != record["sha256"]:
        return "checksum mismatch (the file changed after it was written)"
    return None


def sweep_identity(*, scenario_raw: dict, source, varies: list, runs: int, seed: int,
                   mode: str, max_steps: int, time_budget: float | None) -> dict:
    """What makes two sweeps the same sweep: every input that changes a row. The chunk
    size, the workers and the first-pass budget are not in it: they change where and when a
    run is solved, not its row (a member of a batch equals its run alone, and a re-queued
    straggler is solved again with the full budget). ``varies``: the
    :class:`armsync.sweep.spec.Vary` specs, kept as their texts (``varies``, for the
    messages) and in full (``vary_specs``: ``linspace(100, 400, 8)`` has values that 6
    digits do not tell apart from others). Returned as it reads back from JSON (lists, no
    NaN or inf), so that a folder's identity compares equal to a new one."""
    from armsync.io import json_text

    raw = dict(scenario=scenario_raw, source=None if source is None else str(source),
                varies=[v.text() for v in varies], vary_specs=[v.exact() for v in varies],
                runs=int(runs), seed=int(seed), mode=mode,
                max_steps=int(max_steps),
                time_budget=None if time_budget is None else float(time_budget))
    return json.loads(json_text(raw))


# The command-line flag of each field of the identity, for the refusal.
IDENTITY_FLAGS = dict(runs="--runs", seed="--seed", mode="--mode", varies="--vary",
                      vary_specs="--vary (values beyond the 6 digits shown)",
                      max_steps="--max-steps", time_budget="--time-budget",
                      source="the scenario file")


def sweep_differences(old: dict, new: dict) -> list[str]:
    """What differs between the folder's sweep ``old`` and this one ``new`` (identities of
    :func:`sweep_identity`), one phrase each, this sweep's value first: ``--runs 20 != 10``,
    ``scenario control.k: [200.0] != [335.0]``. Empty when they are the same sweep."""
    out = []
    for key in new:
        if key == "scenario" or (key == "vary_specs" and old.get("varies") != new["varies"]):
            continue
        if old.get(key) != new[key]:
            out.append(f"{IDENTITY_FLAGS.get(key, key)} {_show(new[key])} != "
                       f"{_show(old.get(key))}")
    a, b = _flat(old.get("scenario") or {}), _flat(new["scenario"])
    for key in sorted(set(a) | set(b)):
        if a.get(key, _ABSENT) != b.get(key, _ABSENT):
            out.append(f"scenario {key}: {_show(b.get(key, _ABSENT))} != "
                       f"{_show(a.get(key, _ABSENT))}")
    return out


class _Absent:
    def __repr__(self):
        return "(unset)"


_ABSENT = _Absent()


def _show(value) -> str:
    if isinstance(value, list) and value and all(isinstance(v, str) for v in value):
        return "[" + ", ".join(value) + "]"
    return repr(value)


def _flat(table: dict, prefix: str = "") -> dict:
    """{"control.k": [...], ...}: a nested table's leaves by dotted path."""
    out = {}
    for key, value in table.items():
        path = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flat(value, path + "."))
        else:
            out[path] = value
    return out


def join_rows(out, names: list[str], retries: dict[int, str]):
    """The sweep's table: the rows of the chunk files ``names``, where each run in
    ``retries`` (run -> retry task name) takes the row of its re-run; sorted by run and
    written atomically to ``OUT/runs.parquet``. Returns the table (a pandas DataFrame)."""
    import pandas as pd

    frames = [pd.read_parquet(chunk_path(out, n)) for n in names]
    table = pd.concat(frames, ignore_index=True)
    if retries:
        again = pd.concat([pd.read_parquet(chunk_path(out, n)) for n in retries.values()],
                          ignore_index=True)
        table = pd.concat([table[~table["run"].isin(list(retries))], again[table.columns]],
                          ignore_index=True)
    table = table.sort_values("run", ignore_index=True)
    runs = table["run"].to_numpy()
    if not np.array_equal(runs, np.arange(runs.size)):
        raise ArmsyncError(f"{out}: the chunk files hold {runs.size} rows, not every run "
                           "once; remove the folder and run the sweep again")
    atomic_write(Path(out) / "runs.parquet", lambda tmp: table.to_parquet(tmp, index=False))
    return table
