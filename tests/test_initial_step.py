"""The starting step size (Hairer, Norsett & Wanner I, Sec. II.4)."""

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest
from diffrax import Dopri8, ODETerm
from diffrax._step_size_controller.pid import _select_initial_step

from armsync._initial_step import initial_step

# Same algorithm, same floating-point operations up to their order: agreement to a few ulps.
SAME_ALGORITHM_RTOL = 1e-12


def _linear_field(t, y, a):
    return a @ y + jnp.sin(t)


@pytest.mark.parametrize("norm", [optx.rms_norm, optx.max_norm])
@pytest.mark.parametrize("rtol, atol", [(1e-9, 1e-11), (1e-6, 1e-8)])
def test_matches_diffrax_on_a_bare_ode_term(norm, rtol, atol):
    """diffrax's own estimate (it runs only for an unwrapped ODETerm) is the independent
    implementation; a stiff linear system with a forcing term and a non-zero start."""
    rng = np.random.default_rng(3)
    a = jnp.asarray(-np.diag([1.0, 30.0, 2400.0]) + 0.3 * rng.standard_normal((3, 3)))
    y0 = jnp.asarray([0.4, -1.2, 2.0])
    order = Dopri8().error_order(ODETerm(_linear_field))
    ours, f0 = initial_step(_linear_field, 0.2, y0, a, order=order, rtol=rtol, atol=atol,
                            norm=norm, t_end=10.0)
    np.testing.assert_array_equal(f0, _linear_field(0.2, y0, a))
    theirs = _select_initial_step(ODETerm(_linear_field), 0.2, y0, a,
                                  lambda term, t, y, args: term.vf(t, y, args), order, rtol,
                                  atol, norm)
    assert float(ours) == pytest.approx(float(theirs), rel=SAME_ALGORITHM_RTOL)
    assert 0 < float(ours) < 1.0


def test_is_clipped_to_the_interval():
    h, _ = initial_step(lambda t, y, a: 0.0 * y, 0.0, jnp.ones(2), None, order=9, rtol=1e-3,
                        atol=1e-3, norm=optx.rms_norm, t_end=1e-7)
    assert float(h) == pytest.approx(1e-7)


def test_an_overflowing_trial_state_falls_back_to_the_euler_scale():
    def field(t, y, args):  # finite at y0, inf anywhere else
        return jnp.where(jnp.all(y == 1.0), -jnp.ones_like(y), jnp.inf)

    h = jax.jit(lambda: initial_step(field, 0.0, jnp.ones(3), None, order=9, rtol=1e-6,
                                     atol=1e-8, norm=optx.rms_norm, t_end=5.0)[0])()
    sc = 1e-8 + 1e-6
    assert np.isfinite(float(h))
    assert float(h) == pytest.approx(0.01 * (1 / sc) / (1 / sc))


def test_the_field_is_traced_once():
    """Both evaluations go through one loop body, so a large field is compiled once (a
    second copy cost about 0.3 s of compile time on the paper's case)."""
    traces = []

    def field(t, y, args):
        traces.append(t)
        return -y

    h = jax.jit(lambda: initial_step(field, 0.0, jnp.ones(3), None, order=9, rtol=1e-6,
                                     atol=1e-8, norm=optx.rms_norm, t_end=5.0)[0])()
    assert len(traces) == 1
    assert 0 < float(h) <= 5.0
