"""A scenario in a few lines: ``repr(scenario)``, the notebook's table
(:meth:`armsync.scenario.Scenario._repr_html_`) and what ``armsync show`` adds to its facts.

:func:`rows` gives (label, text) pairs: source, agents, graph, x_d, schedule, law and gains,
the law's channels as written (``[control.leader]``, ``[control.neighbours]``), the posture
term, horizon and solver. ``detail=True`` (the notebook table, ``show``) also builds the law
for the channels' effective settings (:func:`channel_lines`, defaults included) and, for
URDF arms, parses the chain and evaluates the tool at q0 (:func:`urdf_lines`), which
``repr`` leaves out so that it costs nothing.
"""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

__all__ = ["channel_lines", "posture_line", "rows", "scenario_html", "scenario_text",
           "urdf_lines"]

# Agents listed one by one up to this many; beyond, counted per robot (repr stays one
# screen for a network of thousands).
LISTED_AGENTS = 8
# Effective channel settings shown per send rule (beside send, predictor, delay, loss and
# quantum, which every rule has), with their units.
RULE_FIELDS = {
    "event": (("threshold", ""), ("relative", ""), ("min_interval", " s")),
    "periodic": (("period", " s"), ("offset", " s")),
    "random": (("min_interval", " s"), ("max_interval", " s")),
}
BANKS = (("leader", "leader channel (x_d)"), ("neighbours", "neighbour channels (s_j)"))


def _number(value) -> str:
    values = np.unique(np.asarray(value, dtype=float).reshape(-1))
    return " / ".join(f"{v:g}" for v in values[:4]) + (" ..." if values.size > 4 else "")


def written_channels(scenario) -> list[tuple[str, str]]:
    """(label, "key = value, ...") of each channel table the scenario's ``[control]``
    writes, as written (defaults not shown)."""
    control = scenario.raw.get("control", {})
    out = []
    for key, label in BANKS:
        table = control.get(key)
        if isinstance(table, dict):
            out.append((label, ", ".join(f"{k} = {v!r}" if isinstance(v, str) else
                                         f"{k} = {v}" for k, v in table.items())
                        or "the defaults"))
    return out


def channel_lines(control, scenario=None) -> list[tuple[str, str]]:
    """(label, settings) of the law's two banks of channels (a law that has them: the
    networked law), the effective values of :class:`armsync.communication.links.Link`:
    send rule, predictor, the rule's own settings (:data:`RULE_FIELDS`), delay (and its
    maximum when it is random), loss and quantum, and any other key the table writes (a
    seed...). Values that differ per channel are listed, up to four. Empty for a law
    without channels."""
    out = []
    control_table = {} if scenario is None else scenario.raw.get("control", {})
    for key, label in BANKS:
        bank = getattr(control, key, None)
        link = getattr(bank, "link", None)
        if link is None:
            continue
        parts = [f"send = {link.rule}", f"predictor = {link.predictor}"]
        shown = {"send", "predictor"}
        for field, unit in RULE_FIELDS.get(link.rule, ()):
            parts.append(f"{field} = {_number(getattr(link, field))}{unit}")
            shown.add(field)
        parts.append(f"delay = {_number(link.delay)} s")
        if np.any(np.asarray(link.delay_max) > np.asarray(link.delay)):
            parts.append(f"delay_max = {_number(link.delay_max)} s")
        parts += [f"loss = {_number(link.loss)}", f"quantum = {_number(link.quantum)}"]
        shown.update({"delay", "delay_max", "loss", "quantum"})
        table = control_table.get(key) if isinstance(control_table.get(key), dict) else {}
        parts += [f"{k} = {v}" for k, v in table.items() if k not in shown]
        out.append((label, ", ".join(parts)))
    return out


def posture_line(scenario) -> str | None:
    """The null-space posture term of a redundant arm's law, as the scenario writes it
    (``control.posture``, ``control.posture_gain``), or None when it has none."""
    control = scenario.raw.get("control", {})
    if "posture" not in control:
        return None
    return (f"u_i += -k_p (I - J_i^+ J_i)(q_i - q_bar) while agent i's control is on, "
            f"q_bar = {control['posture']}, k_p = {control.get('posture_gain')}")


def urdf_lines(scenario) -> list[tuple[str, str]]:
    """For URDF arms: the parsed chains (moving joints from base to tip, name and type; one
    line per distinct chain, naming its robots), and per agent the tool position h(q0) (its position part) and its distance to
    x_d(t0) [m] (the pose task's orientation part apart, [rad])."""
    from armsync.robots.urdf import UrdfArm, shipped_urdf
    from armsync.robots.urdf_chain import load_chain

    chains: dict[str, list[str]] = {}  # one line per distinct chain, naming its robots
    tables = scenario.raw.get("robots", {})
    for name in dict.fromkeys(scenario.robot_names):
        table = tables.get(name, {})
        if table.get("kind") != "urdf":
            continue
        path = shipped_urdf(table["model"]) if "model" in table else Path(table["path"])
        chain = load_chain(path, table.get("base"), table.get("tip"), f"robots.{name}")
        joints = ", ".join(f"{j} ({t})" for j, t in zip(chain.joint_names, chain.joint_types,
                                                         strict=True))
        chains.setdefault(f"{len(chain.joint_names)} moving joints: {joints}", []).append(name)
    out = [(f"chain of {', '.join(names)}", text) for text, names in chains.items()]
    t0 = scenario.t_span[0]
    xd = np.asarray(scenario.desired.position(t0), dtype=float)
    for i, arm in enumerate(scenario.arms):
        if not isinstance(arm, UrdfArm):
            continue
        x = np.asarray(arm.position(np.asarray(scenario.q0[i], dtype=float)))
        units = np.asarray(arm.task_units())
        p = units == "m"
        text = (f"tool at q0 {np.round(x[p], 6).tolist()} m, "
                f"{np.linalg.norm(x[p] - xd[p]):.4g} m from x_d(t0)")
        if not p.all():
            text += f", orientation {np.linalg.norm(x[~p] - xd[~p]):.4g} rad from it"
        out.append((f"agent {i + 1}", text))
    return out


def _agents(scenario) -> str:
    spec = scenario.control
    n = scenario.n_agents
    pinned = [int(i) + 1 for i in np.flatnonzero(spec.pinned)]
    if n <= LISTED_AGENTS:
        robots = ", ".join(f"{i + 1}: {r} ({a.n_dof} joints)"
                           for i, (r, a) in enumerate(zip(scenario.robot_names, scenario.arms)))
    else:
        names, counts = np.unique(np.asarray(scenario.robot_names), return_counts=True)
        robots = ", ".join(f"{c} x {r}" for r, c in zip(names, counts))
    shown = pinned if len(pinned) <= LISTED_AGENTS else pinned[:LISTED_AGENTS] + ["..."]
    k = np.unique(spec.k[spec.pinned])
    gains = f"k = {k[0]:g}" if k.size == 1 else f"k = {_number(k)}"
    return f"{n} ({robots}); pinned {shown} ({len(pinned)}), {gains}"


def rows(scenario, *, detail: bool = False) -> list[tuple[str, str]]:
    """(label, text) rows of the scenario (module docstring); ``detail`` adds the built
    law's channel settings and the URDF facts."""
    spec = scenario.control
    t0, t1 = scenario.t_span
    graph = scenario.graph.summary()
    schedule = scenario.schedule.summary(t0, t1)
    omegas = ""
    if np.isfinite(schedule["omega1"]) and np.isfinite(schedule["omega2"]):
        omegas = f", omega_1 = {schedule['omega1']:g} s, omega_2 = {schedule['omega2']:g} s"
    desired = getattr(scenario.desired, "expressions", None)
    out = [
        ("source", str(scenario.source)),
        ("agents", _agents(scenario)),
        ("graph", f"{graph['n_agents']} agents, {graph['n_edges']} edges; spanning tree: "
                  f"{'yes' if graph['has_spanning_tree'] else 'no'}"),
        ("desired", ", ".join(desired) if desired else type(scenario.desired).__name__),
        ("schedule", f"{schedule['kind']}: work fraction {schedule['work_fraction']:.3f}"
                     f"{omegas}"),
        ("law", f"{spec.law}, {spec.inverse} inverse"
                + (f" (damping {spec.damping:g} m, {spec.sliding} form of s)"
                   if spec.inverse == "damped" else "")
                + f"; lambda = {spec.lam:g}, c = {spec.c:g}"),
    ]
    if detail:
        from armsync.scenario.schema import build_control

        out += channel_lines(build_control(scenario), scenario)
    else:
        out += written_channels(scenario)
    posture = posture_line(scenario)
    if posture:
        out.append(("posture", posture))
    if detail:
        out += urdf_lines(scenario)
    solver = scenario.solver
    watch = (f"watch |det J_s| <= {solver.singular_threshold:g} (L = "
             f"{solver.singular_length:g} m)" if solver.singular_threshold else "watch off")
    out.append(("horizon", f"[{t0:g}, {t1:g}] s, saved every {scenario.save_dt:g} s, "
                           f"T0 = {scenario.settle_time:g} s; solver {solver.method}, "
                           f"rtol {solver.rtol:g}, {watch}"))
    return out


def scenario_text(scenario) -> str:
    """``repr(scenario)``: ``Scenario(name)``, the description and the :func:`rows`."""
    lines = [f"Scenario({scenario.name})"]
    if scenario.description:
        lines.append(f"  {scenario.description}")
    lines += [f"  {label}: {text}" for label, text in rows(scenario)]
    return "\n".join(lines)


def scenario_html(scenario) -> str:
    """The notebook's summary: the detailed :func:`rows` and one row per agent (robot,
    model, joints, q0, pinned); every user text escaped."""
    def esc(value) -> str:
        return html.escape(str(value))

    spec = scenario.control
    agent_rows = "".join(
        f"<tr><td>{i + 1}</td><td>{esc(robot)}</td><td>{esc(type(arm).__name__)}</td>"
        f"<td>{arm.n_dof}</td><td>{esc(np.round(scenario.q0[i], 4).tolist())}</td>"
        f"<td>{'pinned' if spec.pinned[i] else ''}</td></tr>"
        for i, (robot, arm) in enumerate(zip(scenario.robot_names, scenario.arms)))
    fact_rows = "".join(f"<tr><th style='text-align:left'>{esc(key)}</th><td>{esc(value)}</td>"
                        f"</tr>" for key, value in rows(scenario, detail=True))
    description = f"<p>{esc(scenario.description)}</p>" if scenario.description else ""
    return (f"<div><h4>Scenario {esc(scenario.name)}</h4>{description}"
            f"<table>{fact_rows}</table>"
            "<table><tr><th>agent</th><th>robot</th><th>model</th><th>joints</th>"
            f"<th>q0</th><th></th></tr>{agent_rows}</table></div>")
