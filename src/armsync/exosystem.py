"""The leader as a linear exosystem: w' = S w, x_d = C w (``[desired] kind = "exosystem"``).

The trajectory is x_d(t) = C expm(S (t - t0)) w0. S must be marginally stable: every
eigenvalue has Re <= 0 and those on the imaginary axis are semisimple, so w stays bounded
(a sum of sinusoids and constants, plus decaying modes). A receiver that runs the same model
(``predictor = "model"``) predicts x_d exactly from one message of w.

:func:`sinusoids` writes a sum of sinusoids x_k(t) = o_k + sum_j a_kj sin(omega_j t +
phi_kj), the paper's x_d = (2 sin(3t + 1), cos(2t + 6)) among them, as one exosystem with
w = (1, sin omega_1 t, cos omega_1 t, ...): d/dt (sin, cos) = omega (cos, -sin).
:func:`fit_sinusoids` finds the a_kj, phi_kj of expressions in t by least squares at given
frequencies, at random instants over a window of at least FIT_MIN_SPAN s and FIT_PERIODS
periods of the slowest, and refuses them when the fit is not exact at other random instants
of that window, or when float64 times there cannot resolve a frequency's phase.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from armsync.errors import ExpressionError

# A fit of x_d by sinusoids is exact when its worst residual is below this, relative to the
# largest sample (float64 least squares on a well-conditioned basis reaches ~1e-14), or
# below the round-off of float64 time when that is larger (ROUNDOFF_MARGIN, below).
FIT_RTOL = 1e-9
# The fit window [t0, t0 + span]: FIT_PERIODS periods of the slowest frequency and at least
# FIT_MIN_SPAN seconds, so that content slower than the frequencies given (sin(t) for
# omega = 1e6) is seen: 100 s is ten times the built-in scenarios' 10 s horizon, and over it
# a sinusoid down to omega ~1e-9 rad/s moves x_d by more than FIT_RTOL of its size.
FIT_PERIODS = 4
FIT_MIN_SPAN = 100.0
# The fit and its check use instants drawn uniformly on the window (seeded, so a command
# gives the same table every time): random instants alias no frequency, as a grid of
# spacing h aliases 2 pi / h, so even omega far above the sampling rate is seen as it is.
FIT_SEED, CHECK_SEED = 0, 1
# sin(omega t) of a float64 t carries a phase round-off of about omega |t| eps (t itself is
# rounded to eps |t| / 2 and so is the product). Above PHASE_TOL the sinusoid is not known
# to 1e-6 of its amplitude at every instant of the window (1 um on a 1 m trajectory, below
# any tracking error this project reports): such a frequency is refused. Below it, the
# exactness check allows ROUNDOFF_MARGIN x that round-off per frequency (t's rounding, the
# product's, and the expression's own sum of phase and omega t, each up to eps/2 of it).
PHASE_TOL = 1e-6
ROUNDOFF_MARGIN = 4.0
# The most frequencies one exosystem may hold: w has 2 states per frequency (and one for the
# offsets), so S is (2F + 1) x (2F + 1) and every observer agent integrates 2F + 1 estimates;
# the fit solves for 2F + 1 coefficients per coordinate from its 4001 samples (50 keeps them
# 40 times oversampled). 1,000 frequencies took 24 s and wrote a 2001 x 2001 S.
MAX_FREQUENCIES = 50
# Eigenvalues with |Re| below this count as on the imaginary axis; an eigenvector basis
# with a condition number above MAX_CONDITION marks a Jordan block (not semisimple).
AXIS_TOL = 1e-9
MAX_CONDITION = 1e8


class Exosystem(eqx.Module):
    """x_d(t) = C expm(S (t - t0)) w0, with the interface of
    :class:`armsync.desired.Trajectory` (``position``, ``evaluate``, ``check_finite``, no
    named parameters)."""

    S: jnp.ndarray
    C: jnp.ndarray
    w0: jnp.ndarray
    t0: jnp.ndarray
    params: jnp.ndarray
    param_names: tuple = eqx.field(static=True, default=())
    expressions: tuple | None = eqx.field(static=True, default=None)

    @classmethod
    def build(cls, S, C, w0, t0: float = 0.0, field: str = "desired") -> Exosystem:
        """Validated: S (k, k) marginally stable, C (m, k), w0 (k,), all finite."""
        S = np.asarray(S, dtype=float)
        C = np.asarray(C, dtype=float)
        w0 = np.asarray(w0, dtype=float)
        if S.ndim != 2 or S.shape[0] != S.shape[1] or S.shape[0] < 1:
            raise ExpressionError(f"{field}.S has shape {S.shape}: expected a square matrix")
        k = S.shape[0]
        if C.ndim != 2 or C.shape[1] != k:
            raise ExpressionError(f"{field}.C has shape {C.shape}: expected (m, {k}), one row "
                                  "per task coordinate")
        if w0.shape != (k,):
            raise ExpressionError(f"{field}.w0 has shape {w0.shape}: expected ({k},)")
        for name, a in (("S", S), ("C", C), ("w0", w0)):
            if not np.all(np.isfinite(a)):
                raise ExpressionError(f"{field}.{name} has non-finite entries")
        check_marginally_stable(S, f"{field}.S")
        return cls(S=jnp.asarray(S), C=jnp.asarray(C), w0=jnp.asarray(w0),
                   t0=jnp.asarray(float(t0)), params=jnp.zeros(0))

    @property
    def dim(self) -> int:
        return int(self.C.shape[0])

    @property
    def state_dim(self) -> int:
        return int(self.S.shape[0])

    def state(self, t) -> jax.Array:
        """w(t) = expm(S (t - t0)) w0."""
        t = jnp.asarray(t, dtype=jnp.float64)
        return jax.scipy.linalg.expm(self.S * (t - self.t0)) @ self.w0

    def position(self, t) -> jax.Array:
        return self.C @ self.state(t)

    def evaluate(self, t):
        """(x_d, x_d', x_d'') = (C w, C S w, C S^2 w) at t."""
        w = self.state(t)
        sw = self.S @ w
        return self.C @ w, self.C @ sw, self.C @ (self.S @ sw)

    def check_finite(self, t0: float, t1: float, *, n: int = 201, field: str = "desired"):
        """x_d of a marginally stable exosystem is bounded: nothing to find."""


def check_marginally_stable(S: np.ndarray, field: str) -> None:
    """Refuse an S with an eigenvalue of positive real part, or a Jordan block on the
    imaginary axis (w would grow like a polynomial in t)."""
    eig, vectors = np.linalg.eig(S)
    worst = eig[np.argmax(eig.real)]
    if worst.real > AXIS_TOL:
        raise ExpressionError(f"{field} has the eigenvalue {worst:.6g} with Re > 0: the "
                              "exosystem is not marginally stable (x_d would grow without "
                              "bound)")
    on_axis = np.abs(eig.real) <= AXIS_TOL
    if np.any(on_axis) and np.linalg.cond(vectors[:, on_axis]) > MAX_CONDITION:
        lam = eig[on_axis][0]
        raise ExpressionError(f"{field} has a repeated eigenvalue {lam:.6g} on the imaginary "
                              "axis without a full set of eigenvectors (a Jordan block): the "
                              "exosystem is not marginally stable (x_d would grow like a "
                              "polynomial in t)")


def sinusoids(omegas, amplitudes, phases, offsets, t0: float = 0.0) -> Exosystem:
    """The exosystem of x_k(t) = offsets[k] + sum_j amplitudes[k, j] sin(omegas[j] t +
    phases[k, j]): w = (1, sin omega_1 t, cos omega_1 t, ...)."""
    omegas = np.asarray(omegas, dtype=float).reshape(-1)
    amplitudes = np.atleast_2d(np.asarray(amplitudes, dtype=float))
    phases = np.atleast_2d(np.asarray(phases, dtype=float))
    offsets = np.asarray(offsets, dtype=float).reshape(-1)
    m, n_freq = amplitudes.shape
    if n_freq != omegas.size or phases.shape != amplitudes.shape or offsets.size != m:
        raise ExpressionError("sinusoids: amplitudes and phases must be (m, len(omegas)) and "
                              "offsets (m,)")
    if np.any(omegas <= 0) or len(set(omegas.tolist())) != omegas.size:
        raise ExpressionError(f"sinusoids: omegas = {omegas.tolist()}: expected distinct "
                              "frequencies > 0")
    k = 1 + 2 * n_freq
    S = np.zeros((k, k))
    C = np.zeros((m, k))
    w0 = np.zeros(k)
    C[:, 0], w0[0] = offsets, 1.0
    for j, omega in enumerate(omegas):
        a = 1 + 2 * j
        S[a, a + 1], S[a + 1, a] = omega, -omega
        # a sin(w t + p) = a cos p sin(w t) + a sin p cos(w t)
        C[:, a] = amplitudes[:, j] * np.cos(phases[:, j])
        C[:, a + 1] = amplitudes[:, j] * np.sin(phases[:, j])
        w0[a], w0[a + 1] = math.sin(omega * t0), math.cos(omega * t0)
    return Exosystem.build(S, C, w0, t0)


def check_frequency_count(count: int, field: str) -> None:
    """Refuse more than MAX_FREQUENCIES frequencies (``field`` names where they came from)."""
    if count > MAX_FREQUENCIES:
        raise ExpressionError(f"{field}: {count:,} frequencies; expected at most "
                              f"{MAX_FREQUENCIES} (the exosystem has 2 states per frequency "
                              f"and one for the offsets: S would be {2 * count + 1:,} x "
                              f"{2 * count + 1:,})")


def fit_sinusoids(trajectory, omegas, *, t0: float = 0.0, span: float | None = None,
                  samples: int = 4001):
    """(offsets, amplitudes, phases) of ``trajectory`` (anything with ``position``) as a sum
    of sinusoids at ``omegas``: x_k(t) = o_k + sum_j a_kj sin(omega_j t + phi_kj).

    The window is [t0, t0 + span], span (default) FIT_PERIODS periods of the slowest
    frequency and at least FIT_MIN_SPAN s. The coefficients are the least-squares fit at
    ``samples`` instants drawn uniformly on it (seed FIT_SEED), and the fitted sum is
    checked against x_d at ``samples`` other such instants (seed CHECK_SEED). Raises
    ExpressionError for a frequency that is not finite and > 0, or whose phase float64
    times on the window resolve only to more than PHASE_TOL (omega max(|t|) eps), or when
    the worst misfit at the check instants exceeds FIT_RTOL of the largest value (or
    ROUNDOFF_MARGIN x the phase round-off, if larger): the expressions are not such a sum,
    and the message gives that misfit, its instant and coordinate.
    """
    omegas = np.asarray(omegas, dtype=float).reshape(-1)
    check_frequency_count(omegas.size, "omegas")
    if omegas.size == 0 or not np.all(np.isfinite(omegas) & (omegas > 0)):
        raise ExpressionError(f"omegas = {omegas.tolist()}: expected finite frequencies > 0 "
                              "[rad/s]")
    if not math.isfinite(t0):
        raise ExpressionError(f"t0 = {t0!r}: expected a finite time [s]")
    span = float(span or max(FIT_MIN_SPAN, FIT_PERIODS * 2 * math.pi / omegas.min()))
    end = f"{t0 + span:g}"
    window = f"[{t0:g}, {end if end != f'{t0:g}' else f'{t0:g} + {span:g}'}] s"
    top = max(abs(t0), abs(t0 + span))
    eps = np.finfo(float).eps
    fastest = float(omegas.max())
    phase = fastest * top * eps
    if not phase <= PHASE_TOL:
        raise ExpressionError(
            f"omega = {fastest:g} rad/s: float64 times on the fit window {window} resolve "
            f"its phase only to {phase:.3g} rad (omega |t| eps); expected at most "
            f"{PHASE_TOL:g} rad, i.e. omega <= {PHASE_TOL / (top * eps):.3g} rad/s on this "
            "window (a faster sinusoid is not known to its amplitude's 1e-6 at every "
            "instant)")

    def at(seed):
        ts = t0 + span * np.random.default_rng(seed).random(samples)
        values = np.asarray(jax.vmap(trajectory.position)(jnp.asarray(ts)))  # (T, m)
        bad = ~np.all(np.isfinite(values), axis=1)
        if bad.any():
            raise ExpressionError(f"x_d is not finite at t = {ts[bad][0]:g} s (on the fit "
                                  f"window {window}): not a sum of sinusoids")
        basis = [np.ones_like(ts)]
        for omega in omegas:
            basis += [np.sin(omega * ts), np.cos(omega * ts)]
        return ts, np.stack(basis, axis=1), values

    _, A, values = at(FIT_SEED)
    coef, *_ = np.linalg.lstsq(A, values, rcond=None)
    ts, A_check, check = at(CHECK_SEED)
    misfit = np.abs(A_check @ coef - check)  # (T, m)
    scale = max(np.max(np.abs(values)), np.max(np.abs(check)), 1.0)
    allowed = scale * max(FIT_RTOL, ROUNDOFF_MARGIN * omegas.size * phase)
    worst = np.unravel_index(np.argmax(misfit), misfit.shape)
    if misfit[worst] > allowed:
        raise ExpressionError(
            f"x_d is not a sum of sinusoids at omegas = {omegas.tolist()} rad/s: the best "
            f"fit is off by {misfit[worst]:.3g} at t = {ts[worst[0]]:.6g} s (x_d[{worst[1] + 1}]"
            f"; allowed {allowed:.3g}, checked at {samples} random instants on {window}); "
            "give the frequencies it contains")
    # Round-off of the fit (~1e-16 of the scale, or the phase round-off's share) written as
    # exact zeros, for a readable table.
    zero = scale * max(1e3 * eps, ROUNDOFF_MARGIN * omegas.size * phase)
    coef = np.where(np.abs(coef) < zero, 0.0, coef)
    offsets = coef[0]
    s, c = coef[1::2].T, coef[2::2].T  # (m, F): a cos p, a sin p
    return offsets, np.hypot(s, c), np.arctan2(c, s)


def toml_table(exo: Exosystem) -> str:
    """The ``[desired]`` table of ``exo`` in TOML."""
    def row(v):
        return "[" + ", ".join(repr(float(x)) for x in np.asarray(v)) + "]"

    lines = ["[desired]", 'kind = "exosystem"',
             "S = [" + ", ".join(row(r) for r in np.asarray(exo.S)) + "]",
             "C = [" + ", ".join(row(r) for r in np.asarray(exo.C)) + "]",
             f"w0 = {row(exo.w0)}", f"t0 = {float(exo.t0)!r}"]
    return "\n".join(lines) + "\n"
