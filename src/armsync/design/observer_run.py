"""The observer's bound set beside a run, and the text of the observer analysis.

:func:`measured_estimation_error` compares a run's ||C w_i - x_d|| (``Result.reference``)
with the bound of :mod:`armsync.design.observer`, plus the transient from the initial
estimates (:func:`initial_estimate_error`); :func:`format_observer` writes the report's
Markdown lines of :meth:`ObserverAnalysis.to_dict`.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import scipy.linalg

from armsync.design.observer import ObserverAnalysis, observer_matrix
from armsync.graph import Digraph

__all__ = ["MEASURED_INSTANTS", "NUMERICAL_FLOOR", "decaying_response", "decaying_threshold",
           "format_observer", "initial_estimate_error", "measured_estimation_error"]

# --- a run beside the bound --------------------------------------------------------------
# Saved instants at most at which a run is set against the bound (evenly thinned).
MEASURED_INSTANTS = 400
# Below this [m] a bound of 0 cannot be told from the integration: the estimates and the
# receivers' copies of w are integrated with the arms under one RMS error norm over every
# state (rtol 1e-11) for ~1e5 steps; obs-event's agents 1 and 2, whose bound is 0 after
# the transient, measure up to 7e-8 m. A micrometre keeps a decade of margin.
NUMERICAL_FLOOR = 1e-6


def decaying_threshold(scenario) -> tuple[float, float]:
    """(threshold_initial, threshold_time) of the neighbours' event rule; (0, 1) without
    a decaying part."""
    table = (scenario.control.options or {}).get("neighbours") or {}
    if not isinstance(table, Mapping) or "threshold_initial" not in table:
        return 0.0, 1.0
    return float(table["threshold_initial"]), float(table["threshold_time"])


def decaying_response(H: np.ndarray, mu: float, tau: float, time: float) -> np.ndarray:
    """int_0^tau mu expm(-mu H s) exp(-(tau - s) / time) ds (N x N, entrywise >= 0): what a
    decaying threshold exp(-(t - t0) / time) per sender contributes at tau = t - t0, by the
    augmented exponential of Van Loan (IEEE TAC 23(3), 1978)."""
    n = H.shape[0]
    M = mu * H - np.eye(n) / time
    block = np.zeros((2 * n, 2 * n))
    block[:n, :n], block[:n, n:] = -M * tau, np.eye(n) * tau
    integral = scipy.linalg.expm(block)[:n, n:]  # int_0^tau expm(-M s) ds
    return mu * np.exp(-tau / time) * integral


def initial_estimate_error(scenario, x0) -> np.ndarray | None:
    """(N, k) w_i(t0) - w(t0) under ``control.observer.initial`` ("position":
    pinv(C) x_i(t0); "zero"; "leader": w(t0) for agents with a leader channel), with
    ``x0`` (N, m) the agents' task positions at t0; None for an initial rule not known here."""
    ctl, desired = scenario.control, scenario.desired
    table = (ctl.options or {}).get("observer")
    initial = table.get("initial", "position") if isinstance(table, Mapping) else "position"
    S, C = np.asarray(desired.S, dtype=float), np.asarray(desired.C, dtype=float)
    t0 = scenario.t_span[0]
    w = scipy.linalg.expm(S * (t0 - float(np.asarray(desired.t0)))) @ np.asarray(
        desired.w0, dtype=float)
    from_position = np.asarray(x0, dtype=float) @ np.linalg.pinv(C).T
    if initial == "position":
        return from_position - w
    if initial == "zero":
        return np.broadcast_to(-w, from_position.shape).copy()
    if initial == "leader":
        hearing = np.asarray(ctl.pinned, dtype=bool)[:, None]
        return np.where(hearing, 0.0, from_position - w)
    return None


def measured_estimation_error(result, settle_time: float, analysis: ObserverAnalysis, *,
                              graph: Digraph | None = None, error0=None,
                              decaying: tuple[float, float] = (0.0, 1.0)) -> dict | None:
    """Per agent, max ||C w_i - x_d|| over the run's instants t >= ``settle_time``, beside
    the bound's ``x_error`` (None when the run saved no per-agent reference or stopped
    before T0).

    With ``graph`` and ``error0`` (N, k), the initial errors, and a bound without relative
    terms (which then holds at every t, not only in the limit), ``within_bound`` says
    whether ||C w_i(t) - x_d(t)|| <= ||C|| (kappa_S sum_l [expm(-mu H (t - t0))]_il
    ||w~_l(t0)|| + w_error_i) at every instant checked (at most
    :data:`MEASURED_INSTANTS`), and ``worst_ratio`` the largest measured / allowed.
    ``decaying`` = (a1, T) adds the forced response of a threshold's decaying part
    a1 exp(-(t - t0) / T) (:func:`decaying_response`); :data:`NUMERICAL_FLOOR` is added to
    every allowed value.
    """
    error = getattr(result, "estimation_error", None)
    if error is None:
        return None
    t = np.asarray(result.t)
    keep = np.flatnonzero(t >= settle_time)
    if keep.size == 0:
        return None
    error = np.asarray(error)
    out = dict(settle_time=float(settle_time), status=result.status.code,
               max_error_after_t0=np.max(error[keep], axis=0).tolist())
    bound = analysis.bound
    if (bound is None or error0 is None or graph is None or bound.relative > 0
            or bound.leader_relative > 0):
        return out
    H = observer_matrix(graph, analysis.leader_weight)
    size0 = np.linalg.norm(np.asarray(error0, dtype=float), axis=1)
    chosen = keep[np.unique(np.linspace(0, keep.size - 1, MEASURED_INSTANTS).astype(int))]
    worst = 0.0
    for i in chosen:
        transient = analysis.kappa_S * scipy.linalg.expm(
            -analysis.mu * H * (t[i] - t[0])) @ size0
        forced = bound.w_error
        if decaying[0] > 0:
            A = graph.adjacency()
            forced = forced + analysis.kappa_S * decaying[0] * (decaying_response(
                H, analysis.mu, t[i] - t[0], decaying[1]) @ A @ np.ones(H.shape[0]))
        allowed = bound.C_norm * (transient + forced) + NUMERICAL_FLOOR
        ratio = np.where(allowed > 0, error[i] / np.maximum(allowed, 1e-300),
                         np.where(error[i] > 0, np.inf, 0.0))
        worst = max(worst, float(np.max(ratio)))
    out["within_bound"] = bool(worst <= 1.0)
    if decaying[0] > 0:
        out["decaying"] = [float(decaying[0]), float(decaying[1])]
    out["worst_ratio"] = worst
    out["checked_instants"] = int(chosen.size)
    return out


# --- text --------------------------------------------------------------------------------
def format_observer(d: Mapping) -> list[str]:
    """The report's lines for :meth:`ObserverAnalysis.to_dict` (Markdown)."""
    cond = d["condition"]
    leaders = ", ".join(map(str, d["leader_agents"]))
    lines = ["## Distributed observer (law = observer)", "",
             f"- mu = {d['mu']:g}, leader channels to agents {leaders} (b = "
             f"{', '.join(f'{v:g}' for v in d['leader_weight'])})",
             f"- condition: {cond['statement']}: "
             + ("holds" if cond["holds"] else
                f"fails, agents {', '.join(map(str, cond['unreached']))} are unreached")]
    eig = [_complex_text(re, im) for re, im in zip(d["eigenvalues_re"], d["eigenvalues_im"])]
    lines.append(f"- eigenvalues of H = L + diag(b): {', '.join(eig[:12])}"
                 f"{' ...' if len(eig) > 12 else ''}")
    lines.append(f"- rate alpha = mu min Re eig(H) - max Re eig(S) = {d['mu']:g} x "
                 f"{d['min_re_eig_H']:.6g} - ({d['max_re_eig_S']:.6g}) = {d['rate']:.6g} 1/s"
                 + ("" if d["rate"] > 0 else " (no convergence)"))
    rep = "; ".join(f"{_complex_text(r['re'], r['im'])} algebraic {r['algebraic']}, "
                    f"geometric {r['geometric']}" for r in d["repeated"])
    lines.append(f"- H diagonalizable: {'yes' if d['diagonalizable'] else 'no'}"
                 + (f" (repeated: {rep}; t^p e^(-alpha t) terms)" if not d["diagonalizable"]
                    else (f" (repeated: {rep})" if rep else "")))
    if d.get("decay_time") is not None:
        lines.append(f"- ||expm(-mu H t)|| < {d['decay_level']:g} for t >= "
                     f"{d['decay_time']:.6g} s")
    lines.append(f"- kappa_S = sup ||expm(S t)|| = {_number(d['kappa_S'])} "
                 f"({d['kappa_S_label']})")
    if d.get("H_inv_A_row_sums") is not None:
        lines.append("- row sums of H^-1 A (ultimate error per unit neighbour threshold / "
                     f"kappa_S): {', '.join(f'{v:.4g}' for v in d['H_inv_A_row_sums'])}")
    if d.get("reason"):
        lines.append(f"- {d['reason']}")
    bound = d.get("bound")
    if bound is None:
        lines.append(f"- event-triggered ultimate bound: none ({d.get('bound_reason')})")
    else:
        lines += ["", "| agent | delta_j | limsup ||w_i - w|| <= | limsup ||C w_i - x_d|| <= |"
                  + (" measured max after T0 |" if d.get("measured") else ""),
                  "|---|---|---|---|" + ("---|" if d.get("measured") else "")]
        measured = (d.get("measured") or {}).get("max_error_after_t0")
        for i, (dj, we, xe) in enumerate(zip(bound["delta"], bound["w_error"],
                                             bound["x_error"])):
            row = f"| {i + 1} | {dj:.4g} | {we:.4g} | {xe:.4g} |"
            if measured is not None:
                row += f" {measured[i]:.4g} |"
            lines.append(row)
        lines += ["", f"Bound: kappa_S (H^-1 (A delta + b delta0))_i with delta0 = "
                  f"{bound['delta0']:.4g}, ||C|| = {bound['C_norm']:.4g}; independent of mu; "
                  f"assumes {bound['assumptions']}."]
        if bound.get("spectral_radius") is not None:
            lines.append(f"relative = {bound['relative']:g}: fixed point with sup ||w|| = "
                         f"{bound['w_sup']:.4g}, spectral radius {bound['spectral_radius']:.4g}.")
    m = d.get("measured")
    if m is not None and "within_bound" in m:
        lines.append(f"Simulated run (status {m['status']}, t >= {m['settle_time']:g} s, "
                     f"{m['checked_instants']} instants): "
                     f"{'within' if m['within_bound'] else 'NOT within'} the bound plus "
                     f"the transient ||C|| kappa_S expm(-mu H t) ||w~(t0)||"
                     + (f", the response to the threshold's decaying part "
                        f"{m['decaying'][0]:g} exp(-t / {m['decaying'][1]:g} s)"
                        if m.get("decaying") else "")
                     + f" and {NUMERICAL_FLOOR:g} m for the integration (worst measured / "
                     f"allowed {_number(m['worst_ratio'])}).")
    return lines


def _complex_text(re: float, im: float) -> str:
    return f"{re:.6g}" if abs(im) <= 1e-12 * max(1.0, abs(re)) else f"{re:.6g}{im:+.6g}j"


def _number(v) -> str:
    return "-" if v is None else f"{v:.6g}"
