"""Folders written as one unit, and what armsync may replace or remove.

A folder that is one unit (a run's result.nc, metrics.json, tables and figures) is built by
:func:`staged_folder` in a temporary sibling, listed in ``manifest.json``
(:func:`write_manifest`, with armsync's schema) and swapped in whole (:func:`swap_folder`).
A folder is replaced only where nothing armsync did not write would be lost
(:func:`replace_problems`); :func:`clean_leftovers` removes what a killed earlier write left
behind, and only what it can prove is armsync's.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import glob
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from armsync.errors import FolderError
from armsync.io.files import file_digest, is_temporary, write_json

# --- folders written as one unit -------------------------------------------------------
MANIFEST = "manifest.json"
# What marks a manifest.json as armsync's own: a run folder's manifest carries this schema
# name and version, and a folder is replaced whole only when its manifest has them
# (:func:`replace_problems`). A web app's or a data set's manifest.json has neither.
RUN_FOLDER_SCHEMA = "armsync/run-folder"
RUN_FOLDER_VERSION = 1
# The siblings of a folder OUT that a write of it creates: .OUT.tmp-XXXX (the new folder
# being built) and .OUT.old-XXXX (the previous folder, between the swap and its removal).
STAGING_MARK, RETIRED_MARK = ".tmp-", ".old-"
# The file a staging folder holds from its creation until its manifest is written: what
# proves that a leftover .OUT.tmp-XXXX is armsync's, so that clean_leftovers may remove it.
STAGING_FILE = ".armsync-staging"
# Linux renameat2(2) flag: exchange two paths in one step.
RENAME_EXCHANGE = 2
AT_FDCWD = -100


def folder_entries(folder) -> tuple[list[str], list[str]]:
    """(regular files, other entries) below ``folder``, by ``/``-separated path relative to
    it, sorted. Symbolic links are never followed: a link (to a file or a folder), a FIFO,
    a socket or a device is an "other" entry; folders are walked, not listed."""
    folder = Path(folder)
    files, others = [], []
    pending = [folder]
    while pending:
        with os.scandir(pending.pop()) as scan:
            for entry in scan:
                name = Path(entry.path).relative_to(folder).as_posix()
                if entry.is_dir(follow_symlinks=False):
                    pending.append(Path(entry.path))
                elif entry.is_file(follow_symlinks=False):
                    files.append(name)
                else:
                    others.append(name)
    return sorted(files), sorted(others)


def write_manifest(folder) -> dict:
    """Write ``folder/manifest.json``: the schema (``RUN_FOLDER_SCHEMA``, version) and every
    file below ``folder`` (but the manifest) by its path relative to it (``/``-separated,
    sorted), with its size in bytes and SHA-256. Returns the manifest dict ``{"schema":
    ..., "version": 1, "files": {path: {"size": int, "sha256": str}}}``."""
    folder = Path(folder)
    files = {}
    for name in folder_entries(folder)[0]:
        if name != MANIFEST:
            path = folder / name
            files[name] = {"size": path.stat().st_size, "sha256": file_digest(path)}
    manifest = {"schema": RUN_FOLDER_SCHEMA, "version": RUN_FOLDER_VERSION, "files": files}
    write_json(folder / MANIFEST, manifest)
    return manifest


def read_manifest(folder) -> dict | None:
    """``folder/manifest.json`` if it is armsync's (JSON with ``"schema":
    RUN_FOLDER_SCHEMA`` and a ``files`` table of ``{size, sha256}``), else None."""
    try:
        manifest = json.loads((Path(folder) / MANIFEST).read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    if not (isinstance(manifest, dict) and manifest.get("schema") == RUN_FOLDER_SCHEMA
            and isinstance(manifest.get("files"), dict)
            and all(isinstance(e, dict) and isinstance(e.get("size"), int)
                    and isinstance(e.get("sha256"), str)
                    for e in manifest["files"].values())):
        return None
    return manifest


def _differs(path: Path, entry: dict) -> bool:
    return path.stat().st_size != entry["size"] or file_digest(path) != entry["sha256"]


def manifest_problems(folder) -> list[str]:
    """What does not match ``folder/manifest.json`` (:func:`write_manifest`): a listed file
    missing or of another size or checksum, a file or link that is not listed, or no
    manifest of armsync's. Returns one message a problem; an empty list for a folder that
    is whole."""
    folder = Path(folder)
    manifest = read_manifest(folder)
    if manifest is None:
        return [f"{folder / MANIFEST}: missing, unreadable or not armsync's (no \"schema\": "
                f"\"{RUN_FOLDER_SCHEMA}\")"]
    listed = manifest["files"]
    files, others = folder_entries(folder)
    present = set(files)
    problems = []
    for name, entry in listed.items():
        if name not in present:
            problems.append(f"{name}: listed in the manifest, missing")
        elif _differs(folder / name, entry):
            problems.append(f"{name}: size or checksum differs from the manifest")
    problems += [f"{name}: not in the manifest" for name in sorted(present - set(listed))
                 if name != MANIFEST]
    problems += [f"{name}: not a regular file (a link, FIFO or device)" for name in others]
    return problems


def replace_problems(folder) -> list[str]:
    """Why ``folder`` may not be replaced whole by a new run: an empty list where nothing
    would be lost, i.e. ``folder`` does not exist, holds no file (empty folders only), or
    is a run folder exactly as armsync wrote it: its manifest is armsync's
    (:func:`read_manifest`) and every file in it is listed there with its size and SHA-256
    (a listed file that is missing loses nothing). Otherwise one message a problem: the
    manifest is missing or not armsync's, a file is not listed or was changed, an entry is
    a link, FIFO or device. A file that is not a folder is a problem of its own."""
    folder = Path(folder)
    if not folder.exists() and not folder.is_symlink():
        return []
    if folder.is_symlink() or not folder.is_dir():
        return [f"{folder} is not a folder"]
    files, others = folder_entries(folder)
    if not files and not others:
        return []
    manifest = read_manifest(folder)
    if manifest is None:
        what = "no manifest.json" if MANIFEST not in files else \
            f"its manifest.json is not armsync's (no \"schema\": \"{RUN_FOLDER_SCHEMA}\")"
        return [what, *(f"{name}: not written by armsync" for name in files if name != MANIFEST),
                *(f"{name}: not a regular file" for name in others)]
    listed = manifest["files"]
    problems = [f"{name}: not in its manifest" for name in files
                if name != MANIFEST and name not in listed and not _leftover(name)]
    problems += [f"{name}: changed since armsync wrote it (size or SHA-256 differs from "
                 "its manifest)" for name in files if name in listed
                 and _differs(folder / name, listed[name])]
    problems += [f"{name}: not a regular file (a link, FIFO or device)" for name in others]
    return problems


def refuse_unless_replaceable(folder, *, shown: str | None = None):
    """Raise :class:`FolderError` where ``folder`` may not be replaced whole
    (:func:`replace_problems`), naming what is there. ``shown`` is how the message names
    the folder (default its path, e.g. "--out 'v'" from the command line)."""
    problems = replace_problems(folder)
    if not problems:
        return
    shown = shown or repr(str(folder))
    listed = "; ".join(problems[:6]) + (f"; ... {len(problems) - 6} more"
                                        if len(problems) > 6 else "")
    raise FolderError(f"{shown} is not a run folder that armsync may replace ({listed}); "
                      "each run replaces its folder whole, so expected a new or empty folder "
                      "or a run folder as armsync wrote it: choose another --out, or move "
                      "those files away")


def register_in_manifest(path) -> bool:
    """Add the file ``path``, just written by armsync into a run folder (a figure, an
    animation, a report inside ``OUT``), to that folder's manifest, so that the folder is
    still armsync's own and may be replaced whole by the next run. The run folder is the
    nearest folder above ``path`` holding a manifest.json; nothing is done where that
    manifest is not armsync's (:func:`read_manifest`) or there is none. Returns whether the
    file was registered."""
    path = Path(path).absolute()
    if path.name == MANIFEST:
        return False
    for folder in path.parents:
        if (folder / STAGING_FILE).exists():  # a folder being built: listed when finished
            return False
        if (folder / MANIFEST).exists():
            manifest = read_manifest(folder)
            if manifest is None:
                return False
            name = path.relative_to(folder).as_posix()
            manifest["files"][name] = {"size": path.stat().st_size,
                                       "sha256": file_digest(path)}
            manifest["files"] = dict(sorted(manifest["files"].items()))
            write_json(folder / MANIFEST, manifest)
            return True
    return False


def _leftover(name: str) -> bool:
    """Whether ``name`` (relative, in an armsync run folder) is a temporary file of a killed
    :func:`armsync.io.atomic_write` (a figure or report written into the folder)."""
    return is_temporary(Path(name).name)


def _ours(path: Path) -> bool:
    """Whether ``path`` (a .OUT.tmp-* or .OUT.old-* sibling) is a folder armsync made: a
    staging folder still holding STAGING_FILE, or a finished run folder that is whole."""
    if path.is_symlink() or not path.is_dir():
        return False
    return (path / STAGING_FILE).is_file() or (read_manifest(path) is not None
                                              and not replace_problems(path))


def clean_leftovers(out) -> list[Path]:
    """Remove what a killed earlier write of the folder ``out`` left behind, and return the
    paths removed (or put back). Only folders proven to be armsync's (:func:`_ours`) are
    touched; anything else of the same name stays:

    - ``.OUT.tmp-*`` siblings: new folders that were never swapped in (they still hold
      ``STAGING_FILE``), or the previous run folder after an exchange;
    - ``.OUT.old-*`` siblings: the previous folder, kept aside during a swap. Where ``out``
      itself is missing (killed between the two renames of :func:`swap_folder`) the newest
      one is renamed back to ``out``, which is whole: it was a finished folder;
    - inside ``out``, where it is an armsync run folder (:func:`read_manifest`): the
      temporary files of :func:`armsync.io.atomic_write` (``*.armsync-tmp``, from a killed
      ``armsync plot`` or ``report`` writing into it), none other.
    """
    out = Path(out)
    parent = out.parent
    handled: list[Path] = []
    if not parent.is_dir():
        return handled
    retired = sorted((p for p in parent.glob(f".{glob.escape(out.name)}{RETIRED_MARK}*")
                      if _ours(p)), key=lambda p: p.stat().st_mtime)
    if retired and not out.exists() and not out.is_symlink():
        os.rename(retired.pop(), out)
        handled.append(out)
    staged = [p for p in parent.glob(f".{glob.escape(out.name)}{STAGING_MARK}*") if _ours(p)]
    for path in [*staged, *retired]:
        shutil.rmtree(path)
        handled.append(path)
    if out.is_dir() and not out.is_symlink() and read_manifest(out) is not None:
        for name in folder_entries(out)[0]:
            if _leftover(name):
                (out / name).unlink()
                handled.append(out / name)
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

    ``out`` must be replaceable (:func:`replace_problems`: new, empty, or a run folder as
    armsync wrote it), checked on entry and again just before the swap: if it changed
    meanwhile (a file was added to it), ``out`` is left as it is, the finished folder is
    kept beside it as ``OUT.new-N`` and :class:`FolderError` names both. If the block
    raises (an error, KeyboardInterrupt, SystemExit), the temporary folder is removed,
    ``out`` is left as it was and the exception propagates. A SIGKILL leaves the temporary
    folder (marked by ``STAGING_FILE``), which :func:`clean_leftovers` removes on the next
    write."""
    out = Path(out)
    refuse_unless_replaceable(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}{STAGING_MARK}", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(staging, 0o777 & ~umask)  # mkdtemp makes 0700; a run folder is shared
    try:
        (staging / STAGING_FILE).touch()
        yield staging
        (staging / STAGING_FILE).unlink()
        write_manifest(staging)
        problems = replace_problems(out)
        if problems:
            kept = _free_sibling(out, "new")
            os.rename(staging, kept)
            raise FolderError(f"{str(out)!r} changed while the run was computing "
                              f"({'; '.join(problems[:6])}); it was left as it is, and the "
                              f"new run folder was written to {str(kept)!r}")
        swap_folder(staging, out)
    except BaseException as exc:
        shutil.rmtree(staging, ignore_errors=True)
        if isinstance(exc, OSError) and exc.filename and exc.errno in (errno.ENOSPC,
                                                                       errno.EDQUOT):
            with contextlib.suppress(ValueError):  # named by its place in OUT
                name = Path(exc.filename).relative_to(staging)
                raise OSError(exc.errno, exc.strerror, str(out / name)) from exc
        raise


def _free_sibling(out: Path, word: str) -> Path:
    """``OUT.WORD-N`` beside ``out`` for the smallest N >= 1 that is free."""
    n = 1
    while (candidate := out.with_name(f"{out.name}.{word}-{n}")).exists():
        n += 1
    return candidate
