"""Scenario -> simulation inputs -> Result."""

from __future__ import annotations

import dataclasses

import numpy as np

from armsync.engine import simulate
from armsync.joint_limits import joint_limit_crossings
from armsync.result import Result
from armsync.robots.urdf import joint_names
from armsync.scenario.schema import Scenario, build_control, build_network
from armsync.versions import versions


def run_scenario(scenario: Scenario, *, progress: bool = False) -> Result:
    """Simulate a validated scenario; the result's metadata records what produced it."""
    spec = scenario.control
    metadata = dict(
        scenario=scenario.name,
        source=scenario.source,
        description=scenario.description,
        law=spec.law,
        inverse=spec.inverse,
        damping=spec.damping if spec.inverse == "damped" else None,
        sliding=spec.sliding,
        lam=spec.lam,
        c=spec.c,
        k=spec.k.tolist(),
        pinned=[int(i) + 1 for i in spec.pinned.nonzero()[0]],
        schedule=scenario.schedule.summary(*scenario.t_span),
        settle_time=scenario.settle_time,
        versions=versions(),
        label=label(scenario),
    )
    network = build_network(scenario)
    result = simulate(
        network,
        build_control(scenario),
        scenario.schedule,
        scenario.desired,
        scenario.t_span,
        q0=scenario.q0,
        dq0=scenario.dq0,
        solver=scenario.solver,
        save_dt=scenario.save_dt,
        save=scenario.save,
        progress=progress,
        metadata=metadata,
    )
    return _with_joint_limits(result, scenario, network.arms)


def _with_joint_limits(result: Result, scenario: Scenario, arms) -> Result:
    """The result with the joints that left their URDF limits (arms that have limits and
    a saved trajectory only)."""
    lower, upper = getattr(arms, "lower", None), getattr(arms, "upper", None)
    if lower is None or not result.has_trajectory:
        return result
    names = [joint_names(scenario.raw["robots"][r], f"robots.{r}")
             for r in scenario.robot_names]
    crossings = joint_limit_crossings(result.t, result.q, np.asarray(lower), np.asarray(upper),
                                      names)
    return dataclasses.replace(result, joint_limits=crossings)


def label(scenario: Scenario) -> str:
    """``name (exact inverse)``; an inexact inverse names its sliding form too."""
    spec = scenario.control
    if spec.inverse == "exact":
        return f"{scenario.name} (exact inverse)"
    return f"{scenario.name} ({spec.inverse} inverse, {spec.sliding} form of s)"


def replace_solver(scenario: Scenario, **changes) -> Scenario:
    """The same scenario with some solver options changed."""
    return dataclasses.replace(scenario, solver=dataclasses.replace(scenario.solver, **changes))
