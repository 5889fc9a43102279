"""Joint limits reached during a run (URDF arms carry them; the plant does not enforce them).

The URDF's ``<limit lower upper>`` describe the real arm; armsync's plant is the rigid-body
model without stops, so a run may take a joint past its limit. This module reports it: for
each agent and joint, the first instant its coordinate leaves [lower, upper], found on the
saved trajectory and placed on the cubic Hermite interpolant of q between the two saved
instants around the crossing (their q and dq, the solver's own values there), by
bisection to round-off. The interpolant's error is h^4 max|q^(4)| / 384 over a save
interval h; the crossing time is off by about that over |dq| there, so by save_dt^4:
2.0e-9 s at save_dt = 0.01 s on the crossing of tests/test_joint_limits.py, where linear
interpolation was 3.2e-6 s off. :func:`armsync.scenario.run.refined_crossings` then
re-simulates that save interval (for a law without a state of its own) and places the
crossing on it to 1.4e-11 s there. Without dq (a Result built by hand) the crossing is
placed by linear interpolation, to the save interval's resolution.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["format_joint_limits", "hermite_crossing", "joint_limit_crossings"]


# Bisection steps on the interpolant's parameter s in [0, 1]: 2^-60 is below round-off of t.
BISECTIONS = 60
# The first sign change is looked for on this many subintervals first (a cubic may cross
# the bound up to three times within one save interval).
SCAN = 64


def hermite_crossing(t0: float, t1: float, q0: float, q1: float, dq0: float, dq1: float,
                     bound: float) -> float:
    """The first time in [t0, t1] where the cubic Hermite interpolant of (q0, dq0) at t0
    and (q1, dq1) at t1 reaches ``bound`` (q0 on one side of it, q1 on the other or on
    it), by bisection in the first subinterval of a scan where the sign changes."""
    h = t1 - t0

    def value(s):
        return ((2 * s**3 - 3 * s**2 + 1) * q0 + (s**3 - 2 * s**2 + s) * h * dq0
                + (-2 * s**3 + 3 * s**2) * q1 + (s**3 - s**2) * h * dq1) - bound

    side = np.sign(value(0.0))
    grid = np.linspace(0.0, 1.0, SCAN + 1)
    changed = np.flatnonzero(np.sign(value(grid)) != side)
    lo, hi = (grid[changed[0] - 1], grid[changed[0]]) if changed.size else (0.0, 1.0)
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        if np.sign(value(mid)) == side:
            lo = mid
        else:
            hi = mid
    return float(t0 + h * 0.5 * (lo + hi))


def joint_limit_crossings(t: np.ndarray, q: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                          names: Sequence[Sequence[str]] | None = None,
                          dq: np.ndarray | None = None) -> list[dict]:
    """The first crossing of each (agent, joint) out of its limits, in time order.

    Args:
        t: (T,) saved instants; q: (T, N, n) joint coordinates; dq: (T, N, n) their
            speeds (None: linear interpolation between saved instants).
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
            elif dq is not None:  # between t[k-1] (inside) and t[k] (outside)
                when = hermite_crossing(t[k - 1], t[k], q[k - 1, i, j], q[k, i, j],
                                        dq[k - 1, i, j], dq[k, i, j], bound[i, j])
            else:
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
