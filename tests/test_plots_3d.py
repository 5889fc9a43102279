"""3-D figures (armsync.plots_arms) and ``armsync run --figures``, on synthetic runs: joint
angles q(t) chosen by hand and x = h(q) from the arms' own forward kinematics, so the
figures see consistent data without a simulation (a UR5 network compiles for a minute)."""

import dataclasses
import io
from contextlib import redirect_stderr, redirect_stdout

import equinox as eqx
import jax
import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.image import imread

from armsync.cli import write_run_figures, main
from armsync.plots_arms import plot_arm_snapshots, plot_paths_3d
from armsync.plots_run import applicable, draw
from armsync.result import Result, Status
from armsync.robots import stack_arms
from armsync.scenario import load_scenario
from ur5_pair import UR5_PAIR

T, T1 = 41, 2.0
UR5_Q0 = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0])


# One compilation for all arms of a model (the arm is an argument); eager vmap is slower.
_positions = eqx.filter_jit(lambda arm, q: jax.vmap(arm.position)(q))


def make_result(arms, q0) -> Result:
    """Agents move their joints along small sinusoids from q0; x is each arm's tool point
    (UrdfArm, m = 3) or planar position (PlanarArm, m = 2)."""
    t = np.linspace(0.0, T1, T)
    n_dof = len(q0)
    q = np.stack([q0 + 0.15 * np.sin(t[:, None] * (1 + np.arange(n_dof)) + i)
                  for i in range(len(arms))], axis=1)
    x = np.stack([np.asarray(_positions(a, q[:, i])) for i, a in enumerate(arms)], axis=1)
    zeros = np.zeros(q.shape)
    return Result(t=t, q=q, dq=zeros, effort=np.zeros(q.shape[:2]), x=x,
                  xd=x.mean(axis=1) + 0.02, u=zeros, coupling=zeros,
                  manipulability=np.ones(q.shape[:2]), work=(t % 0.5) < 0.3,
                  status=Status("ok", "completed", t=T1), t_span=(0.0, T1), work_fraction=0.6,
                  solver={}, stats={}, timings={}, metadata={"scenario": "synthetic"})


def stopped(res: Result, t_stop: float) -> Result:
    """``res`` cut at t_stop, as a run that stopped there."""
    keep = res.t <= t_stop
    cut = {f: getattr(res, f)[keep] for f in ("t", "q", "dq", "effort", "x", "xd", "u",
                                              "coupling", "manipulability", "work")}
    status = Status("singular", "agent 2: singular J", t=float(cut["t"][-1]), agent=2)
    return dataclasses.replace(res, **cut, status=status)


@pytest.fixture(scope="module")
def ur5(tmp_path_factory):
    """(scenario, arms, result) of two UR5 arms."""
    path = tmp_path_factory.mktemp("ur5") / "pair.toml"
    path.write_text(UR5_PAIR)
    scenario = load_scenario(path)
    arms = list(scenario.arms)
    return scenario, arms, make_result(arms, UR5_Q0)


@pytest.fixture(scope="module")
def planar():
    """(scenario, arms, result) of the paper's six planar arms."""
    scenario = load_scenario("paper-fig4")
    arms = list(scenario.arms)
    return scenario, arms, make_result(arms, np.array([0.3, 1.2]))


def lines_by_label(ax):
    return {line.get_label(): line for line in ax.get_lines()}


def assert_png(path):
    assert path.exists() and path.stat().st_size > 20_000, path
    img = imread(path)
    assert img.ndim == 3 and img.shape[1] > 800 and img.shape[0] > 300  # the schedule: 390
    assert not list(path.parent.glob(".*.armsync-tmp"))


# --- plot_paths_3d ----------------------------------------------------------------------
def test_paths_3d_draws_the_run(ur5):
    *_, res = ur5
    fig = plot_paths_3d(res)
    assert isinstance(fig, Figure)
    ax3d, *panels = fig.axes
    assert ax3d.name == "3d" and len(panels) == 3 and all(p.name != "3d" for p in panels)
    lines = lines_by_label(ax3d)
    for i in range(res.n_agents):
        np.testing.assert_array_equal(np.array(lines[f"agent {i + 1}"].get_data_3d()).T,
                                      res.x[:, i])
    np.testing.assert_array_equal(np.array(lines[r"desired $x_d$"].get_data_3d()).T, res.xd)
    # equal aspect: the box is proportional to the axis ranges
    spans = np.ptp([ax3d.get_xlim(), ax3d.get_ylim(), ax3d.get_zlim()], axis=1)
    box = np.asarray(ax3d.get_box_aspect())
    np.testing.assert_allclose(box / box.max(), spans / spans.max(), rtol=1e-6)
    for k, panel in enumerate(panels):
        data = [line.get_ydata() for line in panel.get_lines()]
        assert len(data) == res.n_agents + 1 and all(len(d) == T for d in data)
        np.testing.assert_array_equal(data[0], res.x[:, 0, k])
        np.testing.assert_array_equal(data[-1], res.xd[:, k])
        assert panel.get_xlim() == (0.0, res.t[-1])
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[:3] == [r"desired $x_d$", "agent 1", "agent 2"] and "work time" in labels


def test_paths_3d_of_a_stopped_run_ends_where_it_stopped(ur5):
    res = stopped(ur5[-1], 1.2)
    fig = plot_paths_3d(res, labels=["left", "right"])
    assert fig.axes[1].get_xlim()[1] == pytest.approx(res.t[-1]) and res.t[-1] < T1
    title = fig.get_suptitle()
    assert "\n" not in title and title.endswith(f"stopped: singular, agent 2, t = {res.t[-1]:.4g} s")
    assert {"left", "right"} <= set(lines_by_label(fig.axes[0]))


def test_paths_3d_of_a_pose_task_uses_the_position(ur5):
    res = ur5[-1]
    res = dataclasses.replace(res, x=np.concatenate([res.x, 0 * res.x], -1),
                              xd=np.concatenate([res.xd, 0 * res.xd], -1))
    line = lines_by_label(plot_paths_3d(res).axes[0])["agent 2"]
    np.testing.assert_array_equal(np.array(line.get_data_3d()).T, res.x[:, 1, :3])


def test_paths_3d_rejects_a_planar_task(planar, tmp_path):
    res = planar[-1]
    with pytest.raises(ValueError, match="3-D task space.*m = 2"):
        plot_paths_3d(res, tmp_path / "p.png")
    assert not (tmp_path / "p.png").exists()


# --- plot_arm_snapshots -----------------------------------------------------------------
def test_snapshots_default_instants(ur5):
    _, arms, res = ur5
    fig = plot_arm_snapshots(res, arms)
    assert len(fig.axes) == 4 and all(ax.name == "3d" for ax in fig.axes)
    n_points = res.q.shape[-1] + 2  # base, every joint, tool point
    for ax, j in zip(fig.axes, [0, 13, 27, 40]):
        assert ax.get_title().startswith(f"t = {res.t[j]:.6g} s")
        drawn = [np.array(line.get_data_3d()).T for line in ax.get_lines()]
        for i, arm in enumerate(arms):  # a stick from the arm's base to x_i = h(q_i)
            assert any(d.shape == (n_points, 3) and np.allclose(d[0], arm.base_translation)
                       and np.allclose(d[-1], res.x[j, i]) for d in drawn)
            assert any(np.allclose(d, res.x[j, i]) for d in drawn if d.shape == (1, 3))
        assert any(np.allclose(d, res.xd[j]) for d in drawn if d.shape == (1, 3))
    # ... and exactly the arm's joint_positions
    drawn = [np.array(line.get_data_3d()).T for line in fig.axes[1].get_lines()]
    points = np.asarray(arms[1].joint_positions(res.q[13, 1]))
    assert any(d.shape == points.shape and np.allclose(d, points) for d in drawn)


def test_snapshots_snap_to_saved_times_and_accept_stacked_arms(ur5):
    _, arms, res = ur5
    fig = plot_arm_snapshots(res, stack_arms(arms), times=[0.013, 1.0, T1])
    titles = [ax.get_title() for ax in fig.axes]
    assert [t.split(" s")[0] for t in titles] == ["t = 0", "t = 1", "t = 2"]
    assert "(work time)" in titles[0]
    with pytest.raises(ValueError, match="outside the saved instants"):
        plot_arm_snapshots(res, arms, times=[2.5])
    with pytest.raises(ValueError, match="2 arm models"):
        plot_arm_snapshots(res, arms[:1])


def test_snapshots_of_planar_arms(planar):
    _, arms, res = planar
    fig = plot_arm_snapshots(res, arms, times=[0.5])
    (ax,) = fig.axes
    assert ax.name != "3d"
    drawn = [np.column_stack(line.get_data()) for line in ax.get_lines()]
    j = int(np.argmin(abs(res.t - 0.5)))
    for i in range(res.n_agents):  # the tool point of the stick figure is the task-space point
        assert any(np.allclose(d, res.x[j, i][None]) for d in drawn if d.shape == (1, 2))
        assert any(d.shape == (3, 2) and np.allclose(d[-1], res.x[j, i]) for d in drawn)


# --- armsync run --figures (and saving: PNG files from the path argument) ----------------
@pytest.mark.parametrize("kind", ["ur5", "planar"])
def test_run_figures_writes_paths_and_arms(tmp_path, kind, ur5, planar):
    scenario, _, res = ur5 if kind == "ur5" else planar
    out = io.StringIO()
    with redirect_stdout(out):
        written = write_run_figures(res, scenario, tmp_path / "out")
    figures = tmp_path / "out" / "figures"
    # every figure of `armsync plot` that applies (no edges in the metadata: no graph; no
    # log: no traffic), then the stick figures
    expected = [figures / f"{name}.png" for name in applicable(res)]
    assert {"errors", "paths", "schedule"} <= set(applicable(res)) and "graph" not in applicable(res)
    assert written == expected + [tmp_path / "out" / "arms.png"]
    assert out.getvalue().strip() == f"wrote figures {', '.join(str(p) for p in written)}"
    for path in written:
        assert_png(path)
    height, width = imread(figures / "paths.png").shape[:2]
    assert width > 1.8 * height  # coordinates over time beside the path (3-D or planar)
    # a 3-D task goes to plot_paths_3d; the planar arms get coordinates and small multiples
    names = {ax.name for ax in draw(res, "paths").axes}
    assert ("3d" in names) == (kind == "ur5")


def test_run_figures_needs_the_trajectory(tmp_path):
    err = io.StringIO()
    with redirect_stdout(io.StringIO()), redirect_stderr(err):
        code = main(["run", "paper-fig4", "--out", str(tmp_path / "o"), "--save", "metrics",
                     "--figures", "--quiet"])
    assert code == 2 and "--figures needs the trajectory" in err.getvalue()
    assert not (tmp_path / "o").exists()
