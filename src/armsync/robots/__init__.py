"""Robot models. Each family is an equinox Module with the surface the closed loop needs:
``mass_matrix``, ``coriolis``, ``coriolis_force``, ``gravity_torque``, ``position`` (h),
``jacobian`` (J), ``n_dof`` and ``task_dim``."""

from armsync.robots.planar import PlanarArm, paper_arms, stack_arms, unstack_arm

__all__ = ["PlanarArm", "paper_arms", "stack_arms", "unstack_arm"]
