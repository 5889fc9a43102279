"""The commands that simulate: run, batch, compare, design, reproduce, exosystem."""

from __future__ import annotations

import argparse
import math
import shutil
import sys
from pathlib import Path

from armsync.cli.common import (EXIT_OK, EXIT_RUN_STOPPED, add_command, add_set_argument,
                                byte_size, check_out, finite_number, load_with_overrides,
                                overrides_of, positive_number, raise_if_signalled)
from armsync.errors import ArmsyncError

VARY_HELP = ("what to vary: a list (1,2,3), linspace(A,B,N), range(A,B,STEP), uniform(A,B), "
             "normal(M,S), loguniform(A,B), perturb(S); fields control.k, control.k[I], "
             "control.lambda, control.c, desired.params.NAME, agents.q0, agents[I].q0[J], "
             "schedule.seed, control.leader.NAME and control.neighbours.NAME (law = "
             "'networked': threshold, relative, period, min_interval, loss, delay, delay_max, "
             "quantum)")


def add_commands(sub) -> None:
    """The subparsers of this module's commands."""
    run = add_command(
        sub, "run", help="simulate a scenario and save result.nc and metrics.json",
        func=_cmd_run, examples="""
armsync run paper-fig4 --out out/fig4 --csv        # stops singular at 1.167 s: exit 1
armsync run paper-fig5 --out out/fig5 --inverse damped
armsync run examples/my-network.toml --out out/mine --wide-csv --mat --figures
armsync run paper-continuous --out out/big --save metrics""")
    run.add_argument("scenario", help="TOML file or built-in name (see `armsync list`)")
    run.add_argument("--out", required=True,
                     help="output folder, replaced whole by each run (manifest.json lists "
                          "its files); a new, empty or earlier run folder")
    run.add_argument("--csv", action="store_true", help="also write result.csv (long format: "
                     "one row per instant and agent)")
    run.add_argument("--wide-csv", action="store_true",
                     help="also write result-wide.csv (one row per instant: x, q, dq, u, "
                          "coupling of every agent and the work flag)")
    run.add_argument("--mat", action="store_true", help="also write result.mat (MATLAB)")
    run.add_argument("--save", choices=("trajectory", "metrics"),
                     help="override output.save: metrics keeps only the per-agent error, "
                          "|det J| and effort (for large networks)")
    run.add_argument("--inverse", choices=("exact", "damped"), help="override control.inverse")
    add_set_argument(run)
    run.add_argument("--settle-time", type=float, help="override output.settle_time (T0) [s]")
    run.add_argument("--progress", action="store_true",
                     help="show a progress bar (default: only for long runs)")
    run.add_argument("--quiet", action="store_true", help="never show a progress bar")
    run.add_argument("--figures", action="store_true",
                     help="also write the figures of `armsync plot` into OUT/figures and "
                          "arms.png (the arms at 4 instants)")
    run.add_argument("--max-output-size", type=byte_size, default=DEFAULT_MAX_OUTPUT,
                     metavar="SIZE", help="refuse a run whose result.nc is estimated above "
                                          "this (default 2GB; e.g. 500MB, 10GB)")

    rep = add_command(sub, "reproduce", help="reproduce a paper from the built-in scenarios",
                      func=_cmd_reproduce, exits=False, examples="""
armsync reproduce paper --out out/paper
armsync report out/paper --out out/paper/report.html""")
    rep.add_argument("paper", choices=("paper",), help="the seed paper (Section 5)")
    rep.add_argument("--out", required=True, help="output folder")
    rep.add_argument("--progress", action="store_true", help="show progress bars")
    rep.add_argument("--quiet", action="store_true", help="no progress bars (the default)")

    des = add_command(
        sub, "design", help="Theorem 4.1: bounds, conditions, synthesis of gains and pinning "
                            "(law = 'observer': also the observer's convergence and bound)",
        func=_cmd_design, exits=False, examples="""
armsync design paper-fig4
armsync design paper-fig5 --synthesize k --c-max 1000 --k-max 5000 --out out/d5""")
    des.add_argument("scenario", help="TOML file or built-in name (see `armsync list`)")
    add_set_argument(des)
    des.add_argument("--eps", type=float, help="the theorem's eps (default: design.eps or 10)")
    des.add_argument("--synthesize", choices=("c", "k", "mix"),
                     help="find the least-cost gains for the scenario's pinned set: minimise "
                          "c, sum k_i, or w_c c + w_k sum k_i")
    des.add_argument("--weights", type=_weights, default=(1.0, 1.0), metavar="WC,WK",
                     help="weights of the mix objective (default 1,1)")
    des.add_argument("--uniform-k", action="store_true",
                     help="one k for all pinned agents (the paper's style)")
    des.add_argument("--rho", type=positive_number, help="rho of (14) the synthesis aims at (default 1)")
    des.add_argument("--c-max", type=positive_number, help="cap on c (also: smallest pinned sets)")
    des.add_argument("--k-max", type=positive_number, help="cap on every k_i (also: smallest pinned sets)")
    des.add_argument("--no-simulate", action="store_true",
                     help="skip the runs (delta from the ideal motion only; no check of the "
                          "synthesised design)")
    des.add_argument("--out", help="output folder for design.json, design.md and the "
                                   "synthesised scenario (default out/design-NAME)")

    bat = add_command(
        sub, "batch", help="many runs of a scenario in one compiled solve; one Parquet row "
                           "per run", func=_cmd_batch, exits=False, examples="""
armsync batch paper-continuous --inverse damped --vary "agents.q0=uniform(-3.1416, 3.1416)" --runs 100 --out out/mc
armsync batch net-periodic --vary "control.leader.period=0.02,0.05" --out out/front
armsync report out/mc --out out/mc/report.html""")
    bat.add_argument("scenario", help="TOML file or built-in name (see `armsync list`)")
    bat.add_argument("--vary", action="append", default=[], metavar="FIELD=SPEC", help=VARY_HELP)
    bat.add_argument("--runs", type=int, default=1,
                     help="runs per grid point (distributions are drawn for each)")
    bat.add_argument("--seed", type=int, default=0, help="seed of the random draws")
    bat.add_argument("--chunk-size", type=int, default=256,
                     help="runs per compiled solve (memory grows with it)")
    bat.add_argument("--workers", type=int, default=None,
                     help="Dask workers of a LocalCluster, one single-threaded process per "
                          "core (default: one per core this process may use); 1 runs the "
                          "chunks in this process")
    bat.add_argument("--scheduler", metavar="ADDRESS",
                     help="run on an existing Dask cluster (e.g. tls://host:8786, with the "
                          "client certificate in the Dask configuration: docs/batch.md, "
                          "Security) instead of a LocalCluster")
    bat.add_argument("--max-steps", type=int, metavar="N",
                     help="per-run step budget: a member that spends it ends max_steps, the "
                          "others finish (default: the scenario's solver.max_steps)")
    bat.add_argument("--time-budget", type=float, metavar="SECONDS",
                     help="per-run time budget of a re-queued straggler, converted to steps "
                          "from its chunk's measured seconds per step")
    bat.add_argument("--first-pass-steps", type=int, metavar="N",
                     help="step budget of every member's first pass; members that spend it "
                          "are re-queued one by one with the full budget (default 50000)")
    bat.add_argument("--mode", choices=("vmap", "stack"), default="vmap",
                     help="vmap: each run its own steps (default); stack: one block-diagonal "
                          "system")
    bat.add_argument("--inverse", choices=("exact", "damped"), help="override control.inverse")
    add_set_argument(bat)
    bat.add_argument("--out", required=True, help="output folder (resumes if interrupted)")
    bat.add_argument("--quiet", action="store_true", help="no progress bar")

    cmp_ = add_command(
        sub, "compare", help="compare runs: run several scenarios, or read several saved run "
                             "folders, and set error, traffic and effort side by side",
        func=_cmd_compare, examples="""
armsync compare net-paper net-event net-periodic --out out/compare
armsync compare out/fig4 out/fig5 --out out/fig4-vs-fig5   # saved runs: metric differences""")
    cmp_.add_argument("scenarios", nargs="+", metavar="SCENARIO|RUN",
                      help="TOML files or built-in names (run here), or run folders written "
                           "by `armsync run` (read, not rerun); not both kinds at once")
    cmp_.add_argument("--out", default="out/compare",
                      help="folder for compare.json, compare.md and compare.png "
                           "(default out/compare)")
    cmp_.add_argument("--settle-time", type=float,
                      help="T0 [s] of all runs (default: the scenarios' output.settle_time; "
                           "the largest if they differ)")
    cmp_.add_argument("--inverse", choices=("exact", "damped"),
                      help="override control.inverse of every scenario (not for run folders)")

    exo = add_command(
        sub, "exosystem", help="print x_d(t), a sum of sinusoids, as the [desired] table of "
                               "an exosystem (kind = \"exosystem\")",
        func=_cmd_exosystem, exits=False, examples="""
armsync exosystem --omega 3 --omega 2 "2*sin(3*t + 1)" "cos(2*t + 6)"
""")
    exo.add_argument("expressions", nargs="+", metavar="EXPR",
                     help="x_d, one expression in t per task coordinate (put -- before "
                          "the first if it starts with -)")
    exo.add_argument("--omega", type=positive_number, action="append", required=True, metavar="W",
                     help="a frequency [rad/s] of x_d (repeat for each)")
    exo.add_argument("--t0", type=finite_number, default=0.0, help="the instant of w0 [s] (default 0)")


# --max-output-size's default [bytes]: a result.nc above it is most likely a typo in
# output.save_dt (1e-7 s wrote 6.1 GB); a long run that needs more says so with the flag.
DEFAULT_MAX_OUTPUT = 2e9


def _cmd_run(args) -> int:
    from armsync.joint_limits import format_joint_limits
    from armsync.report.run_outputs import (estimate_folder_bytes, format_passages,
                                            format_traffic, write_run_folder)
    from armsync.scenario import load_scenario, run_scenario

    out = check_out(args.out, replaces=True)
    edits = overrides_of(args, **{"control.inverse": args.inverse, "output.save": args.save,
                                  "output.settle_time": args.settle_time})
    scenario = load_scenario(args.scenario)
    if args.settle_time is not None:  # named as the flag; saved as output.settle_time
        t0 = edits.get("simulation.t0", scenario.t_span[0])
        t1 = edits.get("simulation.t1", scenario.t_span[1])
        if all(isinstance(t, (int, float)) for t in (t0, t1)) \
                and not t0 <= args.settle_time <= t1:
            raise ArmsyncError(f"--settle-time {args.settle_time:g}: expected a time in "
                               f"[{t0:g}, {t1:g}]")
    scenario = scenario.replace(edits) if edits else scenario
    if scenario.save == "metrics":
        for flag, given in (("--csv", args.csv or scenario.csv), ("--wide-csv", args.wide_csv),
                            ("--mat", args.mat), ("--figures", args.figures)):
            if given:
                raise ArmsyncError(f"{flag} needs the trajectory; this run saves metrics only "
                                   "(--save metrics or output.save)")
    settle = scenario.settle_time
    t0, t1 = scenario.t_span
    size = _check_output_size(scenario, args.max_output_size)
    _check_free_space(out, estimate_folder_bytes(
        size, csv=args.csv or scenario.csv, wide_csv=args.wide_csv, mat=args.mat,
        figures=args.figures))
    print(f"armsync run: {scenario.name} ({scenario.n_agents} agents, {scenario.control.law} "
          f"law, {scenario.control.inverse} inverse, t in [{t0:g}, {t1:g}] s)")
    result = run_scenario(scenario, progress=_want_progress(args, scenario))
    raise_if_signalled()
    figures = []

    def finish_folder(folder):
        """The last files of the temporary folder, before it is swapped in."""
        if args.figures:  # made in the temporary folder; named by their place in OUT
            figures.extend(Path(p).relative_to(folder)
                           for p in write_run_figures(result, scenario, folder, say=False))
        raise_if_signalled()  # a stop that came while writing: the old folder stays

    replacing = out.exists()
    metrics = write_run_folder(result, out, settle_time=settle, csv=args.csv or scenario.csv,
                               wide_csv=args.wide_csv, mat=args.mat,
                               extra=finish_folder,
                               log=lambda m: print(m, file=sys.stderr))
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
          f"final {o['final_error']:.4g} m; effort {o['control_effort']:.4g}"
          + _work_share(metrics))
    if o.get("max_estimation_error_after_t0") is not None:  # each agent's own x_d estimate
        print(f"max ||x^_d,i - x_d|| (estimate) for t >= {settle:g} s: "
              f"{o['max_estimation_error_after_t0']:.4g} m (agent "
              f"{o['worst_estimation_agent_after_t0']})")
    comm = metrics.get("communication")
    print(format_traffic(None if comm is None else comm["summary"]))
    names = [Path(p).name for p in metrics["files"].values()]
    print(f"wrote {', '.join(names)}, metrics.json and manifest.json in {out}"
          + (" (replacing the previous run's folder whole)" if replacing else ""))
    if figures:
        print(f"wrote figures {', '.join(str(out / p) for p in figures)}")
    return EXIT_OK if result.status.ok else EXIT_RUN_STOPPED


def _work_share(metrics: dict) -> str:
    """The work time's share of the time simulated (the schedule's; the traffic line counts
    the messages), and of the horizon when the run stopped early."""
    share, horizon = metrics["transmission_fraction"], metrics["transmission_fraction_horizon"]
    if share is None:
        return "; work time n/a (nothing simulated)"
    text = f"; work time {share:.1%} of the time simulated"
    if metrics["status"] != "ok":
        text += f" ({horizon:.1%} of the horizon)"
    return text + " (the schedule's; the traffic line counts the messages)"


def _check_free_space(out: Path, need: float):
    """Refuse, before simulating, a run whose folder would not fit on the file system of
    ``out`` (``need`` bytes: :func:`armsync.report.run_outputs.estimate_folder_bytes`). The
    new folder is built beside the old one, so the old one's space does not count."""
    from armsync.report.run_outputs import format_bytes

    place = out
    while not place.exists():
        place = place.parent
    free = shutil.disk_usage(place).free
    if free < need:
        raise ArmsyncError(f"--out {str(out)!r}: this run's folder needs about "
                           f"{format_bytes(need)} and the file system of {str(place)!r} has "
                           f"{format_bytes(free)} free; expected room for it: free some space, "
                           "save less (--save metrics, no --csv) or choose another --out")


def _check_output_size(scenario, limit: float) -> float:
    """Refuse, before simulating, a run whose result.nc is estimated above ``limit``;
    returns the estimate [bytes]."""
    from armsync.report.run_outputs import estimate_result_bytes, format_bytes

    arm = scenario.arms[0]
    size = estimate_result_bytes(t_span=scenario.t_span, save_dt=scenario.save_dt,
                                 n_agents=scenario.n_agents, n_dof=arm.n_dof,
                                 task_dim=arm.task_dim, save=scenario.save)
    if size > limit:
        t0, t1 = scenario.t_span
        raise ArmsyncError(
            f"output.save_dt = {scenario.save_dt:g} s: result.nc would be about "
            f"{format_bytes(size)} ({math.floor((t1 - t0) / scenario.save_dt) + 1:,} saved "
            f"instants x {scenario.n_agents} agents), above --max-output-size "
            f"{format_bytes(limit)}; expected a larger output.save_dt, a shorter horizon, "
            + ("--save metrics (3 values per agent and instant), " if scenario.save ==
               "trajectory" else "")
            + "or a larger --max-output-size")
    return size


def write_run_figures(result, scenario, out, *, say: bool = True) -> list:
    """``run --figures``: every figure of ``armsync plot`` that applies to the run in
    OUT/figures (PNG), and OUT/arms.png (plot_arm_snapshots); prints what was written (when
    ``say``), and why arms.png was not for a robot model that cannot be drawn. Returns the
    paths written."""
    from armsync.plots_arms import plot_arm_snapshots
    from armsync.plots_run import write_figures

    out = Path(out)
    written = list(write_figures(result, out / "figures", formats=("png",)))
    try:
        written.append(plot_arm_snapshots(result, scenario.arms, out / "arms.png"))
    except ValueError as exc:
        print(f"arms.png not written: {exc}", file=sys.stderr)
    if say:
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


def _cmd_reproduce(args) -> int:
    from armsync.report.reproduce import reproduce_paper

    check_out(args.out)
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
    from armsync.io import file_component

    scenario = load_with_overrides(args)
    # the name is user text: one safe component (armsync.io.file_component), never a path
    out = check_out(args.out or Path("out") / f"design-{file_component(scenario.name)}")
    report = design_scenario(
        scenario, eps=args.eps, synthesize=args.synthesize, weights=args.weights,
        uniform_k=args.uniform_k, rho=args.rho, c_max=args.c_max, k_max=args.k_max,
        simulate=not args.no_simulate, log=lambda m: print(m, file=sys.stderr))
    files = write_design(report, out)
    print(format_design(report))
    print(f"\nwrote {', '.join(files.values())}")
    return EXIT_OK


def _cmd_batch(args) -> int:
    from armsync.sweep import parse_vary, run_sweep

    check_out(args.out)
    scenario = load_with_overrides(args, **{"control.inverse": args.inverse})
    if not args.vary:
        raise ArmsyncError("--vary: give at least one FIELD=SPEC")
    varies = [parse_vary(v) for v in args.vary]
    from armsync.sweep import format_summary

    summary = run_sweep(scenario, varies, args.out, runs=args.runs, seed=args.seed,
                        chunk_size=args.chunk_size, workers=args.workers,
                        scheduler=args.scheduler, mode=args.mode, max_steps=args.max_steps,
                        time_budget=args.time_budget, first_pass_steps=args.first_pass_steps,
                        progress=not args.quiet, log=lambda m: print(m, file=sys.stderr))
    print(format_summary(summary))
    print(f"wrote {summary['files']['table']} and {summary['files']['manifest']}")
    return EXIT_OK


def _cmd_compare(args) -> int:
    from armsync.report.compare import compare_scenarios, format_table
    from armsync.report.compare_runs import compare_runs, format_differences, is_run_folder

    check_out(args.out)
    folders = [is_run_folder(s) for s in args.scenarios]
    if any(folders):
        if not all(folders):
            mixed = [s for s, f in zip(args.scenarios, folders) if not f]
            raise ArmsyncError(f"compare: {', '.join(mixed)} not run folders (no result.nc) "
                               "while others are; compare either run folders or scenarios")
        if args.inverse:
            raise ArmsyncError("compare --inverse: saved runs are read, not rerun; rerun them "
                               "with `armsync run --inverse` first")
        report = compare_runs(args.scenarios, args.out, settle_time=args.settle_time)
        print(format_differences(report))
        print(f"wrote {', '.join(report['files'].values())}")
        return EXIT_OK if all(r["status"] == "ok" for r in report["runs"]) else EXIT_RUN_STOPPED

    report = compare_scenarios(args.scenarios, args.out, settle_time=args.settle_time,
                               inverse=args.inverse, log=lambda m: print(m, file=sys.stderr))
    print(format_table(report))
    files = report["files"]
    print(f"wrote {', '.join([files['json'], files['figure'], *files['messages']])}")
    return EXIT_OK if all(r["status"] == "ok" for r in report["rows"]) else EXIT_RUN_STOPPED


def _cmd_exosystem(args) -> int:
    from armsync.desired import Trajectory
    from armsync.exosystem import check_frequency_count, fit_sinusoids, sinusoids, toml_table

    check_frequency_count(len(args.omega), "--omega given")
    trajectory = Trajectory.from_expressions(args.expressions, field="x_d")
    offsets, amplitudes, phases = fit_sinusoids(trajectory, args.omega, t0=args.t0)
    exo = sinusoids(args.omega, amplitudes, phases, offsets, t0=args.t0)
    shown = ", ".join(" ".join(e.split()) for e in args.expressions)
    sys.stdout.write(f"# x_d(t) = ({shown}), omega = {', '.join(f'{w:g}' for w in args.omega)}"
                     f" rad/s (armsync exosystem)\n" + toml_table(exo))
    return EXIT_OK
