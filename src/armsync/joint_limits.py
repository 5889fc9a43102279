"""Joint limits reached during a run (URDF arms carry them; the plant does not enforce them).

The URDF's ``<limit lower upper>`` describe the real arm; armsync's plant is the rigid-body
model without stops, so a run may take a joint past its limit. This module reports it: for
each agent and joint, the first instant its angle leaves [lower, upper], found on the saved
trajectory and placed by linear interpolation between the two saved instants around the
crossing (so to the save interval's resolution, exact where q is linear in between).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["joint_limit_crossings", "format_joint_limits"]


def joint_limit_crossings(t: np.ndarray, q: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                          names: Sequence[Sequence[str]] | None = None) -> list[dict]:
    """The first crossing of each (agent, joint) out of its limits, in time order.

    Args:
        t: (T,) saved instants; q: (T, N, n) joint angles.
        lower, upper: (N, n) limits (-inf/inf where a joint has none).
        names: per agent, the joint names (URDF), or None.
    Returns:
        dicts ``{"t", "agent" (1-based), "joint" (1-based), "name", "limit" ("lower" or
        "upper"), "bound", "extreme"}``: ``extreme`` is the farthest the joint went past the
        bound over the run.
    """
    t, q = np.asarray(t, float), np.asarray(q, float)
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    found = []
    for side, bound, beyond in (("lower", lower, lambda v, b: v < b),
                                ("upper", upper, lambda v, b: v > b)):
        outside = beyond(q, bound[None])
        for i, j in zip(*np.nonzero(outside.any(axis=0)), strict=True):
            k = int(np.argmax(outside[:, i, j]))
            if k == 0:
                when = float(t[0])
            else:  # q crosses the bound between t[k-1] (inside) and t[k] (outside)
                q0, q1 = q[k - 1, i, j], q[k, i, j]
                when = float(t[k - 1] + (t[k] - t[k - 1]) * (bound[i, j] - q0) / (q1 - q0))
            values = q[:, i, j]
            extreme = float(values.min() if side == "lower" else values.max())
            found.append(dict(t=when, agent=int(i) + 1, joint=int(j) + 1,
                              name=None if names is None else str(names[i][j]), limit=side,
                              bound=float(bound[i, j]), extreme=extreme))
    return sorted(found, key=lambda d: (d["t"], d["agent"], d["joint"]))


def format_joint_limits(crossings: list[dict], *, limit: int = 8) -> str:
    """What ``armsync run`` prints: one line per (agent, joint) that left its limits."""
    if not crossings:
        return "no joint limit reached"
    lines = [f"{len(crossings)} joint(s) past their URDF limits (the plant has no stops):"]
    for c in crossings[:limit]:
        name = f" ({c['name']})" if c["name"] else ""
        lines.append(f"  agent {c['agent']} joint {c['joint']}{name} at t = {c['t']:.4g} s: "
                     f"{c['limit']} limit {c['bound']:.4g}, reached {c['extreme']:.4g}")
    if len(crossings) > limit:
        lines.append(f"  ... {len(crossings) - limit} more (metrics.json)")
    return "\n".join(lines)
