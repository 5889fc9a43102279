"""How a run ended, and which agent caused it: the rule, applied to the solve's diagnosis.

1. ``ok``: the run reached t1.
2. A stop margin reached 0 (an event, or a level found at a segment's start). The cause is
   the smallest margin at the stop; margins within ``TIE`` of it tie, and ties go in the
   order diverged, desired, singular (a state that blew up explains everything after it).
   - ``diverged``: the first agent whose state is not finite, else the fastest joint.
   - ``desired``: the trajectory, no agent; the message names the coordinate, the
     derivative and the value.
   - ``singular``: the watched agent with the smallest margin sign_i det J_i / threshold - 1.
3. The field is not finite at a segment's start with every margin positive (a torque
   overflowed): ``diverged``, the first agent whose acceleration is not finite.
4. ``stalled`` (the step size collapsed), ``max_steps`` (the budget is spent) and ``failed``
   (any other solver failure): the agent with the largest joint acceleration at the stop,
   a non-finite one first and the lowest number among equals: its dynamics set the step.
   The message also names the agent with the smallest |det J|. A ``failed`` run whose state
   is no longer finite or too fast is ``diverged`` (rule 2).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from armsync.engine.solve import BAD_FIELD, BUDGET, COMPLETED, FAILED, STALLED, STOPPED
from armsync.engine.options import SolverOptions
from armsync.result import Status

# Two margins closer than this at a stop are one event (the bisection locates a root to
# 1e-10 in the margin).
TIE = 1e-9
DERIVATIVES = ("x_d", "x_d'", "x_d''")


def diagnosis_dict(diag) -> dict:
    """A :class:`armsync.engine.solve.Diagnosis` as a dict of NumPy arrays (the margins a
    tuple of arrays), what :func:`status_of` reads."""
    out = {}
    for f in dataclasses.fields(diag):
        value = getattr(diag, f.name)
        out[f.name] = (tuple(np.asarray(v) for v in value) if isinstance(value, tuple)
                       else np.asarray(value))
    return out


def _first_max(values: np.ndarray) -> int:
    """Index of the largest entry, inf counting as largest and the lowest index first."""
    values = np.where(np.isnan(values), np.inf, values)
    return int(np.flatnonzero(values == np.max(values))[0])


def status_of(diag: dict, options: SolverOptions, *, inverse: str, t1: float,
              expressions=None) -> Status:
    """The :class:`Status` of one run from its diagnosis (NumPy arrays: the fields of
    :class:`armsync.engine.solve.Diagnosis`, one run)."""
    outcome = int(diag["outcome"])
    t = float(diag["t"])
    if outcome == COMPLETED:
        return Status("ok", "completed", t=t)
    margin = {name: float(v) for name, v in zip(("diverged", "desired", "singular"),
                                                  diag["margins"], strict=True)}
    if outcome == STOPPED or (outcome == FAILED
                                        and margin["diverged"] <= 0):
        smallest = min(margin.values())
        cause = next(name for name, value in margin.items() if value <= smallest + TIE)
        return {"diverged": _diverged, "desired": _desired, "singular": _singular}[cause](
            diag, options, t=t, inverse=inverse, expressions=expressions)
    if outcome == BAD_FIELD:
        agent = _first_max(diag["accel"])
        return Status("diverged", f"agent {agent + 1}: the closed loop's acceleration is not "
                                  f"finite at t = {t:.6g} s (a torque overflowed)",
                      t=t, agent=agent + 1)
    agent = _first_max(diag["accel"])
    manip = np.abs(diag["det"])
    weakest = int(np.argmin(manip))
    use = ("watched" if diag["watched"][weakest] else
           "its J^-1 in use, watch off" if diag["in_use"][weakest] else "its J^-1 not in use")
    cause = (f"agent {agent + 1} accelerates fastest (|ddq| = {diag['accel'][agent]:.3g} "
             f"rad/s^2); the smallest |det J| is {manip[weakest]:.3g} (agent {weakest + 1}, "
             f"{use})")
    if outcome == STALLED:
        return Status("stalled", f"the step size collapsed to {float(diag['dt']):.3g} s at "
                                 f"t = {t:.6g} s (solver.dt_min = {options.dt_min:g} s): the "
                                 f"closed loop has no bounded solution here; " + cause,
                      t=t, agent=agent + 1)
    if outcome == BUDGET:
        return Status("max_steps", f"step budget of {options.max_steps} steps spent at "
                                   f"t = {t:.6g} s; " + cause, t=t, agent=agent + 1)
    return Status("failed", f"the solver failed at t = {t:.6g} s; " + cause, t=t,
                  agent=agent + 1)


def _diverged(diag, options, *, t, **_):
    speed = np.asarray(diag["speed"])
    agent = _first_max(speed)
    if not np.isfinite(speed[agent]):
        return Status("diverged", f"agent {agent + 1}: the state is not finite at "
                                  f"t = {t:.6g} s", t=t, agent=agent + 1)
    return Status("diverged", f"agent {agent + 1}: a joint speed of {speed[agent]:.4g} rad/s "
                              f"reached the limit {options.speed_limit:g} rad/s at "
                              f"t = {t:.6g} s", t=t, agent=agent + 1)


def _desired(diag, options, *, t, expressions=None, **_):
    values = np.asarray(diag["desired"])  # (3, m)
    bad = np.where(np.isfinite(values), np.abs(values), np.inf)
    k, i = np.unravel_index(int(np.argmax(bad)), bad.shape)
    text = f" ({expressions[i]!r})" if expressions else ""
    value = values[k, i]
    what = ("is not finite" if not np.isfinite(value) else
            f"= {value:.4g} (SI) reaches solver.desired_limit = {options.desired_limit:g}")
    return Status("desired", f"desired trajectory: {DERIVATIVES[k]}[{i + 1}]{text} {what} "
                             f"at t = {t:.6g} s", t=t)


def measure_name(length: float) -> str:
    """The watch's measure in messages: "|det J|" with L = 1 m (where |det J_s| is |det J|
    in SI units), "|det J_s| (L = ... m)" otherwise."""
    return "|det J|" if length == 1.0 else f"|det J_s| (L = {length:g} m)"


def _singular(diag, options, *, t, inverse, **_):
    th = options.singular_threshold
    det, sign = np.asarray(diag["det"]), np.asarray(diag["sign"])
    watched = np.asarray(diag["watched"], dtype=bool)
    per_agent = np.where(watched, sign * det / th - 1.0, np.inf)
    agent = int(np.argmin(per_agent))
    when = "work time" if float(diag["work"]) > 0 else "rest time"
    measure = measure_name(options.singular_length)
    if per_agent[agent] < -1e-6:
        what = (f"{measure} = {abs(det[agent]):.3g} is below the threshold {th:g} at "
                f"t = {t:.6g} s, where the law takes up its J^-1 ({when})")
    else:
        what = (f"{measure} fell to the threshold {th:g} at t = {t:.6g} s while the law "
                f"uses its J^-1 ({when})")
    hint = ("; try the damped inverse" if inverse == "exact" else f" ({inverse} inverse)")
    return Status("singular", f"agent {agent + 1}: {what}{hint}", t=t, agent=agent + 1)
