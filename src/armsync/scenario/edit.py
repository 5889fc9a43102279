"""Derived scenarios: the same file with new gains, written back as TOML.

A derived scenario is rebuilt from its edited ``raw`` table through the validating loader,
so it is exactly what ``armsync run`` reads from the written file.
"""

from __future__ import annotations

import copy
import re
import tomllib
from collections.abc import Mapping, Sequence

import numpy as np
import tomli_w

from armsync.scenario.schema import Scenario, scenario_from_dict


def with_gains(scenario: Scenario, *, lam: float, c: float, k: Sequence[float],
               pinned: Sequence[bool], name: str | None = None,
               description: str | None = None) -> Scenario:
    """The scenario with control gains replaced: lambda, c, per-agent k and the pinned set.

    ``k`` has one entry per agent (0 for unpinned agents); ``pinned`` is a bool mask.
    """
    raw = copy.deepcopy(scenario.raw)
    pinned = np.asarray(pinned, dtype=bool)
    k = np.asarray(k, dtype=float)
    control = dict(raw.get("control", {}))
    control.pop("pin_count", None)
    control.update({
        "lambda": float(lam),
        "c": float(c),
        "pinned": [int(i) + 1 for i in np.flatnonzero(pinned)],
        "k": [float(v) if p else 0.0 for v, p in zip(k, pinned, strict=True)],
    })
    raw["control"] = control
    if name is not None:
        raw["name"] = name
    if description is not None:
        raw["description"] = description
    return scenario_from_dict(raw, source_name=f"{scenario.source} (gains replaced)")


def scenario_toml(scenario: Scenario, *, header: str = "") -> str:
    """The scenario's table as TOML text that :func:`load_scenario` reads back unchanged."""
    return table_toml(scenario.raw, header=header)


def table_toml(table: Mapping, *, header: str = "") -> str:
    """A scenario table (as ``Scenario.raw``) as TOML text, ``header`` as comment lines
    above it; short arrays on one line (:func:`compact_toml`)."""
    comment = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines())
    return comment + compact_toml(tomli_w.dumps(_plain(table)))


def export_toml(scenario: Scenario) -> str:
    """The scenario as a TOML file's text: a header comment naming its source, then its
    table (``raw``, with ``name`` set), which :func:`load_scenario` reads back to the same
    scenario (robot ``path`` entries are absolute already when it came from a file).

    What is exported is the table the scenario holds, changes made with
    :meth:`Scenario.replace` (``--set``) included."""
    raw = dict(scenario.raw)
    raw = {"name": scenario.name, **raw}  # a name taken from the file name is kept too
    header = (f"Scenario {scenario.name!r}, exported from {scenario.source} by armsync.\n"
              "Run it with: armsync run THIS_FILE --out DIR "
              "(fields: docs/scenarios.md)")
    return table_toml(raw, header=header)


# A short array goes on one line ("q0 = [0.1, 1.2]"), as a person writes it; tomli_w puts
# every item on a line of its own.
SHORT_ARRAY = 72
_ARRAY = re.compile(r"\[\n((?:[ ]+[^\]\s][^\n]*,\n)+)[ ]*\]")


def compact_toml(text: str) -> str:
    """``text`` (TOML from tomli_w) with every array of up to ``SHORT_ARRAY`` characters on
    one line, innermost first; the text as given if that would change what it holds."""
    def join(match: re.Match) -> str:
        items = [line.strip()[:-1] for line in match.group(1).splitlines()]
        if any(item.endswith("[") for item in items):
            return match.group(0)
        joined = "[" + ", ".join(items) + "]"
        return joined if len(joined) <= SHORT_ARRAY else match.group(0)

    compact = text
    while True:
        changed = _ARRAY.sub(join, compact)
        if changed == compact:
            break
        compact = changed
    try:
        same = tomllib.loads(compact) == tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        same = False
    return compact if same else text


def _plain(value):
    """TOML-writable copy: NumPy scalars and arrays become Python numbers and lists."""
    if isinstance(value, dict):
        return {key: _plain(v) for key, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value
