"""A batch varies whatever parameters a law declares in its ``VARIABLE`` (shared or per
agent, by dotted attribute paths), not only k, lambda and c of the pinning law: proved with a
law defined and registered in this file, on the point-mass network of test_plugin_robot."""

import tomllib
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from test_plugin_robot import NETWORK, SOLVER  # registers the point-mass robot

import armsync.engine.batch as batch_module
from armsync.control import LAW_KINDS, PinningControl, register_law
from armsync.engine import Variation, simulate, simulate_batch
from armsync.errors import SimulationError
from armsync.scenario import build_network, load_scenario

# A member of a vmapped batch takes its own adaptive steps, like a single run: the same
# operations in a batched order agree to round-off, which the step-size controller may
# amplify a little over the run. This closed loop is linear and stable (decay rates up to
# ~40 s^-1) and the solver runs at rtol 1e-10, atol 1e-12, so anything above ~1e-12 m
# would be a different computation, not round-off; 1e-9 m leaves a wide margin (measured:
# 6e-15 m).
BATCH_VS_SINGLE_ATOL = 1e-9
# Mode "stack" is one system of B N agents with a max-norm error estimate: its step sequence
# differs from every member's own, each within rtol 1e-10 / atol 1e-12 per step; over 1 s
# of this loop the global error of each is ~1e-9 m at most (measured difference: 4e-12 m),
# while a wrongly tiled or mis-assigned gain moves the states by ~1e-1 m (the members here
# end 0.12 m apart). 1e-8 m is loose enough for other step sequences, tight enough for that.
STACK_VS_VMAP_ATOL = 1e-8


class Tune(eqx.Module):
    """Per-agent multipliers of u_i: ``weights`` is variable, ``fixed`` is not (mode
    "stack" must still tile it to the B N agents)."""

    weights: jnp.ndarray
    fixed: jnp.ndarray


@register_law
class ScaledPinning(PinningControl):
    """Law (28) with u_i scaled by gain_scale * tune.weights_i * tune.fixed_i."""

    gain_scale: float = 1.0
    tune: Tune | None = None

    kind: ClassVar[str] = "scaled-test"
    VARIABLE: ClassVar[dict] = {**PinningControl.VARIABLE, "gain_scale": "shared",
                                "tune.weights": "agent"}

    def torques(self, *args, **kwargs):  # whatever the interface passes, as the parent
        tau, u, s = super().torques(*args, **kwargs)
        factor = self.gain_scale * self.tune.weights * self.tune.fixed
        return tau, [factor * uj for uj in u], s


SCENARIO = 'name = "scaled point masses"' + NETWORK + """
[desired]
x = ["0.3*sin(2*t)", "0.2*cos(t)"]
[control]
law = "continuous"
lambda = 2.0
c = 3.0
pinned = [1, 2]
k = 5.0
[simulation]
t0 = 0.0
t1 = 1.0
""" + SOLVER
FIXED = np.array([1.0, 0.8, 1.2])
B = 3


@pytest.fixture(scope="module")
def case():
    sc = load_scenario(tomllib.loads(SCENARIO))
    base = PinningControl.build(k=5.0, pinned=[1.0, 1.0, 0.0], lam=2.0, c=3.0)
    law = ScaledPinning(**vars(base), gain_scale=jnp.asarray(1.0),
                        tune=Tune(weights=jnp.ones(3), fixed=jnp.asarray(FIXED)))
    return sc, build_network(sc), law


def run_batch(case, variation, **kw):
    sc, network, law = case
    return simulate_batch(network, law, sc.schedule, sc.desired, sc.t_span, variation,
                          q0=sc.q0, dq0=sc.dq0, solver=sc.solver, save_dt=sc.save_dt, **kw)


def run_single(case, law):
    sc, network, _ = case
    return simulate(network, law, sc.schedule, sc.desired, sc.t_span, q0=sc.q0, dq0=sc.dq0,
                    solver=sc.solver, save_dt=sc.save_dt)


def test_the_law_is_registered():
    assert LAW_KINDS["scaled-test"] is ScaledPinning


def test_a_shared_parameter_of_the_law_varies_per_member(case):
    scales = np.array([0.5, 1.0, 2.0])
    res = run_batch(case, Variation(law={"gain_scale": scales}))
    assert [s.code for s in res.status] == ["ok"] * B
    _, _, law = case
    for r, g in enumerate(scales):
        alone = run_single(case, eqx.tree_at(lambda c: c.gain_scale, law, jnp.asarray(g)))
        assert alone.status.code == "ok"
        np.testing.assert_allclose(res.q[r, -1], np.asarray(alone.q)[-1], rtol=0,
                                   atol=BATCH_VS_SINGLE_ATOL)
    # The parameter acts: the members are far apart (not all run with the law's own value).
    assert np.max(np.abs(res.q[0, -1] - res.q[2, -1])) > 1e-2


def test_a_nested_agent_parameter_varies_per_member(case):
    weights = np.array([[1.0, 1.0, 1.0], [0.5, 2.0, 1.0], [2.0, 0.3, 1.0]])
    res = run_batch(case, Variation(law={"tune.weights": weights}))
    _, _, law = case
    r = 2
    alone = run_single(case, eqx.tree_at(lambda c: c.tune.weights, law,
                                         jnp.asarray(weights[r])))
    np.testing.assert_allclose(res.q[r, -1], np.asarray(alone.q)[-1], rtol=0,
                               atol=BATCH_VS_SINGLE_ATOL)


def test_k_through_law_equals_k_alias_and_reuses_the_program(case):
    k = np.array([[5.0, 5.0, 0.0], [10.0, 2.0, 0.0], [1.0, 8.0, 0.0]])
    by_name = run_batch(case, Variation(law={"k": k}))
    by_alias = run_batch(case, Variation(k=k))
    np.testing.assert_array_equal(by_name.q, by_alias.q)
    # Every VARIABLE parameter is on the run axis whichever are varied: one program per law
    # type, so varying another subset compiles nothing.
    assert by_alias.timings["compile_s"] < 0.1
    other = run_batch(case, Variation(lam=np.array([2.0, 3.0, 4.0]),
                                      law={"gain_scale": np.array([1.0, 1.5, 0.5])}))
    assert other.timings["compile_s"] < 0.1
    assert Variation(law={"k": k}).n_runs == B
    np.testing.assert_array_equal(Variation(law={"k": k}).take([0, 2]).law["k"], k[[0, 2]])
    with pytest.raises(SimulationError, match="different run counts"):
        Variation(q0=np.zeros((2, 3, 2)), law={"k": k}).n_runs


@pytest.mark.parametrize("variation, match", [
    (Variation(law={"gain": np.ones(B)}),
     r"variation\.law\['gain'\]: ScaledPinning has no variable parameter 'gain'; its "
     r"VARIABLE allows 'k', 'lam', 'c', 'gain_scale', 'tune\.weights'"),
    (Variation(law={"tune.fixed": np.ones((B, 3))}), r"no variable parameter 'tune\.fixed'"),
    (Variation(law={"gain_scale": np.ones((B, 3))}),
     r"variation\.law\['gain_scale'\] has shape \(3, 3\); expected \(3,\) \(a 'shared'"),
    (Variation(law={"tune.weights": np.ones((B, 2))}),
     r"variation\.law\['tune\.weights'\] has shape \(3, 2\); expected \(3, 3\) \(an 'agent'"),
    (Variation(lam=np.ones(B), law={"lam": np.ones(B)}),
     r"variation\.lam and variation\.law\['lam'\] both set"),
    (Variation(law={"gain_scale": np.array([1.0, np.nan, 1.0])}),
     r"variation\.law\['gain_scale'\] has non-finite entries \(nan at index \(1,\)\)"),
    (Variation(k=np.full((B, 3), np.inf)), r"variation\.k has non-finite entries"),
    (Variation(law={"gain_scale": 2.0}), r"variation\.law\['gain_scale'\] = 2\.0 has shape"),
])
def test_bad_law_variations_are_refused_before_compiling(case, monkeypatch, variation, match):
    def no_compile(*args, **kw):
        raise AssertionError("compiled before validating")

    monkeypatch.setattr(batch_module, "compile_once", no_compile)
    with pytest.raises(SimulationError, match=match):
        run_batch(case, variation)


def test_stack_mode_stacks_agent_parameters_and_refuses_differing_shared_ones(case):
    weights = np.array([[1.0, 1.0, 1.0], [0.5, 2.0, 1.0], [2.0, 0.3, 1.0]])
    k = np.array([[5.0, 5.0, 0.0], [10.0, 2.0, 0.0], [1.0, 8.0, 0.0]])
    variation = Variation(k=k, law={"tune.weights": weights})
    vmap = run_batch(case, variation, mode="vmap")
    stack = run_batch(case, variation, mode="stack")
    assert [s.code for s in stack.status] == ["ok"] * B
    np.testing.assert_allclose(stack.q, vmap.q, rtol=0, atol=STACK_VS_VMAP_ATOL)
    # Equal shared values are fine in stack mode; differing ones are not.
    same = run_batch(case, Variation(k=k, law={"gain_scale": np.full(B, 1.5)}), mode="stack")
    assert [s.code for s in same.status] == ["ok"] * B
    with pytest.raises(SimulationError, match="mode 'stack' needs the same gain_scale for "
                                              "every run.*use mode 'vmap'"):
        run_batch(case, Variation(law={"gain_scale": np.array([1.0, 2.0, 1.0])}),
                  mode="stack")
