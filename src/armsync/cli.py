"""Command line: parse -> build -> call -> print/save.

    armsync run SCENARIO --out DIR [--csv] [--inverse exact|damped] [--figures]
    armsync compare SCENARIO [SCENARIO ...] [--out DIR] [--settle-time T] [--inverse ...]
    armsync exosystem --omega W [--omega W ...] EXPR [EXPR ...] [--t0 T]
    armsync show SCENARIO
    armsync reproduce paper --out DIR
    armsync list

SCENARIO is a TOML file or a built-in name. Exit codes: 0 success; 1 a run ended early
(singular, diverged, step budget; results are still written); 2 bad input.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

from armsync.config import ensure_configured
from armsync.errors import ArmsyncError

EXIT_OK, EXIT_RUN_STOPPED, EXIT_BAD_INPUT = 0, 1, 2


def main(argv=None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    ensure_configured()  # the persistent compilation cache (armsync.config)
    try:
        return args.func(args)
    except ArmsyncError as exc:
        print(f"armsync: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


def _parser():
    p = argparse.ArgumentParser(
        prog="armsync",
        description="Task-space tracking synchronization of networks of robot manipulators.",
    )
    sub = p.add_subparsers(required=True, metavar="COMMAND")

    run = sub.add_parser("run", help="simulate a scenario and save result.nc, metrics.json")
    run.add_argument("scenario", help="TOML file or built-in name (see `armsync list`)")
    run.add_argument("--out", required=True, help="output folder")
    run.add_argument("--csv", action="store_true", help="also write result.csv (long format)")
    run.add_argument("--save", choices=("trajectory", "metrics"),
                     help="override output.save: metrics keeps only the per-agent error, "
                          "|det J| and effort (for large networks)")
    run.add_argument("--inverse", choices=("exact", "damped"), help="override control.inverse")
    run.add_argument("--settle-time", type=float, help="override output.settle_time (T0) [s]")
    run.add_argument("--progress", action="store_true",
                     help="show a progress bar (default: only for long runs)")
    run.add_argument("--quiet", action="store_true", help="never show a progress bar")
    run.add_argument("--figures", action="store_true",
                     help="also write paths.png (task-space paths; in 3-D for a 3-D task) and "
                          "arms.png (the arms at 4 instants)")
    run.set_defaults(func=_cmd_run)

    show = sub.add_parser("show", help="print the parsed scenario, graph and schedule facts")
    show.add_argument("scenario")
    show.add_argument("--json", action="store_true", help="print JSON instead of text")
    show.set_defaults(func=_cmd_show)

    rep = sub.add_parser("reproduce", help="reproduce a paper from the built-in scenarios")
    rep.add_argument("paper", choices=("paper",), help="the seed paper (Section 5)")
    rep.add_argument("--out", required=True, help="output folder")
    rep.add_argument("--progress", action="store_true", help="show progress bars")
    rep.add_argument("--quiet", action="store_true", help="no progress bars (the default)")
    rep.set_defaults(func=_cmd_reproduce)

    des = sub.add_parser(
        "design", help="Theorem 4.1: bounds, conditions, synthesis of gains and pinning")
    des.add_argument("scenario", help="TOML file or built-in name (see `armsync list`)")
    des.add_argument("--eps", type=float, help="the theorem's eps (default: design.eps or 10)")
    des.add_argument("--synthesize", choices=("c", "k", "mix"),
                     help="find the least-cost gains for the scenario's pinned set: minimise "
                          "c, sum k_i, or w_c c + w_k sum k_i")
    des.add_argument("--weights", type=_weights, default=(1.0, 1.0), metavar="WC,WK",
                     help="weights of the mix objective (default 1,1)")
    des.add_argument("--uniform-k", action="store_true",
                     help="one k for all pinned agents (the paper's style)")
    des.add_argument("--rho", type=float, help="rho of (14) the synthesis aims at (default 1)")
    des.add_argument("--c-max", type=float, help="cap on c (also: smallest pinned sets)")
    des.add_argument("--k-max", type=float, help="cap on every k_i (also: smallest pinned sets)")
    des.add_argument("--no-simulate", action="store_true",
                     help="skip the runs (delta from the ideal motion only; no check of the "
                          "synthesised design)")
    des.add_argument("--out", help="output folder for design.json, design.md and the "
                                   "synthesised scenario (default out/design-NAME)")
    des.set_defaults(func=_cmd_design)

    bat = sub.add_parser("batch", help="many runs of a scenario in one compiled solve; one "
                                       "Parquet row per run")
    bat.add_argument("scenario", help="TOML file or built-in name (see `armsync list`)")
    bat.add_argument("--vary", action="append", default=[], metavar="FIELD=SPEC",
                     help="what to vary: a list (1,2,3), linspace(A,B,N), range(A,B,STEP), "
                          "uniform(A,B), normal(M,S), loguniform(A,B), perturb(S); fields "
                          "control.k, control.k[I], control.lambda, control.c, "
                          "desired.params.NAME, agents.q0, agents[I].q0[J], schedule.seed, "
                          "control.leader.NAME and control.neighbours.NAME (law = "
                          "'networked': threshold, relative, period, min_interval, loss, "
                          "delay, delay_max, quantum)")
    bat.add_argument("--runs", type=int, default=1,
                     help="runs per grid point (distributions are drawn for each)")
    bat.add_argument("--seed", type=int, default=0, help="seed of the random draws")
    bat.add_argument("--chunk-size", type=int, default=256,
                     help="runs per compiled solve (memory grows with it)")
    bat.add_argument("--workers", type=int, default=1, help="processes (one per core)")
    bat.add_argument("--mode", choices=("vmap", "stack"), default="vmap",
                     help="vmap: each run its own steps (default); stack: one block-diagonal "
                          "system")
    bat.add_argument("--inverse", choices=("exact", "damped"), help="override control.inverse")
    bat.add_argument("--out", required=True, help="output folder (resumes if interrupted)")
    bat.add_argument("--quiet", action="store_true", help="no progress bar")
    bat.set_defaults(func=_cmd_batch)

    cmp_ = sub.add_parser("compare", help="run several scenarios and compare error, traffic "
                                          "and effort in one table and one figure")
    cmp_.add_argument("scenarios", nargs="+", metavar="SCENARIO",
                      help="TOML files or built-in names (see `armsync list`)")
    cmp_.add_argument("--out", default="out/compare",
                      help="folder for compare.json and compare.png (default out/compare)")
    cmp_.add_argument("--settle-time", type=float,
                      help="T0 [s] of all runs (default: the scenarios' output.settle_time; "
                           "the largest if they differ)")
    cmp_.add_argument("--inverse", choices=("exact", "damped"),
                      help="override control.inverse of every scenario")
    cmp_.set_defaults(func=_cmd_compare)

    exo = sub.add_parser("exosystem", help="print x_d(t), a sum of sinusoids, as the [desired] "
                                           "table of an exosystem (kind = \"exosystem\")")
    exo.add_argument("expressions", nargs="+", metavar="EXPR",
                     help="x_d, one expression in t per task coordinate (put -- before "
                          "the first if it starts with -)")
    exo.add_argument("--omega", type=float, action="append", required=True, metavar="W",
                     help="a frequency [rad/s] of x_d (repeat for each)")
    exo.add_argument("--t0", type=float, default=0.0, help="the instant of w0 [s] (default 0)")
    exo.set_defaults(func=_cmd_exosystem)

    lst = sub.add_parser("list", help="list the built-in scenarios")
    lst.set_defaults(func=_cmd_list)
    return p


def _cmd_run(args) -> int:
    from armsync.joint_limits import format_joint_limits
    from armsync.report.run_outputs import format_passages, format_traffic, write_run
    from armsync.scenario import load_scenario, run_scenario

    scenario = load_scenario(args.scenario)
    if args.inverse:
        scenario = scenario.with_inverse(args.inverse)
    if args.save:
        scenario = dataclasses.replace(scenario, save=args.save)
    if scenario.save == "metrics" and (args.csv or scenario.csv):
        raise ArmsyncError("--csv needs the trajectory; this run saves metrics only "
                           "(--save metrics or output.save)")
    if scenario.save == "metrics" and args.figures:
        raise ArmsyncError("--figures needs the trajectory; this run saves metrics only "
                           "(--save metrics or output.save)")
    settle = scenario.settle_time if args.settle_time is None else args.settle_time
    t0, t1 = scenario.t_span
    if not t0 <= settle <= t1:
        raise ArmsyncError(f"--settle-time {settle:g}: expected a time in [{t0:g}, {t1:g}]")
    print(f"armsync run: {scenario.name} ({scenario.n_agents} agents, {scenario.control.law} "
          f"law, {scenario.control.inverse} inverse, t in [{t0:g}, {t1:g}] s)")
    result = run_scenario(scenario, progress=_want_progress(args, scenario))
    metrics = write_run(result, args.out, settle_time=settle, csv=args.csv or scenario.csv)
    t = result.timings
    print(f"status: {result.status.code} ({result.status.message})")
    print(format_passages(result.passages, metrics["overall"]["passages"]))
    if any(r.get("kind") == "urdf" for r in scenario.raw["robots"].values()):
        print(format_joint_limits(result.joint_limits))
    print(f"compile {t['compile_s']:.2f} s, run {t['run_s']:.3f} s, "
          f"{result.stats.get('num_steps')} steps")
    o = metrics["overall"]
    err = o["max_error_after_t0"]
    print(f"max ||x_i - x_d|| for t >= {settle:g} s: "
          f"{'n/a (stopped before T0)' if err is None else f'{err:.4g} m'}; "
          f"final {o['final_error']:.4g} m; effort {o['control_effort']:.4g}; "
          f"work time {metrics['transmission_fraction']:.1%} of the horizon (the schedule's; "
          "the traffic line counts the messages)")
    comm = metrics.get("communication")
    print(format_traffic(None if comm is None else comm["summary"]))
    print(f"wrote {', '.join(metrics['files'].values())} and metrics.json in {args.out}")
    if args.figures:
        write_run_figures(result, scenario, args.out)
    return EXIT_OK if result.status.ok else EXIT_RUN_STOPPED


def write_run_figures(result, scenario, out) -> list:
    """``run --figures``: OUT/paths.png (plot_paths, or plot_paths_3d for a 3-D task) and
    OUT/arms.png (plot_arm_snapshots); prints what was written, and why arms.png was not
    for a robot model that cannot be drawn."""
    from pathlib import Path

    from armsync.plots import plot_paths
    from armsync.plots_arms import plot_arm_snapshots, plot_paths_3d
    from armsync.robots import PlanarArm

    out = Path(out)
    labels = [f"agent {i + 1}" for i in range(result.n_agents)]
    m = result.x.shape[-1]
    spatial = m in (3, 6) and not any(isinstance(a, PlanarArm) for a in scenario.arms)
    draw = plot_paths_3d if spatial else plot_paths
    written = [draw(result, out / "paths.png", labels=labels)]
    try:
        written.append(plot_arm_snapshots(result, scenario.arms, out / "arms.png"))
    except ValueError as exc:
        print(f"arms.png not written: {exc}", file=sys.stderr)
    print(f"wrote figures {', '.join(str(p) for p in written)}")
    return written


# Agent-seconds of simulated time above which `run` shows a progress bar by default. The
# bar costs a recompilation (diffrax's meter is a host callback, which JAX's persistent
# cache cannot store), about 3 s here, so short runs go without it; the paper's runs are 60.
LONG_RUN_AGENT_SECONDS = 500.0


def _want_progress(args, scenario) -> bool:
    if args.quiet:
        return False
    t0, t1 = scenario.t_span
    return args.progress or scenario.n_agents * (t1 - t0) >= LONG_RUN_AGENT_SECONDS


def _cmd_show(args) -> int:
    from armsync.scenario import load_scenario

    s = load_scenario(args.scenario)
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
        control=dict(law=spec.law, lam=spec.lam, c=spec.c, inverse=spec.inverse,
                     damping=spec.damping, sliding=spec.sliding),
        solver=dataclasses.asdict(s.solver),
        simulation=dict(t0=t0, t1=t1, save_dt=s.save_dt, settle_time=s.settle_time),
    )
    if args.json:
        from armsync.io import json_text

        sys.stdout.write(json_text(info))
        return EXIT_OK
    print(f"{s.name}: {s.description}\n  source: {s.source}")
    print(f"  horizon [{t0:g}, {t1:g}] s, saved every {s.save_dt:g} s, T0 = {s.settle_time:g} s")
    print("agents:")
    for a in info["agents"]:
        pin = f"pinned, k = {a['k']:g}" if a["pinned"] else "not pinned"
        print(f"  {a['agent']}: {a['robot']} ({a['n_dof']} joints), q0 = {a['q0']}, "
              f"dq0 = {a['dq0']}, {pin}")
    g = info["graph"]
    print("graph:")
    for key, value in g.items():
        print(f"  {key}: {value}")
    print(f"desired: x_d(t) = ({', '.join(info['desired']['x'])})"
          + (f", params {info['desired']['params']}" if info["desired"]["params"] else ""))
    print("schedule:")
    for key, value in info["schedule"].items():
        print(f"  {key}: {value}")
    c = info["control"]
    print(f"control: law {c['law']}, lambda = {c['lam']:g}, c = {c['c']:g}, "
          f"inverse {c['inverse']}" + (f" (mu = {c['damping']:g} m, {c['sliding']} form of s)"
                                       if c["inverse"] == "damped" else ""))
    print("solver: " + ", ".join(f"{k} = {v}" for k, v in info["solver"].items()))
    return EXIT_OK


def _cmd_reproduce(args) -> int:
    from armsync.report.reproduce import reproduce_paper

    report = reproduce_paper(args.out, progress=args.progress)
    print(f"\nwrote {args.out}/reproduce.md, reproduce.json and {len(report['figures'])} figures")
    return EXIT_OK


def _weights(text: str) -> tuple[float, float]:
    try:
        wc, wk = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected two numbers WC,WK") from None
    if not (wc >= 0 and wk >= 0 and wc + wk > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: weights must be >= 0, not both 0")
    return wc, wk


def _cmd_design(args) -> int:
    from armsync.report.design_report import (
        design_scenario,
        format_design,
        write_design,
    )
    from armsync.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    report = design_scenario(
        scenario, eps=args.eps, synthesize=args.synthesize, weights=args.weights,
        uniform_k=args.uniform_k, rho=args.rho, c_max=args.c_max, k_max=args.k_max,
        simulate=not args.no_simulate, log=lambda m: print(m, file=sys.stderr))
    files = write_design(report, args.out or f"out/design-{scenario.name}")
    print(format_design(report))
    print(f"\nwrote {', '.join(files.values())}")
    return EXIT_OK


def _cmd_batch(args) -> int:
    from armsync.scenario import load_scenario
    from armsync.sweep import parse_vary, run_sweep

    scenario = load_scenario(args.scenario)
    if args.inverse:
        scenario = scenario.with_inverse(args.inverse)
    if not args.vary:
        raise ArmsyncError("--vary: give at least one FIELD=SPEC")
    varies = [parse_vary(v) for v in args.vary]
    summary = run_sweep(scenario, varies, args.out, runs=args.runs, seed=args.seed,
                        chunk_size=args.chunk_size, workers=args.workers, mode=args.mode,
                        progress=not args.quiet, log=lambda m: print(m, file=sys.stderr))
    print(f"armsync batch: {summary['n_runs']} runs of {scenario.name} in "
          f"{summary['wall_s']:.2f} s ({summary['n_chunks']} chunks, {args.workers} worker(s));"
          f" compile {sum(summary['compile_s']):.2f} s, solve {sum(summary['run_s']):.2f} s")
    print("status: " + ", ".join(f"{k} {v}" for k, v in summary["status_counts"].items()))
    print(f"wrote {summary['files']['table']} and {summary['files']['manifest']}")
    return EXIT_OK


def _cmd_compare(args) -> int:
    from armsync.report.compare import compare_scenarios, format_table

    report = compare_scenarios(args.scenarios, args.out, settle_time=args.settle_time,
                               inverse=args.inverse, log=lambda m: print(m, file=sys.stderr))
    print(format_table(report))
    print(f"wrote {report['files']['json']} and {report['files']['figure']}")
    return EXIT_OK if all(r["status"] == "ok" for r in report["rows"]) else EXIT_RUN_STOPPED


def _cmd_exosystem(args) -> int:
    from armsync.desired import Trajectory
    from armsync.exosystem import fit_sinusoids, sinusoids, toml_table

    trajectory = Trajectory.from_expressions(args.expressions, field="x_d")
    offsets, amplitudes, phases = fit_sinusoids(trajectory, args.omega, t0=args.t0)
    exo = sinusoids(args.omega, amplitudes, phases, offsets, t0=args.t0)
    shown = ", ".join(" ".join(e.split()) for e in args.expressions)
    sys.stdout.write(f"# x_d(t) = ({shown}), omega = {', '.join(f'{w:g}' for w in args.omega)}"
                     f" rad/s (armsync exosystem)\n" + toml_table(exo))
    return EXIT_OK


def _cmd_list(args) -> int:
    from armsync.scenario import builtin_names, load_scenario

    for name in builtin_names():
        print(f"{name}: {load_scenario(name).description}")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
