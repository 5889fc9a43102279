"""What a sweep varies: ``FIELD=SPEC`` pairs, expanded into per-run values.

FIELD is one of
    control.k, control.lambda, control.c        (k: the gain of every pinned agent)
    control.k[I]                                 (agent I's gain, 1-based)
    desired.params.NAME                          (a named parameter of desired.x)
    agents.q0, agents.dq0                        (every joint of every agent, drawn
                                                  independently; a distribution)
    agents[I].q0[J], agents[I].dq0[J]            (one joint of one agent)
    schedule.seed                                (random-aperiodic schedules: one per run)

SPEC is a list ``1,2,3`` or ``[1, 2, 3]``, a range ``linspace(A, B, N)`` / ``range(A, B,
STEP)``, or a distribution ``uniform(A, B)``, ``normal(MEAN, STD)``, ``loguniform(A, B)``
(drawn ``runs`` times with the sweep's seed), or ``perturb(STD)`` for initial conditions
(the scenario's value plus normal noise). Lists and ranges combine as a grid (cartesian
product); distributions are drawn independently for every run of every grid point.
"""

from __future__ import annotations

import ast
import dataclasses
import itertools
import math
import re

import numpy as np

from armsync.errors import ScenarioError

DISTRIBUTIONS = ("uniform", "normal", "loguniform", "perturb")
RANGES = ("linspace", "range")
_INDEXED = re.compile(r"^agents\[(\d+)\]\.(q0|dq0)\[(\d+)\]$")
_K_INDEXED = re.compile(r"^control\.k\[(\d+)\]$")
_PARAM = re.compile(r"^desired\.params\.([A-Za-z_]\w*)$")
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

    def text(self) -> str:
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
            return Vary(field, values=_range(name, args, text))
        if name in DISTRIBUTIONS:
            _check_distribution(name, args, field, text)
            return Vary(field, distribution=name, arguments=tuple(args))
        raise ScenarioError(f"--vary {text!r}: unknown {name!r}; expected a list, one of "
                            f"{', '.join(RANGES)} or a distribution {', '.join(DISTRIBUTIONS)}")
    values = _numbers(spec_l.strip("[]"), text)
    if not values:
        raise ScenarioError(f"--vary {text!r}: the list is empty")
    if field in WHOLE_STATE_FIELDS:
        raise ScenarioError(f"--vary {text!r}: {field} sets every joint of every agent; give a "
                            "distribution (uniform, normal, perturb), or vary agents[I].q0[J]")
    return Vary(field, values=tuple(values))


def _check_field(field: str, text: str):
    if (field in SCALAR_FIELDS or field in WHOLE_STATE_FIELDS or _INDEXED.match(field)
            or _K_INDEXED.match(field) or _PARAM.match(field)):
        return
    raise ScenarioError(
        f"--vary {text!r}: unknown field {field!r}; expected control.k, control.k[I], "
        "control.lambda, control.c, desired.params.NAME, agents.q0, agents.dq0, "
        "agents[I].q0[J], agents[I].dq0[J] or schedule.seed")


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
        return tuple(np.linspace(args[0], args[1], int(args[2])).tolist())
    if len(args) != 3 or args[2] == 0:
        raise ScenarioError(f"--vary {text!r}: range(A, B, STEP) needs STEP != 0")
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
