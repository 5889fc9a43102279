"""Theorem 4.1 of the paper as numbers: conditions (A1), (A2), (14) and the bound (15)-(16).

For given gains (c, k_i, lambda), a schedule (omega1, omega2), an eps > 0 and model bounds
(Mbar, Mlow, Jbar, delta), :func:`check_theorem` computes

- ``xi2_min = max((4 eps + Jbar^2) / (4 Mlow), 2 lambda)``                         (14)
- the admissible xi1: ``rho = xi1 omega1 - xi2 (omega2 - omega1) > 0`` gives the lower end,
  (A1) ``lambda_min(c L^S + K - eps/2 I) >= Mbar xi1 / 2`` and (A2) ``lambda >= xi1 / 2``
  give the upper end;
- the bound ``eps_* - eps_0 = sqrt(2/lambda (v0 / (1 - e^-rho) + delta^2 / (2 eps xi1)))``
  with ``v0 = delta^2/(2 eps) ((1/xi1 + 1/xi2) e^{xi2 (omega2 - omega1)} - 1/xi2)`` (15)-(16).

When xi1 and xi2 are not given, the choice that makes the theorem easiest to satisfy and its
bound smallest is closed form: v0 and e^-rho grow with xi2, so xi2 = xi2_min; eps_* falls as
xi1 grows, so xi1 is the upper end of its range.

A structural consequence (printed in every check): (A2) gives xi1 <= 2 lambda <= xi2, so
rho > 0 needs omega1 > omega2 - omega1 -- no gains certify a schedule whose longest
work-plus-rest period is twice its shortest work time or more.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from armsync.design.eigen import lambda_min, sym_laplacian
from armsync.errors import DesignError
from armsync.graph import Digraph


@dataclasses.dataclass(frozen=True)
class ModelBounds:
    """The constants of Property 3.2 and Section 4 used by Theorem 4.1.

    Attributes:
        Mbar: max_i max_q ||M_i(q)|| (the largest eigenvalue; used in (19)).
        Mlow: min_i min_q lambda_min(M_i(q)) (used in (22): s^T M s >= Mlow |s|^2).
        Jbar: max_i max_q ||J_i(q)||.
        delta: bound on ||Delta_i|| (eq. (10)); None if not known (then no eps_*).
        source: where the numbers come from ("paper (printed)", "computed", ...).
        notes: how each was obtained, for the report.
    """

    Mbar: float
    Mlow: float
    Jbar: float
    delta: float | None = None
    source: str = ""
    notes: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        for name in ("Mbar", "Mlow", "Jbar"):
            _positive(getattr(self, name), f"bounds.{name}")
        if self.delta is not None:
            _positive(self.delta, "bounds.delta")
        if self.Mlow > self.Mbar:
            raise DesignError(f"bounds.Mlow = {self.Mlow} exceeds bounds.Mbar = {self.Mbar}: "
                              "expected Mlow <= Mbar")

    def with_delta(self, delta: float | None) -> ModelBounds:
        return dataclasses.replace(self, delta=delta)

    def to_dict(self) -> dict:
        return dict(Mbar=self.Mbar, Mlow=self.Mlow, Jbar=self.Jbar, delta=self.delta,
                    source=self.source, notes=dict(self.notes))


def paper_printed_bounds() -> ModelBounds:
    """The bounds printed in the paper's Section 5 (no delta is printed)."""
    return ModelBounds(Mbar=8.8, Mlow=0.15, Jbar=2.8, delta=None, source="paper (printed)",
                       notes=dict(Mbar="printed", Mlow="printed", Jbar="printed"))


@dataclasses.dataclass(frozen=True)
class TheoremCheck:
    """Every quantity of Theorem 4.1 for one design, with verdicts and reasons.

    ``xi1_low`` is exclusive (rho > 0); ``xi1_high`` inclusive. ``holds`` is True when the
    chosen xi1, xi2 satisfy (14), (A1) and (A2); ``feasible`` when some xi1 would.
    """

    eps: float
    lam: float
    c: float
    k: tuple[float, ...]
    pinned: tuple[int, ...]          # 1-based
    omega1: float
    omega2: float
    bounds: ModelBounds
    xi2_terms: tuple[float, float]   # ((4 eps + Jbar^2)/(4 Mlow), 2 lambda)
    xi2_min: float
    xi2: float
    xi1_low: float                   # xi2 (omega2 - omega1) / omega1
    xi1_high_a1: float               # 2 lambda_min(c L^S + K - eps/2 I) / Mbar
    xi1_high_a2: float               # 2 lambda
    xi1: float | None
    xi1_given: bool
    rho: float | None
    a1_lhs: float
    a1_rhs: float | None
    a2_lhs: float
    a2_rhs: float | None
    eigenvalues: tuple[float, ...]   # of c L^S + K - eps/2 I, ascending
    holds: bool
    feasible: bool
    reasons: tuple[str, ...]
    v0: float | None
    eps_star: float | None           # eps_* - eps_0 (eps_0 is arbitrarily small)
    max_rest: float | None           # sup of omega2 - omega1 with rho > 0 at these gains
    schedule_limit: str

    @property
    def a1_holds(self) -> bool:
        return self.a1_rhs is not None and self.a1_lhs >= self.a1_rhs

    @property
    def a2_holds(self) -> bool:
        return self.a2_rhs is not None and self.a2_lhs >= self.a2_rhs

    @property
    def rho_holds(self) -> bool:
        return self.rho is not None and self.rho > 0

    def to_dict(self) -> dict:
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["bounds"] = self.bounds.to_dict()
        out["k"] = list(self.k)
        out["pinned"] = list(self.pinned)
        out["eigenvalues"] = list(self.eigenvalues)
        out["xi2_terms"] = list(self.xi2_terms)
        out["reasons"] = list(self.reasons)
        out.update(a1_holds=self.a1_holds, a2_holds=self.a2_holds, rho_holds=self.rho_holds)
        return out


def symmetric_part(laplacian) -> np.ndarray:
    """L^S = (L + L^T) / 2 (Section 2.1), dense: :func:`armsync.design.eigen.sym_laplacian`."""
    return sym_laplacian(np.asarray(laplacian, dtype=float))


def a1_matrix(laplacian, c: float, k, eps: float) -> np.ndarray:
    """c L^S + K - eps/2 I, the matrix of condition (A1)."""
    LS = symmetric_part(laplacian)
    return c * LS + np.diag(np.asarray(k, dtype=float)) - 0.5 * eps * np.eye(LS.shape[0])


def xi2_lower_bound(eps: float, lam: float, bounds: ModelBounds) -> tuple[float, float]:
    """The two terms of (14): ((4 eps + Jbar^2) / (4 Mlow), 2 lambda)."""
    return ((4.0 * eps + bounds.Jbar**2) / (4.0 * bounds.Mlow), 2.0 * lam)


def error_bound(delta: float, eps: float, lam: float, xi1: float, xi2: float,
                omega1: float, omega2: float) -> tuple[float, float]:
    """(v0, eps_* - eps_0) of eqs. (16) and (15). Needs rho > 0."""
    rho = xi1 * omega1 - xi2 * (omega2 - omega1)
    if not rho > 0:
        raise DesignError(f"rho = {rho:.6g} must be > 0 for the bound (15)")
    b = delta**2 / (2.0 * eps)
    v0 = b * ((1.0 / xi1 + 1.0 / xi2) * math.exp(xi2 * (omega2 - omega1)) - 1.0 / xi2)
    inner = v0 / (-math.expm1(-rho)) + b / xi1
    return v0, math.sqrt(2.0 / lam * inner)


def check_theorem(
    graph: Digraph | np.ndarray,
    *,
    pinned: Sequence[bool] | np.ndarray,
    k: Sequence[float] | np.ndarray,
    c: float,
    lam: float,
    omega1: float,
    omega2: float,
    eps: float,
    bounds: ModelBounds,
    xi1: float | None = None,
    xi2: float | None = None,
) -> TheoremCheck:
    """Check Theorem 4.1 for one design.

    Args:
        graph: the digraph, or its Laplacian L (zero row sums, l_ii = in-degree).
        pinned: (N,) bool mask of pinned agents; k: (N,) gains (0 for unpinned agents).
        c, lam: coupling strength and lambda of (9). omega1, omega2: of the schedule.
        eps: the theorem's arbitrary eps > 0. bounds: Mbar, Mlow, Jbar (and delta).
        xi1, xi2: the theorem's free constants; None picks the best (module docstring).
    """
    L = graph.laplacian() if isinstance(graph, Digraph) else np.asarray(graph, dtype=float)
    n = L.shape[0]
    if L.ndim != 2 or L.shape != (n, n):
        raise DesignError(f"laplacian has shape {L.shape}: expected a square (N, N) matrix")
    pinned = np.asarray(pinned, dtype=bool)
    k = np.asarray(k, dtype=float)
    if pinned.shape != (n,):
        raise DesignError(f"pinned has shape {pinned.shape}: expected ({n},) for {n} agents")
    if k.shape != (n,):
        raise DesignError(f"k has shape {k.shape}: expected ({n},) for {n} agents")
    if np.any(k < 0) or not np.all(np.isfinite(k)):
        raise DesignError(f"k = {k.tolist()} must be finite and >= 0")
    if np.any(k[~pinned] != 0):
        bad = [int(i) + 1 for i in np.flatnonzero(~pinned & (k != 0))]
        raise DesignError(f"k is nonzero for unpinned agents {bad}: expected k_i = 0 there "
                          "(K = diag(k_1..k_l, 0..0))")
    _nonnegative(c, "c")
    _positive(lam, "lambda")
    _positive(eps, "eps")
    continuous = isinstance(omega1, float) and math.isinf(omega1) and omega1 > 0
    if not continuous:
        _positive(omega1, "omega1")
    if continuous:
        if not math.isinf(omega2):
            raise DesignError(f"omega2 = {omega2} with omega1 = inf: expected omega2 = inf "
                              "(continuous control)")
    elif not (math.isfinite(omega2) and omega2 > omega1):
        raise DesignError(f"omega2 = {omega2} must be finite and > omega1 = {omega1}")
    if xi1 is not None:
        _positive(xi1, "xi1")
    if xi2 is not None:
        _positive(xi2, "xi2")

    # lambda_min(c L^S + K) by the eigen-computation the synthesis verifies its gains with
    # (armsync.design.eigen: LAPACK on the dense L^S, built as the synthesis builds it); the
    # whole spectrum below is for the report.
    LS = sym_laplacian(graph, sparse=False) if isinstance(graph, Digraph) else symmetric_part(L)
    a1_lhs = lambda_min(LS, c, k) - 0.5 * eps
    eigs = np.linalg.eigvalsh(a1_matrix(L, c, k, eps))
    terms = xi2_lower_bound(eps, lam, bounds)
    xi2_min = max(terms)
    xi2_used = xi2_min if xi2 is None else float(xi2)
    rest = 0.0 if continuous else omega2 - omega1
    xi1_low = 0.0 if continuous else xi2_used * rest / omega1
    xi1_high_a1 = 2.0 * a1_lhs / bounds.Mbar
    xi1_high_a2 = 2.0 * lam
    xi1_high = min(xi1_high_a1, xi1_high_a2)
    feasible = xi2_used >= xi2_min and xi1_high > xi1_low and xi1_high > 0

    reasons: list[str] = []
    if xi2 is not None and xi2_used < xi2_min:
        reasons.append(f"(14): xi2 = {xi2_used:.6g} < max((4 eps + Jbar^2)/(4 Mlow), 2 lambda)"
                       f" = {xi2_min:.6g}")
    if xi1_high_a1 <= xi1_low:
        reasons.append(_a1_reason(L, c, k, pinned, eps, a1_lhs, bounds.Mbar, xi1_low))
    if xi1_high_a2 <= xi1_low:
        reasons.append(f"(A2) with rho > 0: needs lambda > xi1/2 > {xi1_low / 2:.6g}, "
                       f"lambda = {lam:.6g}")

    xi1_used = float(xi1) if xi1 is not None else (xi1_high if feasible else None)
    rho = a1_rhs = a2_rhs = None
    if xi1_used is not None:
        rho = math.inf if continuous else xi1_used * omega1 - xi2_used * rest
        a1_rhs = 0.5 * bounds.Mbar * xi1_used
        a2_rhs = 0.5 * xi1_used
        if xi1 is not None:
            if not rho > 0:
                reasons.append(f"(14): rho = xi1 omega1 - xi2 (omega2 - omega1) = {rho:.6g} "
                               f"<= 0 (needs xi1 > {xi1_low:.6g})")
            if a1_lhs < a1_rhs:
                reasons.append(f"(A1): lambda_min = {a1_lhs:.6g} < Mbar xi1 / 2 = {a1_rhs:.6g}")
            if lam < a2_rhs:
                reasons.append(f"(A2): lambda = {lam:.6g} < xi1 / 2 = {a2_rhs:.6g}")
    holds = (xi1_used is not None and rho is not None and rho > 0 and a1_lhs >= a1_rhs
             and lam >= a2_rhs and xi2_used >= xi2_min)

    v0 = eps_star = None
    if holds and bounds.delta is not None:
        if continuous:  # (19) for all t and Lemma 2.2: V -> delta^2 / (2 eps xi1)
            eps_star = math.sqrt(2.0 / lam * bounds.delta**2 / (2.0 * eps * xi1_used))
        else:
            v0, eps_star = error_bound(bounds.delta, eps, lam, xi1_used, xi2_used, omega1,
                                       omega2)

    if continuous:
        max_rest = None
        limit = "continuous control (law (28)): no rest time, rho is not needed"
    else:
        max_rest = omega1 * xi1_high / xi2_used if xi1_high > 0 else None
        limit = (f"(A2) and (14) give xi1 <= 2 lambda <= xi2, so rho > 0 needs omega2 - omega1"
                 f" < omega1: here omega2 - omega1 = {rest:.6g} s, omega1 = {omega1:.6g} s "
                 f"({'within' if rest < omega1 else 'beyond'} what any gains can certify)")
    return TheoremCheck(
        eps=float(eps), lam=float(lam), c=float(c), k=tuple(map(float, k)),
        pinned=tuple(int(i) + 1 for i in np.flatnonzero(pinned)),
        omega1=float(omega1), omega2=float(omega2), bounds=bounds,
        xi2_terms=terms, xi2_min=xi2_min, xi2=xi2_used, xi1_low=xi1_low,
        xi1_high_a1=xi1_high_a1, xi1_high_a2=xi1_high_a2, xi1=xi1_used,
        xi1_given=xi1 is not None, rho=rho, a1_lhs=a1_lhs, a1_rhs=a1_rhs, a2_lhs=float(lam),
        a2_rhs=a2_rhs, eigenvalues=tuple(map(float, eigs)), holds=bool(holds),
        feasible=bool(feasible), reasons=tuple(reasons), v0=v0, eps_star=eps_star,
        max_rest=max_rest, schedule_limit=limit,
    )


def a1_target(eps: float, xi1: float, Mbar: float) -> float:
    """The smallest lambda_min(c L^S + K) that (A1) accepts: Mbar xi1 / 2 + eps / 2."""
    return 0.5 * Mbar * xi1 + 0.5 * eps


def design_xi(eps: float, lam: float | None, omega1: float, omega2: float,
              bounds: ModelBounds, *, rho: float = 1.0, xi1: float | None = None) -> dict:
    """xi1, xi2 and lambda for a synthesis, and the (A1) target they imply.

    Intermittent control: xi2 = xi2_min and, unless given, xi1 = (rho + xi2 (omega2 -
    omega1)) / omega1, the smallest xi1 with that rho > 0 (so the smallest gains; the bound
    (15) grows as rho -> 0 through 1 / (1 - e^-rho)). ``lam`` None: lambda = xi1 / 2, the
    smallest (A2) allows; it leaves xi2_min unchanged while 2 lambda <= (4 eps + Jbar^2) /
    (4 Mlow). A given lambda is kept if (A2) holds. Continuous control (omega1 = inf): rho is
    not needed and xi1 must be given (or is 2 lambda). Returns xi1, xi2, lam, rho, target.
    """
    _positive(eps, "eps")
    continuous = isinstance(omega1, float) and math.isinf(omega1)
    jterm = (4.0 * eps + bounds.Jbar**2) / (4.0 * bounds.Mlow)
    notes = []
    if continuous:
        if xi1 is None:
            if lam is None:
                raise DesignError("continuous control: give xi1 (the decay rate (19) asks of V)"
                                  " or lambda (then xi1 = 2 lambda)")
            xi1 = 2.0 * float(lam)
        _positive(xi1, "xi1")
        lam_used = 0.5 * xi1 if lam is None else float(lam)
        _positive(lam_used, "lambda")
        if lam_used < 0.5 * xi1:
            raise DesignError(f"(A2): lambda = {lam_used:.6g} < xi1 / 2 = {0.5 * xi1:.6g}")
        return dict(xi1=float(xi1), xi2=None, lam=lam_used, rho=math.inf,
                    target=a1_target(eps, xi1, bounds.Mbar), notes=notes)
    _positive(rho, "rho")
    rest = omega2 - omega1
    if lam is None:
        xi2 = jterm
        xi1 = (rho + xi2 * rest) / omega1 if xi1 is None else float(xi1)
        lam_used = 0.5 * xi1
        if 2.0 * lam_used > xi2:
            raise DesignError(
                f"xi1 = {xi1:.6g} > xi2 = {xi2:.6g}: with lambda = xi1/2 this breaks "
                f"xi2 >= 2 lambda. The schedule (omega1 = {omega1:.6g}, omega2 = "
                f"{omega2:.6g}) admits rho < {xi2 * (2 * omega1 - omega2):.6g} only")
        notes.append(f"lambda = xi1 / 2 = {lam_used:.6g} (the smallest (A2) allows)")
    else:
        _positive(lam, "lambda")
        lam_used = float(lam)
        xi2 = max(jterm, 2.0 * lam_used)
        xi1 = (rho + xi2 * rest) / omega1 if xi1 is None else float(xi1)
        if lam_used < 0.5 * xi1:
            raise DesignError(
                f"(A2): lambda = {lam_used:.6g} < xi1 / 2 = {0.5 * xi1:.6g} (rho = "
                f"{xi1 * omega1 - xi2 * rest:.6g}): no gains c, k satisfy Theorem 4.1 with "
                "this lambda and schedule (let lambda be synthesised too)")
    rho_used = xi1 * omega1 - xi2 * rest
    if not rho_used > 0:
        raise DesignError(f"rho = {rho_used:.6g} <= 0 with xi1 = {xi1:.6g}, xi2 = {xi2:.6g}")
    return dict(xi1=xi1, xi2=xi2, lam=lam_used, rho=rho_used,
                target=a1_target(eps, xi1, bounds.Mbar), notes=notes)


def longest_rest(check: TheoremCheck, *, period: float | None = None) -> dict:
    """The longest rest for which rho > 0 at the checked gains.

    With the shortest work time omega1 fixed: rest < omega1 xi1_max / xi2_min. For a periodic
    schedule of period T (work + rest = T): rest < T xi1_max / (xi1_max + xi2_min).
    """
    xi1_max = min(check.xi1_high_a1, check.xi1_high_a2)
    out = dict(xi1_max=xi1_max, xi2=check.xi2)
    if xi1_max <= 0:
        out.update(rest_given_omega1=None, rest_given_period=None,
                   reason=f"(A1) has lambda_min = {check.a1_lhs:.6g} <= 0: no rest is admissible")
        return out
    out["rest_given_omega1"] = check.omega1 * xi1_max / check.xi2
    if period is not None:
        _positive(period, "period")
        out["period"] = float(period)
        out["rest_given_period"] = period * xi1_max / (xi1_max + check.xi2)
    return out


def _a1_reason(L, c, k, pinned, eps, a1_lhs, Mbar, xi1_low) -> str:
    """Why (A1) cannot reach Mbar xi1 / 2 for any admissible xi1: name the weakest agent."""
    need = 0.5 * Mbar * xi1_low
    LS = symmetric_part(L)
    diag = c * np.diag(LS) + k - 0.5 * eps  # Rayleigh quotients with e_i bound lambda_min
    i = int(np.argmin(diag))
    what = ("unpinned" if not pinned[i] else f"pinned with k = {k[i]:.6g}")
    return (f"(A1): lambda_min(c L^S + K - eps/2 I) = {a1_lhs:.6g} but rho > 0 needs "
            f"> Mbar xi1_min / 2 = {need:.6g}; agent {i + 1} ({what}, l_ii = {np.diag(LS)[i]:.6g})"
            f" alone bounds it by c l_ii + k_i - eps/2 = {diag[i]:.6g}")


def _positive(x, name):
    if not (isinstance(x, (int, float, np.floating, np.integer)) and not isinstance(x, bool)
            and math.isfinite(x) and x > 0):
        raise DesignError(f"{name} = {x!r} must be a finite number > 0")


def _nonnegative(x, name):
    if not (isinstance(x, (int, float, np.floating, np.integer)) and not isinstance(x, bool)
            and math.isfinite(x) and x >= 0):
        raise DesignError(f"{name} = {x!r} must be a finite number >= 0")
