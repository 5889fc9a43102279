"""Writing one file: atomically (:func:`atomic_write`), and JSON through one writer.

Every file armsync writes (result.nc, result.csv, metrics.json, figures, Parquet tables,
sweep.json, design and reproduction reports) goes through :func:`atomic_write`, so a reader
never sees a half-written file: it sees the old file or the new one. Every JSON file goes
through :func:`write_json`, which cleans its data with :func:`json_ready` (the one
sanitiser: NumPy to Python, non-finite floats to ``null``) and dumps it with one
configuration (:func:`json_text`), so all of them are strict JSON in the same layout.
"""

from __future__ import annotations

import dataclasses
import errno
import hashlib
import json
import math
import os
import re
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

# The temporary file of atomic_write: .NAME.XXXXXXXX.armsync-tmp beside NAME (8 characters
# of tempfile's alphabet); the suffix is armsync's own, so that a leftover of a killed write
# is told apart from a user's "*.tmp" files (is_temporary), and only it is ever removed.
TEMP_SUFFIX = ".armsync-tmp"
TEMPORARY = re.compile(r"\..+\.[a-z0-9_]{8}" + re.escape(TEMP_SUFFIX))


def is_temporary(name: str) -> bool:
    """Whether the file name ``name`` is one of :func:`atomic_write`'s temporary files."""
    return TEMPORARY.fullmatch(name) is not None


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

    - a file written into a run folder after the run (a figure of ``armsync plot``, a
      report, an animation) is added to that folder's manifest
      (:func:`register_in_manifest`), so that the folder stays armsync's own and the next
      run may replace it whole.

    There is no fsync: the guarantee is about concurrent readers, not about surviving a
    power cut. Returns ``path`` as a :class:`~pathlib.Path`.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TEMP_SUFFIX, dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        # mkstemp creates 0600; results are meant to be shared like any other file.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
            # named by the file being written, not by its temporary name
            raise OSError(exc.errno, exc.strerror, str(path)) from exc
        raise
    from armsync.io.folders import register_in_manifest  # it writes with this module

    register_in_manifest(path)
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



def file_digest(path) -> str:
    """The SHA-256 of the file at ``path``, as 64 hex digits."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
