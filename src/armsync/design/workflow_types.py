"""Inputs and typed results of the design workflow (:mod:`armsync.design.workflow`).

The inputs are model objects and plain numbers (:class:`DesignInputs`), never scenario
files; what needs the scenario layer (simulating a run, deriving the scenario of a
synthesised design) comes in as callbacks (:data:`Simulate`, :data:`MakeVariant`).

The results are frozen dataclasses. Each ``to_dict()`` gives the JSON-ready dict that
``armsync design`` saves as ``design.json`` and formats as text (``report/design_report.py``,
the layer above): the same keys in the same order.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from armsync.design.gains import GainDesign
from armsync.design.joint_bounds import RobotBounds
from armsync.design.pinning import PinningDesign
from armsync.design.run_bounds import ResultDelta
from armsync.design.theorem import ModelBounds, TheoremCheck, check_theorem
from armsync.design.trajectory_types import IdealMotionDelta, TrajectoryConditioning
from armsync.desired import Trajectory
from armsync.graph import Digraph
from armsync.result import Result
from armsync.robots import AbstractArm
from armsync.schedules import Schedule

__all__ = [
    "BoundVsMeasured",
    "CheckEntry",
    "DeltaEstimates",
    "DeltaRun",
    "DesignGains",
    "DesignInputs",
    "DesignReport",
    "DesignTimings",
    "FigureValue",
    "MakeVariant",
    "NetworkBoundsEntry",
    "PrintedFigure",
    "RobotBoundsEntry",
    "Simulate",
    "SimulationComparison",
    "SynthesisOutcome",
    "short_number",
]


def short_number(v) -> str:
    """A number as the report prints it: 4 significant digits, ``inf``, ``-`` for None."""
    if v is None:
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return f"{v:.4g}" if isinstance(v, float) else str(v)


# --- inputs ------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class DesignInputs:
    """What the design workflow reads: the network's model objects and the design numbers.

    Per agent (0-based arrays, in agent order): ``robot_names``, ``arms``, ``k`` (0 for
    unpinned agents) and the bool mask ``pinned``. ``eps``, ``rho``, ``xi1``, ``xi2`` are
    the defaults of the design (the workflow's arguments override eps and rho);
    ``printed_bounds`` (Mbar, Mlow, Jbar, optional delta) and ``printed`` (figure -> value)
    are what a source paper printed, ``figure_meanings`` (figure -> its formula) names them.
    ``q0`` (N, n): the agents' initial joint coordinates, the start of the nominal motion of
    a redundant arm along x_d (None: taken from the first state of the scenario's run, when
    the workflow simulates one; else no bounds along x_d for redundant arms).
    """

    name: str
    source: str
    law: str
    robot_names: tuple[str, ...]
    arms: tuple[AbstractArm, ...]
    graph: Digraph
    schedule: Schedule
    desired: Trajectory
    t_span: tuple[float, float]
    lam: float
    c: float
    k: np.ndarray
    pinned: np.ndarray
    inverse: str
    settle_time: float
    eps: float
    rho: float
    xi1: float | None = None
    xi2: float | None = None
    printed_bounds: Mapping[str, float] | None = None
    printed: Mapping[str, float] = dataclasses.field(default_factory=dict)
    figure_meanings: Mapping[str, str] = dataclasses.field(default_factory=dict)
    q0: np.ndarray | None = None
    # law = "observer": its convergence analysis (armsync.design.observer.ObserverAnalysis)
    # and what the Theorem 4.1 checks then cover (``theorem_scope``, printed above them).
    observer: Any = None
    theorem_scope: str | None = None

    @property
    def n_agents(self) -> int:
        return len(self.arms)

    def agents_of(self, robot: str) -> list[int]:
        """The agents (1-based) that are this robot."""
        return [i + 1 for i, r in enumerate(self.robot_names) if r == robot]

    def period(self) -> float | None:
        return self.schedule.parameters().get("period")

    def theorem_check(self, eps, bounds: ModelBounds, xi1, xi2, omega1, omega2, *,
                      lam=None, c=None, k=None, pinned=None) -> TheoremCheck:
        """Theorem 4.1 at the network's gains, or at the ones given."""
        return check_theorem(
            self.graph, pinned=self.pinned if pinned is None else pinned,
            k=self.k if k is None else k, c=self.c if c is None else c,
            lam=self.lam if lam is None else lam, omega1=omega1, omega2=omega2, eps=eps,
            bounds=bounds, xi1=xi1, xi2=xi2)


@dataclasses.dataclass(frozen=True)
class DesignGains:
    """The gains of a synthesised design, and the name and description of its scenario."""

    lam: float
    c: float
    k: np.ndarray
    pinned: np.ndarray
    name: str
    description: str


# Run the network at its own gains (None) or at a synthesised design's, with the named
# Jacobian inverse ("exact", "damped", ...).
Simulate = Callable[[DesignGains | None, str], Result]
# What a synthesised design becomes outside this layer (the scenario that `armsync run` can
# read); the report keeps it as ``synthesis["scenario"]``.
MakeVariant = Callable[[DesignGains], Any]


# --- bounds and delta --------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class RobotBoundsEntry:
    """One distinct robot: its bounds over the joint space and along x_d.

    ``error`` says why there is no inverse kinematics of x_d (e.g. a redundant arm without a
    start configuration); then ``conditioning`` and ``delta_ideal`` are None. For a square
    arm the values are over its IK branches (the arm may follow either): the best branch's
    smallest sigma(J), the smaller of the branch maxima of ||Delta||. For a redundant arm
    they are on the nominal motion of each of its agents (one "branch" per agent, each
    agent follows its own): the smallest sigma(J) and the largest ||Delta|| over them.
    """

    robot: str
    agents: tuple[int, ...]
    bounds: RobotBounds
    conditioning: TrajectoryConditioning | None = None
    conditioning_value: float | None = None   # smallest sigma(J) on x_d (see above)
    delta_ideal: IdealMotionDelta | None = None
    delta_ideal_value: float | None = None    # max ||Delta|| on x_d (see above)
    error: str | None = None

    def to_dict(self) -> dict:
        out = dict(agents=list(self.agents), bounds=self.bounds.to_dict())
        if self.error is not None:
            out["conditioning"] = out["delta_ideal"] = dict(error=self.error)
            return out
        out["conditioning"] = self.conditioning.to_dict()
        out["conditioning"]["value"] = self.conditioning_value
        out["delta_ideal"] = self.delta_ideal.to_dict()
        out["delta_ideal"]["value"] = self.delta_ideal_value
        return out


@dataclasses.dataclass(frozen=True)
class NetworkBoundsEntry:
    """The network's Mbar, Mlow, Jbar and the robot that attains each."""

    Mbar: float
    Mbar_robot: str
    Mlow: float
    Mlow_robot: str
    Jbar: float
    Jbar_robot: str
    note: str = ("Mbar = max ||M||, Mlow = min lambda_min(M) (what (22) needs), "
                 "Jbar = max ||J|| over all joint configurations")

    def to_dict(self) -> dict:
        return dict(Mbar=self.Mbar, Mbar_robot=self.Mbar_robot, Mlow=self.Mlow,
                    Mlow_robot=self.Mlow_robot, Jbar=self.Jbar, Jbar_robot=self.Jbar_robot,
                    note=self.note)


@dataclasses.dataclass(frozen=True)
class DeltaRun:
    """The run delta was sampled on: which inverse, and how it ended."""

    variant: str
    status: str
    message: str

    def to_dict(self) -> dict:
        return dict(variant=self.variant, status=self.status, message=self.message)


@dataclasses.dataclass(frozen=True)
class DeltaEstimates:
    """delta from the ideal motion and (when simulated) from a run; ``used`` is checked."""

    ideal_motion: float | None
    ideal_label: str
    used: float | None
    used_label: str
    simulation: ResultDelta | None = None
    simulation_value: float | None = None
    simulation_note: str | None = None
    simulation_run: DeltaRun | None = None

    def to_dict(self) -> dict:
        out: dict = dict(ideal_motion=self.ideal_motion, ideal_label=self.ideal_label)
        if self.simulation_run is not None:
            out["simulation"] = self.simulation.to_dict()
            out["simulation_value"] = self.simulation_value
            out["simulation_note"] = self.simulation_note
            out["simulation_run"] = self.simulation_run.to_dict()
        out["used"], out["used_label"] = self.used, self.used_label
        return out


# --- Theorem 4.1 -------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class CheckEntry:
    """One Theorem 4.1 check, labelled by its bounds and xi."""

    label: str
    check: TheoremCheck

    def to_dict(self) -> dict:
        return dict(label=self.label, check=self.check.to_dict())


@dataclasses.dataclass(frozen=True)
class FigureValue:
    """A printed figure recomputed with one set of bounds, and whether the print holds."""

    label: str            # "printed bounds" or "computed bounds"
    value: float | None
    holds: bool


@dataclasses.dataclass(frozen=True)
class PrintedFigure:
    """A figure the source paper printed, recomputed, with a verdict."""

    figure: str
    meaning: str
    printed: float
    recomputed: tuple[FigureValue, ...]
    verdict: str
    note: str | None = None

    def to_dict(self) -> dict:
        row = dict(figure=self.figure, meaning=self.meaning, printed=self.printed)
        for r in self.recomputed:
            row[r.label] = r.value
            row[f"{r.label} holds"] = r.holds
        row["verdict"] = self.verdict
        if self.note is not None:
            row["note"] = self.note
        return row


# --- synthesis ---------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class BoundVsMeasured:
    """eps_* for one delta against the measured ultimate error of the run."""

    delta: float
    delta_label: str
    eps_star: float | None
    measured: float | None
    ratio: float | None

    def to_dict(self) -> dict:
        return dict(delta=self.delta, delta_label=self.delta_label, eps_star=self.eps_star,
                    measured=self.measured, ratio=self.ratio)


@dataclasses.dataclass(frozen=True)
class SimulationComparison:
    """The synthesised design simulated: its measured ultimate error against eps_*."""

    status: str
    message: str
    exact_inverse_status: str
    exact_inverse_message: str
    delta_of_run: str | None
    settle_time: float
    measured_ultimate_error: float | None
    per_agent_after_t0: tuple
    inverse: str
    rows: tuple[BoundVsMeasured, ...]
    steps: Any
    run_s: float | None

    def to_dict(self) -> dict:
        return dict(status=self.status, message=self.message,
                    exact_inverse_status=self.exact_inverse_status,
                    exact_inverse_message=self.exact_inverse_message,
                    delta_of_run=self.delta_of_run, settle_time=self.settle_time,
                    measured_ultimate_error=self.measured_ultimate_error,
                    per_agent_after_t0=list(self.per_agent_after_t0), inverse=self.inverse,
                    rows=[r.to_dict() for r in self.rows], steps=self.steps,
                    run_s=self.run_s)


@dataclasses.dataclass(frozen=True)
class SynthesisOutcome:
    """Gains at least cost, their check, the smallest pinned sets and the simulation.

    ``verdict`` is set when the synthesis failed (then no check, design or simulation).
    ``design`` holds the synthesised gains; ``variant`` what :data:`MakeVariant` made of
    them (the report's synthesised scenario), None without a callback.
    """

    objective: str
    uniform_k: bool
    rho: float
    weights: tuple[float, ...]
    xi: dict
    gains: GainDesign
    lambda_note: str | None = None
    bisection_cross_check: GainDesign | None = None
    minimal_pinning: Mapping[str, PinningDesign] | None = None
    verdict: str | None = None
    check: TheoremCheck | None = None
    design: DesignGains | None = None
    variant: Any = None
    simulation: SimulationComparison | None = None

    def to_dict(self) -> dict:
        out: dict = dict(objective=self.objective, uniform_k=self.uniform_k, rho=self.rho,
                         weights=list(self.weights))
        if self.lambda_note is not None:
            out["lambda_note"] = self.lambda_note
        out["xi"] = self.xi
        out["gains"] = self.gains.to_dict()
        if self.bisection_cross_check is not None:
            out["bisection_cross_check"] = self.bisection_cross_check.to_dict()
        if self.minimal_pinning is not None:
            out["minimal_pinning"] = {m: p.to_dict() for m, p in self.minimal_pinning.items()}
        if self.verdict is not None:
            out["verdict"] = self.verdict
            return out
        out["check"] = self.check.to_dict()
        out["scenario"] = self.design.name if self.variant is None else self.variant
        if self.simulation is not None:
            out["simulation"] = self.simulation.to_dict()
        return out


# --- the whole report --------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class DesignTimings:
    """Wall-clock seconds of each stage (synthesis_s None when nothing was synthesised)."""

    bounds_s: float
    delta_s: float
    synthesis_s: float | None = None

    def to_dict(self) -> dict:
        out = dict(bounds_s=self.bounds_s, delta_s=self.delta_s)
        if self.synthesis_s is not None:
            out["synthesis_s"] = self.synthesis_s
        return out


@dataclasses.dataclass(frozen=True)
class DesignReport:
    """The design report of a network: bounds, delta, checks, figures, rest, synthesis.

    ``printed_figures`` is None when no figures were printed; ``longest_rest`` None under
    continuous control (omega1 = inf); ``synthesis`` None when nothing was synthesised;
    ``observer`` None unless the law is the observer.
    """

    scenario: str
    source: str
    eps: float
    omega1: float
    omega2: float
    law: str
    schedule: dict
    robots: tuple[RobotBoundsEntry, ...]
    network_bounds: NetworkBoundsEntry
    delta: DeltaEstimates
    checks: tuple[CheckEntry, ...]
    printed_figures: tuple[PrintedFigure, ...] | None
    longest_rest: dict | None
    synthesis: SynthesisOutcome | None
    timings: DesignTimings
    # law = "observer" (see DesignInputs): the observer analysis and the checks' scope.
    observer: Any = None
    theorem_scope: str | None = None

    def to_dict(self) -> dict:
        """The JSON-safe dict ``armsync design`` saves (the synthesised scenario as is)."""
        out: dict = dict(scenario=self.scenario, source=self.source, eps=self.eps,
                         omega1=self.omega1, omega2=self.omega2, law=self.law,
                         schedule=self.schedule)
        if self.theorem_scope is not None:
            out["theorem_scope"] = self.theorem_scope
        out["robots"] = {r.robot: r.to_dict() for r in self.robots}
        out["network_bounds"] = self.network_bounds.to_dict()
        out["delta"] = self.delta.to_dict()
        out["checks"] = [c.to_dict() for c in self.checks]
        if self.printed_figures is not None:
            out["printed_figures"] = [r.to_dict() for r in self.printed_figures]
        if self.longest_rest is not None:
            out["longest_rest"] = self.longest_rest
        if self.synthesis is not None:
            out["synthesis"] = self.synthesis.to_dict()
        if self.observer is not None:
            out["observer"] = self.observer.to_dict()
        out["timings"] = self.timings.to_dict()
        return out
