"""The result types of :mod:`armsync.design.trajectory_bounds`: an inverse-kinematics
branch's extremum, the ideal (or nominal) motion sampled along x_d, and the conditioning and
delta read from it."""

from __future__ import annotations

import dataclasses

import numpy as np

from armsync.design.joint_bounds import Extremum
from armsync.io import json_ready

__all__ = ["BranchExtremum", "IdealMotion", "IdealMotionDelta", "TrajectoryConditioning",
           "float_lists"]


# --- result types -----------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class BranchExtremum:
    """One inverse-kinematics branch's extremum over time (None: the branch was not solved
    at any sample). ``n_unsolved`` counts reachable samples left out: no IK seed converged on
    this branch there, or J(q_d) is exactly singular (the value is not finite)."""

    branch: str
    extremum: Extremum | None
    n_unsolved: int = 0

    def to_dict(self) -> dict:
        return dict(branch=self.branch, n_unsolved=self.n_unsolved,
                    extremum=None if self.extremum is None else self.extremum.to_dict())


@dataclasses.dataclass(frozen=True)
class IdealMotion:
    """The perfectly tracking motion x_i = x_d sampled at ``ts``, per IK branch.

    Shapes: B branches (``branches``), T times, n joints. Arrays are NaN where the branch is
    not solved (``solved`` False), in particular where x_d is unreachable.

    Attributes:
        ts: (T,) [s].
        reachable: (T,) x_d(t) inside the workspace.
        solved: (B, T).
        q, dq, ddq: (B, T, n) q_d, q_d' = J^{-1} x_d', q_d'' = J^{-1}(x_d'' - J' q_d').
        sigma_min: (B, T) smallest singular value of J(q_d).
        delta: (B, T, n) Delta = M(q_d) q_d'' + C(q_d, q_d') q_d' [N m] (eq. (10) with
            x_i = x_d, so r_i = q_d' and r_i' = q_d'').
        ik_method: how q_d was found.
        nominal: True for the nominal motion of a redundant arm (:func:`nominal_motion`):
            one "branch" per start configuration, not per IK branch.
        task_error: (B, T) |h(q_d) - x_d| [m] of the nominal motion (None for IK branches,
            solved to IK_TOL).
        outside_box: (B,) samples of the nominal motion outside the arm's joint box (its
            limits; the law does not enforce them), None for IK branches.
    """

    ts: np.ndarray
    branches: tuple[str, ...]
    reachable: np.ndarray
    solved: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    sigma_min: np.ndarray
    delta: np.ndarray
    ik_method: str
    nominal: bool = False
    task_error: np.ndarray | None = None
    outside_box: np.ndarray | None = None

    def to_dict(self) -> dict:
        out = dict(
            ts=float_lists(self.ts), branches=list(self.branches),
            reachable=self.reachable.tolist(), solved=self.solved.tolist(),
            q=float_lists(self.q), dq=float_lists(self.dq), ddq=float_lists(self.ddq),
            sigma_min=float_lists(self.sigma_min), delta=float_lists(self.delta),
            ik_method=self.ik_method,
        )
        if self.nominal:
            out.update(nominal=True, task_error=float_lists(self.task_error),
                       outside_box=[int(v) for v in self.outside_box])
        return out


@dataclasses.dataclass(frozen=True)
class TrajectoryConditioning:
    """min over sampled t of sigma_min(J(q_d(t))) per IK branch of x_d on [t0, t1].

    Where x_d leaves the workspace there is no q_d and sigma is undefined: those samples are
    excluded from the minimum and listed in ``unreachable`` as (first, last) sample times of
    each run of unreachable samples (``n_unreachable`` samples in all).
    """

    branches: tuple[BranchExtremum, ...]
    t0: float
    t1: float
    n_times: int
    ik_method: str
    unreachable: tuple[tuple[float, float], ...]
    n_unreachable: int

    @property
    def reachable(self) -> bool:
        """x_d is inside the workspace at every sample."""
        return self.n_unreachable == 0

    def to_dict(self) -> dict:
        return dict(
            quantity="min_t sigma_min(J(q_d(t)))", branches=[b.to_dict() for b in self.branches],
            t0=self.t0, t1=self.t1, n_times=self.n_times, ik_method=self.ik_method,
            reachable=self.reachable, unreachable=[list(iv) for iv in self.unreachable],
            n_unreachable=self.n_unreachable,
            note=None if self.reachable else
            "x_d leaves the workspace: no inverse kinematics and sigma undefined there",
        )


@dataclasses.dataclass(frozen=True)
class IdealMotionDelta:
    """ESTIMATE of delta on the perfectly tracking motion: per IK branch, the max over
    sampled t of ||M(q_d) q_d'' + C(q_d, q_d') q_d'|| [N m] (eq. (10) with x_i = x_d; it does
    not depend on lambda). A lower estimate of the smallest delta admissible for the arm:
    any motion that tracks x_d exactly has this Delta, and sampling can miss the peak.
    Unreachable samples are excluded and listed as in :class:`TrajectoryConditioning`."""

    branches: tuple[BranchExtremum, ...]
    t0: float
    t1: float
    n_times: int
    ik_method: str
    unreachable: tuple[tuple[float, float], ...]
    n_unreachable: int
    kind: str = "estimate"
    label: str = "delta estimate: max_t ||Delta|| on the ideal motion x_i = x_d (sampled)"

    def to_dict(self) -> dict:
        return dict(
            kind=self.kind, label=self.label, branches=[b.to_dict() for b in self.branches],
            t0=self.t0, t1=self.t1, n_times=self.n_times, ik_method=self.ik_method,
            unreachable=[list(iv) for iv in self.unreachable], n_unreachable=self.n_unreachable,
        )


def float_lists(a):
    """Nested lists of floats with NaN as None (:func:`armsync.io.json_ready`)."""
    return json_ready(np.asarray(a, dtype=float))
