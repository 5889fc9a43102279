"""File names made from user text: one safe component (:func:`file_component`), and a
path proven to stay inside its folder (:func:`path_inside`)."""

from __future__ import annotations

import re
from pathlib import Path

from armsync.errors import FolderError

# --- file names made from user text -----------------------------------------------------
# What a file name made from user text (a scenario's name, a compare label) may hold: ASCII
# letters, digits and ._+- ; every run of anything else becomes one "_".
NAME_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]+")
# Longest such component [characters]: far below the 255 bytes of a Linux file name, with
# room for the suffixes added to it ("-synth-mix.toml", "-messages.png").
NAME_MAX = 100


def file_component(text) -> str:
    """``text`` (a scenario's name, a label) as one safe file-name component: every run of
    characters outside ``A-Z a-z 0-9 . _ + -`` becomes ``_`` (so ``/``, ``\\``, control
    characters and spaces never reach a path), leading dots and dashes are dropped (no
    hidden file, no ``..``, nothing read as an option), at most ``NAME_MAX`` characters;
    ``"unnamed"`` where nothing is left. ``"../../tmp/x"`` -> ``"_.._tmp_x"``,
    ``"paper-fig4 #2"`` -> ``"paper-fig4_2"``."""
    safe = NAME_UNSAFE.sub("_", str(text)).lstrip(".-")[:NAME_MAX]
    return safe or "unnamed"


def path_inside(folder, name: str) -> Path:
    """``folder / name`` for a file ``name`` that is one path component and stays inside
    ``folder`` once links are resolved; raises :class:`FolderError` otherwise (a name with a
    separator, ``.``, ``..``, or a link that leads out). Every file name built from user
    text goes through :func:`file_component` and then here."""
    folder = Path(folder)
    if (not name or name in (".", "..") or "/" in name or "\\" in name or "\0" in name
            or Path(name).name != name):
        raise FolderError(f"file name {name!r}: expected one file name inside "
                          f"{str(folder)!r}, not a path")
    path = folder / name
    if path.resolve().parent != folder.resolve():
        raise FolderError(f"{str(path)!r} leads outside {str(folder)!r} (through a link); "
                          "expected a file inside the output folder")
    return path
