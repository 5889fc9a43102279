"""The commands that read: list, show, init (scenarios) and plot, animate, report (saved
runs, sweeps and reproductions)."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from armsync.cli.common import (EXIT_OK, add_command, add_set_argument, check_out,
                                load_with_overrides, positive_integer, positive_number)
from armsync.errors import ArmsyncError

FORMATS = ("png", "pdf", "svg")


def add_commands(sub) -> None:
    """The subparsers of this module's commands."""
    add_command(sub, "list", help="list the built-in scenarios", func=_cmd_list, exits=False,
                examples="armsync list").set_defaults(compiles=False)

    show = add_command(
        sub, "show", help="print the parsed scenario, graph and schedule facts, or the "
                          "scenario as TOML", func=_cmd_show, exits=False, examples="""
armsync show paper-fig4
armsync show paper-fig4 --json
armsync show net-event --toml > mine.toml          # any scenario, as a file to edit""")
    show.add_argument("scenario", help="TOML file or built-in name (see `armsync list`)")
    add_set_argument(show)
    kind = show.add_mutually_exclusive_group()
    kind.add_argument("--json", action="store_true", help="print JSON instead of text")
    kind.add_argument("--toml", action="store_true",
                      help="print the scenario as a TOML file that loads back to it")

    init = add_command(
        sub, "init", help="write a commented scenario file to start from", func=_cmd_init,
        exits=False, examples="""
armsync init my-network                   # my-network.toml: a small network that tracks
armsync init mine --from paper-fig4       # a built-in's own file, renamed
armsync run my-network.toml --out out/mine""")
    init.add_argument("name", help="the scenario's name (the file is NAME.toml)")
    init.add_argument("--from", dest="source", metavar="SCENARIO",
                      help="start from this built-in or TOML file instead of the template")
    init.add_argument("--out", help="the file to write (default NAME.toml here)")
    init.add_argument("--force", action="store_true", help="overwrite an existing file")

    plot = add_command(
        sub, "plot", help="draw the figures of a saved run", func=_cmd_plot, exits=False,
        examples="""
armsync plot out/fig4                                  # every figure, PNG and PDF
armsync plot out/fig4 --what errors,manipulability --format svg --bound 0.03
armsync plot out/net --what traffic,graph --out out/net/pub""")
    plot.add_argument("run", metavar="RUN", help="a folder written by `armsync run`")
    plot.add_argument("--what", type=_names, metavar="NAMES",
                      help="comma-separated figures (default: all that apply): errors, "
                           "manipulability, torques, joints, paths, estimation, graph, schedule, "
                           "traffic")
    plot.add_argument("--format", type=_formats, default=("png", "pdf"), metavar="FORMATS",
                      help="comma-separated: png, pdf, svg (default png,pdf)")
    plot.add_argument("--out", help="folder of the figures (default RUN/figures)")
    plot.add_argument("--bound", type=positive_number, metavar="M",
                      help="a claimed error bound [m] to draw on the errors figure")
    plot.add_argument("--settle-time", type=float,
                      help="T0 [s] marked on the errors figure (default the run's)")

    anim = add_command(
        sub, "animate", help="animate the arms of a saved run (stick figures with x_d)",
        func=_cmd_animate, exits=False, examples="""
armsync animate out/fig4 --out out/fig4/arms.gif
armsync animate out/panda --out out/panda/arms.mp4 --fps 30   # MP4 needs ffmpeg""")
    anim.add_argument("run", metavar="RUN", help="a folder written by `armsync run`")
    anim.add_argument("--out", required=True, help="arms.gif (pillow) or arms.mp4 (ffmpeg)")
    anim.add_argument("--fps", type=positive_integer, default=25, help="frames per second (default 25)")
    anim.add_argument("--max-frames", type=int, default=250,
                      help="at most this many frames, sampled evenly from the saved instants "
                           "(default 250)")

    rep = add_command(
        sub, "report", help="one self-contained HTML report of a run, a sweep or a "
                            "reproduction", func=_cmd_report, exits=False, examples="""
armsync report out/fig4 --out out/fig4/report.html
armsync report out/paper --out out/paper/report.html
armsync report out/mc --out out/mc/report.html""")
    rep.add_argument("source", metavar="RUN|SWEEP|REPRODUCE",
                     help="a folder written by `armsync run`, `armsync batch` or "
                          "`armsync reproduce`")
    rep.add_argument("--out", required=True, help="the HTML file to write")
    rep.add_argument("--no-animation", action="store_true",
                     help="leave the animation out of a run's report (faster, smaller)")


def _names(text: str) -> list[str]:
    return [name.strip() for name in text.split(",") if name.strip()]


def _check_figure_names(names: list[str] | None):
    """plot --what: names of figures (:data:`armsync.plots_run.FIGURES`), checked before
    the run is read, so that a typo costs nothing."""
    from armsync.plots_run import FIGURES

    bad = [name for name in names or () if name not in FIGURES]
    if bad or names == []:
        raise ArmsyncError(f"plot --what {','.join(names)!r}: unknown figure(s) "
                           f"{', '.join(bad) or '(none given)'}; expected comma-separated "
                           f"names among {', '.join(FIGURES)}")


def _formats(text: str) -> tuple[str, ...]:
    import argparse

    formats = tuple(_names(text))
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise argparse.ArgumentTypeError(f"{text!r}: expected some of {', '.join(FORMATS)}")
    return formats


def _cmd_plot(args) -> int:
    from armsync.plots_run import write_figures
    from armsync.result_io import load_result

    _check_figure_names(args.what)
    out = check_out(args.out or Path(args.run) / "figures")
    result = load_result(args.run)
    options = {}
    t_span = result.metadata.get("t_span") or (float(result.t[0]), float(result.t[-1]))
    if args.settle_time is not None and not t_span[0] <= args.settle_time <= t_span[1]:
        raise ArmsyncError(f"plot --settle-time {args.settle_time:g}: expected a time in the "
                           f"run's horizon [{t_span[0]:g}, {t_span[1]:g}] s")
    if args.bound is not None:
        options["bound"] = args.bound
    if args.settle_time is not None:
        options["settle_time"] = args.settle_time
    try:
        written = write_figures(result, out, what=args.what,
                                formats=args.format, **options)
    except ValueError as exc:  # a figure that does not apply to this run, named
        raise ArmsyncError(f"plot --what: {exc}") from None
    print(f"wrote {len(written)} figures: {', '.join(str(p) for p in written)}")
    return EXIT_OK


def _cmd_animate(args) -> int:
    from armsync.animate import animate_run

    if args.fps <= 0 or args.max_frames < 2:
        raise ArmsyncError(f"animate: --fps {args.fps} and --max-frames {args.max_frames}: "
                           "expected fps > 0 and at least 2 frames")
    check_out(args.out, kind="file")
    path = animate_run(args.run, args.out, fps=args.fps, max_frames=args.max_frames)
    print(f"wrote {path}")
    return EXIT_OK


def _cmd_report(args) -> int:
    from armsync.report.html import write_report

    check_out(args.out, kind="file")
    path = write_report(args.source, args.out, animation=not args.no_animation)
    print(f"wrote {path}")
    return EXIT_OK


def _cmd_init(args) -> int:
    from armsync.io import write_text_atomic
    from armsync.scenario.init import init_scenario

    text = init_scenario(args.name, source=args.source)
    out = Path(args.out or f"{args.name}.toml")
    if out.exists() and not args.force:
        raise ArmsyncError(f"init: {str(out)!r} exists; choose another --out or add --force")
    # a place that cannot be written (/proc, a read-only folder): one line, not a traceback
    check_out(out, kind="file", flag="init --out" if args.out else "init: the file")
    write_text_atomic(out, text)
    print(f"wrote {out}; run it with: armsync run {out} --out out/{args.name}")
    return EXIT_OK


def _cmd_show(args) -> int:
    import numpy as np

    from armsync.control import LAW_KINDS
    from armsync.scenario.schema import build_control
    from armsync.scenario.summary import channel_lines, posture_line, urdf_lines

    s = load_with_overrides(args)
    if args.toml:
        from armsync.scenario.edit import export_toml

        sys.stdout.write(export_toml(s))
        return EXIT_OK
    t0, t1 = s.t_span
    spec = s.control
    info = dict(
        name=s.name,
        source=s.source,
        description=s.description,
        agents=[
            dict(agent=i + 1, robot=r, n_dof=a.n_dof, q0=s.q0[i].tolist(),
                 dq0=s.dq0[i].tolist(), pinned=bool(spec.pinned[i]), k=float(spec.k[i]))
            for i, (r, a) in enumerate(zip(s.robot_names, s.arms))
        ],
        graph=s.graph.summary(),
        desired=dict(x=list(s.desired.expressions or ()),
                     params=dict(zip(s.desired.param_names, s.desired.params.tolist()))),
        schedule=s.schedule.summary(t0, t1),
        control={"law": spec.law, "lambda": spec.lam, "c": spec.c, "inverse": spec.inverse,
                 "damping": spec.damping, "sliding": spec.sliding},
        solver=dataclasses.asdict(s.solver),
        simulation=dict(t0=t0, t1=t1, save_dt=s.save_dt, settle_time=s.settle_time),
    )
    # The law's channels (effective settings), its posture term, the URDF chains and tools
    # (armsync.scenario.summary): what a reader otherwise reconstructs from the TOML.
    info.update(channels=dict(channel_lines(build_control(s), s)), posture=posture_line(s),
                urdf=dict(urdf_lines(s)))
    if args.json:
        from armsync.io import json_text

        sys.stdout.write(json_text(info))
        return EXIT_OK
    print(f"{s.name}: {s.description}\n  source: {s.source}")
    print(f"  horizon [{t0:g}, {t1:g}] s, saved every {s.save_dt:g} s, T0 = {s.settle_time:g} s")
    print("agents:")
    hears = LAW_KINDS[s.control.law].FEEDBACK_EVERY_AGENT  # pinned: a leader channel
    for a in info["agents"]:
        if hears:
            pin = (f"{'leader channel' if a['pinned'] else 'no leader channel'}, "
                   f"k = {a['k']:g}")
        else:
            pin = f"pinned, k = {a['k']:g}" if a["pinned"] else "not pinned"
        print(f"  {a['agent']}: {a['robot']} ({a['n_dof']} joints), q0 = {a['q0']}, "
              f"dq0 = {a['dq0']}, {pin}")
    g = info["graph"]
    print("graph:")
    for key, value in g.items():
        print(f"  {key}: {value}")
    if hasattr(s.desired, "S"):  # the leader's exosystem
        print(f"desired: exosystem w' = S w, x_d = C w, w in R^{s.desired.state_dim}, "
              f"w(t0) = {np.asarray(s.desired.w0).tolist()}")
    else:
        print(f"desired: x_d(t) = ({', '.join(info['desired']['x'])})"
              + (f", params {info['desired']['params']}" if info["desired"]["params"]
                 else ""))
    print("schedule:")
    for key, value in info["schedule"].items():
        print(f"  {key}: {value}")
    c = info["control"]
    print(f"control: law {c['law']}, lambda = {c['lambda']:g}, c = {c['c']:g}, "
          f"inverse {c['inverse']}" + (f" (mu = {c['damping']:g} m, {c['sliding']} form of s)"
                                       if c["inverse"] == "damped" else ""))
    for label, text in info["channels"].items():
        print(f"{label}: {text}")
    print(f"posture: {info['posture'] or 'none (no null-space term)'}")
    for label, text in info["urdf"].items():
        print(f"{label}: {text}")
    print("solver: " + ", ".join(f"{k} = {v}" for k, v in info["solver"].items()))
    return EXIT_OK


def _cmd_list(args) -> int:
    """Names and descriptions read straight from the built-in files (loading and checking
    each scenario, as ``show`` does, took 7-12 s; the test suite loads every one)."""
    import tomllib
    from importlib import resources

    folder = resources.files("armsync").joinpath("scenario", "builtin")
    for item in sorted(folder.iterdir(), key=lambda p: p.name):
        if item.name.endswith(".toml"):
            data = tomllib.loads(item.read_text(encoding="utf-8"))
            print(f"{item.name[:-5]}: {data.get('description', '')}")
    return EXIT_OK
