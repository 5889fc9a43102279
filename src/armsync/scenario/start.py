"""An agent's initial joint angles: ``[[agents]] q0`` as written, or solved at load time from
a task-space start ``x0`` (and an optional ``q0_guess``) by the arm's inverse kinematics
(:func:`armsync.robots.ik.solve_ik`; docs/scenarios.md, "[[agents]]").

The scenario's table keeps ``x0`` as written (``q0`` is never written into it), so a saved
scenario says what was asked for, and loading it again solves the same q0 bit for bit.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from armsync.errors import ScenarioError
from armsync.robots import AbstractArm
from armsync.robots.ik import IK_TOL, SEEDS, beyond_reach, check_point, solve_ik, unreached
from armsync.validate import MAX_JOINT_VALUE

__all__ = ["START_KEYS", "initial_q", "residual_unit"]

START_KEYS = {"q0", "x0", "q0_guess"}


def residual_unit(arm: AbstractArm) -> str:
    """The unit of a residual |h(q) - x| of ``arm``'s task: "m", or "m and rad" for a task
    with angles (a pose)."""
    return " and ".join(dict.fromkeys(arm.task_units()))


def initial_q(spec: Mapping, arm: AbstractArm, path: str, robot: str) -> np.ndarray:
    """q0 of the agent ``spec`` (its ``[[agents]]`` table, at TOML path ``path``, of robot
    ``robot``): ``q0`` as given, or the inverse kinematics of ``x0`` from ``q0_guess``.
    Every key is checked before anything is solved."""
    from armsync.scenario.sections import read_vector  # sections imports this module

    if "q0" in spec and "x0" in spec:
        raise ScenarioError(f"{path}: give q0 (joint angles) or x0 (a task-space start, "
                            "solved by inverse kinematics), not both")
    if "q0_guess" in spec and "x0" not in spec:
        raise ScenarioError(f"{path}.q0_guess: only with x0 (it is where the inverse "
                            "kinematics of x0 starts); remove it, or give x0 instead of q0")
    if "q0" in spec:
        return read_vector(spec["q0"], f"{path}.q0", arm.n_dof)
    if "x0" not in spec:
        raise ScenarioError(f"{path}.q0: missing; give q0 (joint angles) or x0 (a point of "
                            f"the task {arm.task_name!r}, solved by inverse kinematics)")
    x0 = check_point(spec["x0"], arm, f"{path}.x0", error=ScenarioError)
    guess = None
    if "q0_guess" in spec:
        guess = read_vector(spec["q0_guess"], f"{path}.q0_guess", arm.n_dof)
        for j, v in enumerate(guess):  # as q0 (MAX_JOINT_VALUE's note)
            if abs(v) > MAX_JOINT_VALUE:
                raise ScenarioError(f"{path}.q0_guess[{j + 1}] = {v:g}: expected "
                                    f"|q0_guess| <= {MAX_JOINT_VALUE:g} (rad or m)")
    far = beyond_reach(arm, x0)
    if far is not None:  # known without solving anything
        raise ScenarioError(f"{path}.x0 = {x0.tolist()}: robots.{robot} cannot reach it: {far}")
    solution = solve_ik(arm, x0, guess)
    if not solution.converged:
        shown = [float(f"{v:.6g}") for v in solution.guess]
        start = (f"from q0_guess = {shown}" if guess is not None
                 else f"from the default guess and {SEEDS} more seeds")
        raise ScenarioError(
            f"{path}.x0 = {x0.tolist()}: robots.{robot}'s inverse kinematics did not converge "
            f"{start}: the residual |h(q) - x0| is {solution.residual:.3g} "
            f"{residual_unit(arm)} (tolerance {IK_TOL:g}); {unreached(arm, solution)}")
    return solution.q
