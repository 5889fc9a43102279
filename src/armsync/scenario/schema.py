"""Scenario files: TOML -> a validated :class:`Scenario`, every error naming its TOML path.

The schema is documented field by field in docs/scenarios.md. Validation happens here,
before anything is compiled: a scenario that loads can be simulated.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path

import numpy as np

from armsync.control import LAW_KINDS, AbstractLaw
from armsync.control.base import LawContext
from armsync.control.pinning import INVERSES, SLIDING_FORMS, EdgeCoupling
from armsync.desired import Trajectory
from armsync.errors import ArmsyncError, ScenarioError
from armsync.graph import Digraph
from armsync.robots import AbstractArm, robot_from_table, stack_arms
from armsync.validate import no_unknown
from armsync.schedules import Schedule
from armsync.engine import SAVE_MODES, Network, SolverOptions, singular_start
from armsync.engine.single import first_work_flag, segment_ends
from armsync.scenario.sections import (DEFAULT_EPS, OUTPUT_KEYS, SIMULATION_KEYS, TOP_KEYS,
                                       control_fields, default_threshold, design_fields,
                                       parse_agents, parse_desired, parse_graph, parse_robots,
                                       parse_schedule, parse_solver, read_number, read_table)
# Read by other modules as schema.PRINTED_FIGURES (the figures DesignSpec.printed may hold).
from armsync.scenario.sections import PRINTED_FIGURES as PRINTED_FIGURES

BUILTIN_PACKAGE = "armsync.scenario.builtin"


@dataclasses.dataclass(frozen=True)
class ControlSpec:
    """The control table, validated. ``pinned`` is a bool mask over agents (0-based)."""

    law: str
    lam: float
    c: float
    k: np.ndarray
    pinned: np.ndarray
    inverse: str
    damping: float
    sliding: str = "error"
    # The law's own keys of [control] (its TABLE_KEYS), validated by the law.
    options: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class DesignSpec:
    """The design table: Theorem 4.1's free constants and what a source paper printed.

    ``printed_bounds`` (Mbar, Mlow, Jbar, optional delta) and ``printed`` (figures of the
    paper's own design, keys of ``PRINTED_FIGURES``) are claims to check, never inputs to a
    simulation. ``xi1``/``xi2`` None: the best choice (armsync.design.theorem).
    """

    eps: float = DEFAULT_EPS
    xi1: float | None = None
    xi2: float | None = None
    rho: float = 1.0
    printed_bounds: dict | None = None
    printed: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A validated scenario. ``source`` is the file path or built-in name; ``raw`` the
    parsed TOML, kept for provenance."""

    name: str
    description: str
    robot_names: tuple[str, ...]
    arms: tuple[AbstractArm, ...]
    q0: np.ndarray
    dq0: np.ndarray
    graph: Digraph
    desired: Trajectory
    schedule: Schedule
    control: ControlSpec
    solver: SolverOptions
    t_span: tuple[float, float]
    save_dt: float
    settle_time: float
    csv: bool
    source: str
    raw: dict
    design: DesignSpec = DesignSpec()
    save: str = "trajectory"

    @property
    def n_agents(self) -> int:
        return len(self.arms)

    def with_inverse(self, inverse: str, damping: float | None = None,
                     sliding: str | None = None) -> Scenario:
        """The same scenario with another Jacobian inverse (e.g. the damped fallback) and,
        optionally, another form of the sliding variable (``control.sliding``).

        The singular watch follows the inverse's default (on for exact, off for damped)
        unless the scenario file set ``solver.singular_threshold`` itself.
        """
        if inverse not in INVERSES:
            raise ScenarioError(f"control.inverse = {inverse!r}: expected one of {INVERSES}")
        sliding = self.control.sliding if sliding is None else sliding
        if sliding not in SLIDING_FORMS:
            raise ScenarioError(f"control.sliding = {sliding!r}: expected one of "
                                f"{SLIDING_FORMS}")
        damping = self.control.damping if damping is None else float(damping)
        solver = self.solver
        if "singular_threshold" not in self.raw.get("solver", {}):
            solver = dataclasses.replace(solver, singular_threshold=default_threshold(inverse))
        return dataclasses.replace(
            self,
            control=dataclasses.replace(self.control, inverse=inverse, damping=damping,
                                        sliding=sliding),
            solver=solver,
        )


# --- entry points ------------------------------------------------------------------------
def builtin_names() -> list[str]:
    files = resources.files(BUILTIN_PACKAGE)
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml"))


def load_scenario(source: str | Path | Mapping) -> Scenario:
    """Load a scenario from a TOML file, a built-in name (``paper-fig4``...) or a dict."""
    if isinstance(source, Mapping):
        return scenario_from_dict(source, source_name="<dict>")
    text, name = _read_source(source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{name}: not valid TOML: {exc}") from None
    if Path(name).is_file():
        data = _with_absolute_paths(data, Path(name).resolve().parent)
    return scenario_from_dict(data, source_name=name)


def _with_absolute_paths(data: dict, folder: Path) -> dict:
    """``[robots.NAME] path`` (a URDF file) is relative to the scenario file: made absolute
    here, so that the scenario's tables (written back by ``armsync design`` or a sweep into
    another folder) keep pointing at the same file."""
    robots = data.get("robots")
    if not isinstance(robots, Mapping):
        return data
    fixed = {}
    for name, table in robots.items():
        if isinstance(table, Mapping) and isinstance(table.get("path"), str):
            table = {**table, "path": str(folder / table["path"])}
        fixed[name] = table
    return {**data, "robots": fixed}


def _read_source(source) -> tuple[str, str]:
    path = Path(source)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ScenarioError(f"scenario file {str(path)!r} does not exist")
        return path.read_text(), str(path)
    name = str(source)
    if name in builtin_names():
        return resources.files(BUILTIN_PACKAGE).joinpath(f"{name}.toml").read_text(), name
    raise ScenarioError(
        f"scenario {name!r} is neither a file nor a built-in; built-ins: "
        f"{', '.join(builtin_names())}"
    )


def scenario_from_dict(data: Mapping, *, source_name: str = "<dict>") -> Scenario:
    """Validate a parsed scenario. Raises ScenarioError naming the first bad field."""
    try:
        return _build(dict(data), source_name)
    except ScenarioError:
        raise
    except ArmsyncError as exc:  # errors of the lower layers already name their field
        raise ScenarioError(str(exc)) from exc


# --- the assembly (each section parsed in armsync.scenario.sections) -------------------
def _build(data: dict, source_name: str) -> Scenario:
    no_unknown(data, "scenario", TOP_KEYS, error=ScenarioError)
    name = data.get("name", Path(source_name).stem if source_name != "<dict>" else "scenario")
    if not isinstance(name, str) or not name:
        raise ScenarioError(f"name = {name!r}: expected a non-empty string")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(f"description = {description!r}: expected a string")

    robots = parse_robots(data)
    robot_names, arms, q0, dq0 = parse_agents(data, robots)
    n_agents = len(arms)
    graph = parse_graph(data, n_agents)
    desired = parse_desired(data, arms[0])

    sim = read_table(data, "simulation", "simulation", SIMULATION_KEYS)
    t0 = read_number(sim, "t0", "simulation", default=0.0)
    t1 = read_number(sim, "t1", "simulation")
    if not t1 > t0:
        raise ScenarioError(f"simulation.t1 = {t1:g}: expected a time after t0 = {t0:g}")

    control = ControlSpec(**control_fields(data, graph))
    context = _context(arms, graph, desired, (t0, t1), data.get("robots"), robot_names)
    _law(control, context)  # the law checks its own keys now, before anything is compiled
    schedule = parse_schedule(data, control.law)
    solver = parse_solver(data, control.inverse)
    desired.check_finite(t0, t1, field="desired.x")

    out = read_table(data, "output", "output", OUTPUT_KEYS, required=False)
    save_dt = read_number(out, "save_dt", "output", default=0.01, gt=0)
    if save_dt > t1 - t0:
        raise ScenarioError(
            f"output.save_dt = {save_dt:g}: longer than the horizon {t1 - t0:g} s"
        )
    settle = read_number(out, "settle_time", "output", default=t0 + 0.5 * (t1 - t0))
    if not t0 <= settle <= t1:
        raise ScenarioError(
            f"output.settle_time = {settle:g}: expected a time in [{t0:g}, {t1:g}]"
        )
    csv_flag = out.get("csv", False)
    if not isinstance(csv_flag, bool):
        raise ScenarioError(f"output.csv = {csv_flag!r}: expected true or false")
    save = out.get("save", "trajectory")
    if save not in SAVE_MODES:
        raise ScenarioError(f"output.save = {save!r}: expected one of {', '.join(SAVE_MODES)}")
    if save == "metrics" and csv_flag:
        raise ScenarioError('output.csv = true needs the trajectory; output.save = "metrics" '
                            "keeps only the errors")

    design = DesignSpec(**design_fields(data))
    _check_initial_jacobians(arms, graph, control, schedule, q0, solver, context)
    return Scenario(
        name=name, description=description, robot_names=robot_names, arms=tuple(arms),
        q0=q0, dq0=dq0, graph=graph, desired=desired, schedule=schedule, control=control,
        solver=solver, t_span=(t0, t1), save_dt=save_dt, settle_time=settle, csv=csv_flag,
        source=source_name, raw=data, design=design, save=save,
    )


def build_network(scenario: Scenario) -> Network:
    """The engine's network (stacked arms, edge list) of a scenario."""
    return _network(scenario.arms, scenario.graph)


def build_control(scenario: Scenario) -> AbstractLaw:
    """The engine's law of a scenario."""
    return _law(scenario.control, _context(scenario.arms, scenario.graph, scenario.desired,
                                           scenario.t_span, scenario.raw.get("robots"),
                                           scenario.robot_names))


def _context(arms, graph: Digraph, desired, t_span, robots=None,
             robot_names=None) -> LawContext:
    def model_arms(overrides: Mapping, field: str):
        """The controller's model: each agent's robot table with the overrides on top."""
        if not isinstance(overrides, Mapping):
            raise ScenarioError(f"{field} = {overrides!r}: expected a table of robot tables")
        for name, table in overrides.items():
            if name not in robots:
                raise ScenarioError(f"{field}.{name}: no such robot; expected one of "
                                    f"{', '.join(robots)}")
            if not isinstance(table, Mapping):
                raise ScenarioError(f"{field}.{name} = {table!r}: expected a table")
        try:
            return stack_arms([robot_from_table({**robots[r], **overrides.get(r, {})},
                                                f"{field}.{r}") for r in robot_names])
        except ArmsyncError as exc:
            raise ScenarioError(str(exc)) from exc

    return LawContext(coupling=EdgeCoupling.from_digraph(graph), n_dof=arms[0].n_dof,
                      task_dim=arms[0].task_dim, desired=desired, t_span=tuple(t_span),
                      model_arms=model_arms if robots is not None else None)


def _network(arms, graph: Digraph) -> Network:
    return Network(arms=stack_arms(arms), coupling=EdgeCoupling.from_digraph(graph))


def _law(spec: ControlSpec, context: LawContext) -> AbstractLaw:
    try:  # the law validates its own keys; its messages name the field
        return LAW_KINDS[spec.law].from_spec(spec, spec.options, "control", context)
    except ArmsyncError as exc:
        raise ScenarioError(str(exc)) from exc


def _check_initial_jacobians(arms, graph, control: ControlSpec, schedule, q0,
                             solver: SolverOptions, context: LawContext):
    """Refuse a start where the law uses an agent's J^-1 at a singular configuration
    (:func:`armsync.engine.singular_start`); elsewhere a singular start is legal."""
    t0, t1 = context.t_span
    ends = segment_ends(schedule, t0, t1)
    for i, manip in singular_start(_network(arms, graph), _law(control, context),
                                   first_work_flag(schedule, t0, ends), q0, solver,
                                   control.inverse):
        raise ScenarioError(
            f"agents[{i + 1}].q0 = {q0[i].tolist()}: the Jacobian is singular there "
            f"(|det J| = {manip:.3g}, threshold {solver.singular_threshold or 0:g}) and the "
            "law uses its inverse at t0; choose a configuration away from a stretched or "
            "folded arm"
        )
