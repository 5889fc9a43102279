"""``python -m armsync.cli``: the same as the ``armsync`` command."""

import sys

from armsync.cli import main

sys.exit(main())
