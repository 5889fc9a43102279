"""One self-contained HTML report of a run, a reproduction or a sweep.

:func:`write_report` looks at what a folder holds and writes one HTML file with every
figure inline (base64 PNG, the animation a base64 GIF): no external URL, no script, so the
file opens offline and can be mailed as it is. The pages are Jinja2 templates
(``armsync/report/templates/*.j2``, autoescaped):

- a **run** (a folder holding result.nc and metrics.json, a ``.nc`` file, or a
  :class:`~armsync.result.Result` in memory): status, metrics, per-agent table, passages,
  joint limits, an animation of the arms, every figure of
  :data:`armsync.plots_run.FIGURES` that applies, the scenario as TOML
  (:mod:`armsync.report.html_run`);
- a **reproduction** (``armsync reproduce paper --out DIR``: DIR/reproduce.json): the
  claims with their verdicts and figures, where each run stopped, the passages, every
  figure (:mod:`armsync.report.html_reproduce`);
- a **sweep** (``armsync batch ... --out DIR``: DIR/sweep.json and DIR/runs.parquet): what
  varied, status counts, histograms and quantiles of the main metrics, the worst runs
  (:mod:`armsync.report.html_sweep`).
"""

from __future__ import annotations

import json
from pathlib import Path

from armsync.errors import ArmsyncError
from armsync.io import write_text_atomic
from armsync.report.html_common import environment
from armsync.report.html_run import ANIMATION_DPI, ANIMATION_FRAMES, run_context
from armsync.result import Result

__all__ = ["KINDS", "render_report", "report_kind", "write_report"]

KINDS = ("run", "reproduce", "sweep")
TEMPLATES = {kind: f"{kind}.html.j2" for kind in KINDS}
REPORT_FILE = "report.html"


def report_kind(source) -> str:
    """What ``source`` is: "run" (a Result, a ``.nc`` file or a folder holding result.nc),
    "reproduce" (a folder holding reproduce.json) or "sweep" (a folder holding sweep.json).
    Raises ArmsyncError for anything else, saying what was found."""
    if isinstance(source, Result):
        return "run"
    path = Path(source)
    if path.is_file():
        if path.suffix == ".nc":
            return "run"
        raise ArmsyncError(f"source = {str(path)!r}: expected a run, reproduce or sweep "
                           "folder, or a result .nc file")
    if not path.is_dir():
        raise ArmsyncError(f"source = {str(path)!r} does not exist: expected a run folder "
                           "(result.nc), a reproduce folder (reproduce.json) or a sweep "
                           "folder (sweep.json)")
    if (path / "reproduce.json").is_file():
        return "reproduce"
    if (path / "sweep.json").is_file():
        return "sweep"
    if (path / "result.nc").is_file():
        return "run"
    found = sorted(p.name for p in path.iterdir())[:12]
    raise ArmsyncError(f"source = {str(path)!r} is not an armsync output folder: expected "
                       "result.nc (armsync run), reproduce.json (armsync reproduce) or "
                       f"sweep.json (armsync batch); it holds {found or 'nothing'}")


def render_report(source, *, scenario=None, metrics: dict | None = None, arms=None,
                  animation: bool = True, animation_frames: int = ANIMATION_FRAMES,
                  animation_dpi: float = ANIMATION_DPI) -> str:
    """The HTML text of the report of ``source`` (see :func:`write_report`)."""
    kind = report_kind(source)
    if kind == "run":
        result, metrics, scenario_text = _run_inputs(source, scenario, metrics)
        if arms is None and scenario is not None:
            arms = scenario.arms
        context = run_context(result, metrics, scenario_text=scenario_text, arms=arms,
                              animation=animation, animation_frames=animation_frames,
                              animation_dpi=animation_dpi)
    elif kind == "reproduce":
        from armsync.report.html_reproduce import reproduce_context

        context = reproduce_context(Path(source))
    else:
        from armsync.report.html_sweep import sweep_context

        context = sweep_context(Path(source))
    return environment().get_template(TEMPLATES[kind]).render(**context)


def write_report(source, out, *, scenario=None, metrics: dict | None = None, arms=None,
                 animation: bool = True, animation_frames: int = ANIMATION_FRAMES,
                 animation_dpi: float = ANIMATION_DPI) -> Path:
    """Write the self-contained HTML report of ``source`` to ``out``; returns its path.

    Args:
        source: a run folder (result.nc, metrics.json), a result ``.nc`` file, a reproduce
            folder (reproduce.json), a sweep folder (sweep.json, runs.parquet), or a
            :class:`~armsync.result.Result` in memory.
        out: the ``.html`` file to write (atomically), or a folder: ``out/report.html``.
        scenario: for a Result in memory, the scenario that produced it (its TOML text and
            arms when the result's metadata lack them).
        metrics: for a run, its metrics dict (default: the folder's metrics.json, else
            :func:`armsync.metrics.compute_metrics` with the run's settling time).
        arms: the agents' robot models for the stick figures and the animation (default:
            ``scenario.arms``, else rebuilt from the result's scenario text).
        animation: False leaves the animation of a run out.
        animation_frames, animation_dpi: size of the inline GIF (few frames, low dpi: the
            GIF is embedded in the file).

    Raises ArmsyncError for a source that is none of these or an ``out`` that is not .html.
    """
    out = Path(out)
    if out.is_dir():
        out = out / REPORT_FILE
    if out.suffix.lower() not in (".html", ".htm"):
        raise ArmsyncError(f"out = {str(out)!r}: expected an .html file or a folder")
    html = render_report(source, scenario=scenario, metrics=metrics, arms=arms,
                         animation=animation, animation_frames=animation_frames,
                         animation_dpi=animation_dpi)
    return write_text_atomic(out, html)


def _run_inputs(source, scenario, metrics):
    """(result, metrics, scenario TOML text or None) of a run source."""
    from armsync.metrics import compute_metrics

    if isinstance(source, Result):
        result = source
    else:
        from armsync.result_io import load_result

        result = load_result(source)
        if metrics is None:
            metrics = _saved_metrics(Path(source))
    meta = result.metadata or {}
    if metrics is None:
        metrics = compute_metrics(result, settle_time=meta.get("settle_time"))
        metrics.update(timings=result.timings, solver=result.solver, stats=result.stats)
    text = meta.get("scenario_toml")
    if text is None and scenario is not None:
        from armsync.scenario.edit import scenario_toml

        text = scenario_toml(scenario)
    return result, metrics, text


def _saved_metrics(path: Path) -> dict | None:
    """The metrics.json beside a run: DIR/metrics.json for a folder or DIR/result.nc,
    DIR/STEM-metrics.json for DIR/STEM.nc (the runs of a reproduce folder); None if
    there is none."""
    if path.is_dir():
        candidate = path / "metrics.json"
    elif path.stem == "result":
        candidate = path.with_name("metrics.json")
    else:
        candidate = path.with_name(f"{path.stem}-metrics.json")
    if not candidate.is_file():
        return None
    try:
        return json.loads(candidate.read_text())
    except json.JSONDecodeError as exc:
        raise ArmsyncError(f"{str(candidate)!r} is not valid JSON: {exc}") from None
