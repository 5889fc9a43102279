"""Command line: parse -> build -> call -> print/save.

The commands are defined in :mod:`armsync.cli.simulate` (run, batch, compare, design,
reproduce, exosystem: they simulate) and :mod:`armsync.cli.inspect` (list, show, init, plot,
animate, report: they read scenarios and saved runs). Each module adds its subparsers with
their help and examples; this one assembles them and maps errors to exit codes.
"""

from __future__ import annotations

import argparse
import sys

from armsync.cli import inspect, simulate
from armsync.cli.common import EXIT_BAD_INPUT, EXIT_OK, EXIT_RUN_STOPPED
from armsync.cli.simulate import write_run_figures
from armsync.config import ensure_configured
from armsync.errors import ArmsyncError

__all__ = ["EXIT_BAD_INPUT", "EXIT_OK", "EXIT_RUN_STOPPED", "main", "write_run_figures"]

EPILOG = """\
SCENARIO is a TOML file or a built-in name (`armsync list`); RUN is a folder written by
`armsync run`.

exit codes:
  0  success
  1  a run stopped early with a status (singular, diverged, desired, stalled, max_steps):
     everything up to the stop is still written; `armsync run paper-fig4` is one, so a
     `set -e` script should allow it (`armsync run paper-fig4 --out out/f4 || [ $? = 1 ]`)
  2  bad input (the message names the field, the value and what was expected)

`armsync COMMAND --help` shows each command's options and examples.
"""


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    ensure_configured()  # the persistent compilation cache (armsync.config)
    try:
        return args.func(args)
    except ArmsyncError as exc:
        print(f"armsync: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


def build_parser() -> argparse.ArgumentParser:
    """The whole command line: every subcommand with its help and examples."""
    p = argparse.ArgumentParser(
        prog="armsync",
        description="Task-space tracking synchronization of networks of robot manipulators.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(required=True, metavar="COMMAND")
    simulate.add_commands(sub)
    inspect.add_commands(sub)
    return p
