"""The expanded sweep: every run's values of every varied field, and the batch
:class:`armsync.engine.Variation` that carries them (:func:`plan_sweep`), drawn from the
sweep's seed so that any process rebuilds the same plan from the same arguments; and the
scenario's table as it is now (:func:`effective_raw`), from which a worker rebuilds it."""

from __future__ import annotations

import copy
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from armsync.control import LAW_KINDS
from armsync.engine import Variation, jacobian_measures
from armsync.errors import ScenarioError
from armsync.scenario import build_control, build_network
from armsync.scenario.schema import Scenario
from armsync.schedules import RandomAperiodic
from armsync.sweep.spec import (Vary, channel_field, channel_law, draw, grid_points,
                                indexed_gain, indexed_state, param_name)

# Random initial conditions closer than this factor to the singular threshold are redrawn:
# a batch refuses singular starts, and a start that close stops at once.
START_MARGIN = 10.0

@dataclasses.dataclass(frozen=True)
class SweepPlan:
    """The expanded sweep: per-run values of every varied field and the batch Variation."""

    n_runs: int
    columns: dict            # column name -> (n_runs,) values, for the table
    variation: Variation
    redrawn_starts: int


def plan_sweep(scenario: Scenario, varies: list[Vary], *, runs: int = 1, seed: int = 0
               ) -> SweepPlan:
    """Per-run values for every ``Vary`` (grid x runs; distributions drawn with ``seed``)."""
    points = grid_points(varies, runs)
    n = len(points)
    rng = np.random.default_rng(seed)
    ctl = scenario.control
    law_class = LAW_KINDS[ctl.law]
    # The agents whose k acts: the pinned ones, or every agent (the observer law).
    feedback = (np.ones_like(ctl.pinned, dtype=bool) if law_class.FEEDBACK_EVERY_AGENT
                else ctl.pinned)
    n_agents, n_dof = scenario.q0.shape
    columns: dict[str, np.ndarray] = {}
    k = np.broadcast_to(ctl.k, (n, n_agents)).copy()
    lam = np.full(n, ctl.lam)
    c = np.full(n, ctl.c)
    params = np.broadcast_to(np.asarray(scenario.desired.params), (n, len(
        scenario.desired.param_names))).copy()
    q0 = np.broadcast_to(scenario.q0, (n, n_agents, n_dof)).copy()
    dq0 = np.broadcast_to(scenario.dq0, (n, n_agents, n_dof)).copy()
    seeds = None
    set_q = {"q0": q0, "dq0": dq0}
    channel_values = {}
    for vary in varies:
        if vary.is_grid:
            values = np.array([p[vary.field] for p in points], dtype=float)
        elif vary.field in ("agents.q0", "agents.dq0"):
            values = None
        else:
            values = draw(vary, rng, (n,))
        f = vary.field
        if f == "control.k":
            _positive(values, f)
            k = np.where(feedback, values[:, None], 0.0)
        elif (i := indexed_gain(f)) is not None:
            _agent(i, n_agents, f)
            if not feedback[i]:
                raise ScenarioError(f"--vary {f}: agent {i + 1} is not pinned (its k is unused)")
            _positive(values, f)
            k[:, i] = values
        elif f == "control.lambda":
            _positive(values, f)
            lam = values
        elif f == "control.c":
            if "c" not in law_class.VARIABLE:
                raise ScenarioError(f"--vary {f}: control.law = {ctl.law!r} has no coupling "
                                    "strength c to vary")
            if np.any(values < 0):
                raise ScenarioError(f"--vary {f}: c must be >= 0")
            c = values
        elif (name := param_name(f)) is not None:
            if name not in scenario.desired.param_names:
                raise ScenarioError(f"--vary {f}: desired.x has no parameter {name!r} "
                                    f"(it has {list(scenario.desired.param_names)})")
            params[:, scenario.desired.param_names.index(name)] = values
        elif (idx := indexed_state(f)) is not None:
            which, i, j = idx
            _agent(i, n_agents, f)
            if not 0 <= j < n_dof:
                raise ScenarioError(f"--vary {f}: joint {j + 1} is out of range 1..{n_dof}")
            base = set_q[which][:, i, j]
            set_q[which][:, i, j] = base + values if vary.distribution == "perturb" else values
        elif f in ("agents.q0", "agents.dq0"):
            which = f.split(".")[1]
            noise = draw(vary, rng, (n, n_agents, n_dof))
            set_q[which][...] = set_q[which] + noise if vary.distribution == "perturb" else noise
        elif f == "schedule.seed":
            if not isinstance(scenario.schedule, RandomAperiodic):
                raise ScenarioError(f"--vary {f}: the scenario's schedule is "
                                    f"{scenario.schedule.kind!r}, not random-aperiodic")
            seeds = np.round(values).astype(np.int64)
        elif channel_field(f) is not None:
            channel_values[f] = values
        if values is not None:
            columns[f] = values
    law = None
    if channel_values:  # checked against the law before anything is compiled
        law = channel_law(varies, channel_values, build_control(scenario), ctl.law,
                          scenario.t_span) or None
    redrawn = 0
    if any(_draws_q0(v) for v in varies):
        redrawn = _redraw_singular(scenario, varies, q0, rng)
    # Every column holds the value the run uses, a path Scenario.replace takes
    # (armsync.sweep.rows.scenario_of_row): agents[I].q0[J] the angle itself (not a
    # perturbation's draw, after any redraw near singular).
    for vary in varies:
        if (idx := indexed_state(vary.field)) is not None:
            columns[vary.field] = set_q[idx[0]][:, idx[1], idx[2]].copy()
    for which, arr in (("q0", q0), ("dq0", dq0)):
        if any(v.field == f"agents.{which}" for v in varies):
            for i in range(n_agents):
                for j in range(n_dof):
                    columns[f"agents[{i + 1}].{which}[{j + 1}]"] = arr[:, i, j].copy()
    starts = ends = None
    if seeds is not None:
        t0, t1 = scenario.t_span
        arrays = [dataclasses.replace(scenario.schedule, seed=int(s)).as_arrays(t0, t1)
                  for s in seeds]
        size = max(a[0].size for a in arrays)
        starts = np.stack([np.pad(a[0], (0, size - a[0].size), constant_values=np.inf)
                           for a in arrays])
        ends = np.stack([np.pad(a[1], (0, size - a[1].size), constant_values=-np.inf)
                         for a in arrays])
    c = c if "c" in law_class.VARIABLE else None  # a law without c (the observer's)
    variation = Variation(q0=q0, dq0=dq0, k=k, lam=lam, c=c, desired_params=params,
                          work_starts=starts, work_ends=ends, law=law)
    return SweepPlan(n_runs=n, columns=columns, variation=variation, redrawn_starts=redrawn)


def _redraw_singular(scenario, varies, q0, rng) -> int:
    """Redraw random initial angles whose |det J_s| (the watch's measure,
    :func:`armsync.engine.jacobian_measures`) is within START_MARGIN of the threshold."""
    th = (scenario.solver.singular_threshold or 1e-3) * START_MARGIN
    arms = build_network(scenario).arms
    length = scenario.solver.singular_length
    measure = jax.jit(jax.vmap(lambda q: jnp.abs(jacobian_measures(arms, q, length))))
    redrawn = 0
    q_varies = [v for v in varies if _draws_q0(v)]
    for _ in range(100):
        bad = np.asarray(measure(jnp.asarray(q0))) <= th
        rows = np.flatnonzero(bad.any(axis=1))
        if rows.size == 0:
            return redrawn
        redrawn += rows.size
        for v in q_varies:
            if v.field == "agents.q0":
                fresh = draw(v, rng, (rows.size,) + q0.shape[1:])
                q0[rows] = (scenario.q0 + fresh) if v.distribution == "perturb" else fresh
            else:
                _, i, j = indexed_state(v.field)
                fresh = draw(v, rng, (rows.size,))
                q0[rows, i, j] = scenario.q0[i, j] + fresh if v.distribution == "perturb" \
                    else fresh
    raise ScenarioError("could not draw non-singular initial angles in 100 tries; widen the "
                        "distribution or lower solver.singular_threshold")


def _draws_q0(vary: Vary) -> bool:
    """A distribution over initial joint angles (whose draws may land near singular)."""
    idx = indexed_state(vary.field)
    return not vary.is_grid and (vary.field == "agents.q0" or (idx is not None
                                                               and idx[0] == "q0"))


def _positive(values, field):
    if np.any(values <= 0):
        raise ScenarioError(f"--vary {field}: values must be > 0")


def _agent(i, n, field):
    if not 0 <= i < n:
        raise ScenarioError(f"--vary {field}: agent {i + 1} is out of range 1..{n}")



def effective_raw(scenario: Scenario) -> dict:
    """The scenario's TOML table, from which worker processes rebuild exactly this
    scenario: ``raw`` itself, since every change to a scenario goes through it
    (:meth:`armsync.scenario.schema.Scenario.replace`)."""
    return copy.deepcopy(scenario.raw)

