"""The HTML report of one run: its scenario, its metrics, every figure and an animation.

:func:`run_context` gathers what ``templates/run.html.j2`` shows; the figures are those of
:data:`armsync.plots_run.FIGURES` that apply to the run (one that does not is listed with
the reason), then the arms at four instants (:func:`armsync.plots_arms.plot_arm_snapshots`).
"""

from __future__ import annotations

import inspect
import re
import tempfile
from pathlib import Path

from armsync.errors import ArmsyncError
from armsync.report.html_common import figure_entry, figure_uri, file_uri, number
from armsync.result import Result

ANIMATION_FRAMES = 40  # inline GIF: few frames at a low resolution keep the file small
ANIMATION_DPI = 80
ANIMATION_FPS = 8


def run_context(result: Result, metrics: dict, *, scenario_text: str | None = None,
                arms=None, animation: bool = True, animation_frames: int = ANIMATION_FRAMES,
                animation_dpi: float = ANIMATION_DPI) -> dict:
    """The template context of a run report: ``title``, ``status``, ``metrics`` (rows of
    label and value), ``agents`` (a table), ``passages``, ``joint_limits``, ``scenario_toml``,
    ``figures``, ``skipped`` (figures left out, with why), ``animation`` (a GIF data URI or
    None) and ``animation_note``.

    ``arms``: the agents' robot models for the stick figures (default: rebuilt from the
    scenario saved in the result; without one the arm figures are skipped, saying why)."""
    meta = result.metadata or {}
    if scenario_text is None:
        scenario_text = meta.get("scenario_toml")
    arms, arms_reason = _arms(result, arms)
    figures, skipped = run_figures(result, arms, arms_reason)
    gif, note = None, "left out (animation = False)"
    if animation:
        gif, note = _animation(result, arms, arms_reason, animation_frames, animation_dpi)
    return dict(
        kind="run",
        title=meta.get("label") or meta.get("scenario") or "armsync run",
        description=meta.get("description") or "",
        status=_status(result),
        metrics=metric_rows(metrics, result),
        agents=agent_table(metrics, meta.get("pinned")),
        passages=passage_rows(metrics.get("singular_passages", [])),
        passage_total=(metrics.get("overall") or {}).get("passages", 0),
        joint_limits=joint_limit_rows(metrics.get("joint_limits", [])),
        scenario_toml=scenario_text,
        figures=figures,
        skipped=skipped,
        animation=gif,
        animation_note=note,
        versions=meta.get("versions") or {},
    )


def _status(result: Result) -> dict:
    s = result.status
    return dict(ok=s.ok, code=s.code, message=s.message, t=number(s.t, 5),
                agent=s.agent)


def _arms(result: Result, arms):
    """(arms, None) or (None, why there are none)."""
    if arms is not None:
        return arms, None
    if not result.has_trajectory:
        return None, "needs the trajectory; this run saved metrics only"
    from armsync.result_io import scenario_from_result

    try:
        return scenario_from_result(result).arms, None
    except ArmsyncError as exc:
        return None, f"needs the robot models: {exc}"


def run_figures(result: Result, arms=None, arms_reason: str | None = None):
    """(figures, skipped): every figure of :data:`armsync.plots_run.FIGURES` that applies to
    the run, and the arm snapshots, as :func:`figure_entry` dicts; ``skipped`` lists
    ``{"name", "why"}`` for each that does not apply (its ValueError or ArmsyncError)."""
    from armsync.plots_arms import plot_arm_snapshots
    from armsync.plots_run import FIGURES, why_not

    figures, skipped = [], []
    for name, function in FIGURES.items():
        why = why_not(result, name)
        if why is None:
            try:
                figures.append(figure_entry(name, figure_uri(function(result, None)),
                                            summary_line(function)))
                continue
            except (ValueError, ArmsyncError) as exc:
                why = str(exc)
        skipped.append(dict(name=name, why=why))
    if arms is None:
        skipped.append(dict(name="arms", why=arms_reason or "no robot models"))
    else:
        try:
            figures.append(figure_entry("arms", figure_uri(plot_arm_snapshots(result, arms)),
                                        "the arms at four saved instants"))
        except (ValueError, ArmsyncError) as exc:
            skipped.append(dict(name="arms", why=str(exc)))
    return figures, skipped


def summary_line(function) -> str:
    """The first sentence of a figure function's docstring, as plain text (its caption):
    reST roles and literals unwrapped, a leading "The ``name`` figure:" dropped."""
    text = " ".join((inspect.getdoc(function) or "").split())
    text = re.split(r"(?<!\be\.g)(?<!\bi\.e)\.(?:\s|$)", text)[0]
    text = re.sub(r":[a-z]+:`~?([^`]*)`", r"\1", text)
    text = re.sub(r"``([^`]*)``", r"\1", text)
    return re.sub(r"^The \S+ figure[:,]\s*", "", text)


def _animation(result: Result, arms, arms_reason, frames: int, dpi: float):
    """(GIF data URI, note) or (None, why not)."""
    from armsync.animate import animate_run, frame_indices

    if arms is None:
        return None, f"not made: {arms_reason}"
    with tempfile.TemporaryDirectory(prefix="armsync-report-") as folder:
        path = animate_run(result, Path(folder) / "arms.gif", arms=arms, fps=ANIMATION_FPS,
                           max_frames=frames, dpi=dpi)
        uri = file_uri(path)
    shown = len(frame_indices(result.t.size, frames))
    return uri, (f"{shown} frames of {result.t.size} saved instants at {ANIMATION_FPS} frames "
                 "per second (armsync.animate.animate_run makes larger ones)")


def metric_rows(metrics: dict, result: Result | None = None) -> list[dict]:
    """``{"label", "value"}`` rows of a run's metrics.json (``compute_metrics`` plus what
    ``write_run`` adds): status, errors after T0, final error, the estimation errors (a run
    with a per-agent reference), effort, transmission, traffic, passages, joint limits,
    solver and timings."""
    from armsync.joint_limits import format_joint_limits
    from armsync.report.run_outputs import format_traffic

    o = metrics.get("overall") or {}
    rows = []

    def add(label, value):
        rows.append(dict(label=label, value=value))

    stop = metrics.get("status", "?")
    add("status", f"{stop}: {metrics.get('status_message', '')}")
    if stop != "ok":
        agent = metrics.get("status_agent")
        add("stopped at", f"t = {number(metrics.get('status_t'), 5)} s"
            + ("" if agent is None else f", agent {agent}"))
    horizon = metrics.get("horizon")
    if horizon:
        add("horizon", f"[{number(horizon[0])}, {number(horizon[1])}] s")
    t0 = metrics.get("settle_time")
    add("settling time T0", f"{number(t0)} s")
    worst = o.get("worst_agent_after_t0")
    add("max error after T0", _metres(o.get("max_error_after_t0"))
        + ("" if worst is None else f" (agent {worst})"))
    add("max error after T0, work time", _metres(o.get("max_error_after_t0_work")))
    add("max error after T0, rest time", _metres(o.get("max_error_after_t0_rest")))
    add("RMS error after T0", _metres(o.get("rms_error_after_t0")))
    add("final error", _metres(o.get("final_error")))
    if "max_estimation_error_after_t0" in o:  # a law whose agents track their own x_d
        worst = o.get("worst_estimation_agent_after_t0")
        add("max estimation error after T0", _metres(o["max_estimation_error_after_t0"])
            + ("" if worst is None else f" (agent {worst})"))
        add("final estimation error", _metres(o.get("final_estimation_error")))
    add("control effort (Σ ∫ |u_i|² dt)", number(o.get("control_effort")))
    low = o.get("min_manipulability_agent")
    add("min |det J|", number(o.get("min_manipulability"))
        + ("" if low is None else f" (agent {low})"))
    share = metrics.get("transmission_fraction")
    add("transmission (work time share)",
        "n/a" if share is None else f"{100 * share:.3g} %")
    comm = metrics.get("communication")
    add("traffic", format_traffic(None if comm is None else comm.get("summary"))
        .removeprefix("traffic: "))
    add("singular passages (not stops)", str(o.get("passages", 0)))
    add("joint limits", format_joint_limits(metrics.get("joint_limits", [])).splitlines()[0])
    solver = metrics.get("solver") or (result.solver if result is not None else {})
    stats = metrics.get("stats") or (result.stats if result is not None else {})
    if solver:
        add("solver", ", ".join(f"{k} {v}" for k, v in solver.items() if v is not None))
    if stats:
        add("steps", f"{stats.get('num_steps', 'n/a')} accepted, "
            f"{stats.get('num_rejected_steps', 'n/a')} rejected")
    timings = metrics.get("timings") or (result.timings if result is not None else {})
    if timings:
        add("compile, run", f"{number(timings.get('compile_s'), 3)} s, "
            f"{number(timings.get('run_s'), 3)} s")
    return rows


def _metres(value) -> str:
    return "n/a" if value is None else f"{number(value)} m"


AGENT_COLUMNS = (("max_error_after_t0", "max error after T0 [m]"),
                 ("max_error_after_t0_work", "in work time [m]"),
                 ("max_error_after_t0_rest", "in rest time [m]"),
                 ("rms_error_after_t0", "RMS after T0 [m]"),
                 ("final_error", "final [m]"),
                 ("control_effort", "effort"),
                 ("min_manipulability", "min |det J|"),
                 ("passages", "passages"))
# Shown only for a run with a per-agent reference (the observer law's C w_i).
ESTIMATION_COLUMNS = (("max_estimation_error_after_t0", "estimation error after T0 [m]"),
                      ("final_estimation_error", "final estimation error [m]"))


def agent_table(metrics: dict, pinned=None) -> dict:
    """``{"header", "rows"}``: one row per agent of metrics.json (pinned agents marked;
    the estimation errors too when the run has them)."""
    pinned = set(pinned or metrics.get("pinned") or [])
    agents = metrics.get("agents", [])
    columns = AGENT_COLUMNS
    if agents and "max_estimation_error_after_t0" in agents[0]:
        columns = AGENT_COLUMNS[:5] + ESTIMATION_COLUMNS + AGENT_COLUMNS[5:]
    header = ["agent"] + [label for _, label in columns]
    rows = []
    for a in agents:
        name = f"{a['agent']}" + (" (pinned)" if a["agent"] in pinned else "")
        rows.append([name] + [number(a.get(key)) for key, _ in columns])
    return dict(header=header, rows=rows)


def passage_rows(passages: list[dict]) -> list[list[str]]:
    """One row per passage through det J_i = 0: t, agent, work or rest, J^-1 in use,
    branch before -> after."""
    return [[number(p["t"], 6), str(p["agent"]), "work" if p["work"] else "rest",
             "yes" if p["inverse_in_use"] else "no",
             f"{'+' if p['branch_before'] > 0 else '−'} → "
             f"{'+' if p['branch_after'] > 0 else '−'}"] for p in passages]


def joint_limit_rows(crossings: list[dict]) -> list[list[str]]:
    """One row per (agent, joint) that left its limits: agent, joint, name, t, which limit,
    the bound and the farthest value reached."""
    return [[str(c["agent"]), str(c["joint"]), c.get("name") or "", number(c["t"]),
             c["limit"], number(c["bound"]), number(c["extreme"])] for c in crossings]
