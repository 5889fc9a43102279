"""What every command shares: exit codes and how a subparser gets its examples."""

from __future__ import annotations

import argparse

EXIT_OK, EXIT_RUN_STOPPED, EXIT_BAD_INPUT = 0, 1, 2

EXIT_CODES = ("exit codes: 0 success; 1 a run stopped early with a status (results are still "
              "written); 2 bad input")


def add_command(sub, name: str, *, help: str, examples: str, func, exits: bool = True):
    """A subparser whose --help ends with ``examples`` (one command a line) and, for a
    command that can end a run early, the exit codes."""
    lines = "\n".join(f"  {line}" for line in examples.strip().splitlines())
    epilog = f"examples:\n{lines}" + (f"\n\n{EXIT_CODES}" if exits else "")
    parser = sub.add_parser(name, help=help, description=help[:1].upper() + help[1:] + ".",
                            epilog=epilog, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.set_defaults(func=func)
    return parser
