"""The stiff path: Rosenbrock methods (linearly implicit Runge-Kutta) as diffrax solvers.

One step of size h from (t0, y0) solves, for the stages i = 1..s (Hairer and Wanner,
*Solving Ordinary Differential Equations II*, 2nd ed., IV.7, eq. (7.25), the form without
matrix-vector products):

    (I / (h gamma) - J) u_i = f(t0 + alpha_i h, y0 + sum_j a_ij u_j)
                              + sum_j (c_ij / h) u_j + gamma_i h df/dt(t0, y0)

    y1 = y0 + sum_i m_i u_i,        error estimate  sum_i (m_i - mhat_i) u_i

with J = df/dy(t0, y0) exact (forward-mode, one Jacobian and one LU factorisation per step,
every stage a pair of triangular solves). Because the linear system is solved exactly, no
Newton iteration can fail to converge: the only rejections are those of the error test.
That is what sank diffrax's Kvaerno5 here (docs/solvers.md): each of its implicit stages is
a chord iteration (at most 10, on the Jacobian of the step's start, to the integration's
own tolerance) that gives up when it contracts slowly, and on these strongly nonlinear
loops (M(q)^-1 and the inverse kinematics change within a step) more than half of all
steps were rejected for an iteration that gave up.

The methods are stiffly accurate and L-stable: a mode with h |lambda| >> 1 is damped to
zero in one step, so the step size is set by the accuracy of the slow motion, not by the
fast decay of the tracking error under high gains.

Dense output is the cubic Hermite interpolant of (y0, f0, y1, f1), as for diffrax's
Kvaerno solvers (entries that are not finite, a law's pending times at inf, held); the
events (stops, the law's triggers) are located on it.

The solver works on the engine's flat state (one 1-D array). J is formed densely, D x D for
a state of D numbers: cheap for the networks the stiff path is for (six 7-joint arms: D =
90, a 90 x 90 LU), quadratic in memory and cubic in work beyond a few thousand numbers;
:data:`MAX_DENSE_STATE` bounds it and ``solver.method = "auto"`` stays explicit above it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np

# The largest flat state (numbers) whose Jacobian the stiff path forms and factors densely:
# 4,096^2 float64 is 128 MB and an LU of ~2e10 flops per step (seconds on 2 cores).
MAX_DENSE_STATE = 4096


@dataclasses.dataclass(frozen=True)
class RosenbrockTableau:
    """A Rosenbrock method in the form of the module docstring.

    Attributes:
        gamma: the diagonal gamma_ii (the same for every stage).
        a, c: (s, s) strictly lower triangular.
        alpha: (s,) the stage times' fractions of h.
        gammas: (s,) gamma_i = sum_j gamma_ij, the coefficients of df/dt.
        m, m_hat: (s,) the solution and the embedded solution.
        order: the order of y1 (the embedded solution has order - 1).
    """

    gamma: float
    a: np.ndarray
    c: np.ndarray
    alpha: np.ndarray
    gammas: np.ndarray
    m: np.ndarray
    m_hat: np.ndarray
    order: int

    @property
    def stages(self) -> int:
        return len(self.m)


def _lower(rows) -> np.ndarray:
    """Rows of a strictly lower triangle (lengths 1..s-1) as an (s, s) array."""
    s = len(rows) + 1
    out = np.zeros((s, s))
    for i, row in enumerate(rows, start=1):
        out[i, :i] = row
    return out


# Rodas4: Hairer and Wanner, Solving ODEs II, IV.7, Table 7.2 (the coefficients of their
# RODAS code, in the transformed form above). Order 4(3), 6 stages, L-stable, stiffly
# accurate.
_RODAS4_LAST = [1.221224509226641, 6.019134481288629, 12.53708332932087,
                -0.6878860361058950]
RODAS4 = RosenbrockTableau(
    gamma=0.25,
    a=_lower([[1.544], [0.9466785280815826, 0.2557011698983284],
              [3.314825187068521, 2.896124015972201, 0.9986419139977817],
              _RODAS4_LAST, _RODAS4_LAST + [1.0]]),
    c=_lower([[-5.6688], [-2.430093356833875, -0.2063599157091915],
              [-0.1073529058151375, -9.594562251023355, -20.47028614809616],
              [7.496443313967647, -10.24680431464352, -33.99990352819905, 11.70890893206160],
              [8.083246795921522, -7.981132988064893, -31.52159432874371, 16.31930543123136,
               -6.058818238834054]]),
    alpha=np.array([0.0, 0.386, 0.21, 0.63, 1.0, 1.0]),
    gammas=np.array([0.25, -0.1043, 0.1035, -0.0362, 0.0, 0.0]),
    m=np.array(_RODAS4_LAST + [1.0, 1.0]),
    m_hat=np.array(_RODAS4_LAST + [1.0, 0.0]),
    order=4,
)

# Rodas5P: G. Steinebach, "Construction of Rosenbrock-Wanner method Rodas5P and numerical
# benchmarks within the Julia Differential Equations package", BIT 63 (2023) 27; the
# coefficients of OrdinaryDiffEq.jl's Rodas5P tableau. Order 5(4), 8 stages, L-stable,
# stiffly accurate.
_RODAS5P_LAST = [-7.502846399306121, 2.561846144803919, -11.627539656261098,
                 -0.18268767659942256, 0.030198172008377946]
RODAS5P = RosenbrockTableau(
    gamma=0.21193756319429014,
    a=_lower([[3.0], [2.849394379747939, 0.45842242204463923],
              [-6.954028509809101, 2.489845061869568, -10.358996098473584],
              [2.8029986275628964, 0.5072464736228206, -0.3988312541770524,
               -0.04721187230404641],
              _RODAS5P_LAST, _RODAS5P_LAST + [1.0], _RODAS5P_LAST + [1.0, 1.0]]),
    c=_lower([[-14.155112264123755], [-17.97296035885952, -2.859693295451294],
              [147.12150275711716, -1.41221402718213, 71.68940251302358],
              [165.43517024871676, -0.4592823456491126, 42.90938336958603,
               -5.961986721573306],
              [24.854864614690072, -3.0009227002832186, 47.4931110020768,
               5.5814197821558125, -0.6610691825249471],
              [30.91273214028599, -3.1208243349937974, 77.79954646070892, 34.28646028294783,
               -19.097331116725623, -28.087943162872662],
              [37.80277123390563, -3.2571969029072276, 112.26918849496327, 66.9347231244047,
               -40.06618937091002, -54.66780262877968, -9.48861652309627]]),
    alpha=np.array([0.0, 0.6358126895828704, 0.4095798393397535, 0.9769306725060716,
                    0.4288403609558664, 1.0, 1.0, 1.0]),
    gammas=np.array([0.21193756319429014, -0.42387512638858027, -0.3384627126235924,
                     1.8046452872882734, 2.325825639765069, 0.0, 0.0, 0.0]),
    m=np.array(_RODAS5P_LAST + [1.0, 1.0, 1.0]),
    m_hat=np.array(_RODAS5P_LAST + [1.0, 1.0, 0.0]),
    order=5,
)


class HeldHermiteInterpolation(diffrax.ThirdOrderHermitePolynomialInterpolation):
    """The cubic Hermite interpolant of (y0, f0 h, y1, f1 h), with every entry that is not
    finite at both ends held at y0. The laws' states keep pending times at inf (a message
    not yet due); the plain interpolant's 2 y0 - 2 y1 makes them NaN between the ends, and
    the event search on the dense output then fails ("root not contained")."""

    def __init__(self, *, t0, t1, y0, y1, k0, k1):
        finite = jnp.isfinite(y0) & jnp.isfinite(y1) & jnp.isfinite(k0) & jnp.isfinite(k1)

        def clean(a):
            return jnp.where(finite, a, 0.0)

        super().__init__(t0=t0, t1=t1, y0=clean(y0), y1=clean(y1), k0=clean(k0),
                         k1=clean(k1))
        held = jnp.stack([jnp.zeros_like(y0), jnp.zeros_like(y0), jnp.zeros_like(y0), y0])
        self.coeffs = jnp.where(finite, self.coeffs, held)


class AbstractRosenbrock(diffrax.AbstractAdaptiveSolver):
    """A Rosenbrock method on a 1-D state with a dense, exact Jacobian (module docstring).

    Only for ODE terms (``diffrax.ODETerm``) whose state is one 1-D array, as the engine's
    flat state is.

    Attributes:
        linearisation: ``linearisation(terms, t, y, args)`` -> (f, df/dt, df/dy) at (t, y),
            df/dy a (D, D) matrix; None: forward mode, column by column. The engine passes
            one that uses the network's structure
            (:func:`armsync.engine.jacobian.closed_loop_linearisation`).
    """

    linearisation: Callable | None = eqx.field(default=None, static=True)

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar = HeldHermiteInterpolation.from_k
    tableau: ClassVar[RosenbrockTableau]

    def order(self, terms):
        return self.tableau.order

    def init(self, terms, t0, t1, y0, args):
        if jnp.ndim(y0) != 1:
            raise ValueError(f"{type(self).__name__} integrates one 1-D state; got shape "
                             f"{jnp.shape(y0)}")
        return None

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)

    def linearise(self, terms, t, y, args):
        """(f, df/dt, df/dy) at (t, y): :attr:`linearisation`, or forward mode."""
        if self.linearisation is None:
            f0, f_t = _time_derivative(terms, t, y, args)
            return f0, f_t, _jacobian(terms, t, y, args)
        return self.linearisation(terms, t, y, args)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del made_jump
        f0, f_t, jac = self.linearise(terms, t0, y0, args)
        y1, y_error, dense_info = _rosenbrock_step(self.tableau, terms, t0, t1, y0, args, jac,
                                                   f0, f_t)
        return y1, y_error, dense_info, solver_state, diffrax.RESULTS.successful


class AbstractRosenbrockW(AbstractRosenbrock):
    """A Rosenbrock-W method: its order conditions hold for any matrix in place of J, so
    one Jacobian serves several steps (Hairer and Wanner II, IV.7, "W-methods"; Rang and
    Angermann 2005). Only the LU of W = I/(h gamma) - J is redone every step (h changes).

    J is formed at the start of each solve (each segment between switching instants,
    where the field changes), after every jump (a law event), once it is
    :attr:`jacobian_age` accepted steps old, and whenever a step made with an older J
    fails the error test (``error_ratio`` > 1): that step is then redone at once with a
    fresh J (Shampine's rule: refresh on rejection). The retry happens inside the step
    because diffrax keeps only an accepted step's solver state.

    Attributes:
        jacobian_age: the most accepted steps one J serves.
        error_ratio: ``error_ratio(y0, y1, y_error, args)``, the controller's scaled error
            norm (<= 1 passes), or None: then J is refreshed only by age and jumps.
    """

    jacobian_age: int = eqx.field(default=10, static=True)
    error_ratio: Callable | None = eqx.field(default=None, static=True)

    def init(self, terms, t0, t1, y0, args):
        super().init(terms, t0, t1, y0, args)
        return self.linearise(terms, t0, y0, args)[2], jnp.zeros((), jnp.int32)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        jac, age = solver_state
        tab = self.tableau

        def fresh():
            f0, f_t, new = self.linearise(terms, t0, y0, args)
            return (new, jnp.zeros((), jnp.int32),
                    *_rosenbrock_step(tab, terms, t0, t1, y0, args, new, f0, f_t))

        def reuse():
            out = _rosenbrock_step(tab, terms, t0, t1, y0, args, jac)
            if self.error_ratio is None:
                return (jac, age, *out)
            # The step failed with an old J: redo it with a new one (lax.cond runs one
            # branch; under vmap, in a batch, both).
            return jax.lax.cond(self.error_ratio(y0, out[0], out[1], args) > 1,
                                fresh, lambda: (jac, age, *out))

        stale = jnp.logical_or(made_jump, age >= self.jacobian_age)
        jac, age, y1, y_error, dense_info = jax.lax.cond(stale, fresh, reuse)
        return y1, y_error, dense_info, (jac, age + 1), diffrax.RESULTS.successful


def _jacobian(terms, t, y, args):
    """df/dy at (t, y) by forward mode: one column per state entry."""
    return jax.jacfwd(lambda yy: terms.vf(t, yy, args))(y)


def _time_derivative(terms, t, y, args):
    """(f, df/dt) at (t, y) in one forward-mode pass in t."""
    return jax.jvp(lambda tt: terms.vf(tt, y, args), (t,), (jnp.ones_like(t),))


def _rosenbrock_step(tab: RosenbrockTableau, terms, t0, t1, y0, args, jac, f0=None, f_t=None):
    """One step of the module docstring's scheme with the matrix ``jac`` for J, and
    f(t0, y0), df/dt(t0, y0) (computed when not given); returns (y1, error estimate,
    dense-output information)."""
    dtype = y0.dtype
    h = terms.contr(t0, t1)

    def field(t, y):
        return terms.vf(t, y, args)

    if f0 is None:
        f0, f_t = _time_derivative(terms, t0, y0, args)
    w = jnp.eye(y0.shape[0], dtype=dtype) / (h * tab.gamma) - jac
    lu = jsl.lu_factor(w)
    a = jnp.asarray(tab.a, dtype)
    c = jnp.asarray(tab.c, dtype)
    alpha = jnp.asarray(tab.alpha, dtype)
    gammas = jnp.asarray(tab.gammas, dtype)

    def stage(u, i):
        # Stage i reads only the stages before it (a, c strictly lower triangular).
        f = field(t0 + alpha[i] * h, y0 + a[i] @ u)
        rhs = f + (c[i] @ u) / h + (gammas[i] * h) * f_t
        return u.at[i].set(jsl.lu_solve(lu, rhs)), None

    first = jsl.lu_solve(lu, f0 + (gammas[0] * h) * f_t)  # alpha_1 = 0: f0 itself
    u0 = jnp.zeros((tab.stages, y0.shape[0]), dtype).at[0].set(first)
    u, _ = jax.lax.scan(stage, u0, jnp.arange(1, tab.stages))
    m = jnp.asarray(tab.m, dtype)
    y1 = y0 + m @ u
    y_error = (m - jnp.asarray(tab.m_hat, dtype)) @ u
    f1 = field(t1, y1)
    return y1, y_error, dict(y0=y0, y1=y1, k=jnp.stack([f0 * h, f1 * h]))


class Rodas4(AbstractRosenbrock):
    """Rodas4 (Hairer and Wanner): order 4(3), 6 stages, L-stable."""

    tableau: ClassVar[RosenbrockTableau] = RODAS4


class Rodas5P(AbstractRosenbrock):
    """Rodas5P (Steinebach 2023): order 5(4), 8 stages, L-stable."""

    tableau: ClassVar[RosenbrockTableau] = RODAS5P


# ROS34PW2: J. Rang and L. Angermann, "New Rosenbrock W-methods of order 3 for partial
# differential algebraic equations of index 1", BIT 45 (2005) 761-787; coefficients of
# OrdinaryDiffEq.jl's ROS34PW2 tableau. Order 3(2) for any W, 4 stages, L-stable,
# stiffly accurate.
_ROS34PW2_LAST = [4.18476048231916, -0.28519201735549593, 2.294280360279042]
ROS34PW2 = RosenbrockTableau(
    gamma=0.435866521508459,
    a=_lower([[2.0], [1.4192173174557647, -0.2592322116729697], _ROS34PW2_LAST]),
    c=_lower([[-4.588560720558084], [-4.18476048231916, 0.28519201735549593],
              [-6.368179200128359, -6.795620944466837, 2.8700986043310563]]),
    alpha=np.array([0.0, 0.871733043016918, 0.7315799577888524, 1.0]),
    gammas=np.array([0.435866521508459, -0.435866521508459, -0.4133333762338865, 0.0]),
    m=np.array(_ROS34PW2_LAST + [1.0]),
    m_hat=np.array(_ROS34PW2_LAST + [1.0])
    - np.array([0.2777499476479681, -1.4032398951759992, 1.7726301276675507, 0.5]),
    order=3,
)


class Ros34PW2(AbstractRosenbrockW):
    """ROS34PW2 (Rang and Angermann 2005): a W-method of order 3(2), 4 stages, L-stable;
    one Jacobian per :attr:`jacobian_age` steps."""

    tableau: ClassVar[RosenbrockTableau] = ROS34PW2
