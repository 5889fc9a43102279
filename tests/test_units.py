"""Units per component (issue 27 item 4): prismatic joints' q, dq, u in m, m/s, N; a pose
task's angles in rad and its errors apart; the singular watch on the dimensionless scaled
Jacobian J_s = S_x^-1 J S_q (solver.singular_length)."""

import json

import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
import xarray as xr
from rp_arm import rp_urdf

from armsync.metrics import compute_metrics
from armsync.scenario import scenario_from_dict
from armsync.scenario.run import run_scenario

# A turn about z, then a slide along x (0.5 m out): J = [[-(0.5 + d) s, c], [(0.5 + d) c, s]],
# det J = -(0.5 + d) [m]. With L: det J_s = det J * L / L^2 = det J / L.
RP_URDF = rp_urdf(0.3)
LENGTH = 0.5  # m, solver.singular_length of the RP run
# |det J_s| is computed from the same J in float64 by XLA and by NumPy's LAPACK.
DET_RTOL = 1e-12


def rp_table(path, **solver):
    return {"name": "rp", "robots": {"rp": {"kind": "urdf", "path": str(path),
                                            "task": "planar"}},
            "agents": [{"robot": "rp", "q0": [0.1, 0.0]}, {"robot": "rp", "q0": [0.2, 0.05]}],
            "graph": {"edges": [{"from": 1, "to": 2}]},
            "desired": {"x": ["0.6*cos(t)", "0.6*sin(t)"]},
            "control": {"law": "continuous", "lambda": 5, "c": 5, "k": 20, "pinned": [1]},
            "simulation": {"t1": 0.05}, "output": {"save_dt": 0.01, "settle_time": 0.02},
            "solver": solver}


def run_rp(folder, **solver):
    (folder / "rp.urdf").write_text(RP_URDF)
    scenario = scenario_from_dict(rp_table(folder / "rp.urdf", **solver))
    result = run_scenario(scenario)
    result.save_netcdf(folder / "result.nc")
    result.save_csv(folder / "wide.csv", wide=True)
    return scenario, result, folder


@pytest.fixture(scope="module")
def rp_run(tmp_path_factory):
    return run_rp(tmp_path_factory.mktemp("rp"))


@pytest.fixture(scope="module")
def rp_scaled(tmp_path_factory):
    return run_rp(tmp_path_factory.mktemp("rp-scaled"), singular_length=LENGTH)


def test_prismatic_joints_are_labelled_m_m_per_s_and_n(rp_run):
    _, result, folder = rp_run
    assert result.joint_units == [["rad", "m"], ["rad", "m"]]
    with xr.open_dataset(folder / "result.nc", engine="h5netcdf") as ds:
        assert ds["joint_units"].values.tolist() == [["rad", "m"], ["rad", "m"]]
        for name, units in (("q", "rad: rad; m: m"), ("dq", "rad: rad/s; m: m/s"),
                            ("u", "rad: N m; m: N"), ("coupling", "rad: N m; m: N")):
            assert ds[name].attrs["units"] == "mixed"
            assert ds[name].attrs["component_units"] == "joint_units"
            assert ds[name].attrs["unit_by_joint_unit"] == units
        assert ds["x"].attrs["units"] == "m" and ds["task_units"].values.tolist() == ["m", "m"]
        assert "error_position" not in ds  # a position task: error alone, in m
        assert ds["error"].attrs["units"] == "m"
    header = pd.read_csv(folder / "wide.csv", nrows=0).columns.tolist()
    for column in ("t [s]", "q_1_1 [rad]", "q_1_2 [m]", "dq_2_2 [m/s]", "u_1_2 [N]",
                   "u_1_1 [N m]", "coupling_2_2 [N]", "x_1_2 [m]", "error_2 [m]"):
        assert column in header


def test_the_watch_reads_the_scaled_jacobian(rp_scaled, rp_run):
    scenario, result, folder = rp_scaled
    assert scenario.solver.singular_length == LENGTH
    arm = scenario.arms[0]
    for k in (0, 3, -1):
        for i in range(2):
            det = np.linalg.det(np.asarray(arm.jacobian(jnp.asarray(result.q[k, i]))))
            # Unscaled it would be |det J| = 0.5 + d, about 0.5 m.
            np.testing.assert_allclose(result.manipulability[k, i], abs(det) / LENGTH,
                                       rtol=DET_RTOL)
    with xr.open_dataset(folder / "result.nc", engine="h5netcdf") as ds:
        assert ds["manipulability"].attrs["units"] == "1"
        assert ds["manipulability"].attrs["singular_length"] == LENGTH
    # L = 1 m: |det J| itself, and the same trajectory (the watch never stopped either).
    np.testing.assert_array_equal(rp_run[1].q, result.q)
    np.testing.assert_array_equal(rp_run[1].manipulability * (1 / LENGTH),
                                  result.manipulability)


def test_the_start_check_reads_the_scaled_measure(tmp_path):
    """Agent 1 starts with the slide at 0: |det J| = 0.5 m, so |det J_s| = 0.5 / L."""
    from armsync.errors import ScenarioError

    (tmp_path / "rp.urdf").write_text(RP_URDF)
    path = tmp_path / "rp.urdf"
    scenario_from_dict(rp_table(path, singular_threshold=0.4))                 # 0.5 > 0.4
    with pytest.raises(ScenarioError, match=r"agents\[1\]\.q0 = \[0.1, 0.0\]: the Jacobian "
                                            r"is singular there \(\|det J_s\| \(L = 2 m\) = "
                                            r"0.25, threshold 0.4\)"):
        scenario_from_dict(rp_table(path, singular_length=2.0, singular_threshold=0.4))
    # 0.5 / 0.6 = 0.833 > 0.7, where the unscaled 0.5 would be refused.
    scenario_from_dict(rp_table(path, singular_length=0.6, singular_threshold=0.7))
    with pytest.raises(ScenarioError, match=r"\(\|det J\| = 0.5, threshold 0.7\)"):
        scenario_from_dict(rp_table(path, singular_threshold=0.7))


def test_a_bad_singular_length_is_refused(tmp_path):
    from armsync.errors import ScenarioError

    (tmp_path / "rp.urdf").write_text(RP_URDF)
    with pytest.raises(ScenarioError, match="solver.singular_length = 0: expected a number > 0"):
        scenario_from_dict(rp_table(tmp_path / "rp.urdf", singular_length=0))


POSE = {"name": "pose3",
        "robots": {"arm": {"link_lengths": [1.0, 0.8, 0.5], "link_masses": [1.0, 1.0, 0.5],
                           "com_distances": [0.5, 0.4, 0.25], "task": "pose"}},
        "agents": [{"robot": "arm", "q0": [0.2, 0.9, 0.6]}, {"robot": "arm",
                                                               "q0": [0.1, 1.0, 0.4]}],
        "graph": {"edges": [{"from": 1, "to": 2}]},
        "desired": {"x": ["1.2 + 0.1*sin(t)", "0.9", "1.6"]},
        "control": {"law": "continuous", "lambda": 5, "c": 5, "k": 20, "pinned": [1]},
        "simulation": {"t1": 0.05}, "output": {"save_dt": 0.01, "settle_time": 0.02}}


def test_a_pose_task_reports_position_and_orientation_errors_apart(tmp_path):
    result = run_scenario(scenario_from_dict(POSE))
    assert result.task_units == ["m", "m", "rad"]
    diff = result.x - result.xd[:, None, :]
    np.testing.assert_array_equal(result.error_position, np.linalg.norm(diff[..., :2], axis=-1))
    np.testing.assert_array_equal(result.error_orientation, np.abs(diff[..., 2]))
    result.save_netcdf(tmp_path / "result.nc")
    with xr.open_dataset(tmp_path / "result.nc", engine="h5netcdf") as ds:
        assert ds["error_position"].attrs["units"] == "m"
        assert ds["error_orientation"].attrs["units"] == "rad"
        assert ds["x"].attrs["units"] == ds["xd"].attrs["units"] == "mixed"
        assert ds["x"].attrs["component_units"] == "task_units"
        assert ds["task_units"].values.tolist() == ["m", "m", "rad"]
        assert ds["error"].attrs["units"] == "mixed"
        assert ds["q"].attrs["units"] == "rad"  # revolute joints only
    metrics = json.loads(json.dumps(compute_metrics(result, settle_time=0.02)))
    after = result.t >= 0.02
    agent = metrics["agents"][1]
    assert agent["max_orientation_error_after_t0"] == float(
        result.error_orientation[after, 1].max())
    assert agent["final_position_error"] == float(result.error_position[-1, 1])
    assert metrics["overall"]["max_position_error_after_t0"] == float(
        result.error_position[after].max())
    long = result.to_dataframe()
    assert long.attrs["units"]["x_3"] == "rad" and long.attrs["units"]["error"] == "mixed"
    assert long.attrs["units"]["error_orientation"] == "rad"
