"""What a sweep varies: ``FIELD=SPEC`` pairs, expanded into per-run values.

FIELD is one of
    control.k, control.lambda, control.c        (k: the gain of every pinned agent)
    control.k[I]                                 (agent I's gain, 1-based)
    desired.params.NAME                          (a named parameter of desired.x)
    agents.q0, agents.dq0                        (every joint of every agent, drawn
                                                  independently; a distribution)
    agents[I].q0[J], agents[I].dq0[J]            (one joint of one agent)
    schedule.seed                                (random-aperiodic schedules: one per run)
    control.leader.NAME, control.neighbours.NAME (law = "networked": a parameter of the
                                                  bank's channels, one value per run; NAME
                                                  in threshold, relative, period,
                                                  min_interval, loss, delay, delay_max,
                                                  quantum, those the bank's send rule uses)

SPEC is a list ``1,2,3`` or ``[1, 2, 3]``, a range ``linspace(A, B, N)`` / ``range(A, B,
STEP)``, or a distribution ``uniform(A, B)``, ``normal(MEAN, STD)``, ``loguniform(A, B)``
(drawn ``runs`` times with the sweep's seed), or ``perturb(STD)`` for initial conditions
(the scenario's value plus normal noise). Lists and ranges combine as a grid (cartesian
product); distributions are drawn independently for every run of every grid point.

A channel parameter is checked here against its range (period, min_interval > 0; loss in
[0, 1]; the others >= 0; a distribution's whole support, so ``normal`` is refused) and,
once the scenario is known, against the law and the bank's rule (:func:`channel_law`).
"""

from __future__ import annotations

import ast
import dataclasses
import itertools
import math
import re

import numpy as np

from armsync.errors import ScenarioError
from armsync.validate import bounded_count, range_length

# The most values one --vary field may expand to, and the most runs of one sweep: a table
# of 10^7 rows is ~1 GB of Parquet and days of solves on a workstation; more is a typo
# (range(0, 1e12, 1)) or a job for several sweeps.
MAX_VARY_VALUES = 1_000_000
MAX_RUNS = 10_000_000

DISTRIBUTIONS = ("uniform", "normal", "loguniform", "perturb")
RANGES = ("linspace", "range")
_INDEXED = re.compile(r"^agents\[(\d+)\]\.(q0|dq0)\[(\d+)\]$")
_K_INDEXED = re.compile(r"^control\.k\[(\d+)\]$")
_PARAM = re.compile(r"^desired\.params\.([A-Za-z_]\w*)$")
_CHANNEL = re.compile(r"^control\.(leader|neighbours)\.([A-Za-z_]\w*)$")
# The channel parameters a sweep may vary (NetworkedControl.VARIABLE: "BANK.link.NAME").
CHANNEL_PARAMS = ("threshold", "relative", "period", "min_interval", "loss", "delay",
                  "delay_max", "quantum")
# (lower bound, strict, upper bound) of each.
CHANNEL_RANGES = {"period": (0.0, True, None), "min_interval": (0.0, True, None),
                  "loss": (0.0, False, 1.0)}
# What each send rule uses (mirrors armsync.communication.links.Link.from_table).
NETWORK_PARAMS = ("delay", "delay_max", "loss", "quantum")
RULE_PARAMS = {"continuous": (), "schedule": (), "periodic": ("period",) + NETWORK_PARAMS,
               "event": ("threshold", "relative", "min_interval") + NETWORK_PARAMS,
               "random": ("min_interval",) + NETWORK_PARAMS}
# As links.TIME_TOL: a delay this much over the spacing is the spacing.
_TIME_TOL = 1e-9
SCALAR_FIELDS = ("control.k", "control.lambda", "control.c", "schedule.seed")
WHOLE_STATE_FIELDS = ("agents.q0", "agents.dq0")


@dataclasses.dataclass(frozen=True)
class Vary:
    """One ``FIELD=SPEC``: the field and either grid values or a distribution."""

    field: str
    values: tuple[float, ...] | None = None      # a list or range
    distribution: str | None = None
    arguments: tuple[float, ...] = ()

    @property
    def is_grid(self) -> bool:
        return self.values is not None

    def exact(self) -> dict:
        """The spec with its values in full (``text`` shows 6 digits): a dict of plain
        Python values, what a worker rebuilds it from (:meth:`from_exact`) and what a
        sweep's identity compares."""
        return dict(field=self.field,
                    values=None if self.values is None else [float(v) for v in self.values],
                    distribution=self.distribution,
                    arguments=[float(a) for a in self.arguments])

    @classmethod
    def from_exact(cls, spec: dict) -> Vary:
        """The :class:`Vary` of :meth:`exact`'s dict."""
        values = spec.get("values")
        return cls(spec["field"], values=None if values is None else tuple(values),
                   distribution=spec.get("distribution"),
                   arguments=tuple(spec.get("arguments") or ()))

    def text(self) -> str:
        """``FIELD=SPEC`` as given, the values to 6 significant digits (for display)."""
        if self.is_grid:
            return f"{self.field}={','.join(f'{v:g}' for v in self.values)}"
        return f"{self.field}={self.distribution}({', '.join(f'{a:g}' for a in self.arguments)})"


def parse_vary(text: str) -> Vary:
    """``"control.k=linspace(100, 400, 4)"`` -> :class:`Vary`. Errors name the argument."""
    if "=" not in text:
        raise ScenarioError(f"--vary {text!r}: expected FIELD=SPEC")
    field, spec = (part.strip() for part in text.split("=", 1))
    _check_field(field, text)
    spec_l = spec.strip()
    call = re.fullmatch(r"([a-z]+)\s*\((.*)\)", spec_l)
    if call:
        name, inner = call.group(1), call.group(2)
        args = _numbers(inner, text)
        if name in RANGES:
            values = _range(name, args, text)
            if channel_field(field) is not None:
                for value in values:
                    _check_range(field, value, text)
            return Vary(field, values=values)
        if name in DISTRIBUTIONS:
            _check_distribution(name, args, field, text)
            if channel_field(field) is not None:
                _check_channel_distribution(name, args, field, text)
            return Vary(field, distribution=name, arguments=tuple(args))
        raise ScenarioError(f"--vary {text!r}: unknown {name!r}; expected a list, one of "
                            f"{', '.join(RANGES)} or a distribution {', '.join(DISTRIBUTIONS)}")
    opens, closes = spec_l.startswith("["), spec_l.endswith("]")
    if opens != closes or "[" in spec_l[1:-1] or "]" in spec_l[1:-1]:
        raise ScenarioError(f"--vary {text!r}: the brackets of {spec_l!r} are unbalanced or "
                            "nested; expected one list such as 1,2,3 or [1, 2, 3]")
    values = _numbers(spec_l[1:-1] if opens else spec_l, text)
    if not values:
        raise ScenarioError(f"--vary {text!r}: the list is empty")
    if field in WHOLE_STATE_FIELDS:
        raise ScenarioError(f"--vary {text!r}: {field} sets every joint of every agent; give a "
                            "distribution (uniform, normal, perturb), or vary agents[I].q0[J]")
    if channel_field(field) is not None:
        for value in values:
            _check_range(field, value, text)
    return Vary(field, values=tuple(values))


def _check_field(field: str, text: str):
    if (field in SCALAR_FIELDS or field in WHOLE_STATE_FIELDS or _INDEXED.match(field)
            or _K_INDEXED.match(field) or _PARAM.match(field)):
        return
    channel = _CHANNEL.match(field)
    if channel and channel.group(2) in CHANNEL_PARAMS:
        return
    if channel:
        raise ScenarioError(
            f"--vary {text!r}: control.{channel.group(1)}.{channel.group(2)} cannot be varied; "
            f"expected control.{channel.group(1)}.NAME with NAME one of "
            f"{', '.join(CHANNEL_PARAMS)}")
    if field == "control.lam":  # the Python name (a keyword) of the key control.lambda
        raise ScenarioError(f"--vary {text!r}: unknown field 'control.lam' (did you mean "
                            "'control.lambda'?): fields are the scenario's TOML paths; lam "
                            "is only the Python name of lambda")
    raise ScenarioError(
        f"--vary {text!r}: unknown field {field!r}; expected control.k, control.k[I], "
        "control.lambda, control.c, desired.params.NAME, agents.q0, agents.dq0, "
        "agents[I].q0[J], agents[I].dq0[J], schedule.seed, or (law = 'networked') "
        f"control.leader.NAME or control.neighbours.NAME with NAME one of "
        f"{', '.join(CHANNEL_PARAMS)}")


def channel_field(field: str):
    """``control.leader.threshold`` -> ("leader", "threshold"); else None."""
    m = _CHANNEL.match(field)
    return None if m is None or m.group(2) not in CHANNEL_PARAMS else (m.group(1), m.group(2))


def _expected(name: str) -> str:
    low, strict, high = CHANNEL_RANGES.get(name, (0.0, False, None))
    text = f"{'>' if strict else '>='} {low:g}"
    return text if high is None else f"in [{low:g}, {high:g}]"


def _check_range(field: str, value: float, text: str):
    name = channel_field(field)[1]
    low, strict, high = CHANNEL_RANGES.get(name, (0.0, False, None))
    if (value <= low if strict else value < low) or (high is not None and value > high):
        raise ScenarioError(f"--vary {text!r}: {name} = {value:g}: expected {_expected(name)}")


def _check_channel_distribution(name, args, field, text):
    """A channel parameter's distribution must stay in its range: all of its support."""
    if name == "normal":
        raise ScenarioError(f"--vary {text!r}: {channel_field(field)[1]} must be "
                            f"{_expected(channel_field(field)[1])}; normal(M, S) is unbounded: "
                            "give uniform(A, B) or loguniform(A, B)")
    for value in args:
        _check_range(field, value, text)


def _numbers(inner: str, text: str) -> list[float]:
    if not inner.strip():
        return []
    try:
        node = ast.parse(f"[{inner}]", mode="eval").body
        values = [float(ast.literal_eval(e)) if not isinstance(e, ast.UnaryOp)
                  else float(ast.literal_eval(e)) for e in node.elts]
    except (SyntaxError, ValueError, TypeError):
        raise ScenarioError(f"--vary {text!r}: {inner!r} is not a list of numbers") from None
    if not all(math.isfinite(v) for v in values):
        raise ScenarioError(f"--vary {text!r}: values must be finite")
    return values


def _range(name, args, text) -> tuple[float, ...]:
    if name == "linspace":
        if len(args) != 3 or args[2] < 1 or args[2] != int(args[2]):
            raise ScenarioError(f"--vary {text!r}: linspace(A, B, N) needs an integer N >= 1")
        n = bounded_count(args[2], f"--vary {text!r}", limit=MAX_VARY_VALUES,
                          error=ScenarioError, hint="use a smaller N")
        return tuple(np.linspace(args[0], args[1], n).tolist())
    if len(args) != 3 or args[2] == 0:
        raise ScenarioError(f"--vary {text!r}: range(A, B, STEP) needs STEP != 0")
    # Counted before NumPy allocates: range(0, 1e12, 1) would ask for 7.3 TiB.
    bounded_count(range_length(*args), f"--vary {text!r}", limit=MAX_VARY_VALUES,
                  error=ScenarioError, hint="use a larger STEP or linspace(A, B, N)")
    values = np.arange(args[0], args[1], args[2])
    if values.size == 0:
        raise ScenarioError(f"--vary {text!r}: the range is empty")
    return tuple(values.tolist())


def _check_distribution(name, args, field, text):
    need = 1 if name == "perturb" else 2
    if len(args) != need:
        raise ScenarioError(f"--vary {text!r}: {name} takes {need} number(s)")
    if name == "perturb" and not ("q0" in field or "dq0" in field):
        raise ScenarioError(f"--vary {text!r}: perturb(STD) applies to initial conditions")
    if name in ("uniform", "loguniform") and not args[1] > args[0]:
        raise ScenarioError(f"--vary {text!r}: {name}(A, B) needs B > A")
    if name == "loguniform" and not args[0] > 0:
        raise ScenarioError(f"--vary {text!r}: loguniform(A, B) needs A > 0")
    if name in ("normal", "perturb") and not args[-1] > 0:
        raise ScenarioError(f"--vary {text!r}: the standard deviation must be > 0")


def grid_points(varies: list[Vary], runs: int) -> list[dict]:
    """The grid (cartesian product of list/range fields), each repeated ``runs`` times.

    Returns one dict per run: {field: value} for the grid fields; distribution fields are
    drawn later, per run, by :func:`draw`.
    """
    if not (isinstance(runs, int) and runs >= 1):
        raise ScenarioError(f"--runs {runs!r}: expected an integer >= 1")
    fields = [v.field for v in varies]
    dup = {f for f in fields if fields.count(f) > 1}
    if dup:
        raise ScenarioError(f"--vary: {sorted(dup)[0]} is given twice")
    grid = [v for v in varies if v.is_grid]
    size = math.prod(len(v.values) for v in grid) * runs
    bounded_count(size, "--vary x --runs", limit=MAX_RUNS, error=ScenarioError, what="runs",
                  hint="vary fewer values, or split the sweep into several --out folders")
    combos = itertools.product(*[v.values for v in grid]) if grid else [()]
    points = []
    for combo in combos:
        for _ in range(runs):
            points.append({v.field: value for v, value in zip(grid, combo, strict=True)})
    return points


def draw(vary: Vary, rng: np.random.Generator, shape=()) -> np.ndarray:
    """Samples of a distribution field (``perturb`` returns the noise only)."""
    a = vary.arguments
    if vary.distribution == "uniform":
        return rng.uniform(a[0], a[1], size=shape)
    if vary.distribution == "normal":
        return rng.normal(a[0], a[1], size=shape)
    if vary.distribution == "loguniform":
        return np.exp(rng.uniform(np.log(a[0]), np.log(a[1]), size=shape))
    return rng.normal(0.0, a[0], size=shape)


def indexed_state(field: str):
    """``agents[I].q0[J]`` -> ("q0", I - 1, J - 1); else None."""
    m = _INDEXED.match(field)
    return None if m is None else (m.group(2), int(m.group(1)) - 1, int(m.group(3)) - 1)


def indexed_gain(field: str):
    m = _K_INDEXED.match(field)
    return None if m is None else int(m.group(1)) - 1


def param_name(field: str):
    m = _PARAM.match(field)
    return None if m is None else m.group(1)


def channel_law(varies: list[Vary], values: dict, law, law_kind: str, t_span
                ) -> dict[str, np.ndarray]:
    """The channel parameters among ``varies`` as :class:`armsync.engine.Variation`'s
    ``law`` mapping (``"BANK.link.NAME"`` -> per-run values, from ``values``), checked
    against the built ``law``: it must be the networked law (``law_kind`` is the scenario's
    control.law), the bank's send rule must use the parameter, and each run's delay must not
    exceed its least time between messages (a channel holds one message in flight, as
    :meth:`armsync.communication.links.Link.from_table` requires). Varying ``delay`` of a
    bank with a constant delay (delay_max = delay) varies its delay_max with it."""
    channel = [v for v in varies if channel_field(v.field) is not None]
    out: dict[str, np.ndarray] = {}
    variable = getattr(type(law), "VARIABLE", {})
    for vary in channel:
        bank, name = channel_field(vary.field)
        key = f"{bank}.link.{name}"
        if key not in variable or not hasattr(law, bank):
            raise ScenarioError(
                f"--vary {vary.text()!r}: {vary.field} is a parameter of the channels of "
                f"law = 'networked' ([control.{bank}]); the scenario's law is {law_kind!r}")
        rule = getattr(law, bank).link.rule
        uses = RULE_PARAMS.get(rule, CHANNEL_PARAMS)
        if name not in uses:
            what = (f"it uses {', '.join(uses)}" if uses else
                    "it streams the exact value and uses none of the channel parameters "
                    "(they apply to send = 'periodic', 'event' or 'random')")
            raise ScenarioError(f"--vary {vary.text()!r}: control.{bank}.send = {rule!r} does "
                                f"not use {name}; {what}")
        out[key] = np.asarray(values[vary.field], dtype=float)
    for bank in dict.fromkeys(channel_field(v.field)[0] for v in channel):
        _check_bank(bank, getattr(law, bank).link, out,
                    {channel_field(v.field)[1]: v.text() for v in channel
                     if channel_field(v.field)[0] == bank}, t_span)
    return out


def _check_bank(bank: str, link, out: dict, texts: dict, t_span):
    """Per-run consistency of one bank's varied and fixed parameters (see channel_law)."""
    n = len(next(iter(out.values())))

    def per_run(name):
        return out.get(f"{bank}.link.{name}", np.full(n, float(getattr(link, name))))

    delay, delay_max = per_run("delay"), per_run("delay_max")
    if "delay" in texts and "delay_max" not in texts and float(link.delay_max) == float(
            link.delay):
        delay_max = out[f"{bank}.link.delay_max"] = delay.copy()  # a constant delay stays so
    if np.any(bad := delay_max < delay):
        r = int(np.argmax(bad))
        raise ScenarioError(f"--vary {texts.get('delay_max') or texts['delay']!r}: delay_max = "
                            f"{delay_max[r]:g} s with delay = {delay[r]:g} s: expected "
                            "delay_max >= delay")
    if link.rule == "random":
        low, high = per_run("min_interval"), float(link.max_interval)
        if np.any(bad := low > high):
            raise ScenarioError(f"--vary {texts['min_interval']!r}: min_interval = "
                                f"{low[int(np.argmax(bad))]:g} s: expected <= "
                                f"control.{bank}.max_interval = {high:g} s")
    gap = "period" if link.rule == "periodic" else "min_interval"
    spacing = per_run(gap)
    blame = (texts.get("delay_max") or texts.get("delay") or texts.get(gap)
             or next(iter(texts.values())))
    if np.any(bad := delay_max > spacing + _TIME_TOL):
        r = int(np.argmax(bad))
        raise ScenarioError(f"--vary {blame!r}: delay {delay_max[r]:g} s: longer than the least "
                            f"time between messages of control.{bank} ({gap} = {spacing[r]:g} "
                            f"s); a channel holds one message in flight: expected delay <= "
                            f"{gap}")
    horizon = float(t_span[1]) - float(t_span[0])
    if np.any(bad := delay_max >= horizon):
        raise ScenarioError(f"--vary {blame!r}: delay {delay_max[int(np.argmax(bad))]:g} s: "
                            f"expected shorter than the horizon ({horizon:g} s)")
