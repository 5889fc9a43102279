"""Reproduce the seed paper's Section 5 from the built-in scenarios.

Each built-in runs as the paper writes it (exact J^{-1}); a run that stops at a singular
Jacobian runs again with the damped inverse, under both forms of the sliding variable (6)
(``control.sliding``: with an inexact inverse they differ), and all are reported and
plotted with their labels. Every claim of the paper's example is set against what armsync
measured, with a verdict: ``holds``, ``does not hold`` or ``not tested here`` (with the
reason). Where each run stopped, and every passage of an arm through a singular
configuration that nothing watched (legal, not a stop), are listed after the claims.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from armsync.graph import Digraph
from armsync.io import write_json, write_text_atomic
from armsync.report.run_outputs import write_run
from armsync.result import Result
from armsync.scenario import load_scenario, run_scenario

PAPER_SCENARIOS = ("paper-fig4", "paper-fig5", "paper-continuous")
# The reruns of a run that stops singular: (variant, inverse, form of the sliding variable).
DAMPED_VARIANTS = (("damped", "damped", "error"), ("damped-reference", "damped", "reference"))

# What the paper prints (Section 5). These are the claims under test, not results.
PAPER_LAPLACIAN = np.array(
    [
        [0, 0, 0, 0, 0, 0],
        [0, 0, 0, 0, 0, 0],
        [0, 0, 1, 0, -1, 0],
        [-1, 0, 0, 1, 0, 0],
        [-1, -1, 0, -1, 3, 0],
        [0, 0, -1, 0, -1, 2],
    ],
    dtype=float,
)
PAPER_DEGREE_DIFFERENCES = [2, 1, 0, 0, -1, -2]
PAPER_OMEGA = (0.6, 1.15)
PAPER_FIG4_BOUND = 0.03  # "||x_i(t) - x_d(t)|| <= 0.03", Section 5
# Theorem 4.1 arithmetic of Section 5 from the paper's printed bounds (eps = 10,
# Mbar = 8.8, Mlow = 0.15, Jbar = 2.8); `armsync design paper-fig4` redoes them with
# computed bounds.
PAPER_EPS, PAPER_MBAR, PAPER_MLOW, PAPER_JBAR = 10.0, 8.8, 0.15, 2.8
PAPER_XI2, PAPER_XI1 = 80.0, 74.0
# The claims the simulations test: (scenario, claim, what the paper prints). Each run's
# worst error after T0 is compared with PAPER_FIG4_BOUND, so the bound is drawn on each.
SIMULATED_CLAIMS = (
    ("paper-fig4", "Fig. 4: all errors <= 0.03 after the transient (l = 5)", "<= 0.03"),
    ("paper-fig5", "Fig. 5: small tracking error with l = 3 (gains outside Thm 4.1)",
     "small (compared here with 0.03)"),
    ("paper-continuous", "law (28) tracks with the Fig. 4 gains (implied)",
     "tracks (compared here with 0.03)"),
)
BOUND_LABELS = {"paper-fig4": "paper's bound 0.03 m (Fig. 4)"}
BOUND_COMPARED = "0.03 m (Fig. 4's bound, compared)"
RUN_FIGURES = ("errors", "manipulability", "paths")  # written for every run
FIGURE_FORMATS = ("png", "pdf")


def reproduce_paper(out_dir, *, progress: bool = False,
                    log: Callable[[str], None] = print) -> dict:
    """Run the three built-ins, write results, figures and the claims table into out_dir."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs: dict[str, dict] = {}
    results: dict[str, Result] = {}
    scenarios: dict[str, object] = {}
    for name in PAPER_SCENARIOS:
        scenario = load_scenario(name)
        scenarios[f"{name}-exact"] = scenario
        log(f"[{name}] {scenario.description}")
        result = _run_logged(scenario, progress, log)
        runs[name] = {"exact": _save(result, scenario, out / name, "exact")}
        results[f"{name}-exact"] = result
        if result.status.code == "singular":
            log(f"[{name}] exact inverse stopped: {result.status.message}")
            for variant, inverse, sliding in DAMPED_VARIANTS:
                damped = scenario.with_inverse(inverse, sliding=sliding)
                scenarios[f"{name}-{variant}"] = damped
                log(f"[{name}] rerunning with the {inverse} inverse (mu = "
                    f"{damped.control.damping:g} m), {sliding} form of s")
                rerun = _run_logged(damped, progress, log)
                runs[name][variant] = _save(rerun, damped, out / name, variant)
                results[f"{name}-{variant}"] = rerun

    index, figures, described = write_figures(results, scenarios, out)
    claims = paper_claims(runs, index)
    report = dict(claims=claims, runs=runs, figures=figures)
    write_json(out / "reproduce.json", report)
    table = (HEADER + "\n\n" + format_claims(claims) + "\n\n## Where each run ended\n\n"
             + format_stops(runs) + "\n\n## Passages through singular configurations (not "
             "stops)\n\n" + PASSAGES_TEXT + "\n\n" + format_passages_table(runs)
             + "\n\n## Figures\n\n" + format_figures(described)
             + "\n\n## Timings\n\n" + format_timings(runs))
    write_text_atomic(out / "reproduce.md", table + "\n")
    log("")
    log(table)
    return report


HEADER = """# Reproduction of the seed paper, Section 5

Built-ins paper-fig4, paper-fig5 (law (9), schedule [0, 0.6] U [1.15, 1.8] every 2.2 s) and
paper-continuous (law (28)), 10 s, errors "after the transient" measured for t >= 5 s on the
saved grid (5 ms). The paper gives no initial conditions; armsync's are documented in
docs/scenarios.md (end-effectors 0.3 m from x_d(0), at rest, elbow branch). Each built-in
runs first as written (exact J^{-1}); one that stops at a singular Jacobian runs again with
the damped inverse (mu = 0.05 m) under both forms of the sliding variable (6):
s = J#(de + lambda e) ("error" form) and s = dq - J#(dx_d - lambda e) ("reference" form),
equal for the exact inverse but not for the damped one. A run is stopped as singular only
where the law uses J^{-1} (a pinned agent in work time, or a coupled one while the coupling
is on); timings: compile and run of the solve measured apart; "compile 0.00" means the
compiled solve of an earlier run of the same shape was reused."""

PASSAGES_TEXT = """In rest time law (9) applies no torque and no coupling: J^{-1} enters nothing, and an
arm that coasts through a stretched or folded configuration (det J_i = 0) is regular. Such
passages are legal, recorded and listed here (branch: the sign of det J_i before and
after); the runs stop only where the law itself needs a singular J^{-1}."""


def write_figures(results: dict, scenarios: dict, out: Path):
    """Every figure of the reproduction under ``out/figures``, each as PNG and PDF.

    For each run (``results`` and ``scenarios`` keyed ``<name>-<variant>``): the errors
    (PAPER_FIG4_BOUND and T0 marked), |det J| and paths figures; the graph of paper-fig4
    and paper-fig5 (their pinning differs); the schedule of law (9); exact vs damped per
    scenario and law (9) vs law (28). Returns (index, written, described): ``index`` maps a
    figure's key (as the claims name it) to its PNG relative to ``out``; ``written`` lists
    every file relative to ``out``; ``described`` is (PNG, what it shows) per figure."""
    from armsync import plots, plots_run

    folder = out / "figures"
    index: dict[tuple, str] = {}
    written: list[str] = []
    described: list[tuple[str, str]] = []

    def keep(key, paths, text):
        rel = [str(Path(p).relative_to(out)) for p in paths]
        written.extend(rel)
        index[key] = rel[0]
        described.append((rel[0], text))

    for key, result in results.items():
        name = next(n for n in PAPER_SCENARIOS if key.startswith(n + "-"))
        variant = key[len(name) + 1:]
        scenario = scenarios[key]
        label = result.metadata["label"]
        ended = "" if result.status.ok else f"; {plots.stop_text(result)}"
        bound = BOUND_LABELS.get(name, BOUND_COMPARED)
        options = dict(bound=PAPER_FIG4_BOUND, bound_label=bound,
                       settle_time=scenario.settle_time)
        for kind, text in (
                ("errors", f"||x_i - x_d|| per agent, linear and log, {bound} and T0 = "
                           f"{scenario.settle_time:g} s marked"),
                ("manipulability", "|det J_i| per agent (log), the singular watch and the "
                                   f"unwatched passages through det J = 0 ({len(result.passages)})"),
                ("paths", "x_i(t) against x_d(t) per coordinate (Fig. 3) and each agent's "
                          "path in the plane")):
            paths = plots_run.write_figures(result, folder, what=kind, formats=FIGURE_FORMATS,
                                            stem=f"{key}-",
                                            **(options if kind == "errors" else {}))
            keep(("run", name, variant, kind), paths, f"{label}: {text}{ended}")

    edges_of = {}
    for name in ("paper-fig4", "paper-fig5"):
        key = _preferred(results, name)
        edges_of[name] = [[a, b] for a, b, _ in scenarios[key].graph.edges()]
        paths = plots_run.write_figures(results[key], folder, what="graph",
                                        formats=FIGURE_FORMATS, stem=f"{name}-",
                                        edges=edges_of[name], title=name)
        pinned = ", ".join(map(str, results[key].metadata["pinned"]))
        keep(("graph", name), paths, f"{name}: the digraph of Fig. 2, pinned agents {pinned} "
                                     "ringed, x_d's edges to them dashed")
    key = _preferred(results, "paper-fig4")
    paths = plots_run.write_figures(results[key], folder, what="schedule",
                                    formats=FIGURE_FORMATS, stem="paper-fig4-",
                                    title="law (9): work/rest schedule")
    keep(("schedule", "paper-fig4"), paths,
         f"the work/rest timeline of law (9) over {results[key].metadata['label']}")

    for name in PAPER_SCENARIOS:
        variants = [k for k in results if k.startswith(name + "-")]
        if len(variants) < 2:
            continue
        fig = plots.plot_comparison(
            [results[k] for k in variants], labels=[results[k].metadata["label"] for k in variants],
            title=f"{name}: exact vs damped inverse (both forms of s)",
            bound=PAPER_FIG4_BOUND, bound_label=BOUND_LABELS.get(name, BOUND_COMPARED),
            settle_time=scenarios[variants[0]].settle_time)
        keep(("comparison", name), _save_all(fig, folder / f"{name}-exact-vs-damped"),
             f"{name}: worst agent's error of the exact and both damped runs (log), the bound "
             "and T0 marked")
    best4, bestc = _preferred(results, "paper-fig4"), _preferred(results, "paper-continuous")
    fig = plots.plot_comparison(
        [results[best4], results[bestc]],
        labels=[results[best4].metadata["label"], results[bestc].metadata["label"]],
        title="Intermittent law (9) vs continuous law (28), Fig. 4 gains",
        bound=PAPER_FIG4_BOUND, bound_label=BOUND_LABELS["paper-fig4"],
        settle_time=scenarios[best4].settle_time)
    keep(("intermittent-vs-continuous",), _save_all(fig, folder / "intermittent-vs-continuous"),
         "worst agent's error of law (9) and law (28) with the Fig. 4 gains (log)")
    return index, written, described


def _save_all(fig, stem: Path) -> list[Path]:
    from armsync.plots import save_figure

    return [save_figure(fig, stem.with_name(f"{stem.name}.{fmt}")) for fmt in FIGURE_FORMATS]


def format_figures(described: list[tuple[str, str]]) -> str:
    """One line per figure: its PNG (a PDF lies beside it) and what it shows."""
    return ("Each figure is written as PNG and as PDF (same name, `.pdf`).\n\n"
            + "\n".join(f"- `{path}`: {text}." for path, text in described))


def _run_logged(scenario, progress, log) -> Result:
    result = run_scenario(scenario, progress=progress)
    t = result.timings
    log(f"    status {result.status.code}: compile {t['compile_s']:.2f} s, "
        f"run {t['run_s']:.2f} s, {result.stats.get('num_steps', '?')} steps")
    return result


def _save(result: Result, scenario, folder: Path, variant: str) -> dict:
    metrics = write_run(result, folder, settle_time=scenario.settle_time, csv=True, stem=variant)
    metrics["label"] = result.metadata["label"]
    metrics["pinned"] = result.metadata["pinned"]
    return metrics


def _preferred(results: dict, name: str) -> str:
    """The exact-inverse run if it completed, else the damped one."""
    exact = f"{name}-exact"
    if results[exact].status.ok or f"{name}-damped" not in results:
        return exact
    return f"{name}-damped"


def paper_claims(runs: dict, figures: dict | None = None) -> list[dict]:
    """Each claim of Section 5 against a measured or computed value, with the ``figures``
    that show it (paths relative to the output folder, from :func:`write_figures`'s index;
    none without one)."""
    scenario = load_scenario("paper-fig4")
    graph: Digraph = scenario.graph
    t0, t1 = scenario.t_span
    claims = []

    def add(claim, printed, measured, holds, note="", shows=()):
        verdict = "not tested here" if holds is None else ("holds" if holds else "does not hold")
        claims.append(dict(claim=claim, paper=printed, measured=measured, verdict=verdict,
                           note=note, shows=list(shows)))

    lap = graph.laplacian()
    add("Laplacian of Fig. 2 equals the printed L_A", "L_A (Section 5)",
        f"max |L - L_A| = {np.max(np.abs(lap - PAPER_LAPLACIAN)):g}",
        bool(np.array_equal(lap, PAPER_LAPLACIAN)), shows=[("graph", "paper-fig4")])
    dd = [int(v) for v in graph.degree_difference()]
    add("degree differences of the six agents", "2, 1, 0, 0, -1, -2",
        ", ".join(map(str, dd)), dd == PAPER_DEGREE_DIFFERENCES, shows=[("graph", "paper-fig4")])
    add("Fig. 2 has no directed spanning tree", "no spanning tree",
        "spanning tree" if graph.has_spanning_tree() else "no spanning tree",
        not graph.has_spanning_tree(), shows=[("graph", "paper-fig4")])
    order = [int(i) + 1 for i in graph.pinning_order()]
    add("Remark 4.1 pins the first l agents (l = 5 and l = 3)", "1-5; 1-3",
        f"order {order}", order[:5] == [1, 2, 3, 4, 5],
        shows=[("graph", "paper-fig4"), ("graph", "paper-fig5")])
    w1, w2 = scenario.schedule.omega1(t0, t1), scenario.schedule.omega2(t0, t1)
    add("omega1, omega2 of the work/rest pattern", "0.6, 1.15", f"{w1:.6g}, {w2:.6g}",
        bool(np.isclose(w1, PAPER_OMEGA[0]) and np.isclose(w2, PAPER_OMEGA[1])),
        shows=[("schedule", "paper-fig4")])

    xi2_min = (4 * PAPER_EPS + PAPER_JBAR**2) / (4 * PAPER_MLOW)
    add("xi2 >= 79.7 (eq. 14, printed bounds, eps = 10)", ">= 79.7", f">= {xi2_min:.4f}",
        bool(abs(xi2_min - 79.7) < 0.05), "from the paper's Mlow = 0.15, Jbar = 2.8")
    xi1_min = PAPER_XI2 * (PAPER_OMEGA[1] - PAPER_OMEGA[0]) / PAPER_OMEGA[0]
    add("xi1 > 73.3 for xi2 = 80 (rho > 0)", "> 73.3", f"> {xi1_min:.4f}",
        bool(abs(xi1_min - 73.3) < 0.05))
    add("lambda >= 37 for xi1 = 74 (A2)", ">= 37", f">= {PAPER_XI1 / 2:g}",
        PAPER_XI1 / 2 <= 37)
    spec = scenario.control
    sym = 0.5 * (lap + lap.T)
    lam_min = float(np.linalg.eigvalsh(spec.c * sym + np.diag(spec.k)
                                       - PAPER_EPS / 2 * np.eye(len(spec.k)))[0])
    rhs = PAPER_MBAR * PAPER_XI1 / 2
    add("A1: lambda_min(c L^S + K - eps/2 I) = 326.8 >= Mbar xi1 / 2 = 325.6",
        "326.8 >= 325.6", f"{lam_min:.4f} >= {rhs:.4f}: {lam_min >= rhs}",
        bool(abs(lam_min - 326.8) < 0.05 and lam_min >= rhs),
        "with the paper's Mbar = 8.8; with all six agents pinned (K = 335 I) it would be "
        f"{_all_pinned_a1(spec, sym):.4f}; computed bounds: `armsync design paper-fig4`")

    for name, claim, printed in SIMULATED_CLAIMS:
        for variant, metrics in runs[name].items():
            shows = [("run", name, variant, kind) for kind in RUN_FIGURES]
            if len(runs[name]) > 1:
                shows.append(("comparison", name))
            if metrics["status"] != "ok":
                add(f"{claim} [{_variant_text(variant)}]", printed,
                    f"run stops: {metrics['status_message']}", False,
                    "law (9)/(28) as written cannot continue past a singular J where it "
                    "uses J^-1", shows=shows)
                continue
            o = metrics["overall"]
            agents = metrics["agents"]
            worst = max(agents, key=lambda a: a["max_error_after_t0"])
            pinned = [a for a in agents if a["agent"] in metrics["pinned"]]
            pinned_work = max(a["max_error_after_t0_work"] for a in pinned)
            add(f"{claim} [{_variant_text(variant)}]", printed,
                f"max error for t >= {metrics['settle_time']:g} s: {o['max_error_after_t0']:.3g} m "
                f"(agent {worst['agent']})",
                bool(o["max_error_after_t0"] <= PAPER_FIG4_BOUND),
                f"work time {_fmt(o['max_error_after_t0_work'])} m, rest time "
                f"{_fmt(o['max_error_after_t0_rest'])} m; pinned agents in work time "
                f"{pinned_work:.3g} m", shows=shows)
    # Work time over the time each run simulated; an exact run that stopped early also
    # gives the schedule's share of the whole horizon (what a finished run would send).
    f4, fc = (runs[name]["exact"] for name in ("paper-fig4", "paper-continuous"))

    def share(m):
        text = f"{m['transmission_fraction']:.3f} of the time simulated"
        if m["status"] != "ok":
            text += (f" (to {m['t_end']:.4g} s; {m['transmission_fraction_horizon']:.3f} of "
                     "the horizon)")
        return text

    add("intermittent control transmits x_d less often than law (28)",
        "greatly reduces transmission", f"{share(f4)} vs {share(fc)}",
        f4["transmission_fraction_horizon"] < fc["transmission_fraction_horizon"]
        and f4["transmission_fraction"] < fc["transmission_fraction"],
        shows=[("schedule", "paper-fig4"), ("intermittent-vs-continuous",)])
    figures = figures or {}
    for c in claims:
        c["figures"] = [figures[key] for key in c.pop("shows") if key in figures]
    return claims


def _variant_text(variant: str) -> str:
    return {"exact": "exact inverse", "damped": "damped inverse, error form of s",
            "damped-reference": "damped inverse, reference form of s"}[variant]


def format_stops(runs: dict) -> str:
    rows = [("scenario", "variant", "status", "t [s]", "agent", "why")]
    for name, variants in runs.items():
        for variant, m in variants.items():
            agent = m.get("status_agent")
            rows.append((name, _variant_text(variant), m["status"], f"{m['status_t']:.6g}",
                         "-" if agent is None else str(agent), m["status_message"]))
    return _markdown(rows)


def format_passages_table(runs: dict) -> str:
    rows = [("scenario", "variant", "passages", "first ones: agent at t [s] (rest/work, "
             "branch before -> after)")]
    for name, variants in runs.items():
        for variant, m in variants.items():
            listed = m.get("singular_passages", [])
            first = "; ".join(
                f"{p['agent']} at {p['t']:.4f} ({'work' if p['work'] else 'rest'}, "
                f"{'+' if p['branch_before'] > 0 else '-'} -> "
                f"{'+' if p['branch_after'] > 0 else '-'})" for p in listed[:6])
            more = len(listed) > 6 or m["overall"]["passages"] > len(listed)
            rows.append((name, _variant_text(variant), str(m["overall"]["passages"]),
                         (first or "none") + ("; ..." if more else "")))
    return _markdown(rows)


def _all_pinned_a1(spec, sym) -> float:
    """(A1)'s left side if every agent were pinned at the largest k: the printed 326.8."""
    n = len(spec.k)
    return float(np.linalg.eigvalsh(spec.c * sym + np.max(spec.k) * np.eye(n)
                                    - PAPER_EPS / 2 * np.eye(n))[0])


def _fmt(v):
    return "n/a" if v is None else f"{v:.3g}"


def format_claims(claims: list[dict]) -> str:
    rows = [("claim", "paper", "measured", "verdict", "note")] + [
        (c["claim"], c["paper"], c["measured"], c["verdict"], c["note"]) for c in claims
    ]
    return _markdown(rows)


def format_timings(runs: dict) -> str:
    rows = [("scenario", "variant", "status", "compile [s]", "run [s]", "steps", "rejected")]
    for name, variants in runs.items():
        for variant, m in variants.items():
            rows.append((name, _variant_text(variant), m["status"], f"{m['timings']['compile_s']:.2f}",
                         f"{m['timings']['run_s']:.3f}", str(m["stats"].get("num_steps")),
                         str(m["stats"].get("num_rejected_steps"))))
    return _markdown(rows)


def _markdown(rows) -> str:
    rows = [[str(v).replace("|", "\\|") for v in r] for r in rows]
    widths = [max(len(str(r[i])) for r in rows) for i in range(len(rows[0]))]
    line = lambda r: "| " + " | ".join(str(v).ljust(w) for v, w in zip(r, widths)) + " |"  # noqa: E731
    sep = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    return "\n".join([line(rows[0]), sep] + [line(r) for r in rows[1:]])
