"""Scenario -> simulation inputs -> Result."""

from __future__ import annotations

import dataclasses

from armsync.engine import simulate
from armsync.result import Result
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
    return simulate(
        build_network(scenario),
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


def label(scenario: Scenario) -> str:
    """``name (exact inverse)``; an inexact inverse names its sliding form too."""
    spec = scenario.control
    if spec.inverse == "exact":
        return f"{scenario.name} (exact inverse)"
    return f"{scenario.name} ({spec.inverse} inverse, {spec.sliding} form of s)"


def replace_solver(scenario: Scenario, **changes) -> Scenario:
    """The same scenario with some solver options changed."""
    return dataclasses.replace(scenario, solver=dataclasses.replace(scenario.solver, **changes))
