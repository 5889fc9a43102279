"""The robot interface proved from outside: a model defined and registered in this file (a
Cartesian point mass, M = m I, J = I, x = q) runs from a TOML scenario end to end, through
the loader, the engine and the CLI, with nothing changed under src/, and matches the
analytic solution of its closed loop."""

import json
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from armsync.errors import RobotError, ScenarioError
from armsync.robots import ROBOT_KINDS, AbstractArm, register_robot, stack_arms, unstack_arm
from armsync.scenario import load_scenario, run_scenario
from armsync.validate import no_unknown, real, required

# The engine runs Tsit5 at rtol 1e-10, atol 1e-12 (below); the closed loop is linear with
# decay rates up to ~40 s^-1 over 2 s, so the global error stays within ~1e3 x the local
# tolerance: 1e-8 m leaves a decade over what was seen (about 1e-9 m).
ANALYTIC_ATOL = 1e-8


class PointMass(AbstractArm):
    """A point of mass ``mass`` [kg] moved by a force in each of ``dim`` axes: q is its
    position, so h(q) = q, J = I, M = m I and C = 0."""

    mass: jnp.ndarray
    dim: int = eqx.field(static=True, default=2)

    kind: ClassVar[str] = "point-mass-test"

    @property
    def n_dof(self) -> int:
        return self.dim

    @property
    def task_dim(self) -> int:
        return self.dim

    def kinematics_rows(self, q, unit=None):
        one, zero = jnp.ones_like(q[0]), jnp.zeros_like(q[0])
        jac = [[one if a == b else zero for b in range(self.dim)] for a in range(self.dim)]
        return list(q), jac

    def dynamics_rows(self, q, dq, unit=None):
        x, jac = self.kinematics_rows(q)
        m, zero = self.mass * jnp.ones_like(q[0]), jnp.zeros_like(q[0])
        mass = [[m if a == b else zero for b in range(self.dim)] for a in range(self.dim)]
        return x, jac, mass, [zero] * self.dim

    @classmethod
    def from_table(cls, table, field):
        no_unknown(table, field, {"kind", "mass", "dim"}, error=RobotError)
        required(table, ("mass",), field, error=RobotError)
        mass = real(table["mass"], f"{field}.mass", error=RobotError, gt=0)
        return cls(mass=jnp.asarray(mass), dim=int(table.get("dim", 2)))

    def describe(self) -> str:
        return f"a point mass in {self.dim}-D"


register_robot(PointMass)

# Three point masses on a small digraph (agent 1 pinned), shared with test_plugin_law.py.
NETWORK = """
[robots.light]
kind = "point-mass-test"
mass = 1.5
[robots.heavy]
kind = "point-mass-test"
mass = 4.0
[[agents]]
robot = "light"
q0 = [0.4, -0.3]
dq0 = [0.2, 0.0]
[[agents]]
robot = "heavy"
q0 = [-0.5, 0.6]
[[agents]]
robot = "light"
q0 = [0.1, 0.9]
dq0 = [0.0, -0.5]
[graph]
edges = [{from = 1, to = 2}, {from = 2, to = 3}, {from = 3, to = 2, weight = 0.5}]
"""
SOLVER = """
[solver]
method = "tsit5"
rtol = 1e-10
atol = 1e-12
[output]
save_dt = 0.05
"""
SCENARIO = 'name = "point masses"' + NETWORK + """
[desired]
x = ["0.3", "-0.1"]
[control]
law = "continuous"
lambda = 2.0
c = 3.0
pinned = [1]
k = 5.0
[simulation]
t0 = 0.0
t1 = 2.0
""" + SOLVER

MASSES = np.array([1.5, 4.0, 1.5])
Q0 = np.array([[0.4, -0.3], [-0.5, 0.6], [0.1, 0.9]])
DQ0 = np.array([[0.2, 0.0], [0.0, 0.0], [0.0, -0.5]])
XD = np.array([0.3, -0.1])
LAM, C, K = 2.0, 3.0, 5.0


def analytic_positions(ts):
    """q(t) of the closed loop, per coordinate: m_i e_i'' = -c sum_j l_ij s_j - k_i s_i
    - lam b_i e_i with s = e' + lam e (eqs. (6), (8), (28) with J = I, M = m I, C = 0), a
    linear system z' = A z in z = (e, e'), solved by the matrix exponential."""
    laplacian = np.array([[0.0, 0.0, 0.0], [-1.0, 1.5, -0.5], [0.0, -1.0, 1.0]])
    pinned = np.diag([1.0, 0.0, 0.0])
    gain = C * laplacian + K * pinned
    inv_m = np.diag(1.0 / MASSES)
    a = np.block([[np.zeros((3, 3)), np.eye(3)],
                  [-inv_m @ (LAM * gain + LAM * pinned), -inv_m @ gain]])
    z0 = np.concatenate([Q0 - XD, DQ0])  # (6, 2): one column per coordinate
    return np.stack([(scipy.linalg.expm(a * t) @ z0)[:3] + XD for t in ts])


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("plugin") / "point-masses.toml"
    path.write_text(SCENARIO)
    return path


def test_registered_model_runs_from_toml_and_matches_the_analytic_solution(scenario_file):
    scenario = load_scenario(scenario_file)
    assert all(isinstance(arm, PointMass) for arm in scenario.arms)
    result = run_scenario(scenario)
    assert result.status.code == "ok", result.status.message
    expected = analytic_positions(np.asarray(result.t))
    np.testing.assert_allclose(np.asarray(result.q), expected, rtol=0, atol=ANALYTIC_ATOL)
    # The trajectory is not trivial: the unpinned agents are pulled over tens of cm.
    assert np.max(np.abs(expected[-1] - Q0)) > 0.2


def test_registered_model_stacks_and_unstacks():
    arms = [PointMass(mass=jnp.asarray(m)) for m in MASSES]
    stacked = stack_arms(arms)
    assert stacked.batch_shape == (3,) and arms[0].batch_shape == ()
    assert float(unstack_arm(stacked, 1).mass) == 4.0
    np.testing.assert_array_equal(arms[1].mass_matrix(jnp.zeros(2)), 4.0 * np.eye(2))
    with pytest.raises(RobotError, match=r"agents\[2\] has a point mass in 3-D"):
        stack_arms([arms[0], PointMass(mass=jnp.asarray(1.0), dim=3)])


def test_its_table_is_validated_with_the_field_path(scenario_file):
    bad = SCENARIO.replace("mass = 4.0", "mass = -4.0")
    with pytest.raises(ScenarioError, match=r"robots\.heavy\.mass = -4\.0: expected a number > 0"):
        load_scenario(tomllib.loads(bad))
    with pytest.raises(ScenarioError, match=r"robots\.light\.kind = 'point-mass': expected one "
                                            r"of .*'planar'.*'point-mass-test'"):
        load_scenario(tomllib.loads(SCENARIO.replace('"point-mass-test"', '"point-mass"', 1)))


def test_the_cli_runs_it_when_the_module_registering_it_is_imported(scenario_file, tmp_path):
    """A plug-in reaches the command line by being imported first (here with python -c)."""
    out = tmp_path / "run"
    code = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        import test_plugin_robot  # registers PointMass
        from armsync.cli import main
        sys.exit(main(["run", {str(scenario_file)!r}, "--out", {str(out)!r}]))
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "ok"


def test_the_registry_names_the_model():
    assert ROBOT_KINDS["point-mass-test"] is PointMass
