"""Figures: each function writes a readable PNG of the expected size, for finished and
early-stopped runs, and rejects mismatched labels."""

import numpy as np
import pytest
from matplotlib.image import imread

from armsync import plots
from armsync.result import Result, Status

T, N, M, N_DOF = 200, 3, 2, 2
# A blank 150-dpi PNG of these sizes compresses to a few kB; curves, text and shading add
# well over this, so a smaller file means nothing much was drawn.
MIN_PNG_BYTES = 15_000


def make_result(*, t1=2.0, stop=None, zero_start=False) -> Result:
    """Synthetic run: agents spiral onto a circle x_d(t); work time is the first half of
    each 0.5 s period. ``stop=(code, t_stop)`` truncates it as an early stop would."""
    t = np.linspace(0.0, t1, T)
    xd = np.stack([np.cos(t), np.sin(t)], axis=-1)
    offsets = np.array([[0.3, 0.0], [0.0, -0.2], [-0.25, 0.15]])
    decay = np.exp(-3.0 * t)[:, None, None]
    x = xd[:, None, :] + decay * offsets[None]
    if zero_start:
        x[0] = xd[0]  # exact zero error: must survive the log axis
    work = (t % 0.5) < 0.25
    status = Status("ok", "completed", t=t1)
    if stop is not None:
        code, t_stop = stop
        keep = t <= t_stop
        t, xd, x, work = t[keep], xd[keep], x[keep], work[keep]
        status = Status(code, "Jacobian of agent 2 singular (|det J| = 1e-13)", t=float(t[-1]),
                        agent=2)
    n = t.size
    zeros = lambda *shape: np.zeros((n, *shape))  # noqa: E731
    return Result(
        t=t, q=zeros(N, N_DOF), dq=zeros(N, N_DOF), effort=zeros(N), x=x, xd=xd,
        u=zeros(N, N_DOF), coupling=zeros(N, N_DOF), manipulability=zeros(N), work=work,
        status=status, t_span=(0.0, t1), work_fraction=0.5, solver={}, stats={},
        timings={}, metadata={},
    )


def assert_png(path, *, min_width=400):
    assert path.exists(), path
    assert path.stat().st_size > MIN_PNG_BYTES, (path, path.stat().st_size)
    img = imread(path)
    assert img.ndim == 3 and img.shape[2] in (3, 4)
    assert img.shape[1] >= min_width and img.shape[0] >= 300
    # Not a blank canvas: a real figure has many distinct colours (packed RGB, fast to count).
    rgb = (img[..., :3] * 255).astype(np.uint32)
    assert np.unique(rgb[..., 0] << 16 | rgb[..., 1] << 8 | rgb[..., 2]).size > 50
    assert not list(path.parent.glob(".*.armsync-tmp")), "temporary file left behind"
    assert path.stat().st_mode & 0o044 == 0o044, "figure not readable by group/others"


@pytest.mark.parametrize("stop", [None, ("singular", 1.2)])
def test_paths(tmp_path, stop):
    out = plots.plot_paths(make_result(stop=stop), tmp_path / "paths.png", title="paths")
    assert out == tmp_path / "paths.png"
    assert_png(out)


@pytest.mark.parametrize("log", [False, True])
@pytest.mark.parametrize("stop", [None, ("singular", 1.2)])
def test_errors(tmp_path, log, stop):
    res = make_result(stop=stop, zero_start=True)
    out = plots.plot_errors(res, tmp_path / "err.png", log=log)
    assert_png(out)


def test_error_panels_are_wide(tmp_path):
    out = plots.plot_error_panels(make_result(), tmp_path / "panels.png", title="two panels")
    img = imread(out)
    assert img.shape[1] > 1.8 * img.shape[0]  # two panels side by side
    assert_png(out)


def test_comparison(tmp_path):
    runs = [make_result(), make_result(stop=("diverged", 0.8))]
    out = plots.plot_comparison(runs, tmp_path / "cmp.png", labels=["exact", "damped"])
    assert_png(out)
    with pytest.raises(ValueError, match="labels"):
        plots.plot_comparison(runs, tmp_path / "bad.png", labels=["only one"])
    assert not (tmp_path / "bad.png").exists()


def test_reproduction(tmp_path):
    runs = {"paper-fig4": make_result(), "stopped": make_result(stop=("singular", 1.2))}
    out = plots.plot_reproduction(runs, tmp_path / "figs")
    expected = [tmp_path / "figs" / f"{name}-{kind}.png"
                for name in runs for kind in ("paths", "errors")]
    assert out == expected
    for path in out:
        assert_png(path)


def test_wrong_number_of_labels(tmp_path):
    with pytest.raises(ValueError, match="3 agents"):
        plots.plot_errors(make_result(), tmp_path / "e.png", labels=["a", "b"])


def test_overwrite_is_atomic(tmp_path):
    path = tmp_path / "e.png"
    path.write_bytes(b"old")
    plots.plot_errors(make_result(), path)
    assert_png(path)


def test_plots_module_does_not_import_jax():
    # Checked on the source: the package __init__ imports jax on its own (armsync.config.import_defaults).
    import ast
    import inspect

    tree = ast.parse(inspect.getsource(plots))
    names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert not {name for name in names if name.split(".")[0] in ("jax", "jaxlib")}


@pytest.mark.parametrize("draw", [
    lambda r: plots.plot_paths(r), lambda r: plots.plot_errors(r, log=True),
    lambda r: plots.plot_error_panels(r, bound=0.05),
    lambda r: plots.plot_comparison([r, make_result()], labels=["a", "b"], bound=0.05,
                                    settle_time=1.0),
])
def test_without_a_path_the_figure_is_returned(draw):
    from matplotlib.figure import Figure

    fig = draw(make_result(stop=("singular", 1.2)))
    assert isinstance(fig, Figure)
    title = fig.get_suptitle()
    assert "\n" not in title
    labels = [t.get_text() for legend in fig.legends for t in legend.get_texts()]
    assert labels and not [t for t in labels if "robot" in t]
    for ax in fig.axes:
        assert ax.get_legend() is None  # the legend is the figure's, beside the axes


def test_stopped_title_is_one_line_and_axis_ends_at_the_stop():
    res = make_result(stop=("singular", 1.2))
    fig = plots.plot_errors(res, title="run")
    assert fig.get_suptitle() == f"run — stopped: singular, agent 2, t = {res.t[-1]:.4g} s"
    assert fig.axes[0].get_xlim() == (0.0, res.t[-1])
    assert [line.get_label() for line in fig.axes[0].get_lines()][:3] == \
        ["agent 1", "agent 2", "agent 3"]


def test_svg_and_pdf_and_a_bad_suffix(tmp_path):
    res = make_result()
    assert plots.plot_errors(res, tmp_path / "e.svg").read_bytes()[:5] == b"<?xml"
    assert plots.plot_errors(res, tmp_path / "e.pdf").read_bytes()[:4] == b"%PDF"
    with pytest.raises(ValueError, match=r"\.jpg"):
        plots.plot_errors(res, tmp_path / "e.jpg")
    assert not (tmp_path / "e.jpg").exists()
