"""Scenario files: TOML -> a validated :class:`Scenario`, every error naming its TOML path.

The schema is documented field by field in docs/scenarios.md. Validation happens here,
before anything is compiled: a scenario that loads can be simulated.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from armsync.control import LAW_KINDS, AbstractLaw
from armsync.control.pinning import INVERSES, SLIDING_FORMS, EdgeCoupling
from armsync.desired import Trajectory
from armsync.errors import ArmsyncError, ScenarioError
from armsync.graph import Digraph
from armsync.robots import AbstractArm, robot_from_table, stack_arms
from armsync.schedules import AlwaysOn, Schedule, schedule_from_table
from armsync.engine import (ERROR_NORMS, SAVE_MODES, SOLVERS, Network, SolverOptions,
                            singular_start)
from armsync.engine.single import first_work_flag, segment_ends

BUILTIN_PACKAGE = "armsync.scenario.builtin"

_TOP_KEYS = {"name", "description", "robots", "agents", "graph", "desired", "schedule",
             "control", "solver", "simulation", "output", "design"}
_AGENT_KEYS = {"robot", "q0", "dq0"}
_GRAPH_KEYS = {"edges", "adjacency", "laplacian"}
_DESIRED_KEYS = {"x", "params"}
_CONTROL_KEYS = {"law", "lambda", "c", "k", "pinned", "pin_count", "inverse", "damping",
                 "sliding"}
_SOLVER_KEYS = {"method", "rtol", "atol", "dt0", "max_steps", "singular_threshold",
                "speed_limit", "desired_limit", "dt_min", "error_norm"}
_SIMULATION_KEYS = {"t0", "t1"}
_OUTPUT_KEYS = {"save_dt", "settle_time", "csv", "save"}
_DESIGN_KEYS = {"eps", "xi1", "xi2", "rho", "printed_bounds", "printed"}
_PRINTED_BOUNDS_KEYS = {"Mbar", "Mlow", "Jbar", "delta"}
PRINTED_FIGURES = {
    "xi2_min": "xi2 >= max((4 eps + Jbar^2)/(4 Mlow), 2 lambda)",
    "xi1_low": "xi1 > xi2 (omega2 - omega1) / omega1",
    "lambda_min": "lambda >= xi1 / 2 (A2)",
    "a1_lhs": "lambda_min(c L^S + K - eps/2 I) (A1, left side)",
    "a1_rhs": "Mbar xi1 / 2 (A1, right side)",
}
DEFAULT_EPS = 10.0  # the paper's Section 5 value; see docs/scenarios.md (design.eps)

DEFAULT_DAMPING = 0.05  # m; see docs/scenarios.md (control.damping)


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
            solver = dataclasses.replace(solver, singular_threshold=_default_threshold(inverse))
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
    return scenario_from_dict(data, source_name=name)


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


# --- validation helpers ------------------------------------------------------------------
def _table(data: Mapping, key: str, path: str, allowed: set[str], *, required=True) -> dict:
    if key not in data:
        if required:
            raise ScenarioError(f"{path}: missing; it is required")
        return {}
    value = data[key]
    if not isinstance(value, Mapping):
        raise ScenarioError(f"{path} = {value!r}: expected a table")
    _no_unknown(value, path, allowed)
    return dict(value)


def _no_unknown(table: Mapping, path: str, allowed: set[str]):
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ScenarioError(
            f"{path}.{unknown[0]}: unknown field; allowed: {', '.join(sorted(allowed))}"
        )


def _number(table: Mapping, key: str, path: str, *, default=None, gt=None, ge=None):
    field = f"{path}.{key}" if path else key
    if key not in table:
        if default is None:
            raise ScenarioError(f"{field}: missing; it is required")
        return float(default)
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ScenarioError(f"{field} = {v!r}: expected a finite number")
    if gt is not None and not v > gt:
        raise ScenarioError(f"{field} = {v!r}: expected a number > {gt:g}")
    if ge is not None and not v >= ge:
        raise ScenarioError(f"{field} = {v!r}: expected a number >= {ge:g}")
    return float(v)


def _vector(value, field: str, n: int | None = None) -> np.ndarray:
    if not isinstance(value, list) or any(
        isinstance(v, bool) or not isinstance(v, (int, float)) for v in value
    ):
        raise ScenarioError(f"{field} = {value!r}: expected a list of numbers")
    arr = np.asarray(value, dtype=float)
    if n is not None and arr.size != n:
        raise ScenarioError(f"{field} has {arr.size} entries; expected {n}")
    if not np.all(np.isfinite(arr)):
        raise ScenarioError(f"{field} = {value!r}: entries must be finite")
    return arr


def _matrix(value, field: str, n: int) -> np.ndarray:
    if not isinstance(value, list) or len(value) != n:
        raise ScenarioError(f"{field}: expected {n} rows (one per agent)")
    return np.stack([_vector(row, f"{field}[{r + 1}]", n) for r, row in enumerate(value)])


# --- the sections ------------------------------------------------------------------------
def _build(data: dict, source_name: str) -> Scenario:
    _no_unknown(data, "scenario", _TOP_KEYS)
    name = data.get("name", Path(source_name).stem if source_name != "<dict>" else "scenario")
    if not isinstance(name, str) or not name:
        raise ScenarioError(f"name = {name!r}: expected a non-empty string")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(f"description = {description!r}: expected a string")

    robots = _robots(data)
    robot_names, arms, q0, dq0 = _agents(data, robots)
    n_agents = len(arms)
    graph = _graph(data, n_agents)
    desired = _desired(data, arms[0])

    sim = _table(data, "simulation", "simulation", _SIMULATION_KEYS)
    t0 = _number(sim, "t0", "simulation", default=0.0)
    t1 = _number(sim, "t1", "simulation")
    if not t1 > t0:
        raise ScenarioError(f"simulation.t1 = {t1:g}: expected a time after t0 = {t0:g}")

    control = _control(data, graph)
    schedule = _schedule(data, control.law)
    solver = _solver(data, control.inverse)
    desired.check_finite(t0, t1, field="desired.x")

    out = _table(data, "output", "output", _OUTPUT_KEYS, required=False)
    save_dt = _number(out, "save_dt", "output", default=0.01, gt=0)
    if save_dt > t1 - t0:
        raise ScenarioError(
            f"output.save_dt = {save_dt:g}: longer than the horizon {t1 - t0:g} s"
        )
    settle = _number(out, "settle_time", "output", default=t0 + 0.5 * (t1 - t0))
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

    design = _design(data)
    _check_initial_jacobians(arms, graph, control, schedule, q0, solver, (t0, t1))
    return Scenario(
        name=name, description=description, robot_names=robot_names, arms=tuple(arms),
        q0=q0, dq0=dq0, graph=graph, desired=desired, schedule=schedule, control=control,
        solver=solver, t_span=(t0, t1), save_dt=save_dt, settle_time=settle, csv=csv_flag,
        source=source_name, raw=data, design=design, save=save,
    )


def _design(data) -> DesignSpec:
    table = _table(data, "design", "design", _DESIGN_KEYS, required=False)
    eps = _number(table, "eps", "design", default=DEFAULT_EPS, gt=0)
    xi1 = _number(table, "xi1", "design", gt=0) if "xi1" in table else None
    xi2 = _number(table, "xi2", "design", gt=0) if "xi2" in table else None
    rho = _number(table, "rho", "design", default=1.0, gt=0)
    printed_bounds = None
    if "printed_bounds" in table:
        pb = _table(table, "printed_bounds", "design.printed_bounds", _PRINTED_BOUNDS_KEYS)
        printed_bounds = {key: _number(pb, key, "design.printed_bounds", gt=0)
                          for key in ("Mbar", "Mlow", "Jbar")}
        if "delta" in pb:
            printed_bounds["delta"] = _number(pb, "delta", "design.printed_bounds", gt=0)
    printed = {}
    if "printed" in table:
        pt = _table(table, "printed", "design.printed", set(PRINTED_FIGURES))
        printed = {key: _number(pt, key, "design.printed") for key in pt}
    return DesignSpec(eps=eps, xi1=xi1, xi2=xi2, rho=rho, printed_bounds=printed_bounds,
                      printed=printed)


def _robots(data) -> dict[str, AbstractArm]:
    table = data.get("robots")
    if not isinstance(table, Mapping) or not table:
        raise ScenarioError("robots: missing; give at least one [robots.NAME] table")
    # Each kind validates its own table (armsync.robots.ROBOT_KINDS).
    return {name: robot_from_table(spec, f"robots.{name}") for name, spec in table.items()}


def _agents(data, robots):
    agents = data.get("agents")
    if not isinstance(agents, list) or not agents:
        raise ScenarioError("agents: missing; give one [[agents]] table per arm")
    names, arms, q0, dq0 = [], [], [], []
    for i, spec in enumerate(agents):
        path = f"agents[{i + 1}]"
        if not isinstance(spec, Mapping):
            raise ScenarioError(f"{path} = {spec!r}: expected a table")
        _no_unknown(spec, path, _AGENT_KEYS)
        rname = spec.get("robot")
        if rname not in robots:
            raise ScenarioError(
                f"{path}.robot = {rname!r}: not a robot of this scenario; defined: "
                f"{', '.join(robots)}"
            )
        arm = robots[rname]
        if arms and arm.n_dof != arms[0].n_dof:
            raise ScenarioError(
                f"{path}.robot = {rname!r} has {arm.n_dof} links but agents[1] has "
                f"{arms[0].n_dof}; all agents must have the same number of joints"
            )
        if arms and (arm.task_dim, arm.task_name) != (arms[0].task_dim, arms[0].task_name):
            raise ScenarioError(
                f"{path}.robot = {rname!r} uses task {arm.task_name!r} but agents[1] uses "
                f"{arms[0].task_name!r}; all agents must share the task space"
            )
        if "q0" not in spec:
            raise ScenarioError(f"{path}.q0: missing; it is required")
        q0.append(_vector(spec["q0"], f"{path}.q0", arm.n_dof))
        dq0.append(_vector(spec.get("dq0", [0.0] * arm.n_dof), f"{path}.dq0", arm.n_dof))
        names.append(rname)
        arms.append(arm)
    return tuple(names), arms, np.stack(q0), np.stack(dq0)


def _graph(data, n_agents) -> Digraph:
    g = _table(data, "graph", "graph", _GRAPH_KEYS)
    given = [k for k in ("edges", "adjacency", "laplacian") if k in g]
    if len(given) != 1:
        raise ScenarioError(
            "graph: give exactly one of edges, adjacency or laplacian"
            + (f" (found {', '.join(given)})" if given else "")
        )
    key = given[0]
    if key == "edges":
        edges = g["edges"]
        if not isinstance(edges, list):
            raise ScenarioError(f"graph.edges = {edges!r}: expected a list of tables")
        for e, edge in enumerate(edges):
            if isinstance(edge, Mapping):
                _no_unknown(edge, f"graph.edges[{e + 1}]", {"from", "to", "weight"})
        return Digraph.from_edges(edges, n_agents, field="graph.edges")
    matrix = _matrix(g[key], f"graph.{key}", n_agents)
    try:  # the graph layer's messages start with the field given here
        if key == "adjacency":
            return Digraph.from_adjacency(matrix, field="graph.adjacency")
        return Digraph.from_laplacian(matrix, field="graph.laplacian")
    except ArmsyncError as exc:
        raise ScenarioError(str(exc)) from exc


def _desired(data, arm) -> Trajectory:
    d = _table(data, "desired", "desired", _DESIRED_KEYS)
    exprs = d.get("x")
    if not isinstance(exprs, list) or not all(isinstance(s, str) for s in exprs):
        raise ScenarioError(f"desired.x = {exprs!r}: expected a list of expression strings")
    if len(exprs) != arm.task_dim:
        raise ScenarioError(
            f"desired.x has {len(exprs)} expressions; the robots' task space "
            f"({arm.task_name!r}) has {arm.task_dim} coordinates"
        )
    params = d.get("params", {})
    if not isinstance(params, Mapping):
        raise ScenarioError(f"desired.params = {params!r}: expected a table of numbers")
    values = {k: _number(params, k, "desired.params") for k in params}
    return Trajectory.from_expressions(exprs, params=values or None, field="desired.x")


def _control(data, graph: Digraph) -> ControlSpec:
    table = data.get("control")
    law = table.get("law", "intermittent") if isinstance(table, Mapping) else "intermittent"
    if law not in LAW_KINDS:
        raise ScenarioError(f"control.law = {law!r}: expected one of "
                            f"{', '.join(sorted(LAW_KINDS))}")
    own_keys = LAW_KINDS[law].TABLE_KEYS
    c = _table(data, "control", "control", _CONTROL_KEYS | own_keys)
    n = graph.n_agents
    lam = _number(c, "lambda", "control", gt=0)
    coupling = _number(c, "c", "control", ge=0)
    if ("pinned" in c) == ("pin_count" in c):
        raise ScenarioError(
            "control: give exactly one of pinned (a list of agents) or pin_count "
            "(chooses agents in the order of Remark 4.1)"
        )
    if "pinned" in c:
        pins = c["pinned"]
        if not isinstance(pins, list) or not pins or any(
            isinstance(p, bool) or not isinstance(p, int) for p in pins
        ):
            raise ScenarioError(f"control.pinned = {pins!r}: expected a list of agent numbers")
        mask = np.zeros(n, dtype=bool)
        for p in pins:
            if not 1 <= p <= n:
                raise ScenarioError(f"control.pinned: agent {p} is out of range 1..{n}")
            if mask[p - 1]:
                raise ScenarioError(f"control.pinned: agent {p} is listed twice")
            mask[p - 1] = True
    else:
        count = c["pin_count"]
        if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= n:
            raise ScenarioError(
                f"control.pin_count = {count!r}: expected an integer in 1..{n}"
            )
        try:
            mask = np.asarray(graph.pin(count, field="control.pin_count"), dtype=bool)
        except ArmsyncError as exc:
            raise ScenarioError(str(exc)) from exc
    if "k" not in c:
        raise ScenarioError("control.k: missing; give a gain (scalar or one per agent)")
    kval = c["k"]
    if isinstance(kval, list):
        k = _vector(kval, "control.k", n)
    else:
        k = np.full(n, _number(c, "k", "control", gt=0))  # every pinned agent's gain
    for i in range(n):
        if k[i] < 0 or (mask[i] and k[i] <= 0):
            need = "> 0 (agent is pinned)" if mask[i] else ">= 0"
            raise ScenarioError(f"control.k[{i + 1}] = {k[i]:g}: expected {need}")
    inverse = c.get("inverse", "exact")
    if inverse not in INVERSES:
        raise ScenarioError(f"control.inverse = {inverse!r}: expected one of {INVERSES}")
    damping = _number(c, "damping", "control", default=DEFAULT_DAMPING, gt=0)
    sliding = c.get("sliding", "error")
    if sliding not in SLIDING_FORMS:
        raise ScenarioError(f"control.sliding = {sliding!r}: expected one of "
                            f"{', '.join(SLIDING_FORMS)}")
    options = {key: c[key] for key in own_keys if key in c}
    spec = ControlSpec(law, lam, coupling, k * mask, mask, inverse, damping, sliding, options)
    _law(spec)  # the law checks its own keys now, before anything is compiled
    return spec


def _schedule(data, law: str) -> Schedule:
    if "schedule" not in data:
        if law == "continuous":
            return AlwaysOn()
        raise ScenarioError("schedule: missing; the intermittent law needs a work/rest schedule")
    spec = data["schedule"]
    if not isinstance(spec, Mapping):
        raise ScenarioError(f"schedule = {spec!r}: expected a table")
    # The kind (armsync.schedules.SCHEDULE_KINDS) validates its own table.
    schedule = schedule_from_table(spec, "schedule")
    if law == "continuous" and not isinstance(schedule, AlwaysOn):
        raise ScenarioError(
            f"schedule.kind = {spec.get('kind')!r}: control.law = 'continuous' applies law (28) "
            "at all times; remove [schedule] or set schedule.kind = 'always'"
        )
    return schedule


def _solver(data, inverse: str) -> SolverOptions:
    s = _table(data, "solver", "solver", _SOLVER_KEYS, required=False)
    method = s.get("method", SolverOptions().method)
    if method not in SOLVERS:
        raise ScenarioError(f"solver.method = {method!r}: expected one of {', '.join(SOLVERS)}")
    defaults = SolverOptions()
    kwargs: dict[str, Any] = dict(method=method)
    kwargs["rtol"] = _number(s, "rtol", "solver", default=defaults.rtol, gt=0)
    kwargs["atol"] = _number(s, "atol", "solver", default=defaults.atol, gt=0)
    if "dt0" in s:
        kwargs["dt0"] = _number(s, "dt0", "solver", gt=0)
    if "max_steps" in s:
        ms = s["max_steps"]
        if isinstance(ms, bool) or not isinstance(ms, int) or not 1 <= ms < 2**31:
            raise ScenarioError(f"solver.max_steps = {ms!r}: expected a positive integer "
                                f"below 2**31")
        kwargs["max_steps"] = ms
    kwargs["speed_limit"] = _number(s, "speed_limit", "solver", default=defaults.speed_limit, gt=0)
    kwargs["desired_limit"] = _number(s, "desired_limit", "solver",
                                      default=defaults.desired_limit, gt=0)
    kwargs["dt_min"] = _number(s, "dt_min", "solver", default=defaults.dt_min, gt=0)
    norm = s.get("error_norm", defaults.error_norm)
    if norm not in ERROR_NORMS:
        raise ScenarioError(f"solver.error_norm = {norm!r}: expected one of "
                            f"{', '.join(ERROR_NORMS)}")
    kwargs["error_norm"] = norm
    # The singular watch guards the exact inverse; the damped inverse is bounded through
    # singular configurations, so it is off there unless the file asks for it.
    th = _number(s, "singular_threshold", "solver", default=_default_threshold(inverse) or 0.0,
                 ge=0)
    kwargs["singular_threshold"] = th if th > 0 else None
    return SolverOptions(**kwargs)


def _default_threshold(inverse: str) -> float | None:
    return SolverOptions().singular_threshold if inverse == "exact" else None


def build_network(scenario: Scenario) -> Network:
    """The engine's network (stacked arms, edge list) of a scenario."""
    return _network(scenario.arms, scenario.graph)


def build_control(scenario: Scenario) -> AbstractLaw:
    """The engine's law of a scenario."""
    return _law(scenario.control)


def _network(arms, graph: Digraph) -> Network:
    return Network(arms=stack_arms(arms), coupling=EdgeCoupling.from_digraph(graph))


def _law(spec: ControlSpec) -> AbstractLaw:
    try:  # the law validates its own keys; its messages name the field
        return LAW_KINDS[spec.law].from_spec(spec, spec.options, "control")
    except ArmsyncError as exc:
        raise ScenarioError(str(exc)) from exc


def _check_initial_jacobians(arms, graph, control: ControlSpec, schedule, q0,
                             solver: SolverOptions, t_span):
    """Refuse a start where the law uses an agent's J^-1 at a singular configuration
    (:func:`armsync.engine.singular_start`); elsewhere a singular start is legal."""
    t0, t1 = t_span
    ends = segment_ends(schedule, t0, t1)
    for i, manip in singular_start(_network(arms, graph), _law(control),
                                   first_work_flag(schedule, t0, ends), q0, solver,
                                   control.inverse):
        raise ScenarioError(
            f"agents[{i + 1}].q0 = {q0[i].tolist()}: the Jacobian is singular there "
            f"(|det J| = {manip:.3g}, threshold {solver.singular_threshold or 0:g}) and the "
            "law uses its inverse at t0; choose a configuration away from a stretched or "
            "folded arm"
        )
