"""How to integrate: the solvers on offer and :class:`SolverOptions`."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np

from armsync.engine.rosenbrock import Rodas4, Rodas5P, Ros34PW2
from armsync.errors import SimulationError

# The explicit solvers run their stages in a plain lax.while_loop rather than diffrax's
# default checkpointed one, which exists for reverse-mode gradients through the solve: it
# traces and lowers 0.2-0.4 s faster for the paper's case and its step is no slower.
# Forward mode (jax.jvp / jacfwd in a few gains, tests/test_forward_mode.py) still works;
# reverse mode would need the checkpointed loops back.
SOLVERS: dict[str, Callable[[], diffrax.AbstractSolver]] = {
    "tsit5": functools.partial(diffrax.Tsit5, scan_kind="lax"),
    "dopri5": functools.partial(diffrax.Dopri5, scan_kind="lax"),
    "dopri8": functools.partial(diffrax.Dopri8, scan_kind="lax"),
    "kvaerno5": diffrax.Kvaerno5,
    # The stiff path (armsync.engine.rosenbrock): L-stable, one exact Jacobian and one LU
    # per step.
    "rodas4": Rodas4,
    "rodas5p": Rodas5P,
    "ros34pw2": Ros34PW2,
}
# "auto": the explicit or the stiff path, chosen per run at t0 (armsync.engine.stiffness).
AUTO = "auto"
METHODS = (AUTO, *SOLVERS)

# "trajectory": states and signals on the save grid; "metrics": only what the metrics need
# (per-agent error, |det J|, effort on the save grid), 3 floats per agent and instant.
SAVE_MODES = ("trajectory", "metrics")

# "rms": diffrax's default RMS norm of the scaled error; "max": the largest component, for
# systems that stack independent runs (an RMS would average one run's error away).
ERROR_NORMS = ("rms", "max")

# The event log is a buffer in the compiled program (per run of a batch): bounded so that a
# typo cannot ask for gigabytes.
MAX_EVENT_LOG = 1_000_000


@dataclasses.dataclass(frozen=True, kw_only=True)
class SolverOptions:
    """How to integrate, and when a run stops.

    Attributes:
        method: ``"auto"`` (the default) or one of ``SOLVERS``. ``"auto"`` runs Dopri8,
            or Rodas5P where the closed loop is stiff at t0
            (:func:`armsync.engine.stiffness.choose_method`). Dopri8: on the paper's six
            cases (exact and damped inverse) it reached 1e-6 m against a Dopri8 1e-13
            reference at the lowest cost of the candidates measured (Tsit5 and Dopri8 at
            rtol 1e-9..1e-11); see docs/solvers.md.
        rtol, atol: local error tolerances of the adaptive controller. With the defaults the
            worst task-space error over those cases was 1.6e-7 m (the sensitive
            ``paper-fig5`` damped run); looser settings gave up to 1.4e-4 m there.
        dt0: first step [s] (None: Hairer's starting-step estimate, two evaluations of the
            field; see :mod:`armsync._initial_step`).
        max_steps: step budget of the whole run; when spent it stops with ``max_steps``.
        singular_threshold: stop with status ``singular`` when |det J_s,i| of an agent
            whose J_i^{-1} the law uses falls to this, or det J_i changes sign. None
            disables the watch. J_s = S_x^{-1} J S_q is J made dimensionless with the length
            ``singular_length`` L: rows of position coordinates divided by L, columns of
            prismatic joints multiplied by L (angles and revolute joints as they are);
            sqrt(det(J_s J_s^T)) for a redundant arm
            (:func:`armsync.engine.closed_loop.jacobian_measure`). The threshold is a pure
            number. With L = 1 m it equals |det J| in SI units (m^2 for the planar 2-link
            position task, m^3 for a 3-joint 3-D position task).
        singular_length: L [m] > 0 of the scaled Jacobian above (default 1 m). An arm's
            characteristic length (its reach) makes one threshold mean the same for arms of
            any size; the saved ``manipulability`` is the same |det J_s|.
        speed_limit: stop with status ``diverged`` when a joint speed is at or above this
            [rad/s] (a level, from t0 on), or the state or the acceleration is not finite.
        desired_limit: stop with status ``desired`` when a component of x_d, x_d' or x_d''
            is at or beyond this (SI units of the task coordinates) or not finite.
        dt_min: stop with status ``stalled`` when the step size the controller asks for
            falls below this [s] (or below 1024 ulps of t) and below the step just made.
        error_norm: ``"rms"`` (default) or ``"max"`` norm of the step's scaled error.
        event_log: how many of a law's events (their times and
            :meth:`~armsync.control.base.AbstractLaw.log_entry`, e.g. messages) a run keeps;
            all are counted. Only laws with a trigger keep any.
    """

    method: str = AUTO
    rtol: float = 1e-11
    atol: float = 1e-13
    dt0: float | None = None
    max_steps: int = 2_000_000
    singular_threshold: float | None = 1e-3
    singular_length: float = 1.0
    speed_limit: float = 1e4
    desired_limit: float = 1e6
    # A legitimate step of these closed loops is at least ~1e-7 s (stiff gains k/M ~ 1e4
    # 1/s, Dopri8's stability interval); 1e-12 s is five decades below, reached within a
    # few hundred steps once the field has a pole (docs/scenarios.md, "When a run stops").
    dt_min: float = 1e-12
    error_norm: str = "rms"
    event_log: int = 4096

    def __post_init__(self):
        if self.error_norm not in ERROR_NORMS:
            raise SimulationError(f"solver.error_norm = {self.error_norm!r}: expected one of "
                                  f"{', '.join(ERROR_NORMS)}")
        if self.method not in METHODS:
            raise SimulationError(
                f"solver.method = {self.method!r}: expected one of {', '.join(METHODS)}"
            )
        for name in ("rtol", "atol", "speed_limit", "desired_limit", "dt_min",
                     "singular_length"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and np.isfinite(v)
                                           and v > 0):
                raise SimulationError(f"solver.{name} = {v!r}: expected a number > 0")
        if self.dt0 is not None and not (np.isfinite(self.dt0) and self.dt0 > 0):
            raise SimulationError(f"solver.dt0 = {self.dt0!r}: expected a number > 0")
        if not (isinstance(self.max_steps, int) and 0 < self.max_steps < 2**31):
            raise SimulationError(f"solver.max_steps = {self.max_steps!r}: expected a positive "
                                  f"integer below 2**31")
        if not (isinstance(self.event_log, int) and 1 <= self.event_log <= MAX_EVENT_LOG):
            raise SimulationError(f"solver.event_log = {self.event_log!r}: expected an integer "
                                  f"in 1..{MAX_EVENT_LOG}")
        th = self.singular_threshold
        if th is not None and not (np.isfinite(th) and th >= 0):
            raise SimulationError(
                f"solver.singular_threshold = {th!r}: expected a number >= 0 (0 or None: off)"
            )

    @property
    def watch(self) -> bool:
        """True when the singular watch is on (a threshold > 0)."""
        return bool(self.singular_threshold)

    def setup(self) -> Setup:
        """What a compiled solve is built for; everything else it reads as values."""
        if self.method == AUTO:
            raise SimulationError("solver.method = 'auto' is resolved per run "
                                  "(armsync.engine.single.resolve_method) before compiling")
        return Setup(method=self.method, error_norm=self.error_norm, watch=self.watch,
                     event_log=self.event_log)

    def limits(self) -> Limits:
        return Limits(rtol=jnp.asarray(float(self.rtol)), atol=jnp.asarray(float(self.atol)),
                      dt0=jnp.asarray(float(self.dt0 or 0.0)),
                      max_steps=jnp.asarray(self.max_steps, jnp.int32),
                      threshold=jnp.asarray(float(self.singular_threshold or 0.0)),
                      speed_limit=jnp.asarray(float(self.speed_limit)),
                      desired_limit=jnp.asarray(float(self.desired_limit)),
                      dt_min=jnp.asarray(float(self.dt_min)))


@dataclasses.dataclass(frozen=True)
class Setup:
    """The options that shape a compiled solve: the solver, the error norm, whether the
    singular watch is on, the size of the event log. One compiled program serves every value of the others
    (:class:`Limits`), so a sweep over tolerances or limits compiles once."""

    method: str
    error_norm: str
    watch: bool
    event_log: int = 4096


class Limits(eqx.Module):
    """The options a compiled solve reads as values (``dt0`` 0: the starting-step
    estimate)."""

    rtol: jnp.ndarray
    atol: jnp.ndarray
    dt0: jnp.ndarray
    max_steps: jnp.ndarray
    threshold: jnp.ndarray
    speed_limit: jnp.ndarray
    desired_limit: jnp.ndarray
    dt_min: jnp.ndarray
