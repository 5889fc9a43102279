"""armsync: task-space tracking synchronization of networks of robot manipulators.

Simulate N arms coupled over a directed graph while a few are pinned to a desired
end-effector trajectory, under the aperiodically intermittent pinning control of the seed
paper (law (9)) or its continuous form (law (28)).
"""

from armsync import _jax  # noqa: F401  (float64 and the compilation cache, before anything)

__version__ = "0.1.0"
