"""``armsync ik``: the joint angles that put an agent's tool at a task-space point, by the
inverse kinematics that ``[[agents]] x0`` uses (:func:`armsync.robots.ik.solve_ik`)."""

from __future__ import annotations

import numpy as np

from armsync.cli.common import EXIT_OK, add_command, add_set_argument, load_with_overrides
from armsync.errors import ScenarioError

__all__ = ["add_commands"]


def add_commands(sub) -> None:
    """The ``ik`` subparser."""
    ik = add_command(
        sub, "ik", help="solve the joint angles that put an agent's tool at a task-space "
                        "point (what [[agents]] x0 = [...] does at load time)",
        func=_cmd_ik, exits=False, examples="""
armsync ik paper-fig4 2.0 0.5                       # agent 1's arm, elbow branch det J > 0
armsync ik paper-fig4 2.0 0.5 --guess 0.3 -1.5      # the other branch
armsync ik panda-fig4 0.05 0.1 0.5 --agent 2        # a redundant arm: one of many solutions""")
    ik.add_argument("scenario", help="TOML file or built-in name (see `armsync list`)")
    ik.add_argument("x", nargs="+", type=float, metavar="X",
                    help="the task point, one number per task coordinate (m, rad for an "
                         "orientation)")
    ik.add_argument("--agent", type=int, default=1, metavar="I",
                    help="whose arm (1-based, default 1)")
    ik.add_argument("--guess", nargs="+", type=float, metavar="Q",
                    help="where the iteration starts, one number per joint (default: the "
                         "middle of the joint limits, 0.5 rad for a joint without any, then "
                         "16 fixed seeds); as q0_guess in [[agents]]")
    add_set_argument(ik)


def _cmd_ik(args) -> int:
    from armsync.robots.ik import (IK_TOL, SEEDS, beyond_reach, check_point, solve_ik,
                                   unreached)
    from armsync.scenario.start import residual_unit

    scenario = load_with_overrides(args)
    n_agents = len(scenario.arms)
    if not 1 <= args.agent <= n_agents:
        raise ScenarioError(f"--agent {args.agent}: expected an agent in 1..{n_agents}")
    arm = scenario.arms[args.agent - 1]
    robot = scenario.robot_names[args.agent - 1]
    x = check_point(list(args.x), arm, "X", error=ScenarioError)
    guess = None
    if args.guess is not None:
        guess = np.asarray(args.guess, float)
        if guess.size != arm.n_dof or not np.all(np.isfinite(guess)):
            raise ScenarioError(f"--guess {' '.join(map(str, args.guess))}: expected "
                                f"{arm.n_dof} finite numbers, one per joint of robots.{robot}")
    far = beyond_reach(arm, x)
    if far is not None:
        raise ScenarioError(f"X = {x.tolist()}: robots.{robot} cannot reach it: {far}")
    solution = solve_ik(arm, x, guess)
    units = residual_unit(arm)
    if not solution.converged:
        start = "from --guess" if guess is not None else \
            f"from the default guess and {SEEDS} more seeds"
        raise ScenarioError(
            f"X = {x.tolist()}: robots.{robot}'s inverse kinematics did not converge "
            f"{start}: the residual |h(q) - x| is "
            f"{solution.residual:.3g} {units} (tolerance {IK_TOL:g}); "
            f"{unreached(arm, solution)}")
    units_q = arm.joint_units()
    joint_units = "rad" if set(units_q) == {"rad"} else f"({', '.join(units_q)})"
    print(f"agent {args.agent}: robots.{robot}, {arm.describe()}")
    print(f"  x        = {x.tolist()} {units}")
    print(f"  q        = {[float(v) for v in solution.q]} {joint_units}")
    print(f"  h(q)     = {[float(v) for v in solution.tool]} {units} (the tool, world frame)")
    print(f"  residual = {solution.residual:.3g} {units} (tolerance {IK_TOL:g}), "
          f"{solution.steps} steps from q = {np.round(solution.guess, 6).tolist()}")
    return EXIT_OK
