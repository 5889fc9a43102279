"""The figures of one run by name, for ``armsync plot``, ``Result.plot`` and the reports.

:data:`FIGURES` maps each name of ``armsync plot --what`` to a function
``f(result, path=None, *, title=None, labels=None, **options)`` that returns a matplotlib
Figure when ``path`` is None (else writes the file and returns its path):

=================  =====================================================================
``errors``         ||x_i - x_d|| per agent, linear and log (``bound=``, ``settle_time=``)
``manipulability`` |det J_i| per agent, the singular watch and the passages (``threshold=``)
``torques``        pinning and coupling torque norms per agent (``pinned=``)
``joints``         joint angles per agent
``paths``          x_i(t) against x_d(t) and the path in the plane (or in 3-D)
``estimation``     ||C w_i - x_d|| per agent, linear and log, for a run with a per-agent
                   reference (the observer law) (``settle_time=``)
``graph``          the digraph, pinned agents and the leader (``edges=``, ``pinned=``)
``schedule``       the work/rest timeline and the law's events
``traffic``        messages per channel: raster and cumulative counts
=================  =====================================================================

:func:`draw` and :func:`write_figures` take a :class:`~armsync.result.Result` or the path
of a run folder (or its ``result.nc``).
"""

from __future__ import annotations

import inspect
from pathlib import Path

from armsync import plots, plots_network, plots_paths, plots_signals
from armsync.plots import as_result
from armsync.result import Result

FIGURES = {
    "errors": plots.plot_error_panels,
    "manipulability": plots_signals.plot_manipulability,
    "torques": plots_signals.plot_torques,
    "joints": plots_signals.plot_joints,
    "paths": plots_paths.plot_task_paths,
    "estimation": plots_signals.plot_estimation,
    "graph": plots_network.plot_graph,
    "schedule": plots_network.plot_schedule,
    "traffic": plots_network.plot_traffic,
}


def why_not(result: Result, what: str, **options) -> str | None:
    """Why figure ``what`` does not apply to ``result`` (None: it does)."""
    needs_trajectory = ("torques", "joints", "paths", "estimation")
    if what in needs_trajectory and not result.has_trajectory:
        return "needs the trajectory; this run saved metrics only (save = \"metrics\")"
    if what == "graph" and options.get("edges") is None \
            and (result.metadata or {}).get("edges") is None:
        return "needs the edges: the run's metadata has none (pass edges=[[from, to], ...])"
    if what == "schedule" and not plots_network.schedule_applies(result):
        return "the law is not switched by work/rest and has no events: nothing to time"
    if what == "estimation" and result.reference is None:
        return ("needs a per-agent reference (result.reference): in this run every agent "
                "tracks the true x_d; laws that give each agent its own estimate of x_d "
                "(law = \"observer\") save it")
    if what == "traffic" and result.communication is None:
        return "needs a communication log; this run has none"
    return None


def applicable(result_or_path, **options) -> list[str]:
    """The names of :data:`FIGURES` that apply to a run, in order."""
    result = as_result(result_or_path)
    return [name for name in FIGURES if why_not(result, name, **options) is None]


def _check(what: str) -> None:
    if what not in FIGURES:
        raise ValueError(f"what = {what!r}: expected one of {', '.join(FIGURES)}")


def _accepted(function, options: dict) -> dict:
    """The options that ``function`` takes by name."""
    names = inspect.signature(function).parameters
    return {k: v for k, v in options.items() if k in names}


def draw(result_or_path, what: str, path=None, **options):
    """The figure ``what`` (a key of :data:`FIGURES`) of a run: a Figure, or the path
    written when ``path`` is given. An option the figure does not take is an error."""
    _check(what)
    result = as_result(result_or_path)
    function = FIGURES[what]
    unknown = sorted(set(options) - set(_accepted(function, options)))
    if unknown:
        raise ValueError(f"{what} figure: unknown option(s) {', '.join(unknown)}; it takes "
                         f"{', '.join(_options_of(function))}")
    return function(result, path, **options)


def _options_of(function) -> list[str]:
    return [p.name for p in inspect.signature(function).parameters.values()
            if p.kind is inspect.Parameter.KEYWORD_ONLY]


def write_figures(result_or_path, out_dir, *, what=None, formats=("png", "pdf"),
                  stem: str = "", **options) -> list[Path]:
    """Write figures of a run into ``out_dir`` as ``<stem><name>.<format>`` for each format
    (``png``, ``pdf``, ``svg``) and return the paths written, figure by figure.

    ``what`` None: every figure of :data:`FIGURES` that applies to the run (those that do
    not, e.g. ``traffic`` without a log, are skipped); a name or a list of names: those,
    where an unknown or inapplicable one is a ValueError naming it and the choices.
    ``options`` go to each figure that takes them (``bound``, ``settle_time``,
    ``threshold``, ``edges``, ``pinned``, ``title``, ``labels``...); one that no chosen
    figure takes is a ValueError."""
    result = as_result(result_or_path)
    formats = [formats] if isinstance(formats, str) else list(formats)
    bad = [f for f in formats if f not in plots.FORMATS]
    if bad or not formats:
        raise ValueError(f"formats = {formats!r}: expected some of {', '.join(plots.FORMATS)}")
    if what is None:
        names = applicable(result, **options)
    else:
        names = [what] if isinstance(what, str) else list(what)
        for name in names:
            _check(name)
            reason = why_not(result, name, **options)
            if reason is not None:
                raise ValueError(f"what = {name!r} does not apply to this run: {reason}; "
                                 f"it has {', '.join(applicable(result, **options))}")
    taken = set().union(*(_accepted(FIGURES[n], options) for n in names)) if names else set()
    unknown = sorted(set(options) - taken)
    if unknown:
        raise ValueError(f"option(s) {', '.join(unknown)} taken by none of the figures "
                         f"{', '.join(names)}")
    out = Path(out_dir)
    written = []
    for name in names:
        fig = FIGURES[name](result, None, **_accepted(FIGURES[name], options))
        for fmt in formats:
            written.append(plots.save_figure(fig, out / f"{stem}{name}.{fmt}"))
    return written
