"""Robot models behind one interface (:class:`armsync.robots.base.AbstractArm`), registered
under their TOML ``kind`` (:data:`ROBOT_KINDS`). Built in: ``"planar"``
(:class:`PlanarArm`) and ``"urdf"`` (:class:`UrdfArm`)."""

from armsync.robots.base import (ROBOT_KINDS, AbstractArm, register_robot, robot_from_table,
                                 stack_arms, unstack_arm)
from armsync.robots.planar import PlanarArm, paper_arms
from armsync.robots.urdf import UrdfArm

__all__ = ["ROBOT_KINDS", "AbstractArm", "PlanarArm", "UrdfArm", "paper_arms", "register_robot",
           "robot_from_table", "stack_arms", "unstack_arm"]
