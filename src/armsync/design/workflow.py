"""The design workflow: Theorem 4.1 for a whole network, with computed bounds and synthesis.

For a network and an eps this computes the model bounds of its robots, estimates delta,
checks the theorem with the paper's printed bounds (when the design carries them) and with
the computed ones side by side, recomputes every figure the source paper printed for its
design, and optionally synthesises gains at least cost, finds the smallest pinned sets at a
gain cap and the longest admissible rest, then simulates the synthesised design to set the
measured ultimate error against the bound eps_*.

It takes model objects (:class:`~armsync.design.workflow_types.DesignInputs`) and callbacks
for what needs the scenario layer (simulating, deriving the synthesised scenario), and
returns a :class:`~armsync.design.workflow_types.DesignReport`. The synthesis and the
simulation of its design are in :mod:`armsync.design.synthesis_run`; the text and files in
``report/design_report.py`` (the layer above, which also adapts a scenario to these inputs).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from armsync.design.gain_problem import OBJECTIVES
from armsync.design.joint_bounds import bounds_key, robot_bounds
from armsync.design.run_bounds import delta_from_result
from armsync.design.synthesis_run import synthesize_design, unbounded_delta
from armsync.design.theorem import ModelBounds, longest_rest
from armsync.design.trajectory_bounds import (
    conditioning_of_motion,
    delta_of_motion,
    sampled_motion,
)
from armsync.design.workflow_types import (
    CheckEntry,
    DeltaEstimates,
    DeltaRun,
    DesignInputs,
    DesignReport,
    DesignTimings,
    FigureValue,
    MakeVariant,
    NetworkBoundsEntry,
    PrintedFigure,
    RobotBoundsEntry,
    Simulate,
)
from armsync.errors import ArmsyncError, DesignError
from armsync.result import Result

__all__ = [
    "OBJECTIVES",
    "PRINTED_DIGIT_UNITS",
    "delta_estimates",
    "design_workflow",
    "network_robot_bounds",
    "printed_figures",
]

# A printed figure "holds" when the recomputed value is within one unit of its last printed
# digit: the paper rounds some figures and truncates others (79.733 -> 79.7).
PRINTED_DIGIT_UNITS = 1.0


def design_workflow(
    inputs: DesignInputs,
    *,
    eps: float | None = None,
    synthesize: str | None = None,
    weights: tuple[float, float] = (1.0, 1.0),
    uniform_k: bool = False,
    rho: float | None = None,
    c_max: float | None = None,
    k_max: float | None = None,
    simulate: Simulate | None = None,
    make_variant: MakeVariant | None = None,
    log: Callable[[str], None] = print,
) -> DesignReport:
    """The design report of a network.

    ``eps``/``rho`` None: the design's own (``inputs.eps``, ``inputs.rho``). ``simulate``
    None: no runs (delta from the ideal motion only; no check of the synthesised design).
    ``make_variant`` turns a synthesised design into what the report keeps of it.
    """
    if synthesize is not None and synthesize not in OBJECTIVES:
        raise DesignError(f"synthesize = {synthesize!r}: expected one of {', '.join(OBJECTIVES)}")
    if synthesize is not None and inputs.observer is not None:
        # The synthesis chooses c and the pinned agents' k of law (9); the observer law has
        # c = 0 and its pinned agents are the leader channels, so its result means nothing.
        raise DesignError(f"synthesize = {synthesize!r}: not for law = {inputs.law!r} (no "
                          "coupling through s_j, control.pinned are the leader channels)")
    eps = inputs.eps if eps is None else float(eps)
    rho = inputs.rho if rho is None else float(rho)
    if not (math.isfinite(eps) and eps > 0):
        raise DesignError(f"eps = {eps!r}: expected a finite number > 0")
    t0, t1 = inputs.t_span
    omega1 = inputs.schedule.omega1(t0, t1)
    omega2 = inputs.schedule.omega2(t0, t1)

    # A redundant arm's bounds along x_d start from its agents' q0: from the inputs, else
    # from the first state of the run that delta needs anyway (simulated first, then).
    run, run_s, q0 = None, 0.0, inputs.q0
    redundant = any(arm.n_dof > arm.task_dim for arm in inputs.arms)
    if redundant and q0 is None and simulate is not None:
        tic = time.perf_counter()
        run = _run_for_delta(inputs, simulate, log)
        run_s = time.perf_counter() - tic
        q0 = np.asarray(run[0].q)[0]

    tic = time.perf_counter()
    robots, network = network_robot_bounds(inputs, q0=q0)
    bounds_s = time.perf_counter() - tic
    log(f"[{inputs.name}] bounds: Mbar {network.Mbar:.4g}, Mlow {network.Mlow:.4g}, "
        f"Jbar {network.Jbar:.4g} ({bounds_s:.1f} s)")

    tic = time.perf_counter()
    delta = delta_estimates(inputs, robots, simulate=simulate, log=log, run=run)
    delta_s = time.perf_counter() - tic + run_s

    computed = ModelBounds(Mbar=network.Mbar, Mlow=network.Mlow, Jbar=network.Jbar,
                           delta=delta.used, source="computed",
                           notes=dict(delta=delta.used_label))
    variants = []
    printed = None
    if inputs.printed_bounds is not None:
        pb = inputs.printed_bounds
        printed = ModelBounds(Mbar=pb["Mbar"], Mlow=pb["Mlow"], Jbar=pb["Jbar"],
                              delta=pb.get("delta", delta.used), source="paper (printed)",
                              notes=dict(delta="printed" if "delta" in pb
                                         else delta.used_label))
        variants.append(("printed bounds", printed))
    variants.append(("computed bounds", computed))

    checks = []
    for label, b in variants:
        if inputs.xi1 is not None or inputs.xi2 is not None:
            checks.append(CheckEntry(f"{label}, xi as given", inputs.theorem_check(
                eps, b, inputs.xi1, inputs.xi2, omega1, omega2)))
        checks.append(CheckEntry(f"{label}, best xi", inputs.theorem_check(
            eps, b, None, None, omega1, omega2)))
    figures = None
    if inputs.printed:
        figures = printed_figures(inputs, eps, printed, computed, omega1, omega2)
    rest = None
    if not math.isinf(omega1):
        best = inputs.theorem_check(eps, computed, None, None, omega1, omega2)
        rest = longest_rest(best, period=inputs.period())

    synthesis = synthesis_s = None
    if synthesize is not None:
        tic = time.perf_counter()
        synthesis = synthesize_design(inputs, eps, rho, computed, omega1, omega2, synthesize,
                                      weights, uniform_k, c_max, k_max, simulate,
                                      make_variant, log)
        synthesis_s = time.perf_counter() - tic
    return DesignReport(
        scenario=inputs.name, source=inputs.source, eps=eps, omega1=omega1, omega2=omega2,
        law=inputs.law, schedule=inputs.schedule.summary(t0, t1), robots=tuple(robots),
        network_bounds=network, delta=delta, checks=tuple(checks), printed_figures=figures,
        longest_rest=rest, synthesis=synthesis,
        timings=DesignTimings(bounds_s=bounds_s, delta_s=delta_s, synthesis_s=synthesis_s),
        observer=inputs.observer, theorem_scope=inputs.theorem_scope)


# --- bounds and delta --------------------------------------------------------------------
def network_robot_bounds(inputs: DesignInputs, *, q0=None
                         ) -> tuple[list[RobotBoundsEntry], NetworkBoundsEntry]:
    """Bounds of each distinct robot, and the network's Mbar, Mlow, Jbar with their agents.

    Robots whose joint-space bounds are one computation (:func:`bounds_key`: the same model
    and parameters up to base placement and gravity) share it. Along x_d: the IK branches of
    a square arm; for a redundant arm the nominal motion from each of its agents' ``q0``
    ((N, n), default ``inputs.q0``), or, without q0, an ``error`` saying why there is none.
    """
    t0, t1 = inputs.t_span
    q0 = inputs.q0 if q0 is None else q0
    robots: dict[str, RobotBoundsEntry] = {}
    shared: dict[tuple, object] = {}
    for name, arm in zip(inputs.robot_names, inputs.arms, strict=True):
        if name in robots:
            continue
        key = bounds_key(arm)
        if key not in shared:
            shared[key] = robot_bounds(arm)
        rb = shared[key]
        agents = tuple(inputs.agents_of(name))
        redundant = arm.n_dof > arm.task_dim
        try:
            if redundant and q0 is None:
                raise DesignError(
                    f"{arm.describe()} is redundant (n_dof {arm.n_dof} > task_dim "
                    f"{arm.task_dim}): x_d has a {arm.n_dof - arm.task_dim}-dimensional family "
                    "of inverse kinematics solutions at each t, so there are no IK branches; "
                    "the bounds along x_d are taken on the nominal motion q' = J^+ x_d' from "
                    "the agents' q0, which this design was not given")
            starts = None if not redundant else np.asarray(q0, dtype=float)[
                [a - 1 for a in agents]]
            labels = None if not redundant else [f"nominal from agent {a}'s q0"
                                                 for a in agents]
            motion = sampled_motion(arm, inputs.desired, t0, t1, q_start=starts,
                                    start_labels=labels)
            cond, ideal = conditioning_of_motion(motion), delta_of_motion(motion)
        except ArmsyncError as exc:  # e.g. a redundant arm without q0
            robots[name] = RobotBoundsEntry(robot=name, agents=agents, bounds=rb,
                                            error=str(exc))
            continue
        if redundant:
            # each agent follows its own nominal motion: the worst of them
            cond_value = _best_branch_value(cond.branches, min)
            ideal_value = _best_branch_value(ideal.branches, max)
        else:
            # The arm may follow either branch: the smaller of the branch maxima is what any
            # exactly tracking motion must at least see.
            cond_value = _best_branch_value(cond.branches, max)
            ideal_value = _best_branch_value(ideal.branches, min)
        robots[name] = RobotBoundsEntry(
            robot=name, agents=agents, bounds=rb, conditioning=cond,
            conditioning_value=cond_value, delta_ideal=ideal, delta_ideal_value=ideal_value)

    def pick(attr, better):
        best_name = None
        for name, entry in robots.items():
            value = getattr(entry.bounds, attr).value
            if best_name is None or better(value, getattr(robots[best_name].bounds, attr).value):
                best_name = name
        return getattr(robots[best_name].bounds, attr).value, best_name

    Mbar, r_mbar = pick("mass_max", lambda a, b: a > b)
    Mlow, r_mlow = pick("mass_min_eig", lambda a, b: a < b)
    Jbar, r_jbar = pick("jacobian_max", lambda a, b: a > b)
    network = NetworkBoundsEntry(Mbar=Mbar, Mbar_robot=r_mbar, Mlow=Mlow, Mlow_robot=r_mlow,
                                 Jbar=Jbar, Jbar_robot=r_jbar)
    return list(robots.values()), network


def _best_branch_value(branches, pick):
    values = [b.extremum.value for b in branches if b.extremum is not None]
    return pick(values) if values else None


def delta_estimates(inputs: DesignInputs, robots: list[RobotBoundsEntry], *,
                    simulate: Simulate | None, log, run: tuple[Result, str] | None = None
                    ) -> DeltaEstimates:
    """delta from the ideal (perfectly tracking) motion of each robot and from a run
    (``run``: the (result, variant) of :func:`_run_for_delta` if already simulated)."""
    ideal = [e.delta_ideal_value for e in robots if e.error is None]
    ideal = [v for v in ideal if v is not None]
    ideal_motion = max(ideal) if ideal else None
    ideal_label = ("estimate: max ||M q_d'' + C q_d'|| on the exact tracking "
                   "motion (a lower estimate of any valid delta)")
    nominal = [e.robot for e in robots
               if e.delta_ideal is not None and e.delta_ideal.label.startswith(
                   "delta estimate: max_t ||Delta|| on the nominal")]
    if nominal:
        ideal_label = ("estimate: max ||M q_d'' + C q_d'|| on the exact tracking motion; "
                       f"for the redundant robots ({', '.join(nominal)}) on their nominal "
                       "motion q' = J^+ x_d' from the agents' q0, one of the exact tracking "
                       "motions (the one the law's reference form leads to), not a lower "
                       "estimate over all of them")
    sim = {}
    if simulate is not None:
        result, variant = run if run is not None else _run_for_delta(inputs, simulate, log)
        est = delta_from_result(result, inputs.arms, inputs.desired, inputs.lam)
        sampled = None if est.delta is None else est.delta.value
        unbounded = unbounded_delta(result, sampled)
        sim = dict(simulation=est, simulation_value=math.inf if unbounded else sampled,
                   simulation_note=unbounded or "max ||Delta_i|| over the run's saved instants",
                   simulation_run=DeltaRun(variant=variant, status=result.status.code,
                                           message=result.status.message))
    # The ideal-motion value is the one used: it is what any exactly tracking motion must
    # see. A run's value (exact J^{-1}) grows without bound as an arm nears a singular
    # configuration, so it says more about the run than about the theorem's delta.
    if ideal_motion is not None:
        used, used_label = ideal_motion, ideal_label
    elif sim:
        used, used_label = sim.get("simulation_value"), (
            "estimate: max ||Delta_i|| sampled on the scenario's simulated run")
    else:
        used, used_label = None, ("none: no motion along x_d was sampled (redundant arms "
                                  "without q0) and no run was simulated")
    return DeltaEstimates(ideal_motion=ideal_motion, ideal_label=ideal_label, used=used,
                          used_label=used_label, **sim)


def _run_for_delta(inputs: DesignInputs, simulate: Simulate, log) -> tuple[Result, str]:
    result = simulate(None, inputs.inverse)
    if result.status.code == "singular" and inputs.inverse == "exact":
        log(f"[{inputs.name}] run for delta stopped ({result.status.message}); "
            "using the damped inverse")
        return simulate(None, "damped"), "damped inverse"
    return result, f"{inputs.inverse} inverse"


# --- Theorem 4.1 -------------------------------------------------------------------------
def printed_figures(inputs: DesignInputs, eps, printed: ModelBounds | None,
                    computed: ModelBounds, omega1, omega2) -> tuple[PrintedFigure, ...]:
    """Each figure the source paper printed for its design, recomputed with its own bounds
    and with the computed ones."""
    rows = []
    recomputed = {}
    for label, b in (("printed bounds", printed), ("computed bounds", computed)):
        if b is None:
            continue
        ch = inputs.theorem_check(eps, b, inputs.xi1, inputs.xi2, omega1, omega2)
        recomputed[label] = dict(xi2_min=ch.xi2_terms[0], xi1_low=ch.xi1_low,
                                 lambda_min=None if ch.a2_rhs is None else ch.a2_rhs,
                                 a1_lhs=ch.a1_lhs, a1_rhs=ch.a1_rhs)
    for key, value in inputs.printed.items():
        unit = PRINTED_DIGIT_UNITS * 10.0 ** -_printed_decimals(value)
        values = tuple(
            FigureValue(label=label, value=vals[key],
                        holds=vals[key] is not None and abs(vals[key] - value) <= unit + 1e-12)
            for label, vals in recomputed.items())
        holds = {v.label: v.holds for v in values}
        held = holds.get("printed bounds", holds.get("computed bounds"))
        verdict = "holds" if held else "does not hold"
        if "printed bounds" in holds and "computed bounds" in holds and (
                holds["printed bounds"] != holds["computed bounds"]):
            verdict = ("holds with the printed bounds, not with the computed ones"
                       if held else "holds only with the computed bounds")
        note = None
        if key == "a1_lhs" and not held:
            note = a1_explanation(inputs, eps, value)
        rows.append(PrintedFigure(figure=key, meaning=inputs.figure_meanings[key],
                                  printed=value, recomputed=values, verdict=verdict,
                                  note=note))
    return tuple(rows)


def a1_explanation(inputs: DesignInputs, eps, printed_value) -> str:
    """Try the obvious misreadings of (A1) to say where a printed lambda_min comes from."""
    LS = 0.5 * (inputs.graph.laplacian() + inputs.graph.laplacian().T)
    kval = float(np.max(inputs.k))
    all_pinned = float(np.linalg.eigvalsh(inputs.c * LS + kval * np.eye(len(LS)))[0]) - eps / 2
    stated = float(np.linalg.eigvalsh(inputs.c * LS + np.diag(inputs.k))[0]) - eps / 2
    unpinned = [int(i) + 1 for i in np.flatnonzero(~inputs.pinned)]
    text = (f"with the stated K (agents {unpinned} unpinned) lambda_min = {stated:.6g}; "
            f"an unpinned agent i bounds it by c l_ii - eps/2")
    if abs(all_pinned - printed_value) <= 0.1:
        text += (f". With every agent pinned at k = {kval:g} it is {all_pinned:.6g}, which "
                 f"is the printed {printed_value:g}: the paper's figure treats all agents as "
                 "pinned")
    return text


def _printed_decimals(value: float) -> int:
    """How many decimals a printed figure shows (its last printed digit)."""
    text = repr(float(value))
    if "e" in text or "." not in text:
        return 0
    frac = text.split(".")[1].rstrip("0")
    return len(frac)
