"""Scenario files: TOML -> a validated :class:`Scenario`, every error naming its TOML path.

The schema is documented field by field in docs/scenarios.md. Validation happens here,
before anything is compiled: a scenario that loads can be simulated.
"""

from __future__ import annotations

import contextvars
import dataclasses
import re
import tomllib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path

import numpy as np

from armsync.control import LAW_KINDS, AbstractLaw
from armsync.control.base import LawContext
from armsync.control.pinning import INVERSES, EdgeCoupling
from armsync.desired import Trajectory
from armsync.errors import ArmsyncError, ScenarioError
from armsync.graph import Digraph
from armsync.robots import AbstractArm, robot_from_table, stack_arms
from armsync.validate import (FAILED, MAX_JOINT_VALUE, MAX_NESTING, MAX_TIME, Problems,
                              check_nesting, unknown_keys)
from armsync.schedules import Schedule
from armsync.engine import SAVE_MODES, Network, SolverOptions, singular_start
from armsync.engine.single import SAVE_GRID_SLACK, first_work_flag, segment_ends
from armsync.engine.status import measure_name
from armsync.scenario.control_table import control_draft
from armsync.scenario.sections import (DEFAULT_EPS, OUTPUT_KEYS, SIMULATION_KEYS, TOP_KEYS,
                                       agent_count, design_fields, law_name,
                                       parse_agents, parse_desired, parse_graph, parse_robots,
                                       parse_schedule, parse_solver, raw_inverse, read_number,
                                       read_table)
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


# Set while the validator assembles a Scenario: any other construction (dataclasses.replace
# among them) would hold numbers nothing checked and a table that no longer says what runs.
_VALIDATING: contextvars.ContextVar[bool] = contextvars.ContextVar("armsync_validating",
                                                                   default=False)


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A validated scenario. ``source`` is the file path or built-in name; ``raw`` the
    parsed TOML: what runs, and what a result saves (``scenario_toml``).

    Only the validator builds one (:func:`load_scenario`, :func:`scenario_from_dict`); change
    one with :meth:`replace`, which edits ``raw`` and validates it again. Constructing one
    otherwise, ``dataclasses.replace`` included, raises :class:`ScenarioError`: its fields
    would hold numbers nothing checked, and ``raw`` would no longer say what was run.
    """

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

    def __post_init__(self):
        if not _VALIDATING.get():
            raise ScenarioError(
                "a Scenario is built by the validator: change one with "
                "scenario.replace({'control.c': 20, ...}) (dotted TOML paths, validated "
                "again), not dataclasses.replace or Scenario(...)")

    @property
    def n_agents(self) -> int:
        return len(self.arms)

    def replace(self, changes: Mapping[str, object] | None = None, /, **named) -> Scenario:
        """The scenario with the keys at dotted TOML paths set, validated again as a file is
        (:mod:`armsync.scenario.overrides`): ``sc.replace({"control.c": 20,
        "agents[2].q0": [0.1, 1.2]})`` or ``sc.replace(**{"solver.rtol": 1e-8})``. The
        result's ``raw`` holds the change, so a saved run rebuilds to this scenario."""
        from armsync.scenario.overrides import with_changes

        raw = with_changes(self.raw, {**dict(changes or {}), **named})
        return scenario_from_dict(raw, source_name=self.source)

    def __repr__(self) -> str:
        """One screen of facts, not the arrays and modules
        (:func:`armsync.scenario.summary.scenario_text`)."""
        from armsync.scenario.summary import scenario_text

        return scenario_text(self)

    def _repr_html_(self) -> str:
        """A summary for notebooks (Jupyter calls this):
        :func:`armsync.scenario.summary.scenario_html`."""
        from armsync.scenario.summary import scenario_html

        return scenario_html(self)

    def with_inverse(self, inverse: str, damping: float | None = None,
                     sliding: str | None = None) -> Scenario:
        """The same scenario with another Jacobian inverse (e.g. the damped fallback) and,
        optionally, another form of the sliding variable (``control.sliding``).

        The singular watch follows the inverse's default (on for exact, off for damped)
        unless the scenario file set ``solver.singular_threshold`` itself.
        """
        if inverse not in INVERSES:
            raise ScenarioError(f"control.inverse = {inverse!r}: expected one of {INVERSES}")
        changes: dict[str, object] = {"control.inverse": inverse}
        if damping is not None:
            changes["control.damping"] = float(damping)
        if sliding is not None:
            changes["control.sliding"] = sliding
        return self.replace(changes)


# --- entry points ------------------------------------------------------------------------
def builtin_names() -> list[str]:
    files = resources.files(BUILTIN_PACKAGE)
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml"))


def load_scenario(source: str | Path | Mapping) -> Scenario:
    """Load a scenario from a TOML file, a built-in name (``paper-fig4``...) or a dict."""
    if isinstance(source, Mapping):
        return scenario_from_dict(source, source_name="<dict>")
    text, name = scenario_text(source)
    data = parse_toml(text, name)
    if Path(name).is_file():
        data = with_absolute_paths(data, Path(name).resolve().parent)
    return scenario_from_dict(data, source_name=name)


def parse_toml(text: str, name: str) -> dict:
    """The table of the TOML ``text`` (of the scenario ``name``), or ScenarioError: not
    valid TOML, or tables and arrays nested deeper than ``MAX_NESTING`` levels."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{name}: not valid TOML: {exc}") from None
    except RecursionError:  # deeper than the parser follows (Python's recursion limit)
        data = {}
        for _ in range(MAX_NESTING):
            data = {"nested": data}
    check_nesting(data, name, error=ScenarioError)
    return data


def with_absolute_paths(data: dict, folder: Path) -> dict:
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


def scenario_text(source: str | Path) -> tuple[str, str]:
    """The TOML text of a scenario file or built-in, and its name (the file path as given,
    or the built-in's name). Raises ScenarioError for neither, for a folder, for a file that
    cannot be read or is not UTF-8 text (TOML's encoding)."""
    path = Path(source)
    if path.suffix == ".toml" or path.exists():
        if path.is_dir():
            raise ScenarioError(f"scenario {str(path)!r} is a folder: expected a TOML file "
                                "or a built-in name (`armsync list`)")
        if not path.exists():
            raise ScenarioError(f"scenario file {str(path)!r} does not exist")
        if not path.is_file():  # a FIFO (reading it would wait for a writer), a device
            raise ScenarioError(f"scenario file {str(path)!r} is not a regular file: "
                                "expected a TOML file")
        try:
            return path.read_bytes().decode("utf-8"), str(path)
        except UnicodeDecodeError as exc:
            bad = exc.object[exc.start:exc.end]
            line = exc.object[:exc.start].count(b"\n") + 1
            raise ScenarioError(
                f"scenario file {str(path)!r} is not UTF-8 text (byte {bad.hex(' ')} at line "
                f"{line}, offset {exc.start}): expected a TOML file saved as UTF-8") from None
        except OSError as exc:
            raise ScenarioError(f"scenario file {str(path)!r} cannot be read "
                                f"({exc.strerror}): expected a readable TOML file") from None
    name = str(source)
    if name in builtin_names():
        return resources.files(BUILTIN_PACKAGE).joinpath(f"{name}.toml").read_text(), name
    raise ScenarioError(
        f"scenario {name!r} is neither a file nor a built-in; built-ins: "
        f"{', '.join(builtin_names())}"
    )


def scenario_from_dict(data: Mapping, *, source_name: str = "<dict>") -> Scenario:
    """Validate a parsed scenario. Raises one ScenarioError that lists every problem found
    (``errors``, one message each): each section is checked on its own, and a section that
    needs one that failed (the agents need the robots) is skipped, not reported twice."""
    check_nesting(data, f"scenario {source_name}", error=ScenarioError)
    token = _VALIDATING.set(True)
    try:
        return _build(dict(data), source_name)
    except ScenarioError:
        raise
    except ArmsyncError as exc:  # errors of the lower layers already name their field
        raise ScenarioError(str(exc), errors=getattr(exc, "errors", None)) from exc
    finally:
        _VALIDATING.reset(token)


# --- the assembly (each section parsed in armsync.scenario.sections) -------------------
def _failed(*values) -> bool:
    return any(value is FAILED for value in values)


def _build(data: dict, source_name: str) -> Scenario:
    problems = Problems()
    problems.add(unknown_keys(data, "scenario", TOP_KEYS))
    name = problems.attempt(_name, data, source_name)
    description = problems.attempt(_description, data)

    robots = problems.attempt(parse_robots, data)
    agents = FAILED if robots is FAILED else problems.attempt(parse_agents, data, robots)
    for i, q in enumerate([] if agents is FAILED else agents[2]):  # MAX_JOINT_VALUE's note
        problems.add([f"agents[{i + 1}].q0[{j + 1}] = {v:g}: expected |q0| <= "
                      f"{MAX_JOINT_VALUE:g} (rad or m)" for j, v in enumerate(q)
                      if abs(v) > MAX_JOINT_VALUE])
    # The graph needs only how many agents there are, which the [[agents]] tables say
    # even when a robot is bad.
    n_agents = agent_count(data)
    graph = FAILED if n_agents is None else problems.attempt(parse_graph, data, n_agents)
    desired = FAILED if agents is FAILED else problems.attempt(parse_desired, data,
                                                                agents[1][0])
    t_span = problems.attempt(_horizon, data)
    # [control] is checked whole: its common fields' problems, then (with stand-ins for
    # the fields that failed) the law's own keys, so one error lists them all.
    fields, failures = (None, []) if graph is FAILED else control_draft(data, graph)
    problems.add(failures)
    control = FAILED if fields is None or failures else ControlSpec(**fields)
    context = FAILED
    if fields is not None and not _failed(agents, graph, desired, t_span):
        context = _context(agents[1], graph, desired, t_span, data.get("robots"), agents[0])
        # the law checks its own keys now, before anything is compiled
        if problems.attempt(_law, ControlSpec(**fields), context) is FAILED \
                or control is FAILED:
            context = FAILED
    law = law_name(data) if control is FAILED else control.law
    schedule = FAILED if law is None else problems.attempt(parse_schedule, data, law)
    inverse = raw_inverse(data) if control is FAILED else control.inverse
    solver = problems.attempt(parse_solver, data, inverse)
    if not _failed(desired, t_span):
        problems.attempt(desired.check_finite, *t_span, field="desired.x")
    output = problems.attempt(_output, data, None if t_span is FAILED else t_span)
    design = problems.attempt(design_fields, data)
    problems.raise_if_any(error=ScenarioError, where=f"scenario {source_name}")

    robot_names, arms, q0, dq0 = agents
    _check_initial_jacobians(arms, graph, control, schedule, q0, solver, context)
    return Scenario(
        name=name, description=description, robot_names=robot_names, arms=tuple(arms),
        q0=q0, dq0=dq0, graph=graph, desired=desired, schedule=schedule, control=control,
        solver=solver, t_span=t_span, source=source_name, raw=data,
        design=DesignSpec(**design), **output,
    )


def _name(data: dict, source_name: str) -> str:
    name = data.get("name", Path(source_name).stem if source_name != "<dict>" else "scenario")
    if not isinstance(name, str) or not name:
        raise ScenarioError(f"name = {name!r}: expected a non-empty string")
    return name


def _description(data: dict) -> str:
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(f"description = {description!r}: expected a string")
    return description


def _horizon(data: dict) -> tuple[float, float]:
    sim = read_table(data, "simulation", "simulation", SIMULATION_KEYS)
    t0 = read_number(sim, "t0", "simulation", default=0.0)
    t1 = read_number(sim, "t1", "simulation")
    for key, value in (("t0", t0), ("t1", t1)):
        if abs(value) > MAX_TIME:  # see armsync.validate.MAX_TIME
            raise ScenarioError(f"simulation.{key} = {value:g} s: expected |{key}| <= "
                                f"{MAX_TIME:g} s (float64 times there resolve no time value "
                                "shorter than 0.125 s)")
    if not t1 > t0:
        raise ScenarioError(f"simulation.t1 = {t1:g}: expected a time after t0 = {t0:g}")
    return t0, t1


def _output(data: dict, t_span: tuple[float, float] | None) -> dict:
    """The [output] table: ``save_dt``, ``settle_time``, ``csv`` and ``save`` of a
    :class:`Scenario`. Without a horizon (``t_span`` None: [simulation] is bad) the checks
    against it are skipped."""
    problems = Problems()
    out = read_table(data, "output", "output", OUTPUT_KEYS, required=False)
    save_dt = problems.attempt(read_number, out, "save_dt", "output", default=0.01, gt=0)
    settle = None
    if t_span is not None:
        t0, t1 = t_span
        if save_dt is not FAILED and save_dt > (t1 - t0) * (1 + SAVE_GRID_SLACK):
            problems.add([f"output.save_dt = {save_dt:g}: longer than the horizon "
                          f"{t1 - t0:g} s"])
        settle = problems.attempt(read_number, out, "settle_time", "output",
                                  default=t0 + 0.5 * (t1 - t0))
        if settle is not FAILED and not t0 <= settle <= t1:
            problems.add([f"output.settle_time = {settle:g}: expected a time in "
                          f"[{t0:g}, {t1:g}]"])
    csv_flag = out.get("csv", False)
    if not isinstance(csv_flag, bool):
        problems.add([f"output.csv = {csv_flag!r}: expected true or false"])
    save = out.get("save", "trajectory")
    if save not in SAVE_MODES:
        problems.add([f"output.save = {save!r}: expected one of {', '.join(SAVE_MODES)}"])
    elif save == "metrics" and csv_flag is True:
        problems.add(['output.csv = true needs the trajectory; output.save = "metrics" '
                      "keeps only the errors"])
    problems.raise_if_any(error=ScenarioError)
    return dict(save_dt=save_dt, settle_time=settle, csv=csv_flag, save=save)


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
            kind = robots[name].get("kind", "planar")
            if table.get("kind", kind) != kind:
                raise ScenarioError(f"{field}.{name}.kind = {table['kind']!r}: the model is "
                                    f"robots.{name}'s table with changes on top; its kind "
                                    f"({kind!r}) stays")
        models = {r: model_arm(r, overrides.get(r, {}), f"{field}.{r}") for r in robots
                  if r in robot_names}
        return stack_arms([models[r] for r in robot_names])

    def model_arm(name: str, override: Mapping, field: str):
        """Robot ``name``'s model; a problem is named where it was written: a key of the
        override as ``field.KEY``, one of ``[robots.NAME]`` as ``robots.NAME.KEY``."""
        try:
            return robot_from_table({**robots[name], **override}, field)
        except ArmsyncError as exc:
            note = (f" (the controller's model: {field} sets "
                    f"{', '.join(override) or 'nothing'} on top of robots.{name})")
            problems = []
            for message in exc.errors:
                key = re.match(rf"{re.escape(field)}\.([A-Za-z_]\w*)", message)
                if key and key.group(1) not in override:
                    message = f"robots.{name}." + message[len(field) + 1:]
                problems.append(message + note)
            raise ScenarioError.listing(problems) from exc

    return LawContext(coupling=EdgeCoupling.from_digraph(graph), n_dof=arms[0].n_dof,
                      task_dim=arms[0].task_dim, desired=desired, t_span=tuple(t_span),
                      model_arms=model_arms if robots is not None else None)


def _network(arms, graph: Digraph) -> Network:
    return Network(arms=stack_arms(arms), coupling=EdgeCoupling.from_digraph(graph))


def _law(spec: ControlSpec, context: LawContext) -> AbstractLaw:
    try:  # the law validates its own keys; its messages name the field
        return LAW_KINDS[spec.law].from_spec(spec, spec.options, "control", context)
    except ArmsyncError as exc:
        raise ScenarioError(str(exc), errors=exc.errors) from exc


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
            f"({measure_name(solver.singular_length)} = {manip:.3g}, threshold "
            f"{solver.singular_threshold or 0:g}) and the "
            "law uses its inverse at t0; choose a configuration away from a stretched or "
            "folded arm"
        )
