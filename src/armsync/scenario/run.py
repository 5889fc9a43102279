"""Scenario -> simulation inputs -> Result."""

from __future__ import annotations

import dataclasses

from armsync.control.pinning import EdgeCoupling, PinningControl
from armsync.result import Result
from armsync.robots.planar import stack_arms
from armsync.scenario.schema import Scenario
from armsync.simulate import Network, simulate
from armsync.versions import versions


def build_network(scenario: Scenario) -> Network:
    return Network(
        arms=stack_arms(scenario.arms), coupling=EdgeCoupling.from_digraph(scenario.graph)
    )


def build_control(scenario: Scenario) -> PinningControl:
    spec = scenario.control
    return PinningControl.build(
        k=spec.k, pinned=spec.pinned, lam=spec.lam, c=spec.c,
        inverse=spec.inverse, damping=spec.damping,
    )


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
        lam=spec.lam,
        c=spec.c,
        k=spec.k.tolist(),
        pinned=[int(i) + 1 for i in spec.pinned.nonzero()[0]],
        schedule=scenario.schedule.summary(*scenario.t_span),
        settle_time=scenario.settle_time,
        versions=versions(),
        label=f"{scenario.name} ({spec.inverse} inverse)",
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


def replace_solver(scenario: Scenario, **changes) -> Scenario:
    """The same scenario with some solver options changed."""
    return dataclasses.replace(scenario, solver=dataclasses.replace(scenario.solver, **changes))
