"""The sections of a scenario file: one parser per TOML table, each error naming its TOML path.

:mod:`armsync.scenario.schema` assembles these into a :class:`~armsync.scenario.schema.Scenario`
([control] is parsed in :mod:`armsync.scenario.control_table`); the key sets here are the
fields each table accepts (documented in docs/scenarios.md).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from armsync.control import LAW_KINDS
from armsync.control.pinning import INVERSES
from armsync.desired import Trajectory
from armsync.exosystem import Exosystem
from armsync.errors import ArmsyncError, ScenarioError
from armsync.graph import Digraph
from armsync.robots import AbstractArm, robot_from_table
from armsync.validate import Problems, no_unknown, real
from armsync.schedules import AlwaysOn, Schedule, schedule_from_table
from armsync.engine import ERROR_NORMS, METHODS, SolverOptions
from armsync.engine.options import MAX_EVENT_LOG
from armsync.scenario.start import START_KEYS, initial_q

__all__ = [
    "AGENT_KEYS", "CONTROL_KEYS", "DEFAULT_DAMPING", "DEFAULT_EPS", "DESIGN_KEYS",
    "DESIRED_KEYS", "GRAPH_KEYS", "OUTPUT_KEYS", "PRINTED_BOUNDS_KEYS", "PRINTED_FIGURES",
    "SIMULATION_KEYS", "SOLVER_KEYS", "TOP_KEYS", "agent_count",
    "default_threshold", "design_fields", "law_name", "parse_agents", "parse_desired",
    "parse_graph", "parse_robots", "parse_schedule", "parse_solver", "raw_inverse",
    "read_matrix", "read_number", "read_table", "read_vector",
]

TOP_KEYS = {"name", "description", "robots", "agents", "graph", "desired", "schedule",
            "control", "solver", "simulation", "output", "design"}
AGENT_KEYS = {"robot", "dq0"} | START_KEYS
GRAPH_KEYS = {"edges", "adjacency", "laplacian"}
DESIRED_KEYS = {"kind", "x", "params", "S", "C", "w0", "t0"}
DESIRED_KINDS = ("expressions", "exosystem")
CONTROL_KEYS = {"law", "lambda", "c", "k", "pinned", "pin_count", "inverse", "damping",
                "sliding"}
SOLVER_KEYS = {"method", "rtol", "atol", "dt0", "max_steps", "singular_threshold",
               "singular_length", "speed_limit", "desired_limit", "dt_min", "error_norm",
               "event_log"}
SIMULATION_KEYS = {"t0", "t1"}
OUTPUT_KEYS = {"save_dt", "settle_time", "csv", "save"}
DESIGN_KEYS = {"eps", "xi1", "xi2", "rho", "printed_bounds", "printed"}
PRINTED_BOUNDS_KEYS = {"Mbar", "Mlow", "Jbar", "delta"}
PRINTED_FIGURES = {
    "xi2_min": "xi2 >= max((4 eps + Jbar^2)/(4 Mlow), 2 lambda)",
    "xi1_low": "xi1 > xi2 (omega2 - omega1) / omega1",
    "lambda_min": "lambda >= xi1 / 2 (A2)",
    "a1_lhs": "lambda_min(c L^S + K - eps/2 I) (A1, left side)",
    "a1_rhs": "Mbar xi1 / 2 (A1, right side)",
}
DEFAULT_EPS = 10.0  # the paper's Section 5 value; see docs/scenarios.md (design.eps)

DEFAULT_DAMPING = 0.05  # m; see docs/scenarios.md (control.damping)


# --- validation helpers ------------------------------------------------------------------
def read_table(data: Mapping, key: str, path: str, allowed: set[str], *,
               required=True) -> dict:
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
    no_unknown(table, path, allowed, error=ScenarioError)


# The largest gain (lambda, c, each k_i) a scenario may give: far above any design (the
# stiff ones use k ~ 1e4) and small enough that products with the bounds and the Laplacian
# (c L, k s, lambda^2 in Theorem 4.1) stay finite in float64; beyond it the design's
# eigenvalues overflow and a run stops at t0 with an overflowed torque.
GAIN_MAX = 1e100


def read_number(table: Mapping, key: str, path: str, *, default=None, gt=None, ge=None,
                le=None):
    field = f"{path}.{key}" if path else key
    if key not in table:
        if default is None:
            raise ScenarioError(f"{field}: missing; it is required")
        return float(default)
    return real(table[key], field, error=ScenarioError, gt=gt, ge=ge, le=le)


def read_vector(value, field: str, n: int | None = None) -> np.ndarray:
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


def read_matrix(value, field: str, n: int) -> np.ndarray:
    if not isinstance(value, list) or len(value) != n:
        raise ScenarioError(f"{field}: expected {n} rows (one per agent)")
    return np.stack([read_vector(row, f"{field}[{r + 1}]", n) for r, row in enumerate(value)])


# --- the sections ------------------------------------------------------------------------
def design_fields(data) -> dict:
    """The [design] table, validated: the keyword arguments of ``schema.DesignSpec``."""
    table = read_table(data, "design", "design", DESIGN_KEYS, required=False)
    eps = read_number(table, "eps", "design", default=DEFAULT_EPS, gt=0)
    xi1 = read_number(table, "xi1", "design", gt=0) if "xi1" in table else None
    xi2 = read_number(table, "xi2", "design", gt=0) if "xi2" in table else None
    rho = read_number(table, "rho", "design", default=1.0, gt=0)
    printed_bounds = None
    if "printed_bounds" in table:
        pb = read_table(table, "printed_bounds", "design.printed_bounds", PRINTED_BOUNDS_KEYS)
        printed_bounds = {key: read_number(pb, key, "design.printed_bounds", gt=0)
                          for key in ("Mbar", "Mlow", "Jbar")}
        if "delta" in pb:
            printed_bounds["delta"] = read_number(pb, "delta", "design.printed_bounds", gt=0)
    printed = {}
    if "printed" in table:
        pt = read_table(table, "printed", "design.printed", set(PRINTED_FIGURES))
        printed = {key: read_number(pt, key, "design.printed") for key in pt}
    return dict(eps=eps, xi1=xi1, xi2=xi2, rho=rho, printed_bounds=printed_bounds,
                printed=printed)


def parse_robots(data) -> dict[str, AbstractArm]:
    """The [robots.NAME] tables as arms; every bad robot is reported (one error)."""
    table = data.get("robots")
    if not isinstance(table, Mapping) or not table:
        raise ScenarioError("robots: missing; give at least one [robots.NAME] table")
    # Each kind validates its own table (armsync.robots.ROBOT_KINDS).
    problems = Problems()
    robots = {name: problems.attempt(robot_from_table, spec, f"robots.{name}")
              for name, spec in table.items()}
    problems.raise_if_any(error=ScenarioError)
    return robots


def agent_count(data) -> int | None:
    """How many [[agents]] tables the scenario has (None if ``agents`` is no list of them)."""
    agents = data.get("agents")
    return len(agents) if isinstance(agents, list) and agents else None


def law_name(data) -> str | None:
    """``control.law`` where it names a law (the default where the key is left out), else
    None: what the schedule's check needs when the rest of [control] is bad."""
    table = data.get("control")
    if not isinstance(table, Mapping):
        return None
    law = table.get("law", "intermittent")
    return law if isinstance(law, str) and law in LAW_KINDS else None


def raw_inverse(data) -> str:
    """``control.inverse`` where it names an inverse, else the default ``"exact"``: what
    the solver's defaults need when the rest of [control] is bad."""
    table = data.get("control")
    inverse = table.get("inverse", "exact") if isinstance(table, Mapping) else "exact"
    return inverse if isinstance(inverse, str) and inverse in INVERSES else "exact"


def parse_agents(data, robots):
    agents = data.get("agents")
    if agents is None:
        raise ScenarioError("agents: missing; give one [[agents]] table per arm")
    if isinstance(agents, Mapping):
        raise ScenarioError("agents is one table ([agents]); expected one [[agents]] table "
                            "per arm (double brackets: an array of tables)")
    if not isinstance(agents, list) or not agents:
        raise ScenarioError(f"agents = {agents!r}: expected one [[agents]] table per arm")
    names, arms, q0, dq0 = [], [], [], []
    for i, spec in enumerate(agents):
        path = f"agents[{i + 1}]"
        if not isinstance(spec, Mapping):
            raise ScenarioError(f"{path} = {spec!r}: expected a table")
        _no_unknown(spec, path, AGENT_KEYS)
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
        q0.append(initial_q(spec, arm, path, rname))  # q0, or x0 by inverse kinematics
        dq0.append(read_vector(spec.get("dq0", [0.0] * arm.n_dof), f"{path}.dq0", arm.n_dof))
        names.append(rname)
        arms.append(arm)
    return tuple(names), arms, np.stack(q0), np.stack(dq0)


def parse_graph(data, n_agents) -> Digraph:
    g = read_table(data, "graph", "graph", GRAPH_KEYS)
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
    matrix = read_matrix(g[key], f"graph.{key}", n_agents)
    try:  # the graph layer's messages start with the field given here
        if key == "adjacency":
            return Digraph.from_adjacency(matrix, field="graph.adjacency")
        return Digraph.from_laplacian(matrix, field="graph.laplacian")
    except ArmsyncError as exc:
        raise ScenarioError(str(exc)) from exc


def parse_desired(data, arm):
    """A :class:`armsync.desired.Trajectory` (``kind = "expressions"``, the default: one
    expression in t per coordinate) or an :class:`armsync.exosystem.Exosystem`."""
    d = read_table(data, "desired", "desired", DESIRED_KEYS)
    kind = d.get("kind", "expressions")
    if kind not in DESIRED_KINDS:
        raise ScenarioError(f"desired.kind = {kind!r}: expected one of {', '.join(DESIRED_KINDS)}")
    own = {"expressions": {"kind", "x", "params"}, "exosystem": {"kind", "S", "C", "w0", "t0"}}
    no_unknown(d, "desired", own[kind], error=ScenarioError)
    if kind == "exosystem":
        return _exosystem(d, arm)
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
    values = {k: read_number(params, k, "desired.params") for k in params}
    return Trajectory.from_expressions(exprs, params=values or None, field="desired.x")


def _exosystem(d, arm) -> Exosystem:
    for key in ("S", "C", "w0"):
        if key not in d:
            raise ScenarioError(f"desired.{key}: missing; kind = 'exosystem' needs S, C and w0")
    w0 = d["w0"]
    if not isinstance(w0, list) or not w0:
        raise ScenarioError(f"desired.w0 = {w0!r}: expected a non-empty list of numbers")
    k = len(w0)
    if not isinstance(d["S"], list) or len(d["S"]) != k:
        raise ScenarioError(f"desired.S = {d['S']!r}: expected {k} rows of {k} numbers (w0 "
                            f"has {k} entries)")
    S = np.stack([read_vector(r, f"desired.S[{i + 1}]", k) for i, r in enumerate(d["S"])])
    C = d["C"]
    if not isinstance(C, list) or len(C) != arm.task_dim:
        raise ScenarioError(f"desired.C = {C!r}: expected {arm.task_dim} rows (the task "
                            f"space {arm.task_name!r}), each of {k} numbers")
    rows = np.stack([read_vector(r, f"desired.C[{i + 1}]", k) for i, r in enumerate(C)])
    w0 = read_vector(w0, "desired.w0", k)
    t0 = read_number(d, "t0", "desired", default=0.0)
    try:
        return Exosystem.build(S, rows, w0, t0, field="desired")
    except ArmsyncError as exc:
        raise ScenarioError(str(exc)) from exc


def parse_schedule(data, law: str) -> Schedule:
    if "schedule" not in data:
        if law != "intermittent":
            return AlwaysOn()
        raise ScenarioError("schedule: missing; the intermittent law needs a work/rest schedule")
    spec = data["schedule"]
    if not isinstance(spec, Mapping):
        raise ScenarioError(f"schedule = {spec!r}: expected a table")
    # The kind (armsync.schedules.SCHEDULE_KINDS) validates its own table.
    schedule = schedule_from_table(spec, "schedule")
    if law in LAW_KINDS and not LAW_KINDS[law].USES_SCHEDULE \
            and not isinstance(schedule, AlwaysOn):
        raise ScenarioError(f"schedule.kind = {spec.get('kind')!r}: control.law = {law!r} "
                            "runs all the time; remove [schedule] or set schedule.kind = "
                            "'always'")
    if law == "continuous" and not isinstance(schedule, AlwaysOn):
        raise ScenarioError(
            f"schedule.kind = {spec.get('kind')!r}: control.law = 'continuous' applies law (28) "
            "at all times; remove [schedule] or set schedule.kind = 'always'"
        )
    return schedule


def parse_solver(data, inverse: str) -> SolverOptions:
    s = read_table(data, "solver", "solver", SOLVER_KEYS, required=False)
    method = s.get("method", SolverOptions().method)
    if method not in METHODS:
        raise ScenarioError(f"solver.method = {method!r}: expected one of {', '.join(METHODS)}")
    defaults = SolverOptions()
    kwargs: dict[str, Any] = dict(method=method)
    kwargs["rtol"] = read_number(s, "rtol", "solver", default=defaults.rtol, gt=0)
    kwargs["atol"] = read_number(s, "atol", "solver", default=defaults.atol, gt=0)
    if "dt0" in s:
        kwargs["dt0"] = read_number(s, "dt0", "solver", gt=0)
    if "max_steps" in s:
        ms = s["max_steps"]
        if isinstance(ms, bool) or not isinstance(ms, int) or not 1 <= ms < 2**31:
            raise ScenarioError(f"solver.max_steps = {ms!r}: expected a positive integer "
                                f"below 2**31")
        kwargs["max_steps"] = ms
    if "event_log" in s:
        size = s["event_log"]
        if isinstance(size, bool) or not isinstance(size, int) or not 1 <= size <= MAX_EVENT_LOG:
            raise ScenarioError(f"solver.event_log = {size!r}: expected an integer in "
                                f"1..{MAX_EVENT_LOG}")
        kwargs["event_log"] = size
    kwargs["speed_limit"] = read_number(s, "speed_limit", "solver", default=defaults.speed_limit,
                                        gt=0)
    kwargs["desired_limit"] = read_number(s, "desired_limit", "solver",
                                      default=defaults.desired_limit, gt=0)
    kwargs["dt_min"] = read_number(s, "dt_min", "solver", default=defaults.dt_min, gt=0)
    norm = s.get("error_norm", defaults.error_norm)
    if norm not in ERROR_NORMS:
        raise ScenarioError(f"solver.error_norm = {norm!r}: expected one of "
                            f"{', '.join(ERROR_NORMS)}")
    kwargs["error_norm"] = norm
    # The singular watch guards the exact inverse; the damped inverse is bounded through
    # singular configurations, so it is off there unless the file asks for it.
    th = read_number(s, "singular_threshold", "solver",
                     default=default_threshold(inverse) or 0.0, ge=0)
    kwargs["singular_threshold"] = th if th > 0 else None
    kwargs["singular_length"] = read_number(s, "singular_length", "solver",
                                            default=defaults.singular_length, gt=0)
    return SolverOptions(**kwargs)


def default_threshold(inverse: str) -> float | None:
    return SolverOptions().singular_threshold if inverse == "exact" else None

