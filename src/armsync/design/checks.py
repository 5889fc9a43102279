"""Argument checks and small helpers shared by the (A1) design modules.

Used by :mod:`armsync.design.eigen`, :mod:`armsync.design.gains`,
:mod:`armsync.design.gain_problem` and :mod:`armsync.design.pinning`. Every check raises
:class:`~armsync.errors.DesignError` naming the argument and what was expected. Agents are
1-based in messages; arrays are 0-based.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from armsync.errors import DesignError
from armsync.graph import Digraph

__all__ = [
    "check_choice",
    "check_graph",
    "check_mask",
    "check_real",
    "format_agents",
    "is_real",
]


def is_real(x) -> bool:
    """True for a real number that is not a bool."""
    return isinstance(x, numbers.Real) and not isinstance(x, bool | np.bool_)


def check_real(x, name: str, *, minimum: float | None = None, strict: bool = False,
               allow_none: bool = False) -> float | None:
    """``x`` as a finite float (``>= minimum``, or ``> minimum`` when ``strict``)."""
    if x is None and allow_none:
        return None
    if not is_real(x) or not math.isfinite(float(x)):
        raise DesignError(f"{name} = {x!r}: expected a finite number")
    x = float(x)
    if minimum is not None and (x <= minimum if strict else x < minimum):
        raise DesignError(f"{name} = {x!r}: expected a number {'>' if strict else '>='} {minimum}")
    return x


def check_graph(graph) -> Digraph:
    """``graph`` itself when it is a :class:`~armsync.graph.Digraph`."""
    if not isinstance(graph, Digraph):
        raise DesignError(f"graph = {type(graph).__name__}: expected an armsync.graph.Digraph")
    return graph


def check_mask(pinned, n: int) -> np.ndarray:
    """A copy of ``pinned`` as an ``(n,)`` bool mask (0/1 numbers are accepted)."""
    arr = np.asarray(pinned)
    if arr.shape != (n,):
        raise DesignError(f"pinned has shape {arr.shape}: expected a ({n},) bool mask, one "
                          f"entry per agent")
    if arr.dtype != bool:
        if not (np.issubdtype(arr.dtype, np.number) and np.all((arr == 0) | (arr == 1))):
            raise DesignError(f"pinned = {arr.tolist()!r}: expected a bool mask (or 0/1)")
        arr = arr.astype(bool)
    return arr.copy()


def check_choice(value, name: str, allowed: tuple, *, upper: bool = False) -> str:
    """``value`` (upper-cased first when ``upper``) when it is one of ``allowed``."""
    v = value.upper() if upper and isinstance(value, str) else value
    if v not in allowed:
        raise DesignError(f"{name} = {value!r}: expected one of {', '.join(map(repr, allowed))}")
    return v


def format_agents(idx) -> str:
    """0-based agent indices as a 1-based list for messages (the first 10, then a count)."""
    idx = [int(i) + 1 for i in idx]
    if len(idx) > 10:
        return ", ".join(map(str, idx[:10])) + f", ... ({len(idx)} agents)"
    return ", ".join(map(str, idx))
