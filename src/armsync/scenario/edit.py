"""Derived scenarios: the same file with new gains, written back as TOML.

A derived scenario is rebuilt from its edited ``raw`` table through the validating loader,
so it is exactly what ``armsync run`` reads from the written file.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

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
    comment = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines())
    return comment + tomli_w.dumps(_plain(scenario.raw))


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
