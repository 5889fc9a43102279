"""`armsync design`: Theorem 4.1 for a whole scenario, with computed bounds and synthesis.

For a scenario and an eps this computes the model bounds of its robots, estimates delta,
checks the theorem with the paper's printed bounds (when the scenario's ``design`` table
carries them) and with the computed ones side by side, recomputes every figure the source
paper printed for its design, and optionally synthesises gains at least cost, finds the
smallest pinned sets at a gain cap and the longest admissible rest, then simulates the
synthesised design to set the measured ultimate error against the bound eps_*.

The computation is :func:`armsync.design.workflow.design_workflow`, on model objects; this
module turns a :class:`Scenario` into its inputs and callbacks (runs by
:func:`run_scenario`, the synthesised scenario by :func:`with_gains`), and formats and
writes the report.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np

from armsync.design.observer import observer_analysis_of
from armsync.design.observer_run import (
    decaying_threshold,
    format_observer,
    initial_estimate_error,
    measured_estimation_error,
)
from armsync.design.synthesis_run import unbounded_delta
from armsync.design.workflow import OBJECTIVES, PRINTED_DIGIT_UNITS, design_workflow
from armsync.design.workflow_types import (
    DesignGains,
    DesignInputs,
    DesignReport,
    short_number,
)
from armsync.io import file_component, path_inside, write_json, write_text_atomic
from armsync.result import Result
from armsync.scenario import run_scenario
from armsync.scenario.edit import scenario_toml, with_gains
from armsync.scenario.schema import PRINTED_FIGURES, Scenario

__all__ = ["OBJECTIVES", "PRINTED_DIGIT_UNITS", "design_inputs", "design_scenario",
           "design_scenario_report", "format_design", "unbounded_delta", "write_design"]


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
    return design_scenario_report(
        scenario, eps=eps, synthesize=synthesize, weights=weights, uniform_k=uniform_k,
        rho=rho, c_max=c_max, k_max=k_max, simulate=simulate, log=log).to_dict()


def design_scenario_report(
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
) -> DesignReport:
    """The design report of a scenario, typed (:meth:`DesignReport.to_dict` is
    :func:`design_scenario`'s dict)."""
    variants: dict[str, Scenario] = {}
    own_runs: list[Result] = []  # the scenario's own runs (law = "observer": vs its bound)

    def make_variant(design: DesignGains) -> Scenario:
        """The scenario with the synthesised gains (what `armsync run` reads back)."""
        variants[design.name] = with_gains(
            scenario, lam=design.lam, c=design.c, k=design.k, pinned=design.pinned,
            name=design.name, description=design.description)
        return variants[design.name]

    def run(design: DesignGains | None, inverse: str) -> Result:
        if design is None:
            sc = scenario
        else:
            sc = variants[design.name] if design.name in variants else make_variant(design)
        if inverse != sc.control.inverse:
            sc = sc.with_inverse(inverse)
        result = run_scenario(sc)
        if design is None:
            own_runs.append(result)
        return result

    report = design_workflow(
        design_inputs(scenario), eps=eps, synthesize=synthesize, weights=weights,
        uniform_k=uniform_k, rho=rho, c_max=c_max, k_max=k_max,
        simulate=run if simulate else None, make_variant=make_variant, log=log)
    if report.observer is not None and own_runs and own_runs[-1].x is not None:
        result = own_runs[-1]  # the damped one when the exact inverse stopped
        measured = measured_estimation_error(
            result, scenario.settle_time, report.observer, graph=scenario.graph,
            error0=initial_estimate_error(scenario, np.asarray(result.x)[0]),
            decaying=decaying_threshold(scenario))
        report = dataclasses.replace(report, observer=dataclasses.replace(
            report.observer, measured=measured))
    return report


# law = "observer": what the Theorem 4.1 checks of the report then cover.
OBSERVER_THEOREM_SCOPE = (
    "Theorem 4.1 does not apply to the observer law as it stands: each agent tracks its own "
    "estimate x_d,i = C w_i, not x_d, and there is no coupling through s_j (c = 0). The "
    "checks below are of its limit system w_i = w, every agent alone on x_d with its own k "
    "(c = 0, every agent counted as pinned); the estimate error w_i - w, which separates the "
    "two, is analysed in the observer section")


def design_inputs(scenario: Scenario) -> DesignInputs:
    """What the design workflow reads of a scenario: its model objects and design table."""
    ctl, spec = scenario.control, scenario.design
    pinned, observer, scope = ctl.pinned, None, None
    if ctl.law == "observer":  # every agent applies its k (to its own estimate)
        pinned = np.ones(scenario.n_agents, dtype=bool)
        observer, scope = observer_analysis_of(scenario), OBSERVER_THEOREM_SCOPE
    return DesignInputs(
        name=scenario.name, source=scenario.source, law=ctl.law,
        robot_names=tuple(scenario.robot_names), arms=tuple(scenario.arms),
        graph=scenario.graph, schedule=scenario.schedule, desired=scenario.desired,
        t_span=scenario.t_span, lam=ctl.lam, c=ctl.c, k=ctl.k, pinned=pinned,
        inverse=ctl.inverse, settle_time=scenario.settle_time, eps=spec.eps, rho=spec.rho,
        xi1=spec.xi1, xi2=spec.xi2, printed_bounds=spec.printed_bounds,
        printed=spec.printed or {}, figure_meanings=PRINTED_FIGURES,
        q0=np.asarray(scenario.q0), observer=observer, theorem_scope=scope)


# --- output ------------------------------------------------------------------------------
def write_design(report: dict | DesignReport, out_dir) -> dict:
    """design.json, design.md and (after a synthesis) the synthesised scenario's TOML."""
    if isinstance(report, DesignReport):
        report = report.to_dict()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    synth = report.get("synthesis", {}).get("scenario")
    if isinstance(synth, Scenario):
        header = (f"Written by `armsync design {report['scenario']} --synthesize "
                  f"{report['synthesis']['objective']}`.\n{synth.description}")
        path = path_inside(out, f"{file_component(synth.name)}.toml")
        write_text_atomic(path, scenario_toml(synth, header=header))
        files["scenario"] = str(path)
    saved = file_spelling(_jsonable(report))
    saved["files"] = files
    write_json(out / "design.json", saved)
    write_text_atomic(out / "design.md", format_design(report) + "\n")
    files.update(json=str(out / "design.json"), markdown=str(out / "design.md"))
    return files


def file_spelling(value):
    """``value`` with every dict key ``"lam"`` written ``"lambda"``: the files say lambda,
    as the scenario's TOML does (``lam`` is the Python name, ``lambda`` being a keyword)."""
    if isinstance(value, dict):
        return {("lambda" if key == "lam" else key): file_spelling(v)
                for key, v in value.items()}
    if isinstance(value, list | tuple):
        return [file_spelling(v) for v in value]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return file_spelling({f.name: getattr(value, f.name)
                              for f in dataclasses.fields(value)})
    if callable(getattr(value, "to_dict", None)):
        return file_spelling(value.to_dict())
    return value


def _jsonable(report: dict) -> dict:
    out = dict(report)
    if "synthesis" in out:
        synthesis = dict(out["synthesis"])
        if isinstance(synthesis.get("scenario"), Scenario):
            synthesis["scenario"] = synthesis["scenario"].name
        out["synthesis"] = synthesis
    return out


def format_design(report: dict | DesignReport) -> str:
    """A readable report: bounds, conditions with margins, verdicts, synthesis."""
    if isinstance(report, DesignReport):
        report = report.to_dict()
    lines = [f"# Theorem 4.1 for {report['scenario']} (eps = {report['eps']:g})", ""]
    lines += [f"Schedule: omega1 = {short_number(report['omega1'])} s, omega2 = "
              f"{short_number(report['omega2'])} s ({report['law']} law).", ""]
    lines += ["## Model bounds (computed over all joint configurations)", "",
              "| robot | agents | Mbar = max ||M|| | min lambda_min(M) | min ||M|| | "
              "Jbar = max ||J|| | min sigma(J) on x_d |", "|---|---|---|---|---|---|---|"]
    for name, e in report["robots"].items():
        b = e["bounds"]
        cond = e.get("conditioning", {})
        lines.append(f"| {name} | {', '.join(map(str, e['agents']))} | "
                     f"{_extremum_text(b['mass_max'])} | "
                     f"{_extremum_text(b['mass_min_eig'])} | "
                     f"{_extremum_text(b['mass_min_norm'])} | "
                     f"{_extremum_text(b['jacobian_max'])} | {_conditioning_text(cond)} |")
    nb = report["network_bounds"]
    lines += ["", f"Network: Mbar = {nb['Mbar']:.4g} ({nb['Mbar_robot']}), Mlow = "
              f"{nb['Mlow']:.4g} ({nb['Mlow_robot']}), Jbar = {nb['Jbar']:.4g} "
              f"({nb['Jbar_robot']}).", ""]
    d = report["delta"]
    lines += ["## delta (bound on ||Delta_i||, eq. (10)): estimates", ""]
    lines.append(f"- ideal tracking motion: {short_number(d.get('ideal_motion'))} "
                 f"({d['ideal_label']})")
    if "simulation_value" in d:
        run = d["simulation_run"]
        lines.append(f"- simulated run ({run['variant']}, status {run['status']}): "
                     f"{short_number(d['simulation_value'])} ({d['simulation_note']})")
    lines.append(f"- used below: {short_number(d['used'])} ({d['used_label']})")
    lines += ["", "## Conditions", ""]
    if "theorem_scope" in report:
        lines += [report["theorem_scope"] + ".", ""]
    lines += [
              "| bounds, xi | xi2 >= | xi2 | xi1 range | xi1 | rho | (A1) lambda_min "
              ">= Mbar xi1/2 | (A2) lambda >= xi1/2 | verdict | eps_* |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for entry in report["checks"]:
        c = entry["check"]
        hi = min(c["xi1_high_a1"], c["xi1_high_a2"])
        a1 = f"{c['a1_lhs']:.6g} vs {short_number(c['a1_rhs'])}"
        a2 = f"{c['a2_lhs']:.6g} vs {short_number(c['a2_rhs'])}"
        verdict = "holds" if c["holds"] else "does not hold"
        empty = " empty" if hi <= c["xi1_low"] else ""
        lines.append(f"| {entry['label']} | {c['xi2_min']:.6g} | {c['xi2']:.6g} | "
                     f"({c['xi1_low']:.6g}, {hi:.6g}]{empty} | {short_number(c['xi1'])} | "
                     f"{short_number(c['rho'])} | {a1} | {a2} | {verdict} | "
                     f"{short_number(c['eps_star'])} |")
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
                         f"{short_number(r.get('printed bounds'))} | "
                         f"{short_number(r.get('computed bounds'))} | {r['verdict']} |")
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
    if "observer" in report:
        lines += ["", *format_observer(report["observer"])]
    t = report.get("timings", {})
    lines += ["", "Timings: " + ", ".join(f"{k[:-2]} {v:.2f} s" for k, v in t.items())]
    return "\n".join(lines)


def _format_synthesis(s: dict) -> list[str]:
    lines = [f"## Synthesis (objective {s['objective']}"
             f"{', uniform k' if s['uniform_k'] else ''})", ""]
    xi = s["xi"]
    if "lambda_note" in s:
        lines.append(f"- {s['lambda_note']}")
    lines.append(f"- lambda = {xi['lam']:.6g}, xi1 = {xi['xi1']:.6g}, xi2 = "
                 f"{short_number(xi['xi2'])}, rho = {short_number(xi['rho'])}; (A1) target "
                 f"lambda_min(c L^S + K) >= {xi['target']:.6g}")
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
        lines.append(f"- bisection cross-check: c = {short_number(b.get('c'))}, k = "
                     f"{short_number(max(b['k']) if b.get('k') else None)}, status {b['status']}")
    if "check" in s:
        c = s["check"]
        lines.append(f"- Theorem 4.1 at these gains: {'holds' if c['holds'] else 'does not hold'}"
                     f"; eps_* = {short_number(c['eps_star'])} m")
    for m, p in s.get("minimal_pinning", {}).items():
        pins = p.get("pinned_agents") or []
        lines.append(f"- smallest pinned set ({m}, c <= {short_number(p.get('c_max'))}, k <= "
                     f"{short_number(p.get('k_max'))}): {pins} (size {p.get('size')}, "
                     f"{p.get('status')})"
                     f"{'; ' + p['reason'] if p.get('reason') else ''}")
    sim = s.get("simulation")
    if sim:
        lines += ["", "| delta | eps_* (bound) | measured max error after T0 | bound / measured |",
                  "|---|---|---|---|"]
        for r in sim["rows"]:
            lines.append(f"| {r['delta']:.4g} ({r['delta_label']}) | "
                         f"{short_number(r['eps_star'])} | {short_number(r['measured'])} | "
                         f"{short_number(r['ratio'])} |")
        if sim.get("delta_of_run"):
            lines.append(f"\ndelta of this run: {sim['delta_of_run']}.")
        if sim["exact_inverse_status"] != sim["status"]:
            lines.append(f"\nWith the exact inverse: {sim['exact_inverse_message']}.")
        lines.append(f"\nSimulated ({sim['inverse']} inverse): status {sim['status']}, "
                     f"T0 = {sim['settle_time']:g} s, {sim['steps']} steps, run "
                     f"{short_number(sim['run_s'])} s.")
    return lines


def _extremum_text(e: dict) -> str:
    """An extremum and the joint configuration that attains it."""
    q = e.get("q")
    at = "" if q is None else f" at q = ({', '.join(f'{v:.3f}' for v in q)})"
    return f"{e['value']:.4g}{at}"


def _conditioning_text(cond: dict) -> str:
    """The smallest sigma(J) along x_d on each IK branch (and where x_d is unreachable)."""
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
