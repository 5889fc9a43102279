"""Changing a scenario's numbers safely: dotted TOML paths set in its table, then the whole
table validated again (:meth:`armsync.scenario.schema.Scenario.replace`, ``--set``).

A path names a key of the scenario file as written (docs/scenarios.md): ``control.c``,
``control.lambda``, ``solver.method``, ``simulation.t1``, ``control.neighbours.threshold``.
``name[i]`` picks entry i (1-based, as every message counts agents) of an array of tables,
``agents[2].q0``, or of a list of values, ``agents[2].q0[1]`` (the first joint's angle) or
``control.k[3]`` (a scalar ``k`` is first spread to one entry per agent). ``agents.q0``
(no index) sets the key in every entry, in order, from a value with one item per entry. Tables that are missing are created. The value None removes
the key (its default applies again). Setting ``control.pinned`` removes ``control.pin_count``
and the other way round (the file may hold only one of them); so does setting an agent's
``x0`` to its ``q0``, and ``q0`` to its ``x0`` and ``q0_guess``.

Because the changed table goes through the same validator as a file, a changed scenario is
exactly what ``armsync run`` reads from its saved ``scenario_toml``.
"""

from __future__ import annotations

import copy
import re
import tomllib
from collections.abc import Mapping

import numpy as np

from armsync.errors import ScenarioError
from armsync.validate import MAX_NESTING

_SEGMENT = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?$")
# Keys of which a table may hold only one: setting one removes the others.
EXCLUSIVE = {("control", "pinned"): ("pin_count",), ("control", "pin_count"): ("pinned",),
             # an agent starts at q0 or at x0 (from q0_guess): setting one removes the other
             ("agents", "q0"): ("x0", "q0_guess"), ("agents", "x0"): ("q0",)}


def plain_value(value, path: str):
    """``value`` as TOML data: NumPy arrays and scalars, tuples -> lists and Python
    numbers; a value TOML cannot hold is refused naming ``path``."""
    if isinstance(value, np.ndarray):
        return plain_value(value.tolist(), path)
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [plain_value(v, path) for v in value]
    if isinstance(value, Mapping):
        return {str(k): plain_value(v, f"{path}.{k}") for k, v in value.items()}
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise ScenarioError(f"{path} = {value!r}: expected a number, string, boolean, list or "
                        "table (a TOML value)")


def parse_path(path: str) -> list[tuple[str, int | None]]:
    """``"agents[2].q0"`` -> ``[("agents", 2), ("q0", None)]``; refused unless every
    segment is a key with an optional 1-based index."""
    if not isinstance(path, str) or not path:
        raise ScenarioError(f"{path!r}: expected a dotted path such as control.c or "
                            "agents[2].q0")
    segments = []
    for part in path.split("."):
        match = _SEGMENT.match(part)
        if not match:
            raise ScenarioError(f"{path}: {part!r} is not a key (letters, digits, _) with an "
                                "optional [index] from 1")
        index = None if match.group(2) is None else int(match.group(2))
        if index == 0:
            raise ScenarioError(f"{path}: indices count from 1")
        segments.append((match.group(1), index))
    return segments


# Keys that hold a number or one number per agent: ``control.k[I]`` on a scalar k first
# spreads it to one entry per [[agents]] table (the same gains: a scalar is every agent's).
PER_AGENT = {("control", "k")}


def set_path(table: dict, path: str, value) -> None:
    """Set ``path`` (module docstring) to ``value`` in ``table``, in place."""
    segments = parse_path(path)
    keys = tuple(key for key, _ in segments)
    if keys in PER_AGENT and segments[-1][1] is not None:
        parent = table.get(keys[0])
        agents = table.get("agents")
        if isinstance(parent, dict) and isinstance(parent.get(keys[1]), int | float) \
                and not isinstance(parent.get(keys[1]), bool) and isinstance(agents, list):
            parent[keys[1]] = [parent[keys[1]]] * len(agents)
    _set(table, segments, plain_value(value, path), path, ())


def _set(table: dict, segments, value, path: str, keys: tuple) -> None:
    (key, index), rest = segments[0], segments[1:]
    where = ".".join((*keys, key))
    if not rest and index is None:
        if value is None:
            table.pop(key, None)
        else:
            table[key] = value
        for other in EXCLUSIVE.get((*keys, key), ()):
            table.pop(other, None)
        return
    entry = table.get(key)
    if index is None:
        if isinstance(entry, list) and entry and all(isinstance(e, dict) for e in entry):
            # Every entry of an array of tables, in order.
            if not isinstance(value, list) or len(value) != len(entry):
                raise ScenarioError(f"{path}: [[{where}]] has {len(entry)} entries; expected "
                                    f"a list of {len(entry)} values, got {value!r}")
            for e, v in zip(entry, value, strict=True):
                _set(e, rest, v, path, (*keys, key))
            return
        if entry is None:
            entry = table[key] = {}
        if not isinstance(entry, dict):
            raise ScenarioError(f"{path}: {where} is a value, not a table")
        _set(entry, rest, value, path, (*keys, key))
        return
    if not rest and isinstance(entry, list) and not any(isinstance(e, dict) for e in entry):
        # entry INDEX of a list of values (agents[2].q0[1], control.k[3])
        if not 1 <= index <= len(entry):
            raise ScenarioError(f"{path}: {where} has {len(entry)} entries; expected an index "
                                f"in 1..{len(entry)}")
        if value is None:
            raise ScenarioError(f"{path}: an entry of {where} cannot be removed; give a value")
        entry[index - 1] = value
        return
    if not isinstance(entry, list) or not all(isinstance(e, dict) for e in entry):
        raise ScenarioError(f"{path}: {where} is not an array of tables ([[{where}]]) or a "
                            "list of values")
    if not 1 <= index <= len(entry):
        raise ScenarioError(f"{path}: [[{where}]] has {len(entry)} entries; expected an index "
                            f"in 1..{len(entry)}")
    if not rest:
        if not isinstance(value, dict):
            raise ScenarioError(f"{path}: expected a table for an entry of [[{where}]]")
        entry[index - 1] = value
        return
    _set(entry[index - 1], rest, value, path, (*keys, key))


def with_changes(table: Mapping, changes: Mapping[str, object]) -> dict:
    """A deep copy of ``table`` with every ``path: value`` of ``changes`` set."""
    out = copy.deepcopy(dict(table))
    for path, value in changes.items():
        set_path(out, path, value)
    return out


def parse_assignment(text: str) -> tuple[str, object]:
    """``"control.c=20"`` -> ``("control.c", 20)``, as ``--set`` reads it: the value is a
    TOML value (``20``, ``1e-6``, ``[0.1, 1.2]``, ``"damped"``, ``true``); a bare word that is
    not one (``damped``) is taken as a string."""
    path, sep, raw = text.partition("=")
    path, raw = path.strip(), raw.strip()
    if not sep or not path or not raw:
        raise ScenarioError(f"--set {text!r}: expected PATH=VALUE, e.g. control.c=20 or "
                            "agents[2].q0=[0.1,1.2]")
    parse_path(path)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except RecursionError:  # nested deeper than the parser follows
        raise ScenarioError(f"--set {path}=...: the value's arrays or tables nest more than "
                            f"{MAX_NESTING} levels deep; expected a TOML value") from None
    except tomllib.TOMLDecodeError:
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.\-]*", raw):
            raise ScenarioError(f"--set {text!r}: {raw!r} is not a TOML value (a number, "
                                "a quoted string, true/false or a [list])") from None
        value = raw
    return path, value
