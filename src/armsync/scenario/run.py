"""Scenario -> simulation inputs -> Result, with metadata that describe the run fully.

The result's metadata hold the scenario's TOML text (``scenario_toml``, read back by
:func:`armsync.result_io.scenario_from_result`) and, readable without it, the graph, the
robots, the initial state, x_d, the schedule's work intervals and the solver's singular
threshold, so that result.nc says what produced it.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np

from armsync.control.pinning import PinningControl
from armsync.engine import simulate
from armsync.errors import SimulationError
from armsync.joint_limits import joint_limit_crossings
from armsync.result import Result, json_default
from armsync.robots.urdf import joint_names
from armsync.scenario.edit import scenario_toml
from armsync.scenario.schema import Scenario, build_control, build_network
from armsync.versions import versions

# Task spaces and how many of their coordinates are positions [m] (the rest are angles).
POSITION_COORDINATES = {"position": None, "planar": 2}


def run_scenario(scenario: Scenario, *, progress: bool = False) -> Result:
    """Simulate a validated scenario; the result's metadata record what produced it
    (:func:`run_metadata`)."""
    network = build_network(scenario)
    control = build_control(scenario)
    result = simulate(
        network,
        control,
        scenario.schedule,
        scenario.desired,
        scenario.t_span,
        q0=scenario.q0,
        dq0=scenario.dq0,
        solver=scenario.solver,
        save_dt=scenario.save_dt,
        save=scenario.save,
        progress=progress,
        metadata=run_metadata(scenario, control),
    )
    return _with_joint_limits(result, scenario, network, control)


def run_metadata(scenario: Scenario, control=None) -> dict:
    """What produced a run, as plain JSON data (lists, not tuples or arrays, so that a
    result read back from its file has equal metadata).

    Keys: scenario, source, description, law, inverse, damping, sliding, lambda, c, k (per
    agent), pinned (1-based), schedule (its summary), work_intervals ((m, 2) work time on
    the horizon [s], exact), settle_time, versions, label, scenario_toml (the scenario as
    TOML, :func:`armsync.scenario.edit.scenario_toml`), edges ([from, to], 1-based: agent
    ``to`` receives from ``from``), edge_weights (a_ij), robots (each agent's robot name),
    robot_tables (the ``[robots]`` tables), q0, dq0 (N, n), desired (:func:`desired_description`),
    task_space, manipulability_units (None when |det J| has no single unit),
    singular_threshold (None: the watch is off), t_span and intermittent
    (:func:`is_intermittent`).
    """
    spec = scenario.control
    control = build_control(scenario) if control is None else control
    t0, t1 = scenario.t_span
    arm = scenario.arms[0]
    metadata = dict(
        scenario=scenario.name,
        source=scenario.source,
        description=scenario.description,
        law=spec.law,
        inverse=spec.inverse,
        damping=spec.damping if spec.inverse == "damped" else None,
        sliding=spec.sliding,
        # the file's spelling, as in TOML (lam is the Python name: lambda is a keyword)
        **{"lambda": spec.lam},
        c=spec.c,
        k=spec.k.tolist(),
        pinned=[int(i) + 1 for i in spec.pinned.nonzero()[0]],
        schedule=scenario.schedule.summary(t0, t1),
        work_intervals=scenario.schedule.work_intervals(t0, t1).tolist(),
        settle_time=scenario.settle_time,
        versions=versions(),
        label=label(scenario),
        scenario_toml=scenario_toml(scenario),
        edges=[[j, i] for j, i, _ in scenario.graph.edges()],
        edge_weights=[w for _, _, w in scenario.graph.edges()],
        robots=list(scenario.robot_names),
        robot_tables=scenario.raw.get("robots", {}),
        q0=np.asarray(scenario.q0, dtype=float).tolist(),
        dq0=np.asarray(scenario.dq0, dtype=float).tolist(),
        desired=desired_description(scenario.desired),
        task_space=arm.task_name,
        manipulability_units=manipulability_units(scenario.arms),
        singular_threshold=scenario.solver.singular_threshold,
        t_span=[float(t0), float(t1)],
        intermittent=is_intermittent(scenario, control),
    )
    # One JSON round trip: NumPy scalars become Python numbers, tuples lists (NaN and inf
    # are kept: json writes and reads them).
    return json.loads(json.dumps(metadata, default=json_default))


def desired_description(desired) -> dict:
    """x_d as data: ``{"kind": "expressions", "x": [...], "params": {...}}`` for
    expressions, ``{"kind": "exosystem", "S", "C", "w0", "t0"}`` for an exosystem
    (x_d = C expm(S (t - t0)) w0), ``{"kind": "callable", "dim"}`` for a Python callable."""
    if hasattr(desired, "S"):
        return dict(kind="exosystem", S=np.asarray(desired.S).tolist(),
                    C=np.asarray(desired.C).tolist(), w0=np.asarray(desired.w0).tolist(),
                    t0=float(desired.t0))
    if desired.expressions is None:
        return dict(kind="callable", dim=int(desired.dim))
    params = dict(zip(desired.param_names, np.asarray(desired.params).tolist(), strict=True))
    return dict(kind="expressions", x=list(desired.expressions), params=params)


def is_intermittent(scenario: Scenario, control) -> bool | None:
    """True when the law's torques are switched by a work/rest schedule: the schedule is
    not work all the time on the horizon and the law applies torques in work time only.

    ``"intermittent"`` (law (9)) follows the schedule; ``"continuous"`` (law (28)) has an
    always-on schedule; ``"networked"`` follows it with ``rest = "off"`` and not with
    ``rest = "on"``. None for another (plug-in) law, whose use of the flag is not known.
    """
    t0, t1 = scenario.t_span
    work = scenario.schedule.work_intervals(t0, t1)
    always = work.shape[0] == 1 and work[0, 0] <= t0 and work[0, 1] >= t1
    if always:
        return False
    if not isinstance(control, PinningControl):
        return None
    return getattr(control, "rest", "off") == "off"


def manipulability_units(arms) -> str | None:
    """The unit of |det J_i| (sqrt(det J_i J_i^T) for a redundant arm) when it is one: a
    row of J per task coordinate (m per rad for a position, 1 for an angle) and a column per
    joint, so revolute joints give m^p for p position coordinates ("m2" for the planar
    2-link arms). None when prismatic joints (m per m) mix the units."""
    if any(np.any(np.asarray(getattr(a, "prismatic", 0.0)) > 0) for a in arms):
        return None
    arm = arms[0]
    task = arm.task_name
    if task in POSITION_COORDINATES:
        p = POSITION_COORDINATES[task] or arm.task_dim
    elif task == "pose":  # planar (x, y, phi) or spatial (x, y, z, three angles)
        p = arm.task_dim - (1 if arm.task_dim == 3 else 3)
    else:
        return None
    return f"m{p}" if p != 1 else "m"


# Save subintervals of the re-simulated save interval around a joint-limit crossing: the
# Hermite interpolant's error falls by this to the 4th (1.7e7), below the solver's error.
REFINE_SUBINTERVALS = 64


def _with_joint_limits(result: Result, scenario: Scenario, network, control) -> Result:
    """The result with the joints that left their URDF limits (arms that have limits and
    a saved trajectory only), each first crossing placed by :func:`refined_crossings`."""
    arms = network.arms
    lower, upper = getattr(arms, "lower", None), getattr(arms, "upper", None)
    if lower is None or not result.has_trajectory:
        return result
    names = [joint_names(scenario.raw["robots"][r], f"robots.{r}")
             for r in scenario.robot_names]
    lower, upper = np.asarray(lower), np.asarray(upper)
    crossings = joint_limit_crossings(result.t, result.q, lower, upper, names, dq=result.dq)
    crossings = refined_crossings(crossings, result, scenario, network, control,
                                  lower, upper, names)
    return dataclasses.replace(result, joint_limits=crossings)


def refined_crossings(crossings, result, scenario, network, control, lower, upper, names):
    """The crossings placed again on a re-simulation of their save interval: for each save
    interval [t_k-1, t_k] holding first crossings, the closed loop is solved afresh from
    the saved state at t_k-1 with the run's solver options, saved :data:`REFINE_SUBINTERVALS`
    times as often, and the crossing is found on that (cubic Hermite, bisection). Only for
    a law without a state of its own (the saved q, dq are then the whole state); for one
    with a state (held messages, an observer), or where the short run fails or does not
    cross, the crossing stays where the saved instants put it."""
    if control.state_size(network) > 0 or not crossings:
        return crossings
    out = [dict(c) for c in crossings]
    brackets = {}
    for index, c in enumerate(out):
        k = int(np.searchsorted(result.t, c["t"], side="left"))
        if 0 < k < result.t.size:
            brackets.setdefault(k, []).append(index)
    for k, members in brackets.items():
        t_a, t_b = float(result.t[k - 1]), float(result.t[k])
        try:
            short = simulate(network, control, scenario.schedule, scenario.desired, (t_a, t_b),
                             q0=result.q[k - 1], dq0=result.dq[k - 1], solver=scenario.solver,
                             save_dt=(t_b - t_a) / REFINE_SUBINTERVALS)
        except SimulationError:
            continue
        found = {(f["agent"], f["joint"], f["limit"]): f["t"]
                 for f in joint_limit_crossings(short.t, short.q, lower, upper, names,
                                                dq=short.dq)}
        for index in members:
            c = out[index]
            c["t"] = found.get((c["agent"], c["joint"], c["limit"]), c["t"])
    return sorted(out, key=lambda d: (d["t"], d["agent"], d["joint"]))


def label(scenario: Scenario) -> str:
    """``name (exact inverse)``; an inexact inverse names its sliding form too."""
    spec = scenario.control
    if spec.inverse == "exact":
        return f"{scenario.name} (exact inverse)"
    return f"{scenario.name} ({spec.inverse} inverse, {spec.sliding} form of s)"


def replace_solver(scenario: Scenario, **changes) -> Scenario:
    """The same scenario with some solver options changed (``[solver]`` keys, validated
    again: :meth:`Scenario.replace`). ``singular_threshold=None`` turns the watch off (0);
    ``dt0=None`` restores the starting-step estimate."""
    if "singular_threshold" in changes and changes["singular_threshold"] is None:
        changes["singular_threshold"] = 0.0
    return scenario.replace({f"solver.{key}": value for key, value in changes.items()})
