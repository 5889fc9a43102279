"""The design workflow's synthesis: gains at least cost, and the synthesised design simulated.

:func:`synthesize_design` picks xi and lambda (:func:`~armsync.design.theorem.design_xi`),
synthesises the gains (:func:`~armsync.design.gains.synthesize_gains`, with the bisection
cross-check for uniform k), finds the smallest pinned sets at the gain caps, checks Theorem
4.1 at the gains found and (with a ``simulate`` callback) runs the synthesised design to set
its measured ultimate error against eps_* (:func:`compare_with_simulation`).
:func:`unbounded_delta` says when no finite delta bounds a run.
"""

from __future__ import annotations

import math

import numpy as np

from armsync.design.gains import synthesize_gains
from armsync.design.pinning import minimal_pinning
from armsync.design.run_bounds import delta_from_result
from armsync.design.theorem import ModelBounds, design_xi
from armsync.design.workflow_types import (
    BoundVsMeasured,
    DesignGains,
    DesignInputs,
    MakeVariant,
    Simulate,
    SimulationComparison,
    SynthesisOutcome,
    short_number,
)
from armsync.errors import DesignError
from armsync.metrics import compute_metrics
from armsync.result import Result

__all__ = ["compare_with_simulation", "synthesize_design", "unbounded_delta"]


def unbounded_delta(result: Result, sampled: float | None) -> str | None:
    """Why no finite delta bounds ||Delta_i|| along ``result``, or None.

    Delta_i = M r_i' + C r_i with r_i = J_i^{-1}(x_d' - lambda e_i) (eqs. (5), (10)): r_i grows
    like 1/det J_i and r_i' like 1/det J_i^2 at a singular configuration. A run that passes
    one (det J_i changes sign) has sup ||Delta_i|| = inf; the largest value on its save grid
    only says how near a saved instant fell to the passage."""
    if not result.passages:
        return None
    first = result.passages[0]
    total = int(sum(result.passage_counts)) if result.passage_counts is not None else \
        len(result.passages)
    where = "work" if first["work"] else "rest"
    return (f"unbounded: the run passes through det J = 0 {total} time(s), first agent "
            f"{first['agent']} at t = {first['t']:.4g} s ({where} time), where r_i' ~ "
            f"1/det J_i^2; the largest value on the save grid, {short_number(sampled)}, is "
            "only where a saved instant fell near a passage")


def synthesize_design(inputs: DesignInputs, eps, rho, bounds: ModelBounds, omega1, omega2,
                      objective, weights, uniform_k, c_max, k_max,
                      simulate: Simulate | None, make_variant: MakeVariant | None,
                      log) -> SynthesisOutcome:
    """Gains at least cost for the network's pinned set, checked and (optionally) run."""
    lam = inputs.lam
    lambda_note = None
    try:
        xi = design_xi(eps, lam, omega1, omega2, bounds, rho=rho, xi1=None)
    except DesignError as exc:
        lambda_note = (f"the scenario's lambda = {lam:g} cannot satisfy Theorem 4.1: "
                       f"{exc}; lambda synthesised too")
        xi = design_xi(eps, None, omega1, omega2, bounds, rho=rho, xi1=None)
    target = xi["target"]
    log(f"[{inputs.name}] synthesis: objective {objective}, lambda {xi['lam']:.4g}, "
        f"xi1 {xi['xi1']:.4g}, xi2 {xi['xi2'] if xi['xi2'] is None else round(xi['xi2'], 4)},"
        f" target lambda_min(c L^S + K) >= {target:.6g}")
    method = "bisection" if uniform_k and inputs.n_agents > 200 else "sdp"
    gains = synthesize_gains(inputs.graph, inputs.pinned, target, objective=objective,
                             weights=weights, uniform_k=uniform_k, c_max=c_max,
                             k_max=k_max, method=method)
    cross = None
    if uniform_k and method == "sdp" and objective != "mix":
        cross = synthesize_gains(inputs.graph, inputs.pinned, target, objective=objective,
                                 weights=weights, uniform_k=True, c_max=c_max,
                                 k_max=k_max, method="bisection")
    pinning = None
    if c_max is not None and k_max is not None:
        pinning = {
            m: minimal_pinning(inputs.graph, target, c_max=c_max, k_max=k_max, method=m)
            for m in (("exact", "greedy", "remark") if inputs.n_agents <= 14
                      else ("greedy", "remark"))}
    outcome = dict(objective=objective, uniform_k=uniform_k, rho=rho, weights=tuple(weights),
                   xi=xi, gains=gains, lambda_note=lambda_note, bisection_cross_check=cross,
                   minimal_pinning=pinning)
    if not gains.ok:
        return SynthesisOutcome(**outcome, verdict=f"{gains.status}: {gains.reason}")
    k = np.asarray(gains.k, dtype=float)
    check = inputs.theorem_check(eps, bounds, xi["xi1"], xi["xi2"], omega1, omega2,
                                 lam=xi["lam"], c=gains.c, k=k)
    design = DesignGains(lam=xi["lam"], c=gains.c, k=k, pinned=inputs.pinned,
                         name=f"{inputs.name}-synth-{objective}",
                         description=(f"{inputs.name} with gains synthesised by armsync "
                                      f"design (objective {objective}, eps {eps:g}, rho "
                                      f"{xi['rho']:.4g})"))
    variant = None if make_variant is None else make_variant(design)
    simulation = None
    if simulate is not None:
        simulation = compare_with_simulation(inputs, design, simulate, eps, bounds, xi,
                                             omega1, omega2, log)
    return SynthesisOutcome(**outcome, check=check, design=design, variant=variant,
                            simulation=simulation)


def compare_with_simulation(inputs: DesignInputs, design: DesignGains, simulate: Simulate,
                            eps, bounds: ModelBounds, xi, omega1,
                            omega2, log) -> SimulationComparison:
    """Run the synthesised design; set its measured ultimate error against eps_*."""
    log(f"[{design.name}] simulating the synthesised design")
    inverse = inputs.inverse
    result = simulate(design, inverse)
    first_status = result.status
    if result.status.code == "singular" and inverse == "exact":
        log(f"[{design.name}] {result.status.message}; rerunning with the damped inverse")
        inverse = "damped"
        result = simulate(design, inverse)
    metrics = compute_metrics(result, settle_time=inputs.settle_time)
    measured = metrics["overall"]["max_error_after_t0"]
    est = delta_from_result(result, inputs.arms, inputs.desired, design.lam)
    sampled = None if est.delta is None else est.delta.value
    unbounded = unbounded_delta(result, sampled)
    rows = []
    for label, delta in (("delta of this run (estimate)", None if unbounded else sampled),
                         ("delta used for the check", bounds.delta)):
        if delta is None or not math.isfinite(delta):
            continue
        ch = inputs.theorem_check(eps, bounds.with_delta(delta), xi["xi1"], xi["xi2"],
                                  omega1, omega2, lam=design.lam, c=design.c, k=design.k,
                                  pinned=design.pinned)
        rows.append(BoundVsMeasured(
            delta=delta, delta_label=label, eps_star=ch.eps_star, measured=measured,
            ratio=None if (measured in (None, 0) or ch.eps_star is None)
            else ch.eps_star / measured))
    return SimulationComparison(
        status=result.status.code, message=result.status.message,
        exact_inverse_status=first_status.code, exact_inverse_message=first_status.message,
        delta_of_run=unbounded, settle_time=inputs.settle_time,
        measured_ultimate_error=measured,
        per_agent_after_t0=tuple(a["max_error_after_t0"] for a in metrics["agents"]),
        inverse=inverse, rows=tuple(rows), steps=result.stats.get("num_steps"),
        run_s=result.timings.get("run_s"))
