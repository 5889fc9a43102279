"""`armsync design`: Theorem 4.1 for a whole scenario, with computed bounds and synthesis.

For a scenario and an eps this computes the model bounds of its robots, estimates delta,
checks the theorem with the paper's printed bounds (when the scenario's ``design`` table
carries them) and with the computed ones side by side, recomputes every figure the source
paper printed for its design, and optionally synthesises gains at least cost, finds the
smallest pinned sets at a gain cap and the longest admissible rest, then simulates the
synthesised design to set the measured ultimate error against the bound eps_*.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from armsync.design.gains import synthesize_gains
from armsync.design.joint_bounds import robot_bounds
from armsync.design.pinning import minimal_pinning
from armsync.design.run_bounds import delta_from_result
from armsync.design.theorem import (
    ModelBounds,
    TheoremCheck,
    check_theorem,
    design_xi,
    longest_rest,
)
from armsync.design.trajectory_bounds import delta_ideal_motion, trajectory_conditioning
from armsync.errors import ArmsyncError, DesignError
from armsync.io import write_json, write_text_atomic
from armsync.metrics import compute_metrics
from armsync.result import Result
from armsync.scenario import run_scenario
from armsync.scenario.edit import scenario_toml, with_gains
from armsync.scenario.schema import PRINTED_FIGURES, Scenario

OBJECTIVES = ("c", "k", "mix")
# A printed figure "holds" when the recomputed value is within one unit of its last printed
# digit: the paper rounds some figures and truncates others (79.733 -> 79.7).
PRINTED_DIGIT_UNITS = 1.0


def design_scenario(
    scenario: Scenario,
    *,
    eps: float | None = None,
    synthesize: str | None = None,
    weights: tuple[float, float] = (1.0, 1.0),
    uniform_k: bool = False,
    rho: float | None = None,
    c_max: float | None = None,
    k_max: float | None = None,
    simulate: bool = True,
    log: Callable[[str], None] = print,
) -> dict:
    """The design report of a scenario (a JSON-safe dict; :func:`format_design` prints it)."""
    if synthesize is not None and synthesize not in OBJECTIVES:
        raise DesignError(f"synthesize = {synthesize!r}: expected one of {', '.join(OBJECTIVES)}")
    spec = scenario.design
    eps = spec.eps if eps is None else float(eps)
    rho = spec.rho if rho is None else float(rho)
    if not (math.isfinite(eps) and eps > 0):
        raise DesignError(f"eps = {eps!r}: expected a finite number > 0")
    t0, t1 = scenario.t_span
    omega1 = scenario.schedule.omega1(t0, t1)
    omega2 = scenario.schedule.omega2(t0, t1)
    timings: dict[str, float] = {}
    report: dict = dict(scenario=scenario.name, source=scenario.source, eps=eps,
                        omega1=omega1, omega2=omega2, law=scenario.control.law,
                        schedule=scenario.schedule.summary(t0, t1))

    tic = time.perf_counter()
    robots, network = _robot_bounds(scenario)
    timings["bounds_s"] = time.perf_counter() - tic
    report["robots"] = robots
    report["network_bounds"] = network
    log(f"[{scenario.name}] bounds: Mbar {network['Mbar']:.4g}, Mlow {network['Mlow']:.4g}, "
        f"Jbar {network['Jbar']:.4g} ({timings['bounds_s']:.1f} s)")

    tic = time.perf_counter()
    delta = _delta_estimates(scenario, robots, simulate=simulate, log=log)
    timings["delta_s"] = time.perf_counter() - tic
    report["delta"] = delta

    computed = ModelBounds(Mbar=network["Mbar"], Mlow=network["Mlow"], Jbar=network["Jbar"],
                           delta=delta["used"], source="computed",
                           notes=dict(delta=delta["used_label"]))
    variants = []
    printed = None
    if spec.printed_bounds is not None:
        pb = spec.printed_bounds
        printed = ModelBounds(Mbar=pb["Mbar"], Mlow=pb["Mlow"], Jbar=pb["Jbar"],
                              delta=pb.get("delta", delta["used"]), source="paper (printed)",
                              notes=dict(delta="printed" if "delta" in pb
                                         else delta["used_label"]))
        variants.append(("printed bounds", printed))
    variants.append(("computed bounds", computed))

    checks = []
    for label, b in variants:
        if spec.xi1 is not None or spec.xi2 is not None:
            checks.append(_check_entry(f"{label}, xi as given", scenario, eps, b,
                                       spec.xi1, spec.xi2, omega1, omega2))
        checks.append(_check_entry(f"{label}, best xi", scenario, eps, b, None, None,
                                   omega1, omega2))
    report["checks"] = checks
    if spec.printed:
        report["printed_figures"] = _printed_figures(scenario, eps, printed, computed,
                                                     omega1, omega2)
    if not math.isinf(omega1):
        best = _check(scenario, eps, computed, None, None, omega1, omega2)
        report["longest_rest"] = longest_rest(best, period=_period(scenario))

    if synthesize is not None:
        tic = time.perf_counter()
        report["synthesis"] = _synthesis(scenario, eps, rho, computed, omega1, omega2,
                                         synthesize, weights, uniform_k, c_max, k_max,
                                         simulate, log)
        timings["synthesis_s"] = time.perf_counter() - tic
    report["timings"] = timings
    return report


# --- bounds and delta --------------------------------------------------------------------
def _robot_bounds(scenario: Scenario) -> tuple[dict, dict]:
    """Bounds of each distinct robot, and the network's Mbar, Mlow, Jbar with their agents."""
    t0, t1 = scenario.t_span
    robots: dict[str, dict] = {}
    for name, arm in zip(scenario.robot_names, scenario.arms, strict=True):
        if name in robots:
            continue
        rb = robot_bounds(arm)
        entry = dict(agents=_agents_of(scenario, name), bounds=rb.to_dict(), _rb=rb)
        try:
            cond = trajectory_conditioning(arm, scenario.desired, t0, t1)
            ideal = delta_ideal_motion(arm, scenario.desired, t0, t1)
        except ArmsyncError as exc:  # e.g. a redundant arm: no unique inverse kinematics
            entry["conditioning"] = entry["delta_ideal"] = dict(error=str(exc))
        else:
            entry["conditioning"] = cond.to_dict()
            entry["conditioning"]["value"] = _best_branch(cond.branches, max)
            entry["delta_ideal"] = ideal.to_dict()
            # The arm may follow either branch: the smaller of the branch maxima is what any
            # exactly tracking motion must at least see.
            entry["delta_ideal"]["value"] = _best_branch(ideal.branches, min)
        robots[name] = entry

    def pick(attr, better):
        best_name = None
        for name, entry in robots.items():
            value = getattr(entry["_rb"], attr).value
            if best_name is None or better(value, getattr(robots[best_name]["_rb"], attr).value):
                best_name = name
        return getattr(robots[best_name]["_rb"], attr).value, best_name

    Mbar, r_mbar = pick("mass_max", lambda a, b: a > b)
    Mlow, r_mlow = pick("mass_min_eig", lambda a, b: a < b)
    Jbar, r_jbar = pick("jacobian_max", lambda a, b: a > b)
    for entry in robots.values():
        entry.pop("_rb")
    network = dict(Mbar=Mbar, Mbar_robot=r_mbar, Mlow=Mlow, Mlow_robot=r_mlow, Jbar=Jbar,
                   Jbar_robot=r_jbar,
                   note="Mbar = max ||M||, Mlow = min lambda_min(M) (what (22) needs), "
                        "Jbar = max ||J|| over all joint configurations")
    return robots, network


def _best_branch(branches, pick):
    values = [b.extremum.value for b in branches if b.extremum is not None]
    return pick(values) if values else None


def _agents_of(scenario: Scenario, robot: str) -> list[int]:
    return [i + 1 for i, r in enumerate(scenario.robot_names) if r == robot]


def _delta_estimates(scenario: Scenario, robots: dict, *, simulate: bool, log) -> dict:
    """delta from the ideal (perfectly tracking) motion of each robot and from a run."""
    ideal = [e["delta_ideal"].get("value") for e in robots.values()
             if isinstance(e.get("delta_ideal"), dict)]
    ideal = [v for v in ideal if v is not None]
    out: dict = dict(ideal_motion=max(ideal) if ideal else None,
                     ideal_label="estimate: max ||M q_d'' + C q_d'|| on the exact tracking "
                                 "motion (a lower estimate of any valid delta)")
    if simulate:
        result, variant = _run_for_delta(scenario, log)
        est = delta_from_result(result, scenario.arms, scenario.desired,
                                scenario.control.lam)
        out["simulation"] = est.to_dict()
        sampled = None if est.delta is None else est.delta.value
        unbounded = unbounded_delta(result, sampled)
        out["simulation_value"] = math.inf if unbounded else sampled
        out["simulation_note"] = unbounded or "max ||Delta_i|| over the run's saved instants"
        out["simulation_run"] = dict(variant=variant, status=result.status.code,
                                     message=result.status.message)
    # The ideal-motion value is the one used: it is what any exactly tracking motion must
    # see. A run's value (exact J^{-1}) grows without bound as an arm nears a singular
    # configuration, so it says more about the run than about the theorem's delta.
    if out["ideal_motion"] is not None:
        out["used"], out["used_label"] = out["ideal_motion"], out["ideal_label"]
    else:
        value = out.get("simulation_value")
        out["used"], out["used_label"] = value, (
            "estimate: max ||Delta_i|| sampled on the scenario's simulated run")
    return out


def unbounded_delta(result: Result, sampled: float | None) -> str | None:
    """Why no finite delta bounds ||Delta_i|| along ``result``, or None.

    Delta_i = M r_i' + C r_i with r_i = J_i^{-1}(x_d' - lambda e_i) (eqs. (5), (10)): r_i grows
    like 1/det J_i and r_i' like 1/det J_i^2 at a singular configuration. A run that passes
    one (det J_i changes sign) has sup ||Delta_i|| = inf; the largest value on its save grid
    only says how near a saved instant fell to the passage."""
    if not result.passages:
        return None
    first = result.passages[0]
    total = int(sum(result.passage_counts)) if result.passage_counts is not None else \
        len(result.passages)
    where = "work" if first["work"] else "rest"
    return (f"unbounded: the run passes through det J = 0 {total} time(s), first agent "
            f"{first['agent']} at t = {first['t']:.4g} s ({where} time), where r_i' ~ "
            f"1/det J_i^2; the largest value on the save grid, {_f(sampled)}, is only where "
            "a saved instant fell near a passage")


def _run_for_delta(scenario: Scenario, log) -> tuple[Result, str]:
    result = run_scenario(scenario)
    if result.status.code == "singular" and scenario.control.inverse == "exact":
        log(f"[{scenario.name}] run for delta stopped ({result.status.message}); "
            "using the damped inverse")
        return run_scenario(scenario.with_inverse("damped")), "damped inverse"
    return result, f"{scenario.control.inverse} inverse"


# --- Theorem 4.1 -------------------------------------------------------------------------
def _check(scenario, eps, bounds, xi1, xi2, omega1, omega2, *, lam=None, c=None, k=None,
           pinned=None) -> TheoremCheck:
    ctl = scenario.control
    return check_theorem(
        scenario.graph, pinned=ctl.pinned if pinned is None else pinned,
        k=ctl.k if k is None else k, c=ctl.c if c is None else c,
        lam=ctl.lam if lam is None else lam, omega1=omega1, omega2=omega2, eps=eps,
        bounds=bounds, xi1=xi1, xi2=xi2)


def _check_entry(label, scenario, eps, bounds, xi1, xi2, omega1, omega2) -> dict:
    ch = _check(scenario, eps, bounds, xi1, xi2, omega1, omega2)
    return dict(label=label, check=ch.to_dict())


def _printed_figures(scenario, eps, printed: ModelBounds | None, computed: ModelBounds,
                     omega1, omega2) -> list[dict]:
    """Each figure the source paper printed for its design, recomputed with its own bounds
    and with the computed ones."""
    spec = scenario.design
    rows = []
    recomputed = {}
    for label, b in (("printed bounds", printed), ("computed bounds", computed)):
        if b is None:
            continue
        ch = _check(scenario, eps, b, spec.xi1, spec.xi2, omega1, omega2)
        recomputed[label] = dict(xi2_min=ch.xi2_terms[0], xi1_low=ch.xi1_low,
                                 lambda_min=None if ch.a2_rhs is None else ch.a2_rhs,
                                 a1_lhs=ch.a1_lhs, a1_rhs=ch.a1_rhs)
    for key, value in spec.printed.items():
        unit = PRINTED_DIGIT_UNITS * 10.0 ** -_decimals(value)
        row = dict(figure=key, meaning=PRINTED_FIGURES[key], printed=value)
        for label, vals in recomputed.items():
            v = vals[key]
            row[label] = v
            row[f"{label} holds"] = v is not None and abs(v - value) <= unit + 1e-12
        held = row.get("printed bounds holds", row.get("computed bounds holds"))
        row["verdict"] = "holds" if held else "does not hold"
        if "printed bounds holds" in row and "computed bounds holds" in row and (
                row["printed bounds holds"] != row["computed bounds holds"]):
            row["verdict"] = ("holds with the printed bounds, not with the computed ones"
                              if held else "holds only with the computed bounds")
        if key == "a1_lhs" and not held:
            row["note"] = _a1_explanation(scenario, eps, value)
        rows.append(row)
    return rows


def _a1_explanation(scenario, eps, printed_value) -> str:
    """Try the obvious misreadings of (A1) to say where a printed lambda_min comes from."""
    ctl = scenario.control
    LS = 0.5 * (scenario.graph.laplacian() + scenario.graph.laplacian().T)
    kval = float(np.max(ctl.k))
    all_pinned = float(np.linalg.eigvalsh(ctl.c * LS + kval * np.eye(len(LS)))[0]) - eps / 2
    stated = float(np.linalg.eigvalsh(ctl.c * LS + np.diag(ctl.k))[0]) - eps / 2
    unpinned = [int(i) + 1 for i in np.flatnonzero(~ctl.pinned)]
    text = (f"with the stated K (agents {unpinned} unpinned) lambda_min = {stated:.6g}; "
            f"an unpinned agent i bounds it by c l_ii - eps/2")
    if abs(all_pinned - printed_value) <= 0.1:
        text += (f". With every agent pinned at k = {kval:g} it is {all_pinned:.6g}, which "
                 f"is the printed {printed_value:g}: the paper's figure treats all agents as "
                 "pinned")
    return text


def _decimals(value: float) -> int:
    text = repr(float(value))
    if "e" in text or "." not in text:
        return 0
    frac = text.split(".")[1].rstrip("0")
    return len(frac)


def _period(scenario) -> float | None:
    params = scenario.schedule.parameters()
    return params.get("period")


# --- synthesis -----------------------------------------------------------------------------
def _synthesis(scenario, eps, rho, bounds: ModelBounds, omega1, omega2, objective, weights,
               uniform_k, c_max, k_max, simulate, log) -> dict:
    ctl = scenario.control
    out: dict = dict(objective=objective, uniform_k=uniform_k, rho=rho, weights=list(weights))
    lam = ctl.lam
    try:
        xi = design_xi(eps, lam, omega1, omega2, bounds, rho=rho, xi1=None)
    except DesignError as exc:
        out["lambda_note"] = (f"the scenario's lambda = {lam:g} cannot satisfy Theorem 4.1: "
                              f"{exc}; lambda synthesised too")
        xi = design_xi(eps, None, omega1, omega2, bounds, rho=rho, xi1=None)
    out["xi"] = xi
    target = xi["target"]
    log(f"[{scenario.name}] synthesis: objective {objective}, lambda {xi['lam']:.4g}, "
        f"xi1 {xi['xi1']:.4g}, xi2 {xi['xi2'] if xi['xi2'] is None else round(xi['xi2'], 4)},"
        f" target lambda_min(c L^S + K) >= {target:.6g}")
    method = "bisection" if uniform_k and scenario.n_agents > 200 else "sdp"
    gains = synthesize_gains(scenario.graph, ctl.pinned, target, objective=objective,
                             weights=weights, uniform_k=uniform_k, c_max=c_max,
                             k_max=k_max, method=method)
    out["gains"] = gains.to_dict()
    if uniform_k and method == "sdp":
        cross = synthesize_gains(scenario.graph, ctl.pinned, target, objective=objective,
                                 weights=weights, uniform_k=True, c_max=c_max,
                                 k_max=k_max, method="bisection") if objective != "mix" \
            else None
        if cross is not None:
            out["bisection_cross_check"] = cross.to_dict()
    if c_max is not None and k_max is not None:
        out["minimal_pinning"] = {
            m: minimal_pinning(scenario.graph, target, c_max=c_max, k_max=k_max,
                               method=m).to_dict()
            for m in (("exact", "greedy", "remark") if scenario.n_agents <= 14
                      else ("greedy", "remark"))}
    if not gains.ok:
        out["verdict"] = f"{gains.status}: {gains.reason}"
        return out
    k = np.asarray(gains.k, dtype=float)
    check = _check(scenario, eps, bounds, xi["xi1"], xi["xi2"], omega1, omega2,
                   lam=xi["lam"], c=gains.c, k=k)
    out["check"] = check.to_dict()
    synth = with_gains(scenario, lam=xi["lam"], c=gains.c, k=k, pinned=ctl.pinned,
                       name=f"{scenario.name}-synth-{objective}",
                       description=(f"{scenario.name} with gains synthesised by armsync "
                                    f"design (objective {objective}, eps {eps:g}, rho "
                                    f"{xi['rho']:.4g})"))
    out["scenario"] = synth
    if simulate:
        out["simulation"] = _criteria_vs_simulation(synth, eps, bounds, xi, omega1, omega2,
                                                    log)
    return out


def _criteria_vs_simulation(synth: Scenario, eps, bounds: ModelBounds, xi, omega1, omega2,
                            log) -> dict:
    """Run the synthesised design; set its measured ultimate error against eps_*."""
    log(f"[{synth.name}] simulating the synthesised design")
    result = run_scenario(synth)
    first_status = result.status
    if result.status.code == "singular" and synth.control.inverse == "exact":
        log(f"[{synth.name}] {result.status.message}; rerunning with the damped inverse")
        synth = synth.with_inverse("damped")
        result = run_scenario(synth)
    metrics = compute_metrics(result, settle_time=synth.settle_time)
    measured = metrics["overall"]["max_error_after_t0"]
    est = delta_from_result(result, synth.arms, synth.desired, synth.control.lam)
    sampled = None if est.delta is None else est.delta.value
    unbounded = unbounded_delta(result, sampled)
    rows = []
    for label, delta in (("delta of this run (estimate)", None if unbounded else sampled),
                         ("delta used for the check", bounds.delta)):
        if delta is None or not math.isfinite(delta):
            continue
        ch = _check(synth, eps, bounds.with_delta(delta), xi["xi1"], xi["xi2"], omega1,
                    omega2)
        rows.append(dict(delta=delta, delta_label=label, eps_star=ch.eps_star,
                         measured=measured,
                         ratio=None if (measured in (None, 0) or ch.eps_star is None)
                         else ch.eps_star / measured))
    return dict(status=result.status.code, message=result.status.message,
                exact_inverse_status=first_status.code,
                exact_inverse_message=first_status.message, delta_of_run=unbounded,
                settle_time=synth.settle_time, measured_ultimate_error=measured,
                per_agent_after_t0=[a["max_error_after_t0"] for a in metrics["agents"]],
                inverse=synth.control.inverse, rows=rows,
                steps=result.stats.get("num_steps"), run_s=result.timings.get("run_s"))


# --- output ------------------------------------------------------------------------------
def write_design(report: dict, out_dir) -> dict:
    """design.json, design.md and (after a synthesis) the synthesised scenario's TOML."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    synth = report.get("synthesis", {}).get("scenario")
    if isinstance(synth, Scenario):
        header = (f"Written by `armsync design {report['scenario']} --synthesize "
                  f"{report['synthesis']['objective']}`.\n{synth.description}")
        path = out / f"{synth.name}.toml"
        write_text_atomic(path, scenario_toml(synth, header=header))
        files["scenario"] = str(path)
    saved = _jsonable(report)
    saved["files"] = files
    write_json(out / "design.json", saved)
    write_text_atomic(out / "design.md", format_design(report) + "\n")
    files.update(json=str(out / "design.json"), markdown=str(out / "design.md"))
    return files


def _jsonable(report: dict) -> dict:
    out = dict(report)
    if "synthesis" in out:
        synthesis = dict(out["synthesis"])
        if isinstance(synthesis.get("scenario"), Scenario):
            synthesis["scenario"] = synthesis["scenario"].name
        out["synthesis"] = synthesis
    return out


def format_design(report: dict) -> str:
    """A readable report: bounds, conditions with margins, verdicts, synthesis."""
    lines = [f"# Theorem 4.1 for {report['scenario']} (eps = {report['eps']:g})", ""]
    lines += [f"Schedule: omega1 = {_f(report['omega1'])} s, omega2 = {_f(report['omega2'])} s"
              f" ({report['law']} law).", ""]
    lines += ["## Model bounds (computed over all joint configurations)", "",
              "| robot | agents | Mbar = max ||M|| | min lambda_min(M) | min ||M|| | "
              "Jbar = max ||J|| | min sigma(J) on x_d |", "|---|---|---|---|---|---|---|"]
    for name, e in report["robots"].items():
        b = e["bounds"]
        cond = e.get("conditioning", {})
        lines.append(f"| {name} | {', '.join(map(str, e['agents']))} | "
                     f"{_ext(b['mass_max'])} | {_ext(b['mass_min_eig'])} | "
                     f"{_ext(b['mass_min_norm'])} | {_ext(b['jacobian_max'])} | "
                     f"{_cond(cond)} |")
    nb = report["network_bounds"]
    lines += ["", f"Network: Mbar = {nb['Mbar']:.4g} ({nb['Mbar_robot']}), Mlow = "
              f"{nb['Mlow']:.4g} ({nb['Mlow_robot']}), Jbar = {nb['Jbar']:.4g} "
              f"({nb['Jbar_robot']}).", ""]
    d = report["delta"]
    lines += ["## delta (bound on ||Delta_i||, eq. (10)): estimates", ""]
    lines.append(f"- ideal tracking motion: {_f(d.get('ideal_motion'))} ({d['ideal_label']})")
    if "simulation_value" in d:
        run = d["simulation_run"]
        lines.append(f"- simulated run ({run['variant']}, status {run['status']}): "
                     f"{_f(d['simulation_value'])} ({d['simulation_note']})")
    lines.append(f"- used below: {_f(d['used'])} ({d['used_label']})")
    lines += ["", "## Conditions", "",
              "| bounds, xi | xi2 >= | xi2 | xi1 range | xi1 | rho | (A1) lambda_min "
              ">= Mbar xi1/2 | (A2) lambda >= xi1/2 | verdict | eps_* |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for entry in report["checks"]:
        c = entry["check"]
        hi = min(c["xi1_high_a1"], c["xi1_high_a2"])
        a1 = f"{c['a1_lhs']:.6g} vs {_f(c['a1_rhs'])}"
        a2 = f"{c['a2_lhs']:.6g} vs {_f(c['a2_rhs'])}"
        verdict = "holds" if c["holds"] else "does not hold"
        empty = " empty" if hi <= c["xi1_low"] else ""
        lines.append(f"| {entry['label']} | {c['xi2_min']:.6g} | {c['xi2']:.6g} | "
                     f"({c['xi1_low']:.6g}, {hi:.6g}]{empty} | {_f(c['xi1'])} | {_f(c['rho'])} | "
                     f"{a1} | {a2} | {verdict} | {_f(c['eps_star'])} |")
    for entry in report["checks"]:
        for reason in entry["check"]["reasons"]:
            lines.append(f"- {entry['label']}: {reason}")
    last = report["checks"][-1]["check"]
    lines += ["", f"Eigenvalues of c L^S + K - eps/2 I: "
              f"{', '.join(f'{v:.6g}' for v in last['eigenvalues'][:12])}"
              f"{' ...' if len(last['eigenvalues']) > 12 else ''}", "",
              f"Schedule limit: {last['schedule_limit']}."]
    if "printed_figures" in report:
        lines += ["", "## The paper's printed figures, recomputed", "",
                  "| figure | printed | with printed bounds | with computed bounds | verdict |",
                  "|---|---|---|---|---|"]
        for r in report["printed_figures"]:
            lines.append(f"| {r['meaning']} | {r['printed']:g} | "
                         f"{_f(r.get('printed bounds'))} | {_f(r.get('computed bounds'))} | "
                         f"{r['verdict']} |")
        for r in report["printed_figures"]:
            if "note" in r:
                lines.append(f"- {r['figure']}: {r['note']}")
    if "longest_rest" in report:
        lr = report["longest_rest"]
        lines += ["", "## Longest rest with rho > 0 at the scenario's gains (computed bounds)",
                  ""]
        if lr.get("rest_given_omega1") is None:
            lines.append(f"- none: {lr.get('reason')}")
        else:
            lines.append(f"- with work time omega1 = {report['omega1']:g} s: rest < "
                         f"{lr['rest_given_omega1']:.6g} s")
            if lr.get("rest_given_period") is not None:
                lines.append(f"- periodic, period {lr['period']:g} s: rest < "
                             f"{lr['rest_given_period']:.6g} s per period")
    if "synthesis" in report:
        lines += ["", *_format_synthesis(report["synthesis"])]
    t = report.get("timings", {})
    lines += ["", "Timings: " + ", ".join(f"{k[:-2]} {v:.2f} s" for k, v in t.items())]
    return "\n".join(lines)


def _format_synthesis(s: dict) -> list[str]:
    lines = [f"## Synthesis (objective {s['objective']}"
             f"{', uniform k' if s['uniform_k'] else ''})", ""]
    xi = s["xi"]
    if "lambda_note" in s:
        lines.append(f"- {s['lambda_note']}")
    lines.append(f"- lambda = {xi['lam']:.6g}, xi1 = {xi['xi1']:.6g}, xi2 = {_f(xi['xi2'])}, "
                 f"rho = {_f(xi['rho'])}; (A1) target lambda_min(c L^S + K) >= "
                 f"{xi['target']:.6g}")
    g = s["gains"]
    if g["status"] != "ok":
        lines.append(f"- {g['status']}: {g.get('reason')}")
    else:
        ks = [v for v in g["k"] if v > 0]
        wall = (g.get("timings") or {}).get("wall_s", 0.0)
        lines.append(f"- c = {g['c']:.6g}, k = [{', '.join(f'{v:.6g}' for v in g['k'])}] "
                     f"(sum {sum(ks):.6g}); lambda_min(c L^S + K) = {g['lambda_min']:.6g}; "
                     f"{g.get('method')} {g.get('solver') or ''} in {wall:.2f} s")
    if "bisection_cross_check" in s:
        b = s["bisection_cross_check"]
        lines.append(f"- bisection cross-check: c = {_f(b.get('c'))}, k = "
                     f"{_f(max(b['k']) if b.get('k') else None)}, status {b['status']}")
    if "check" in s:
        c = s["check"]
        lines.append(f"- Theorem 4.1 at these gains: {'holds' if c['holds'] else 'does not hold'}"
                     f"; eps_* = {_f(c['eps_star'])} m")
    for m, p in s.get("minimal_pinning", {}).items():
        pins = p.get("pinned_agents") or []
        lines.append(f"- smallest pinned set ({m}, c <= {_f(p.get('c_max'))}, k <= "
                     f"{_f(p.get('k_max'))}): {pins} (size {p.get('size')}, {p.get('status')})"
                     f"{'; ' + p['reason'] if p.get('reason') else ''}")
    sim = s.get("simulation")
    if sim:
        lines += ["", "| delta | eps_* (bound) | measured max error after T0 | bound / measured |",
                  "|---|---|---|---|"]
        for r in sim["rows"]:
            lines.append(f"| {r['delta']:.4g} ({r['delta_label']}) | {_f(r['eps_star'])} | "
                         f"{_f(r['measured'])} | {_f(r['ratio'])} |")
        if sim.get("delta_of_run"):
            lines.append(f"\ndelta of this run: {sim['delta_of_run']}.")
        if sim["exact_inverse_status"] != sim["status"]:
            lines.append(f"\nWith the exact inverse: {sim['exact_inverse_message']}.")
        lines.append(f"\nSimulated ({sim['inverse']} inverse): status {sim['status']}, "
                     f"T0 = {sim['settle_time']:g} s, {sim['steps']} steps, run "
                     f"{_f(sim['run_s'])} s.")
    return lines


def _ext(e: dict) -> str:
    q = e.get("q")
    at = "" if q is None else f" at q = ({', '.join(f'{v:.3f}' for v in q)})"
    return f"{e['value']:.4g}{at}"


def _cond(cond: dict) -> str:
    if not cond or "error" in cond:
        return "n/a"
    parts = []
    for b in cond.get("branches", []):
        e = b.get("extremum")
        where = "-" if e is None else f"{e['value']:.4g} (t {e['t']:.4g} s)"
        parts.append(f"{b['branch']} {where}")
    if not cond.get("reachable", True):
        parts.append(f"x_d unreachable at {cond['n_unreachable']} samples")
    return "; ".join(parts)


def _f(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return f"{v:.4g}" if isinstance(v, float) else str(v)
