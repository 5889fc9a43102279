"""The [control] table of a scenario file, checked whole: every problem of its common
fields in one list, with stand-ins for the fields that failed so that the law can still
check its own keys (its subtables) and report their problems in the same error
(:func:`armsync.scenario.schema.scenario_from_dict`)."""

from __future__ import annotations

import re
from collections.abc import Mapping

import numpy as np

from armsync.control import LAW_KINDS
from armsync.control.pinning import INVERSES, SLIDING_FORMS
from armsync.errors import ArmsyncError, ScenarioError
from armsync.graph import Digraph
from armsync.scenario.sections import (CONTROL_KEYS, DEFAULT_DAMPING, GAIN_MAX, read_number,
                                       read_vector)
from armsync.validate import FAILED, Problems, raise_listing, unknown_keys

__all__ = ["control_draft", "control_fields"]


def control_fields(data, graph: Digraph) -> dict:
    """The [control] table, validated: the keyword arguments of ``schema.ControlSpec``.
    Raises one ScenarioError listing every problem of the table (:func:`control_draft`);
    the law's own keys (``options``) are checked by the law, once the spec is built."""
    fields, problems = control_draft(data, graph)
    raise_listing(problems, error=ScenarioError)
    return fields


# Stand-ins for common fields that failed, so that the law can still check its own keys
# (its subtables) and report their problems with the table's: c = 0 and every agent
# pinned are the values no law refuses (the observer law needs c = 0 and every agent
# reached from a pinned one).
_STAND_INS = dict(lam=1.0, c=0.0, inverse="exact", damping=DEFAULT_DAMPING, sliding="error")


# lam is the Python name of lambda (a keyword): ControlSpec.lam, PinningControl.lam; the
# scenario (and every file and CLI line) says lambda.
_PYTHON_SPELLING = ("control.lam: unknown field (did you mean 'lambda'?): the scenario's key "
                    "is lambda, the paper's symbol; lam is only its Python name "
                    "(ControlSpec.lam), lambda being a Python keyword")


def control_draft(data, graph: Digraph) -> tuple[dict | None, list[str]]:
    """The [control] table checked whole: (the keyword arguments of ``schema.ControlSpec``,
    with a stand-in where a field failed; None when the table or its law is unusable,
    the list of every problem found, one message each). Each field is checked on its own,
    so one error reports them all; ``k`` is checked only when the pinned agents are known."""
    table = data.get("control")
    law = table.get("law", "intermittent") if isinstance(table, Mapping) else "intermittent"
    if law not in LAW_KINDS:
        return None, [f"control.law = {law!r}: expected one of "
                      f"{', '.join(sorted(LAW_KINDS))}"]
    if not isinstance(table, Mapping):
        return None, [f"control = {table!r}: expected a table" if "control" in data
                      else "control: missing; it is required"]
    own_keys = LAW_KINDS[law].TABLE_KEYS
    c = dict(table)
    problems = Problems()
    problems.add([_PYTHON_SPELLING if m.startswith("control.lam:") else m
                  for m in unknown_keys(c, "control", CONTROL_KEYS | own_keys)])
    n = graph.n_agents
    fields = dict(law=law, options={key: c[key] for key in own_keys if key in c})
    fields["lam"] = problems.attempt(read_number, c, "lambda", "control", gt=0, le=GAIN_MAX)
    fields["c"] = problems.attempt(read_number, c, "c", "control", ge=0, le=GAIN_MAX)
    mask = problems.attempt(_pinned_mask, c, graph)
    k = problems.attempt(_gains, c, n, law, None if mask is FAILED else mask)
    inverse = c.get("inverse", "exact")
    if inverse not in INVERSES:
        problems.add([f"control.inverse = {inverse!r}: expected one of {INVERSES}"])
        inverse = FAILED
    fields["inverse"] = inverse
    fields["damping"] = problems.attempt(read_number, c, "damping", "control",
                                         default=DEFAULT_DAMPING, gt=0)
    sliding = c.get("sliding", "error")
    if sliding not in SLIDING_FORMS:
        problems.add([f"control.sliding = {sliding!r}: expected one of "
                      f"{', '.join(SLIDING_FORMS)}"])
        sliding = FAILED
    fields["sliding"] = sliding
    for key, value in _STAND_INS.items():
        if fields[key] is FAILED:
            fields[key] = value
    mask = np.ones(n, dtype=bool) if mask is FAILED else mask
    feedback = np.ones(n, dtype=bool) if LAW_KINDS[law].FEEDBACK_EVERY_AGENT else mask
    k = np.ones(n) if k is FAILED else k
    fields.update(k=k * feedback, pinned=mask)
    # A misspelt key ("lamda", did you mean 'lambda'?) is one problem, not also "missing".
    meant = {f"control.{m.group(1)}: missing" for m in
             (re.search(r"did you mean '(\w+)'", p) for p in problems.messages) if m}
    return fields, [p for p in problems.messages if not p.startswith(tuple(meant))]


def _pinned_mask(c: Mapping, graph: Digraph) -> np.ndarray:
    """(N,) bool: the pinned agents, from ``control.pinned`` or ``control.pin_count``."""
    n = graph.n_agents
    if ("pinned" in c) == ("pin_count" in c):
        raise ScenarioError(
            "control: give exactly one of pinned (a list of agents) or pin_count "
            "(chooses agents in the order of Remark 4.1)"
        )
    if "pin_count" in c:
        count = c["pin_count"]
        if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= n:
            raise ScenarioError(f"control.pin_count = {count!r}: expected an integer in 1..{n}")
        try:
            return np.asarray(graph.pin(count, field="control.pin_count"), dtype=bool)
        except ArmsyncError as exc:
            raise ScenarioError(str(exc)) from exc
    pins = c["pinned"]
    if not isinstance(pins, list) or not pins or any(
        isinstance(p, bool) or not isinstance(p, int) for p in pins
    ):
        raise ScenarioError(f"control.pinned = {pins!r}: expected a list of agent numbers")
    mask = np.zeros(n, dtype=bool)
    for p in pins:
        if not 1 <= p <= n:
            raise ScenarioError(f"control.pinned: agent {p} is out of range 1..{n}")
        if mask[p - 1]:
            raise ScenarioError(f"control.pinned: agent {p} is listed twice")
        mask[p - 1] = True
    return mask


def _gains(c: Mapping, n: int, law: str, mask) -> np.ndarray:
    """(N,) the gains k_i of ``control.k`` (a scalar: each agent's), checked against the
    pinned agents ``mask`` (None when they are unknown: only the values are checked)."""
    if "k" not in c:
        raise ScenarioError("control.k: missing; give a gain (scalar or one per agent)")
    if isinstance(c["k"], list):
        k = read_vector(c["k"], "control.k", n)
    else:
        k = np.full(n, read_number(c, "k", "control", gt=0, le=GAIN_MAX))  # each pinned
    # Agents that apply their gain: the pinned ones, or all of them for a law whose every
    # agent tracks a reference of its own (the observer law).
    # Unknown pinned agents (``mask`` None): only k >= 0 is checked, or k > 0 for all.
    every = LAW_KINDS[law].FEEDBACK_EVERY_AGENT
    feedback = (np.ones(n, dtype=bool) if every else
                np.zeros(n, dtype=bool) if mask is None else mask)
    problems = []
    for i in range(n):
        if k[i] > GAIN_MAX:
            problems.append(f"control.k[{i + 1}] = {k[i]:g}: expected a number <= "
                            f"{GAIN_MAX:g}")
        elif k[i] < 0 or (feedback[i] and k[i] <= 0):
            pinned = mask is not None and mask[i]
            need = ("> 0 (agent is pinned)" if pinned else "> 0 (every agent tracks its "
                    "own estimate)") if feedback[i] else ">= 0"
            problems.append(f"control.k[{i + 1}] = {k[i]:g}: expected {need}")
    raise_listing(problems, error=ScenarioError)
    return k
