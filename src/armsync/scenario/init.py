"""Starting points for a new scenario file: ``armsync init NAME [--from SOURCE]``.

:func:`init_scenario` returns TOML text, never writes it: the caller (the CLI) chooses the
file. Without a source the text is the commented template ``templates/starter.toml``; with
one it is that scenario's own text (comments kept), under the new name.
"""

from __future__ import annotations

import re
import tomllib
from importlib import resources
from pathlib import Path

import tomli_w

from armsync.errors import ScenarioError
from armsync.scenario.edit import table_toml
from armsync.scenario.schema import parse_toml, scenario_text, with_absolute_paths

__all__ = ["STARTER", "check_name", "init_scenario"]

# The templates ship as package data of armsync.scenario (pyproject: scenario/templates/).
TEMPLATES = ("armsync.scenario", "templates")
STARTER = "starter"  # templates/starter.toml: the scenario `armsync init NAME` writes

# The first table header or array-of-tables header ends the top-level keys of a TOML file.
_TABLE_HEADER = re.compile(r"^\s*\[", re.MULTILINE)
_NAME_LINE = re.compile(r"^[ \t]*name[ \t]*=[^\n]*$", re.MULTILINE)


def check_name(name) -> str:
    """``name`` as a scenario name (it also names the file ``NAME.toml``): a non-empty
    string without a path separator, control characters or a ``.toml`` ending."""
    problem = None
    if not isinstance(name, str) or not name.strip():
        problem = "expected a non-empty name"
    elif name != name.strip():
        problem = "expected no leading or trailing spaces"
    elif any(sep in name for sep in ("/", "\\")) or name in (".", ".."):
        problem = "expected a name, not a path (no '/' or '\\')"
    elif any(ord(ch) < 32 or ord(ch) == 127 for ch in name):
        problem = "expected no control characters"
    elif name.lower().endswith(".toml"):
        problem = f"expected the name without '.toml' (the file is NAME.toml), e.g. {name[:-5]!r}"
    if problem:
        raise ScenarioError(f"init: name = {name!r}: {problem}")
    return name


def init_scenario(name: str, *, source: str | Path | None = None) -> str:
    """The TOML text of a new scenario called ``name``.

    Without ``source``: the starter template, every section and key explained in comments,
    with values that run (four planar 2-link arms, agent 1 pinned, law (28); measured in
    examples/README.md). With ``source`` (a built-in name or a TOML file): that file's own
    text, comments kept, with its top-level ``name`` replaced and a header comment saying
    where it came from. A file whose robots give a relative URDF ``path`` is written from
    its table instead, with the paths made absolute (its comments are then lost), so that
    the new file finds the same URDF wherever it is saved.

    Raises ScenarioError for a bad ``name``, an unknown source or a source that is not
    valid TOML. The text is not validated as a scenario: ``armsync show`` does that.
    """
    name = check_name(name)
    if source is None:
        package, folder = TEMPLATES
        text = resources.files(package).joinpath(folder, f"{STARTER}.toml").read_text()
        return _renamed(text, name)
    text, label = scenario_text(source)
    data = parse_toml(text, label)
    is_file = Path(label).is_file()
    origin = "the file" if is_file else "the built-in scenario"
    header = f"# Made by `armsync init {name}` from {origin} {label}.\n#\n"
    if is_file:
        absolute = with_absolute_paths(data, Path(label).resolve().parent)
        if absolute != data:
            return _dumped({**absolute, "name": name}, header, label)
    return header + _renamed(text, name)


def _renamed(text: str, name: str) -> str:
    """``text`` with its top-level ``name = ...`` line replaced (or one added before the
    first table), checked by parsing: the result holds the same tables with the new name."""
    line = tomli_w.dumps({"name": name}).strip()
    header = _TABLE_HEADER.search(text)
    top_end = header.start() if header else len(text)
    match = _NAME_LINE.search(text, 0, top_end)
    if match:
        renamed = text[:match.start()] + line + text[match.end():]
    else:
        renamed = text[:top_end] + line + "\n\n" + text[top_end:]
    try:
        before, after = tomllib.loads(text), tomllib.loads(renamed)
    except tomllib.TOMLDecodeError:
        after = None
    if after is None or after != {**before, "name": name}:
        # a name written over several lines, or some other layout the line edit misses
        return _dumped({**before, "name": name}, "", "")
    return renamed


def _dumped(data: dict, header: str, label: str) -> str:
    """``data`` written out as TOML (comments of the source cannot be kept)."""
    note = (f"(written from the table of {label}: its comments are not kept)" if label
            else "(written from the table: the source's comments are not kept)")
    return header + table_toml(data, header=note)
