"""Tests of armsync.scenario.schema: the built-ins carry the paper's parameters, the accepted
forms of each field load, the reference's example loads, and every kind of bad scenario is
refused with a ScenarioError that starts with its TOML path. Loading only: nothing is simulated.
"""

import copy
import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from armsync.errors import ScenarioError
from armsync.graph import Digraph
from armsync.report.reproduce import PAPER_LAPLACIAN as PAPER_L  # the paper's L_A, as printed
from armsync.robots.planar import paper_arms
from armsync.scenario import builtin_names, load_scenario
from armsync.schedules import AlwaysOn, Explicit, Periodic, RandomAperiodic

DOCS = Path(__file__).resolve().parents[1] / "docs" / "scenarios.md"

PAPER_X = ["2*sin(3*t + 1)", "cos(2*t + 6)"]

# Robot 2's parameters are robot 1's times 0.9 / 1.1 / 0.95 / 1.05 written as decimals in the
# TOML (1.35, 1.32...), so they equal the products to a few ulps, not bit for bit.
SCALED_RTOL = 1e-14
# The built-ins' q0 are rounded to 4 decimals: |dq| <= 5e-5 rad per joint moves the end-effector
# by at most (l1 + l2) 5e-5 + l2 5e-5 <= 2.7e-4 m, i.e. 9e-4 rad of direction at 0.3 m.
IC_DISTANCE_TOL = 3e-4  # m
IC_ANGLE_TOL = 1e-3  # rad

# Random-schedule boundaries are running sums of draws (t <= 10 s): a few ulps of 10 s.
RUNNING_SUM_ATOL = 1e-13  # s

DELETE = object()


# ----------------------------------------------------------------------------- helpers


def base() -> dict:
    """A valid 4-agent scenario: agents 1 and 2 have zero in-degree, 1, 2 -> 3 -> 4."""
    return {
        "name": "base",
        "robots": {
            "arm_a": {"link_lengths": [1.5, 1.2], "link_masses": [2.2, 1.8],
                      "com_distances": [0.6, 0.5]},
            "arm_b": {"link_lengths": [1.35, 1.32], "link_masses": [1.98, 1.98],
                      "com_distances": [0.57, 0.525]},
        },
        "agents": [
            {"robot": "arm_a", "q0": [-0.0905, 1.2416]},
            {"robot": "arm_b", "q0": [-0.0063, 1.2025]},
            {"robot": "arm_a", "q0": [0.0136, 1.5296]},
            {"robot": "arm_b", "q0": [-0.2679, 1.7772], "dq0": [0.1, -0.1]},
        ],
        "graph": {"edges": [{"from": 1, "to": 3}, {"from": 2, "to": 3, "weight": 0.5},
                            {"from": 3, "to": 4}]},
        "desired": {"x": list(PAPER_X)},
        "schedule": {"kind": "periodic", "period": 2.2, "work": [[0.0, 0.6], [1.15, 1.8]]},
        "control": {"law": "intermittent", "lambda": 37, "c": 8, "k": 335, "pin_count": 2},
        "simulation": {"t0": 0.0, "t1": 10.0},
        "output": {"save_dt": 0.01, "settle_time": 5.0},
    }


_SEGMENT = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


def _steps(path: str) -> list:
    """'agents[2].q0' -> ['agents', 1, 'q0']: the TOML path of messages, 1-based, to keys."""
    steps = []
    for part in path.split("."):
        m = _SEGMENT.match(part)
        assert m, f"bad test path {path!r}"
        steps.append(m.group(1))
        steps += [int(k) - 1 for k in re.findall(r"\[(\d+)\]", m.group(2))]
    return steps


def variant(*edits) -> dict:
    """A deep copy of base() with edits (path, value) applied; value DELETE removes the key."""
    data = copy.deepcopy(base())
    for path, value in edits:
        *parents, last = _steps(path)
        node = data
        for step in parents:
            node = node[step]
        if value is DELETE:
            del node[last]
        else:
            node[last] = value
    return data


def doc_toml_blocks() -> list[str]:
    return re.findall(r"^```toml\n(.*?)^```", DOCS.read_text(), flags=re.M | re.S)


# ----------------------------------------------------------------------------- built-ins


def test_builtin_names():
    assert {"paper-fig4", "paper-fig5", "paper-continuous"} <= set(builtin_names())


@pytest.mark.parametrize(
    "name, law, lam, c, k, n_pinned",
    [
        ("paper-fig4", "intermittent", 37, 8, 335, 5),
        ("paper-fig5", "intermittent", 25, 5, 200, 3),
        ("paper-continuous", "continuous", 37, 8, 335, 5),
    ],
)
def test_builtin_gains_and_pinning(name, law, lam, c, k, n_pinned):
    s = load_scenario(name)
    assert s.name == name and s.source == name
    assert s.control.law == law
    assert s.control.lam == lam and s.control.c == c
    pinned = np.arange(6) < n_pinned  # the first l agents: Remark 4.1's order for Fig. 2
    np.testing.assert_array_equal(s.control.pinned, pinned)
    np.testing.assert_array_equal(s.control.k, np.where(pinned, float(k), 0.0))
    assert s.control.inverse == "exact"
    assert s.t_span == (0.0, 10.0) and s.save_dt == 0.005 and s.settle_time == 5.0


@pytest.mark.parametrize("name", ["paper-fig4", "paper-fig5"])
def test_builtin_intermittent_schedule_is_the_papers(name):
    sched = load_scenario(name).schedule
    assert isinstance(sched, Periodic)
    assert sched.period == 2.2 and sched.work == ((0.0, 0.6), (1.15, 1.8))
    assert sched.omega1() == 0.6 and sched.omega2() == 1.15
    # Section 5's listed work time, boundaries exactly as printed.
    np.testing.assert_array_equal(
        sched.work_intervals(0.0, 6.2)[:6],
        [[0, 0.6], [1.15, 1.8], [2.2, 2.8], [3.35, 4], [4.4, 5], [5.55, 6.2]],
    )


def test_builtin_continuous_is_always_on():
    assert isinstance(load_scenario("paper-continuous").schedule, AlwaysOn)


@pytest.mark.parametrize("name", ["paper-fig4", "paper-fig5", "paper-continuous"])
def test_builtin_network_robots_and_trajectory(name):
    s = load_scenario(name)
    assert s.n_agents == 6
    np.testing.assert_array_equal(s.graph.laplacian(), PAPER_L)
    assert s.graph.degree_difference().tolist() == [2, 1, 0, 0, -1, -2]
    assert list(s.desired.expressions) == PAPER_X
    first, second = paper_arms()
    m1, m2, l1, l2, lc1, lc2 = 2.2, 1.8, 1.5, 1.2, 0.6, 0.5
    for i, arm in enumerate(s.arms):
        ref = first if i % 2 == 0 else second
        for field in ("link_lengths", "link_masses", "com_distances", "inertias"):
            np.testing.assert_allclose(getattr(arm, field), getattr(ref, field),
                                       rtol=SCALED_RTOL, err_msg=f"agent {i + 1} {field}")
    a, b = s.arms[0], s.arms[1]
    np.testing.assert_array_equal(a.link_lengths, [l1, l2])
    np.testing.assert_array_equal(a.link_masses, [m1, m2])
    np.testing.assert_array_equal(a.com_distances, [lc1, lc2])
    np.testing.assert_allclose(b.link_lengths, [0.9 * l1, 1.1 * l2], rtol=SCALED_RTOL)
    np.testing.assert_allclose(b.link_masses, [0.9 * m1, 1.1 * m2], rtol=SCALED_RTOL)
    np.testing.assert_allclose(b.com_distances, [0.95 * lc1, 1.05 * lc2], rtol=SCALED_RTOL)
    for arm in (a, b):  # I = m lc^2 / 3 (Section 5)
        np.testing.assert_allclose(arm.inertias, arm.link_masses * arm.com_distances**2 / 3,
                                   rtol=SCALED_RTOL)


@pytest.mark.parametrize("name", ["paper-fig4", "paper-fig5", "paper-continuous"])
def test_builtin_initial_conditions_as_documented(name):
    """The built-ins' comment: at rest, 0.3 m from x_d(0) in direction 60 (i - 1) degrees,
    elbow q2 in (0, pi), |det J_i(q0)| in [1.66, 1.80] m^2."""
    s = load_scenario(name)
    xd0 = np.asarray(s.desired.position(0.0))
    np.testing.assert_array_equal(s.dq0, 0.0)
    for i, (arm, q) in enumerate(zip(s.arms, s.q0)):
        d = np.asarray(arm.position(q)) - xd0
        assert abs(np.linalg.norm(d) - 0.3) <= IC_DISTANCE_TOL, f"agent {i + 1}"
        angle = math.atan2(d[1], d[0]) - math.radians(60 * i)
        assert abs(math.remainder(angle, 2 * math.pi)) <= IC_ANGLE_TOL, f"agent {i + 1}"
        assert 0 < q[1] < math.pi
        assert 1.66 <= abs(np.linalg.det(np.asarray(arm.jacobian(q)))) <= 1.80


# ----------------------------------------------------------------------------- accepted forms


def test_dict_scenario_and_defaults():
    s = load_scenario(base())
    assert s.name == "base" and s.source == "<dict>" and s.n_agents == 4
    assert s.robot_names == ("arm_a", "arm_b", "arm_a", "arm_b")
    np.testing.assert_array_equal(s.q0[3], [-0.2679, 1.7772])
    np.testing.assert_array_equal(s.dq0, [[0, 0], [0, 0], [0, 0], [0.1, -0.1]])
    assert s.graph == Digraph.from_edges([(1, 3), (2, 3, 0.5), (3, 4)], 4)
    assert s.control.pinned.tolist() == [True, True, False, False]  # zero in-degree first
    assert s.control.k.tolist() == [335, 335, 0, 0]
    # Defaults documented in docs/scenarios.md.
    assert s.control.inverse == "exact" and s.control.damping == 0.05
    assert s.solver.method == "auto" and s.solver.rtol == 1e-11 and s.solver.atol == 1e-13
    assert s.solver.singular_threshold == 1e-3 and s.solver.speed_limit == 1e4
    assert s.solver.max_steps == 2_000_000 and s.solver.dt0 is None
    assert s.csv is False
    np.testing.assert_allclose(s.arms[0].inertias, [2.2 * 0.6**2 / 3, 1.8 * 0.5**2 / 3])
    assert float(s.arms[0].gravity) == 9.81 and s.arms[0].task == "position"


def test_defaults_of_optional_tables():
    data = variant(("output", DELETE), ("simulation.t0", DELETE), ("name", DELETE),
                   ("control.law", DELETE))
    s = load_scenario(data)
    assert s.name == "scenario" and s.control.law == "intermittent"
    assert s.t_span == (0.0, 10.0) and s.save_dt == 0.01 and s.settle_time == 5.0


def test_damped_inverse_turns_the_singular_watch_off():
    stretched = ("agents[3].q0", [0.3, 0.0])
    s = load_scenario(variant(stretched, ("control.inverse", "damped"),
                              ("control.damping", 0.1)))
    assert s.solver.singular_threshold is None and s.control.damping == 0.1
    with pytest.raises(ScenarioError, match=r"^agents\[3\]\.q0"):  # unless asked for
        load_scenario(variant(stretched, ("control.inverse", "damped"),
                              ("solver", {"singular_threshold": 1e-3})))


def test_exact_inverse_refuses_an_exactly_singular_start_with_the_watch_off():
    data = variant(("agents[3].q0", [0.3, 0.0]), ("solver", {"singular_threshold": 0}))
    with pytest.raises(ScenarioError, match=r"^agents\[3\]\.q0"):
        load_scenario(data)
    assert load_scenario(variant(("solver", {"singular_threshold": 0}))).solver \
        .singular_threshold is None


def test_edges_adjacency_laplacian_give_one_graph():
    A = [[0, 0, 0, 0], [0, 0, 0, 0], [1, 0.5, 0, 0], [0, 0, 1, 0]]  # A[i][j] = a_ij
    L = [[0, 0, 0, 0], [0, 0, 0, 0], [-1, -0.5, 1.5, 0], [0, 0, -1, 1]]
    forms = {
        "tables": base()["graph"],
        "arrays": {"edges": [[1, 3], [2, 3, 0.5], [3, 4]]},
        "adjacency": {"adjacency": A},
        "laplacian": {"laplacian": L},
    }
    graphs = {k: load_scenario(variant(("graph", g))).graph for k, g in forms.items()}
    ref = graphs["tables"]
    for k, g in graphs.items():
        assert g == ref, k
    np.testing.assert_array_equal(ref.adjacency(), A)
    np.testing.assert_array_equal(ref.laplacian(), L)
    np.testing.assert_array_equal(ref.laplacian().sum(axis=1), 0.0)


def test_per_agent_k_list():
    s = load_scenario(variant(("control.k", [300, 310.5, 0, 7])))
    # Agents 3 and 4 are not pinned: their entries are allowed (>= 0) and ignored.
    assert s.control.k.tolist() == [300.0, 310.5, 0.0, 0.0]


def test_explicit_pinned_list():
    s = load_scenario(variant(("control.pin_count", DELETE), ("control.pinned", [1, 2, 4]),
                              ("control.k", [100, 200, 0, 400])))
    assert s.control.pinned.tolist() == [True, True, False, True]
    assert s.control.k.tolist() == [100, 200, 0, 400]


def test_pin_count_follows_remark_4_1():
    s = load_scenario(variant(("control.pin_count", 3)))
    # Zero in-degree 1, 2; then degree differences 3: -0.5, 4: -1.
    assert s.control.pinned.tolist() == [True, True, True, False]


def test_random_schedule():
    spec = {"kind": "random", "work_min": 0.4, "work_max": 0.8, "rest_min": 0.2,
            "rest_max": 0.5, "seed": 7}
    s = load_scenario(variant(("schedule", spec)))
    assert isinstance(s.schedule, RandomAperiodic)
    assert s.schedule.parameters() == {k: v for k, v in spec.items() if k != "kind"}
    assert s.schedule.omega_bounds() == (0.4, 1.3)
    iv = s.schedule.work_intervals(*s.t_span)
    lengths = iv[:-1, 1] - iv[:-1, 0]  # the last may be cut by t1
    assert iv[0, 0] == 0.0 and lengths.size > 3
    assert np.all(lengths >= 0.4 - RUNNING_SUM_ATOL) and np.all(lengths <= 0.8 + RUNNING_SUM_ATOL)


def test_explicit_schedule():
    s = load_scenario(variant(("schedule", {"kind": "explicit",
                                            "work": [[0.0, 1.0], [1.0, 2.5], [4.0, 5.0]]})))
    assert isinstance(s.schedule, Explicit)
    np.testing.assert_array_equal(s.schedule.work_intervals(*s.t_span), [[0, 2.5], [4, 5]])


def test_continuous_law_with_or_without_an_always_schedule():
    for data in (variant(("control.law", "continuous"), ("schedule", DELETE)),
                 variant(("control.law", "continuous"), ("schedule", {"kind": "always"}))):
        s = load_scenario(data)
        assert s.control.law == "continuous" and isinstance(s.schedule, AlwaysOn)


def test_desired_params_and_pose_task():
    s = load_scenario(variant(("desired", {"x": ["A*sin(w*t + 1)", "cos(2*t + 6)"],
                                           "params": {"A": 2.0, "w": 3}})))
    np.testing.assert_array_equal(s.desired.position(0.5),
                                  load_scenario(base()).desired.position(0.5))
    arm3 = {"link_lengths": [1.0, 0.8, 0.5], "link_masses": [2, 1.5, 1],
            "com_distances": [0.5, 0.4, 0.25], "task": "pose"}
    data = variant(("robots", {"arm3": arm3}), ("desired.x", PAPER_X + ["0.1*t"]))
    for agent in data["agents"]:
        agent.update(robot="arm3", q0=[0.1, 1.0, 0.5])
        agent.pop("dq0", None)
    s = load_scenario(data)
    assert s.arms[0].task_dim == 3 and s.desired.dim == 3


def test_load_from_file_name_defaults_to_stem(tmp_path):
    text = doc_toml_blocks()[0].replace('name = "two-arms"\n', "")
    path = tmp_path / "my-run.toml"
    path.write_text(text)
    s = load_scenario(path)
    assert s.name == "my-run" and s.source == str(path)
    assert s.raw == tomllib.loads(text)


# ----------------------------------------------------------------------------- the reference


def test_docs_example_loads(tmp_path):
    """The first ```toml block of docs/scenarios.md is a complete scenario that loads."""
    blocks = doc_toml_blocks()
    assert blocks, "docs/scenarios.md has no ```toml block"
    path = tmp_path / "example.toml"
    path.write_text(blocks[0])
    s = load_scenario(path)
    assert s.name == "two-arms" and s.n_agents == 2
    assert s.graph.edges() == [(1, 2, 1.0)]
    assert s.control.pinned.tolist() == [True, False]
    assert isinstance(s.schedule, Periodic) and s.t_span == (0.0, 10.0)


def test_docs_toml_blocks_are_valid_toml():
    for block in doc_toml_blocks():
        tomllib.loads(block)


def test_docs_mention_every_schema_field():
    from armsync.robots import PlanarArm
    from armsync.scenario import sections

    text = DOCS.read_text()
    keys = (sections.TOP_KEYS | PlanarArm.TABLE_KEYS | {"kind"} | sections.AGENT_KEYS | sections.GRAPH_KEYS
            | sections.DESIRED_KEYS | sections.CONTROL_KEYS | sections.SOLVER_KEYS
            | sections.SIMULATION_KEYS | sections.OUTPUT_KEYS | sections.DESIGN_KEYS
            | sections.PRINTED_BOUNDS_KEYS | set(sections.PRINTED_FIGURES)
            | {"period", "work", "offset", "work_min", "work_max", "rest_min", "rest_max",
               "seed"})
    missing = sorted(k for k in keys if f"`{k}`" not in text)
    assert not missing, f"docs/scenarios.md does not document {missing}"


# ----------------------------------------------------------------------------- bad scenarios

ARM_3 = {"link_lengths": [1.0, 0.8, 0.5], "link_masses": [2, 1.5, 1],
         "com_distances": [0.5, 0.4, 0.25]}
ZERO_4 = [[0.0] * 4 for _ in range(4)]

# (id, edits, how the message starts: the TOML path, for some cases followed by what must
# come next (the field named once, then the value or the reason), other text it contains)
NETWORKED = ("control.law", "networked")
BAD = [
    ("unknown-top-level-key", [("colour", "red")], "scenario.colour", "unknown field"),
    ("unknown-key-in-control", [("control.lamda", 37)], "control.lamda", "allowed"),
    ("solver-error-norm", [("solver", {"error_norm": "l1"})], "solver.error_norm", "rms"),
    ("design-eps-negative", [("design", {"eps": -1})], "design.eps", "> 0"),
    ("design-unknown-key", [("design", {"epsilon": 1})], "design.epsilon", "unknown"),
    ("design-printed-bound-zero", [("design", {"printed_bounds": {"Mbar": 1, "Mlow": 0,
                                                                 "Jbar": 1}})],
     "design.printed_bounds.Mlow", "> 0"),
    ("design-printed-unknown", [("design", {"printed": {"xi3": 1}})], "design.printed.xi3",
     "unknown"),
    ("unknown-key-in-robot", [("robots.arm_a.mass", 2.0)], "robots.arm_a.mass", "unknown"),
    ("unknown-key-in-agent", [("agents[2].qdot", [0, 0])], "agents[2].qdot", "unknown"),
    ("unknown-key-in-edge", [("graph.edges[2].w", 1)], "graph.edges[2].w", "unknown"),
    ("unknown-key-in-schedule", [("schedule.phase", 0.1)], "schedule", "'phase'"),
    ("missing-robots", [("robots", DELETE)], "robots", "missing"),
    ("missing-agents", [("agents", DELETE)], "agents", "missing"),
    ("missing-graph", [("graph", DELETE)], "graph", "missing"),
    ("missing-lambda", [("control.lambda", DELETE)], "control.lambda", "missing"),
    ("missing-t1", [("simulation.t1", DELETE)], "simulation.t1", "missing"),
    ("unknown-robot-reference", [("agents[2].robot", "arm_z")], "agents[2].robot", "arm_z"),
    ("robot-kind", [("robots.arm_a.kind", "scara")], "robots.arm_a.kind", "planar"),
    ("robot-task", [("robots.arm_b.task", "orientation")], "robots.arm_b.task", "position"),
    ("negative-link-length", [("robots.arm_a.link_lengths", [-1.5, 1.2])],
     "robots.arm_a.link_lengths[1]", "> 0"),
    ("com-beyond-link", [("robots.arm_b.com_distances", [0.57, 1.5])],
     "robots.arm_b.com_distances[2]", "exceeds"),
    ("masses-wrong-length", [("robots.arm_a.link_masses", [2.2])],
     "robots.arm_a.link_masses", "expected 2"),
    ("negative-gravity", [("robots.arm_a.gravity", -9.81)], "robots.arm_a.gravity", ">= 0"),
    ("mixed-link-counts", [("robots.arm_c", ARM_3), ("agents[2].robot", "arm_c")],
     "agents[2].robot", "same number of joints"),
    ("q0-wrong-length", [("agents[2].q0", [0.1])], "agents[2].q0", "expected 2"),
    ("q0-not-numbers", [("agents[3].q0", ["a", "b"])], "agents[3].q0", "list of numbers"),
    ("q0-missing", [("agents[1].q0", DELETE)], "agents[1].q0", "missing"),
    ("dq0-wrong-length", [("agents[4].dq0", [0.0])], "agents[4].dq0", "expected 2"),
    ("edge-out-of-range", [("graph.edges[1].from", 5)], "graph.edges[1]", "out of range 1..4"),
    ("self-loop", [("graph.edges[2]", {"from": 3, "to": 3})], "graph.edges[2]", "self-loop"),
    ("negative-weight", [("graph.edges[2].weight", -0.5)], "graph.edges[2]", "weight"),
    ("duplicate-edge", [("graph.edges[3]", {"from": 1, "to": 3})], "graph.edges[3]",
     "duplicates graph.edges[1]"),
    ("edge-missing-to", [("graph.edges[1]", {"from": 1})], "graph.edges[1]", "'to'"),
    ("adjacency-wrong-shape", [("graph", {"adjacency": [[0, 0], [0, 0]]})],
     "graph.adjacency", "4 rows"),
    ("adjacency-short-row", [("graph", {"adjacency": ZERO_4[:3] + [[0, 0, 0]]})],
     "graph.adjacency[4]", "expected 4"),
    ("adjacency-negative", [("graph", {"adjacency": [[0, -1, 0, 0]] + ZERO_4[1:]})],
     "graph.adjacency: entry (row 1, column 2)", "must be finite and >= 0"),
    ("laplacian-row-sum", [("graph", {"laplacian": ZERO_4[:2] + [[-1, 0, 2, 0], [0, 0, -1, 1]]})],
     "graph.laplacian: row 3 sums to 1", "expected 0"),
    ("edges-and-adjacency", [("graph.adjacency", ZERO_4)], "graph",
     "exactly one of edges, adjacency or laplacian (found edges, adjacency)"),
    ("expression-import", [("desired.x[2]", "__import__('os')")], "desired.x[2]",
     "'__import__'"),
    ("expression-attribute", [("desired.x[1]", "t.real")], "desired.x[1]", "not allowed"),
    ("expression-count", [("desired.x", ["sin(t)"])], "desired.x", "2 coordinates"),
    ("expression-not-finite", [("desired.x[1]", "log(t)")], "desired.x", "non-finite"),
    ("overlapping-work", [("schedule.work", [[0.0, 0.6], [0.5, 1.8]])], "schedule.work[2]",
     "before schedule.work[1] ends"),
    ("work-ends-before-start", [("schedule.work[1]", [0.6, 0.0])], "schedule.work[1]",
     "ends before it starts"),
    ("work-outside-period", [("schedule.work[2][2]", 2.5)], "schedule.work[2]",
     "outside [0, period]"),
    ("negative-period", [("schedule.period", -2.2)], "schedule.period", "> 0"),
    ("unknown-schedule-kind", [("schedule.kind", "weekly")], "schedule.kind", "weekly"),
    ("random-bounds", [("schedule", {"kind": "random", "work_min": 0.5, "work_max": 0.4,
                                     "rest_min": 0.1, "rest_max": 0.2, "seed": 1})],
     "schedule.work_max", ">= schedule.work_min"),
    ("continuous-with-periodic", [("control.law", "continuous")], "schedule.kind",
     "control.law = 'continuous'"),
    ("intermittent-without-schedule", [("schedule", DELETE)], "schedule", "missing"),
    ("unknown-law", [("control.law", "sometimes")], "control.law", "intermittent"),
    ("lambda-zero", [("control.lambda", 0)], "control.lambda", "> 0"),
    ("c-negative", [("control.c", -1)], "control.c", ">= 0"),
    ("pinned-and-pin-count", [("control.pinned", [1, 2])], "control", "exactly one of pinned"),
    ("neither-pinned-nor-pin-count", [("control.pin_count", DELETE)], "control",
     "exactly one of pinned"),
    ("pin-count-below-zero-in-degree", [("control.pin_count", 1)],
     "control.pin_count = 1: agents 1, 2 have zero in-degree", "Remark 4.1"),
    ("pin-count-too-large", [("control.pin_count", 5)], "control.pin_count", "1..4"),
    ("pinned-out-of-range", [("control.pin_count", DELETE), ("control.pinned", [1, 2, 5])],
     "control.pinned", "agent 5 is out of range 1..4"),
    ("pinned-twice", [("control.pin_count", DELETE), ("control.pinned", [1, 2, 1])],
     "control.pinned", "listed twice"),
    ("k-list-wrong-length", [("control.k", [335, 335, 335])], "control.k", "expected 4"),
    ("k-zero-for-pinned", [("control.k", [335, 0, 335, 335])], "control.k[2]",
     "agent is pinned"),
    ("k-negative-for-unpinned", [("control.k", [335, 335, 0, -1])], "control.k[4]", ">= 0"),
    ("k-scalar-zero", [("control.k", 0)], "control.k = 0:", "> 0"),
    ("k-missing", [("control.k", DELETE)], "control.k", "missing"),
    ("unknown-inverse", [("control.inverse", "pinv")], "control.inverse", "exact"),
    ("damping-zero", [("control.damping", 0)], "control.damping", "> 0"),
    ("unknown-solver-method", [("solver", {"method": "euler"})], "solver.method", "tsit5"),
    ("rtol-zero", [("solver", {"rtol": 0})], "solver.rtol", "> 0"),
    ("atol-negative", [("solver", {"atol": -1e-9})], "solver.atol", "> 0"),
    ("max-steps-zero", [("solver", {"max_steps": 0})], "solver.max_steps", "positive integer"),
    ("max-steps-float", [("solver", {"max_steps": 1e6})], "solver.max_steps",
     "positive integer"),
    ("singular-threshold-negative", [("solver", {"singular_threshold": -1})],
     "solver.singular_threshold", ">= 0"),
    ("t1-not-after-t0", [("simulation.t1", 0.0)], "simulation.t1", "after t0"),
    ("t1-infinite", [("simulation.t1", math.inf)], "simulation.t1", "finite"),
    ("save-dt-zero", [("output.save_dt", 0)], "output.save_dt", "> 0"),
    ("save-dt-beyond-horizon", [("output.save_dt", 20.0)], "output.save_dt", "horizon"),
    ("settle-time-outside", [("output.settle_time", 11.0)], "output.settle_time", "[0, 10]"),
    ("csv-not-boolean", [("output.csv", "yes")], "output.csv", "true or false"),
    ("save-unknown", [("output.save", "states")], "output.save", "trajectory, metrics"),
    ("csv-without-trajectory", [("output.save", "metrics"), ("output.csv", True)],
     "output.csv", "needs the trajectory"),
    ("singular-start-stretched", [("agents[3].q0", [0.3, 0.0])], "agents[3].q0", "singular"),
    ("singular-start-folded", [("agents[1].q0", [0.3, math.pi])], "agents[1].q0", "singular"),
    ("boolean-for-number", [("control.c", True)], "control.c", "finite number"),
    ("boolean-in-list", [("agents[1].q0", [True, 1.0])], "agents[1].q0", "list of numbers"),
    ("boolean-pin-count", [("control.pin_count", True)], "control.pin_count", "integer"),
    ("string-for-number", [("control.lambda", "37")], "control.lambda", "finite number"),
    ("table-expected", [("control", 3)], "control", "expected a table"),
    # The networked law's channels (docs/communication.md).
    ("link-negative-threshold", [NETWORKED, ("control.leader", {"send": "event",
                                                                 "threshold": -0.1})],
     "control.leader.threshold", ">= 0"),
    ("link-negative-period", [NETWORKED, ("control.leader", {"send": "periodic",
                                                              "period": -1.0})],
     "control.leader.period", "> 0"),
    ("link-delay-past-horizon", [NETWORKED, ("control.leader", {
        "send": "periodic", "period": 20.0, "delay": 15.0})], "control.leader.delay",
     "horizon"),
    ("link-delay-past-spacing", [NETWORKED, ("control.leader", {
        "send": "periodic", "period": 0.01, "delay": 0.02})], "control.leader.delay",
     "in flight"),
    ("link-loss-above-one", [NETWORKED, ("control.leader", {"send": "periodic",
                                                             "period": 0.1, "loss": 1.5})],
     "control.leader.loss", "<= 1"),
    ("link-unknown-rule", [NETWORKED, ("control.leader", {"send": "sometimes"})],
     "control.leader.send", "event"),
    ("link-unknown-key", [NETWORKED, ("control.leader", {"send": "periodic", "period": 0.1,
                                                          "jitter": 1})],
     "control.leader.jitter", "unknown"),
    ("link-missing-period", [NETWORKED, ("control.leader", {"send": "periodic"})],
     "control.leader.period", "missing"),
    ("link-model-needs-exosystem", [NETWORKED, ("control.leader", {
        "send": "event", "threshold": 0.01, "predictor": "model"})],
     "control.leader.predictor", "exosystem"),
    ("link-drop-unknown-channel", [NETWORKED, ("control.neighbours", {
        "send": "periodic", "period": 0.1, "drop": [[1, 2, 3]]})],
     "control.neighbours.drop[1]", "no channel"),
    ("link-drop-message-zero", [NETWORKED, ("control.leader", {
        "send": "periodic", "period": 0.1, "drop": [[1, 0]]})],
     "control.leader.drop[1]", "never lost"),
    ("link-neighbour-predictor", [NETWORKED, ("control.neighbours", {
        "send": "periodic", "period": 0.1, "predictor": "first-order"})],
     "control.neighbours.predictor", "hold"),
    ("link-stream-with-loss", [NETWORKED, ("control.leader", {"send": "continuous",
                                                               "loss": 0.1})],
     "control.leader", "streams"),
    ("link-dynamic-needs-beta", [NETWORKED, ("control.leader", {
        "send": "dynamic", "threshold": 0.01, "theta": 1.0})], "control.leader.beta",
     "missing"),
    ("link-self-not-for-neighbours", [NETWORKED, ("control.neighbours", {
        "send": "self", "threshold": 0.01})], "control.neighbours.send", "expected one of"),
    ("link-burst-probability", [NETWORKED, ("control.leader", {
        "send": "periodic", "period": 0.1, "burst": {"enter": 1.5, "leave": 0.5}})],
     "control.leader.burst.enter", "<= 1"),
    ("link-burst-needs-leave", [NETWORKED, ("control.leader", {
        "send": "periodic", "period": 0.1, "burst": {"enter": 0.1}})],
     "control.leader.burst.leave", "missing"),
    ("model-unknown-robot", [NETWORKED, ("control.model", {"arm_z": {"link_lengths": [1, 1]}})],
     "control.model.arm_z", "no such robot"),
    ("model-bad-length", [NETWORKED, ("control.model", {"arm_a": {"link_lengths": [-1.5, 1.2]}})],
     "control.model.arm_a.link_lengths", "> 0"),
    ("networked-rest-mode", [NETWORKED, ("control.rest", "sometimes")], "control.rest",
     "off"),
    ("exosystem-unstable", [("desired", {"kind": "exosystem", "S": [[0.1, 0.0], [0.0, 0.0]],
                                         "C": [[1.0, 0.0], [0.0, 1.0]], "w0": [1.0, 1.0]})],
     "desired.S", "marginally stable"),
    ("exosystem-jordan-block", [("desired", {"kind": "exosystem", "S": [[0.0, 1.0], [0.0, 0.0]],
                                             "C": [[1.0, 0.0], [0.0, 1.0]],
                                             "w0": [1.0, 1.0]})],
     "desired.S", "Jordan block"),
    ("exosystem-wrong-C", [("desired", {"kind": "exosystem", "S": [[0.0]], "C": [[1.0]],
                                        "w0": [1.0]})], "desired.C", "2 rows"),
    ("event-log-size", [("solver", {"event_log": 0})], "solver.event_log", "integer"),
]


@pytest.mark.parametrize("edits, start, text", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_scenario_names_its_field(edits, start, text):
    with pytest.raises(ScenarioError) as info:
        load_scenario(variant(*edits))
    message = str(info.value)
    assert isinstance(info.value, ValueError)
    assert message.startswith(start), message
    assert text in message, message


def test_bad_scenario_kinds_are_distinct_and_many():
    ids = [b[0] for b in BAD]
    assert len(set(ids)) == len(ids) >= 20


def test_invalid_toml_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text(doc_toml_blocks()[0].replace("t1 = 10.0", "t1 = = 10.0"))
    with pytest.raises(ScenarioError, match="not valid TOML") as info:
        load_scenario(path)
    assert str(path) in str(info.value)


def test_missing_file(tmp_path):
    path = tmp_path / "nowhere.toml"
    with pytest.raises(ScenarioError, match="does not exist") as info:
        load_scenario(str(path))
    assert str(path) in str(info.value)


def test_unknown_builtin_lists_the_builtins():
    with pytest.raises(ScenarioError, match="paper-fig9") as info:
        load_scenario("paper-fig9")
    assert "paper-fig4" in str(info.value)


def test_file_errors_name_the_file_and_field(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(doc_toml_blocks()[0].replace("lambda = 37", "lambda = -37"))
    with pytest.raises(ScenarioError, match=r"^control\.lambda = -37"):
        load_scenario(path)
