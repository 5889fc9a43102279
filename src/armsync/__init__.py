"""armsync: task-space tracking synchronization of networks of robot manipulators.

Simulate N arms coupled over a directed graph while a few are pinned to a desired
end-effector trajectory, under the aperiodically intermittent pinning control of the seed
paper (law (9)) or its continuous form (law (28)).
"""

from armsync.config import import_defaults

# float64 and equinox's error mode, before any other armsync module runs (armsync.config).
import_defaults()

__version__ = "0.1.0"
