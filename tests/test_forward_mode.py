"""Derivatives through the compiled solve (DESIGN: gradients through the simulation, for gain
tuning). The solve runs plain while loops (diffrax ``ForwardMode``, ``scan_kind="lax"``),
which support forward mode: jax.jvp with respect to a gain, checked against a central
difference of two solves."""


import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import armsync.engine.single as sim
from armsync.scenario import load_scenario, run_scenario
from armsync.scenario.run import replace_solver

# Central difference step in c (c = 8). Its truncation error is h^2 |q'''| / 6 (about 1e-9
# here) and each solve's own error is at most about rtol = 1e-10 per unit, which a
# difference quotient divides by 2h: 5e-7 at worst. Measured: 7e-9 rad.
FD_STEP = 1e-4
FD_ATOL = 1e-6  # rad per unit of c


def test_jvp_in_the_coupling_gain_matches_a_central_difference(monkeypatch):
    captured = {}
    original = sim.compile_once

    def capture(fn, *args, key=()):
        captured["solve"], captured["args"] = fn, args
        return original(fn, *args, key=key)

    monkeypatch.setattr(sim, "compile_once", capture)
    sc = load_scenario("paper-continuous").with_inverse("damped")
    sc = replace_solver(sc.replace({"simulation.t0": 0.0, "simulation.t1": 1.0,
                                    "output.settle_time": 0.5}), rtol=1e-10,
                        atol=1e-12)
    run_scenario(sc)
    solve, (problem, v0, ts, segment_ends, limits) = captured["solve"], captured["args"]

    def final_angles(c):
        varied = eqx.tree_at(lambda a: a.control.c, problem, c)
        # the joint angles: the first N n entries of the flat final state
        n_angles = problem.network.n_agents * problem.network.n_dof
        return solve(varied, v0, ts, segment_ends, limits)[2][:n_angles]

    c0 = jnp.asarray(problem.control.c, dtype=float)
    _, tangent = jax.jvp(final_angles, (c0,), (jnp.ones_like(c0),))
    central = (final_angles(c0 + FD_STEP) - final_angles(c0 - FD_STEP)) / (2 * FD_STEP)
    assert np.max(np.abs(central)) > 0.01  # the gain matters: the comparison has content
    np.testing.assert_allclose(tangent, central, atol=FD_ATOL, rtol=0)
