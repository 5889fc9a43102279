"""Animations of runs (armsync.animate): GIF and MP4 files read back frame by frame, on one
short simulated run of the paper's planar arms (it stops singular after the first rest
interval, with passages) and on a synthetic run of two UR5 arms drawn in 3-D."""

import copy
import dataclasses
import shutil
import subprocess

import equinox as eqx
import jax
import numpy as np
import pytest
from matplotlib import animation
from PIL import Image

from armsync.animate import animate_run, frame_indices
from armsync.errors import ArmsyncError, SimulationError
from armsync.report.run_outputs import write_run
from armsync.result import Result, Status
from armsync.scenario import load_scenario, run_scenario
from ur5_pair import UR5_PAIR

FRAMES = 12  # frames of the animations written here (each costs ~0.1 s to draw)
DPI = 40
# A frame that shows something: more than this share of its pixels differs from white.
INK_SHARE = 0.02



@pytest.fixture(scope="module")
def stopped_run(tmp_path_factory):
    """(scenario, result, run folder) of paper-fig4 to t = 1.3 s: it stops singular at
    1.1669 s after six passages in the rest interval (0.6, 1.15) s."""
    base = load_scenario("paper-fig4")
    raw = copy.deepcopy(base.raw)
    raw["simulation"]["t1"] = 1.3
    raw["output"]["settle_time"] = 0.5
    scenario = load_scenario(raw)
    result = run_scenario(scenario)
    folder = tmp_path_factory.mktemp("run")
    write_run(result, folder, settle_time=scenario.settle_time)
    return scenario, result, folder


@pytest.fixture(scope="module")
def ur5_run(tmp_path_factory):
    """(arms, result) of two UR5 arms moving along sinusoids (no simulation: x = h(q))."""
    path = tmp_path_factory.mktemp("ur5") / "pair.toml"
    path.write_text(UR5_PAIR)
    arms = list(load_scenario(path).arms)
    t = np.linspace(0.0, 1.0, 21)
    q0 = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0])
    q = np.stack([q0 + 0.2 * np.sin(t[:, None] * (1 + np.arange(6)) + i) for i in range(2)],
                 axis=1)
    positions = eqx.filter_jit(lambda arm, qs: jax.vmap(arm.position)(qs))
    x = np.stack([np.asarray(positions(a, q[:, i])) for i, a in enumerate(arms)], axis=1)
    zeros = np.zeros(q.shape)
    result = Result(t=t, q=q, dq=zeros, effort=np.zeros(q.shape[:2]), x=x,
                    xd=x.mean(axis=1) + 0.02, u=zeros, coupling=zeros,
                    manipulability=np.ones(q.shape[:2]), work=np.ones(t.size, bool),
                    status=Status("ok", "completed", t=1.0), t_span=(0.0, 1.0),
                    work_fraction=1.0, solver={}, stats={}, timings={},
                    metadata={"scenario": "synthetic UR5 pair"})
    return arms, result


def gif_frames(path) -> list[Image.Image]:
    with Image.open(path) as gif:
        frames = []
        for k in range(gif.n_frames):
            gif.seek(k)
            frames.append(gif.convert("RGB"))
    return frames


def ink(image: Image.Image) -> float:
    """Share of the pixels that are not white."""
    pixels = np.asarray(image.convert("RGB"))
    return float((pixels.min(axis=-1) < 250).mean())


def test_frame_indices_sample_the_saved_instants_evenly():
    for n_saved in (1, 2, 5, 61, 235, 1001):
        for cap in (2, 3, 12, 60, 200):
            index = frame_indices(n_saved, cap)
            assert index.size == min(n_saved, cap), (n_saved, cap)
            assert index[0] == 0 and index[-1] == n_saved - 1
            assert np.all(np.diff(index) > 0)
            if n_saved > cap:  # evenly: the gaps differ by at most one instant
                gaps = np.diff(index)
                assert gaps.max() - gaps.min() <= 1


def test_gif_holds_the_promised_frames_of_a_stopped_run(stopped_run, tmp_path):
    scenario, result, _ = stopped_run
    assert result.status.code == "singular" and result.passages  # what the frames mark
    out = animate_run(result, tmp_path / "arms.gif", arms=scenario.arms, max_frames=FRAMES,
                      dpi=DPI)
    assert out == tmp_path / "arms.gif"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arms.gif"]  # no temporary left
    frames = gif_frames(out)
    assert len(frames) == len(frame_indices(result.t.size, FRAMES)) == FRAMES
    first, last = frames[0], frames[-1]
    assert first.size == (round(7.6 * DPI), round(6.8 * DPI))
    for frame in (first, last):
        assert len(frame.getcolors(maxcolors=1 << 16) or range(2)) > 1
        assert ink(frame) > INK_SHARE
    # The arms move and the stop is marked in red only on the last frame.
    assert np.abs(np.asarray(first, float) - np.asarray(last, float)).mean() > 1.0

    def red(image):
        p = np.asarray(image).astype(int)
        return int(((p[..., 0] > 200) & (p[..., 1] < 60) & (p[..., 2] < 60)).sum())

    assert red(last) > red(frames[-2]) + 20


def test_fewer_saved_instants_than_max_frames_gives_one_frame_each(stopped_run, tmp_path):
    scenario, result, _ = stopped_run
    keep = slice(0, 7)
    short = dataclasses.replace(result, **{f: getattr(result, f)[keep] for f in (
        "t", "q", "dq", "effort", "x", "xd", "u", "coupling", "manipulability", "work")},
        status=Status("ok", "completed", t=float(result.t[6])), passages=[])
    out = animate_run(short, tmp_path / "short.gif", arms=scenario.arms, max_frames=50,
                      dpi=DPI)
    assert len(gif_frames(out)) == 7


@pytest.mark.skipif(not animation.writers.is_available("ffmpeg") or not shutil.which("ffprobe"),
                    reason="ffmpeg/ffprobe not installed: apt-get install ffmpeg")
def test_mp4_holds_the_promised_frames(stopped_run, tmp_path):
    scenario, result, _ = stopped_run
    out = animate_run(result, tmp_path / "arms.mp4", arms=scenario.arms, max_frames=FRAMES,
                      dpi=DPI)
    probe = subprocess.run(
        ["ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0", "-show_entries",
         "stream=nb_read_frames,codec_name", "-of", "default=noprint_wrappers=1", str(out)],
        capture_output=True, text=True, check=True).stdout
    fields = dict(line.split("=", 1) for line in probe.split())
    assert int(fields["nb_read_frames"]) == FRAMES
    assert fields["codec_name"] == "h264"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arms.mp4"]


def test_a_run_folder_gets_its_arms_from_the_saved_scenario(stopped_run, tmp_path):
    _, result, folder = stopped_run
    out = animate_run(folder, tmp_path / "from-folder.gif", max_frames=4, dpi=DPI)
    assert len(gif_frames(out)) == 4


def test_urdf_arms_are_drawn_in_3d(ur5_run, tmp_path):
    arms, result = ur5_run
    out = animate_run(result, tmp_path / "ur5.gif", arms=arms, max_frames=5, dpi=DPI)
    frames = gif_frames(out)
    assert len(frames) == 5 and ink(frames[2]) > INK_SHARE
    assert np.abs(np.asarray(frames[0], float) - np.asarray(frames[-1], float)).mean() > 0.2


def test_bad_requests_are_clear_errors(stopped_run, tmp_path, monkeypatch):
    scenario, result, _ = stopped_run
    with pytest.raises(ArmsyncError, match=r"expected a \.gif or \.mp4 file, not '\.avi'"):
        animate_run(result, tmp_path / "a.avi", arms=scenario.arms)
    with pytest.raises(ArmsyncError, match="not 'no suffix'"):
        animate_run(result, tmp_path / "a", arms=scenario.arms)
    with pytest.raises(ArmsyncError, match="max_frames = 1: expected an integer >= 2"):
        animate_run(result, tmp_path / "a.gif", arms=scenario.arms, max_frames=1)
    with pytest.raises(ArmsyncError, match="fps = 0"):
        animate_run(result, tmp_path / "a.gif", arms=scenario.arms, fps=0)
    with pytest.raises(ArmsyncError, match="agent 1 has 6 joints, the run 2"):
        animate_run(result, tmp_path / "a.gif", arms=[load_scenario_ur5_arm(tmp_path)] * 6)
    monkeypatch.setattr(animation.writers, "is_available", lambda name: False)
    with pytest.raises(ArmsyncError, match="install ffmpeg .* or write a .gif"):
        animate_run(result, tmp_path / "a.mp4", arms=scenario.arms)
    assert not list(tmp_path.iterdir()) or all(p.suffix == ".toml" for p in tmp_path.iterdir())


def load_scenario_ur5_arm(folder):
    path = folder / "pair.toml"
    path.write_text(UR5_PAIR)
    return load_scenario(path).arms[0]


def test_a_metrics_only_run_cannot_be_animated(stopped_run, tmp_path):
    scenario, result, _ = stopped_run
    bare = dataclasses.replace(result, q=None, dq=None, x=None, xd=None, u=None, coupling=None,
                               tracking_error=result.error)
    with pytest.raises(SimulationError, match="needs the trajectory"):
        animate_run(bare, tmp_path / "a.gif", arms=scenario.arms)
