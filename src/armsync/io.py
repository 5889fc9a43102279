"""Writing armsync's output files: one way to write a file atomically, one JSON writer.

Every file armsync writes (result.nc, result.csv, metrics.json, figures, Parquet tables,
sweep.json, design and reproduction reports) goes through :func:`atomic_write`, so a reader
never sees a half-written file: it sees the old file or the new one. Every JSON file goes
through :func:`write_json`, which cleans its data with :func:`json_ready` (the one
sanitiser: NumPy to Python, non-finite floats to ``null``) and dumps it with one
configuration (:func:`json_text`), so all of them are strict JSON in the same layout.

A folder that is one unit (a run's result.nc, metrics.json, tables and figures) is built by
:func:`staged_folder` in a temporary sibling, listed in ``manifest.json``
(:func:`write_manifest`) and swapped in whole (:func:`swap_folder`); :func:`clean_leftovers`
removes what a killed earlier write left behind.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import errno
import hashlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

__all__ = ["MANIFEST", "atomic_write", "clean_leftovers", "json_ready", "json_text",
           "manifest_problems", "staged_folder", "swap_folder", "write_json",
           "write_manifest", "write_text_atomic"]

# The one configuration of every JSON file armsync writes (after json_ready).
JSON_INDENT = 2


def atomic_write(path, write: Callable[[str], object]) -> Path:
    """Create ``path`` by calling ``write(tmp)`` on a temporary file, then renaming it.

    ``write`` gets the name (a str) of a new empty file in ``path``'s folder (created with
    its parents if missing) and must write the whole content there. Guarantees:

    - readers never see a partial file: ``path`` is replaced in one ``os.replace`` (atomic
      on one file system, which the temporary file shares), so it holds either its old
      content or all of the new;
    - if ``write`` (or anything before the rename) raises, the temporary file is removed,
      ``path`` is left as it was and the exception propagates;
    - the new file gets the usual permissions (0666 less the umask), not mkstemp's 0600.

    There is no fsync: the guarantee is about concurrent readers, not about surviving a
    power cut. Returns ``path`` as a :class:`~pathlib.Path`.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        # mkstemp creates 0600; results are meant to be shared like any other file.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_text_atomic(path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (:func:`atomic_write`: readers see the old
    file or all of ``text``, never part of it). Returns ``path`` as a Path."""

    def write(tmp):
        with open(tmp, "w") as fh:
            fh.write(text)

    return atomic_write(path, write)


def json_ready(value):
    """A copy of ``value`` that the standard ``json`` module writes as strict JSON.

    - dicts stay dicts (keys: NumPy scalars become Python ones; str, int, float, bool and
      None are kept, for ``json`` to write as it does; any other key becomes ``str(key)``);
    - lists and tuples become lists;
    - NumPy arrays become nested lists, NumPy scalars Python numbers and bools;
    - non-finite floats (NaN, +-inf) become None (``null``), as the docs promise for
      metrics.json;
    - a dataclass instance becomes the dict of its fields, an object with ``to_dict()``
      that dict, a :class:`os.PathLike` its path string;
    - anything else is returned as it is (so ``json`` raises on what it cannot write).

    The input is not modified.
    """
    if isinstance(value, dict):
        return {_json_key(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, (str, int, bool)):
        return value
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return json_ready({f.name: getattr(value, f.name) for f in dataclasses.fields(value)})
    if callable(getattr(value, "to_dict", None)):
        return json_ready(value.to_dict())
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return value


def _json_key(key):
    if isinstance(key, np.generic):
        key = key.item()
    if key is None or isinstance(key, (str, int, float, bool)):
        return key
    return str(key)


def json_text(data) -> str:
    """``data`` as armsync writes JSON: :func:`json_ready`, then ``json.dumps`` with
    indent 2 and ``allow_nan=False`` (strict JSON: raises ValueError rather than write NaN),
    plus a final newline."""
    return json.dumps(json_ready(data), indent=JSON_INDENT, allow_nan=False) + "\n"


def write_json(path, data) -> Path:
    """Write ``data`` to ``path`` as :func:`json_text`, atomically (readers see the old file
    or the whole new one, never part of it). Returns ``path`` as a Path."""
    return write_text_atomic(path, json_text(data))


# --- folders written as one unit -------------------------------------------------------
MANIFEST = "manifest.json"
# The siblings of a folder OUT that a write of it creates: .OUT.tmp-XXXX (the new folder
# being built) and .OUT.old-XXXX (the previous folder, between the swap and its removal).
STAGING_MARK, RETIRED_MARK = ".tmp-", ".old-"
# Linux renameat2(2) flag: exchange two paths in one step.
RENAME_EXCHANGE = 2
AT_FDCWD = -100


def file_digest(path) -> str:
    """The SHA-256 of the file at ``path``, as 64 hex digits."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def write_manifest(folder) -> dict:
    """Write ``folder/manifest.json``: every file below ``folder`` (but the manifest) by its
    path relative to it (``/``-separated, sorted), with its size in bytes and SHA-256.
    Returns the manifest dict ``{"files": {path: {"size": int, "sha256": str}}}``."""
    folder = Path(folder)
    files = {}
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        name = path.relative_to(folder).as_posix()
        if name != MANIFEST:
            files[name] = {"size": path.stat().st_size, "sha256": file_digest(path)}
    manifest = {"files": files}
    write_json(folder / MANIFEST, manifest)
    return manifest


def manifest_problems(folder) -> list[str]:
    """What does not match ``folder/manifest.json`` (:func:`write_manifest`): a listed file
    missing or of another size or checksum, a file that is not listed, or no manifest.
    Returns one message a problem; an empty list for a folder that is whole."""
    folder = Path(folder)
    try:
        listed = json.loads((folder / MANIFEST).read_text())["files"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return [f"{folder / MANIFEST}: unreadable ({exc})"]
    problems = []
    present = {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()}
    for name, entry in listed.items():
        path = folder / name
        if name not in present:
            problems.append(f"{name}: listed in the manifest, missing")
        elif path.stat().st_size != entry["size"] or file_digest(path) != entry["sha256"]:
            problems.append(f"{name}: size or checksum differs from the manifest")
    problems += [f"{name}: not in the manifest" for name in sorted(present - set(listed))
                 if name != MANIFEST]
    return problems


def clean_leftovers(out) -> list[Path]:
    """Remove what a killed earlier write of the folder ``out`` left behind, and return the
    paths removed (or put back):

    - ``.OUT.tmp-*`` siblings: new folders that were never swapped in;
    - ``.OUT.old-*`` siblings: the previous folder, kept aside during a swap. Where ``out``
      itself is missing (killed between the two renames of :func:`swap_folder`) the newest
      one is renamed back to ``out``, which is whole: it was a finished folder;
    - ``.*.tmp`` files inside ``out`` (and its subfolders): temporary files of
      :func:`atomic_write` killed before its rename.
    """
    out = Path(out)
    parent = out.parent
    handled: list[Path] = []
    if not parent.is_dir():
        return handled
    retired = sorted(parent.glob(f".{out.name}{RETIRED_MARK}*"), key=lambda p: p.stat().st_mtime)
    if retired and not out.exists():
        os.rename(retired.pop(), out)
        handled.append(out)
    for path in [*parent.glob(f".{out.name}{STAGING_MARK}*"), *retired]:
        shutil.rmtree(path) if path.is_dir() else path.unlink()
        handled.append(path)
    if out.is_dir():
        for path in out.rglob(".*.tmp"):
            if path.is_file():
                path.unlink()
                handled.append(path)
    return handled


def _exchange(a: Path, b: Path) -> bool:
    """Swap the paths ``a`` and ``b`` in one atomic step (Linux renameat2 RENAME_EXCHANGE).
    Returns False where the system or file system does not offer it."""
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                          ctypes.c_uint]
    if renameat2(AT_FDCWD, os.fsencode(a), AT_FDCWD, os.fsencode(b), RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EXDEV):
        return False
    raise OSError(code, os.strerror(code), str(a))


def swap_folder(new, out) -> Path:
    """Put the finished folder ``new`` in the place of ``out`` and remove the old ``out``.

    - ``out`` missing: one ``os.rename`` (atomic).
    - ``out`` present, on Linux: the two are exchanged by one ``renameat2`` call (atomic: a
      reader sees the old folder or the new one), then the old one, now at ``new``'s name
      (a ``.OUT.tmp-*`` sibling), is removed.
    - elsewhere: ``out`` is renamed aside to ``.OUT.old-XXXX``, ``new`` renamed to ``out``,
      and the old one removed. Each rename is atomic; between the two ``out`` is missing
      for an instant, and a kill there is repaired by :func:`clean_leftovers`, which puts
      the old folder back.

    Both must be on one file system (``new`` is made as a sibling of ``out`` for that).
    A kill after the swap leaves at most the old folder under a temporary name, which the
    next write removes. Returns ``out`` as a Path.
    """
    new, out = Path(new), Path(out)
    if not out.exists():
        os.rename(new, out)
        return out
    if _exchange(new, out):
        shutil.rmtree(new)
        return out
    old = Path(tempfile.mkdtemp(prefix=f".{out.name}{RETIRED_MARK}", dir=out.parent))
    os.rmdir(old)
    os.rename(out, old)
    os.rename(new, out)
    shutil.rmtree(old)
    return out


@contextlib.contextmanager
def staged_folder(out) -> Iterator[Path]:
    """Build the folder ``out`` as one unit: yields a new empty sibling folder
    ``.OUT.tmp-XXXX`` to write every file into; when the block ends normally its
    ``manifest.json`` is written (:func:`write_manifest`) and it replaces ``out`` whole
    (:func:`swap_folder`), so no file of the previous ``out`` is left beside the new ones.
    If the block raises (an error, KeyboardInterrupt, SystemExit), the temporary folder is
    removed, ``out`` is left as it was and the exception propagates. A SIGKILL leaves the
    temporary folder, which :func:`clean_leftovers` removes on the next write."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}{STAGING_MARK}", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(staging, 0o777 & ~umask)  # mkdtemp makes 0700; a run folder is shared
    try:
        yield staging
        write_manifest(staging)
        swap_folder(staging, out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
