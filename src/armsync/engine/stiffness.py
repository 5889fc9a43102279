"""``solver.method = "auto"``: the explicit or the stiff path, from the closed loop's fastest
mode at t0.

An explicit method's step is bounded by stability: h |lambda| <= R for the field's
eigenvalues lambda, with R = :data:`EXPLICIT_STABILITY` for Dopri8 (the end of its
stability interval on the negative real axis, computed from diffrax's tableau: |R(z)| <= 1
for -5.17 <= z <= 0). So its step cannot exceed

    h_stab = R / rho,

rho the spectral radius of J = df/dy at (t0, v0) in the first segment, estimated by the
power method on Jacobian-vector products (:data:`POWER_ITERATIONS` of them, forward mode, no
J formed). "auto" takes the stiff path (:data:`STIFF_METHOD`) when rtol is at least
:data:`STIFF_RTOL_MIN`, h_stab is below :data:`STIFF_STEP`, the state is small enough for
the stiff path's dense Jacobian (:data:`armsync.engine.rosenbrock.MAX_DENSE_STATE`) and the
law has no trigger; Dopri8 otherwise.

Why rtol >= 1e-7: at tight tolerances the explicit method's high order wins even where
stability binds it. panda-fig4 (intermittent, its rtol 1e-9): Dopri8 38,002 steps, 20.7 s;
Rodas5P 5,504 steps, 52.7 s (both before the structured Jacobian of
:mod:`armsync.engine.jacobian`). Six Pandas always on at rtol 1e-5 over 10 s: Rodas5P 0.64 s,
Dopri8 at the scenario's rtol 1e-9 35.5 s (docs/solvers.md).

Why 1 ms: that is the step Dopri8 takes for accuracy on the paper's cases at the default
tolerance (paper-fig4: 880 steps over its 1.17 s), which have h_stab = 7 ms (rho = 731 1/s):
below 1 ms the explicit step is set by stability, not by the motion. Six Pandas under
law (28) have rho = 2.4e4 1/s, h_stab = 0.22 ms: over 10 s Dopri8 took 64,256 steps where
Rodas5P took 360 for 5.5e-7 m (benchmarks/p1_stiff.py).

Why Rodas5P: it was the cheapest stiff method at every tolerance measured there that
reaches 1e-6 m (10 s, rtol 1e-5: 0.64 s against ROS34PW2's 1.15 s), and its order 5 suits the
tight tolerances armsync's defaults ask for (rtol 1e-11), where an order-3 method's step
count grows fastest.

Why not with a trigger: a law's event ends the solve and the next one starts with a new
Jacobian and a small first step; on obs-event (102 events in 10 s) the stiff path was
slower than Dopri8 (docs/solvers.md), so "auto" keeps those explicit until that is
measured otherwise.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from armsync.engine.closed_loop import flat_field
from armsync.engine.rosenbrock import MAX_DENSE_STATE

EXPLICIT_METHOD = "dopri8"
STIFF_METHOD = "rodas5p"
EXPLICIT_STABILITY = 5.17
STIFF_STEP = 1e-3
# The stiff path's step count grows fastest as rtol falls (order 5 against Dopri8's 8, and a
# Jacobian per step): below this rtol "auto" stays explicit without estimating anything.
STIFF_RTOL_MIN = 1e-7
# The power method's estimate converges like (|lambda_2| / |lambda_1|)^k in direction but
# its norm ratio is within a few per cent of rho after a few tens of products on these
# fields; the decision compares with a threshold a decade away from every case measured.
POWER_ITERATIONS = 40


@dataclasses.dataclass(frozen=True)
class MethodChoice:
    """What ``"auto"`` chose and why (written into metrics.json under ``solver.choice``).

    Attributes:
        method: the method run.
        spectral_radius: the estimate of rho = max |eig(df/dy)| at t0 [1/s].
        stability_step: EXPLICIT_STABILITY / rho [s], the largest stable explicit step.
        state_size: the number of state entries (the stiff path's Jacobian is that square).
        reason: one sentence.
    """

    method: str
    spectral_radius: float
    stability_step: float
    state_size: int
    reason: str

    def as_dict(self) -> dict:
        """As JSON data (NaN, for what was not estimated, as None)."""
        out = {k: (None if isinstance(v, float) and not np.isfinite(v) else v)
               for k, v in dataclasses.asdict(self).items()}
        return dict(out, stiff_step=STIFF_STEP, stiff_rtol_min=STIFF_RTOL_MIN,
                    explicit_stability=EXPLICIT_STABILITY)


@functools.lru_cache(maxsize=8)
def _compiled_radius():
    def radius(t, v, segment):
        def product(w):
            return jax.jvp(lambda y: flat_field(t, y, segment), (v,), (w,))[1]

        def body(_, carry):
            w, _rho = carry
            jw = product(w)
            norm = jnp.linalg.norm(jw)
            return jnp.where(norm > 0, jw / norm, w), norm

        # A fixed, dense start (every entry non-zero) so that no mode is missed by symmetry.
        w0 = jnp.cos(jnp.arange(v.shape[0], dtype=v.dtype) * 1.234567) + 1.5
        w0 = w0 / jnp.linalg.norm(w0)
        _, rho = jax.lax.fori_loop(0, POWER_ITERATIONS, body, (w0, jnp.zeros((), v.dtype)))
        return rho

    return jax.jit(radius)


def spectral_radius(t0: float, v0, segment) -> float:
    """The power method's estimate of max |eig(df/dy)| at (t0, v0) in ``segment``."""
    rho = float(_compiled_radius()(jnp.asarray(float(t0)), jnp.asarray(v0), segment))
    return rho if np.isfinite(rho) else float("inf")


def choose_method(t0: float, t1: float, v0, segment, *, rtol: float,
                  state_size: int | None = None) -> MethodChoice:
    """The method ``"auto"`` runs for the closed loop of ``segment`` from (t0, v0) to t1 at
    the relative tolerance ``rtol``; ``state_size``: the size of the state the solve
    integrates (default v0's). Below :data:`STIFF_RTOL_MIN` nothing is estimated
    (``spectral_radius`` and ``stability_step`` are NaN)."""
    del t1
    size = int(state_size or np.shape(v0)[-1])
    if rtol < STIFF_RTOL_MIN:
        return MethodChoice(EXPLICIT_METHOD, float("nan"), float("nan"), size,
                            f"rtol {rtol:g} < {STIFF_RTOL_MIN:g}: at tight tolerances the "
                            "explicit path is the faster one (docs/solvers.md)")
    rho = spectral_radius(t0, v0, segment)
    step = EXPLICIT_STABILITY / rho if rho > 0 else float("inf")
    said = f"stable explicit step {step:.3g} s (spectral radius {rho:.3g} 1/s)"
    if step >= STIFF_STEP:
        return MethodChoice(EXPLICIT_METHOD, rho, step, size,
                            f"not stiff: {said} >= {STIFF_STEP:g} s")
    if size > MAX_DENSE_STATE:
        return MethodChoice(EXPLICIT_METHOD, rho, step, size,
                            f"stiff ({said}) but the state has {size} entries > "
                            f"{MAX_DENSE_STATE}, too many for the stiff path's dense Jacobian")
    if type(segment.problem.control).TRIGGERED:
        return MethodChoice(EXPLICIT_METHOD, rho, step, size,
                            f"stiff ({said}) but the law has a trigger: its events restart "
                            "the solve, where the stiff path was measured slower")
    return MethodChoice(STIFF_METHOD, rho, step, size,
                        f"stiff: {said} < {STIFF_STEP:g} s")
