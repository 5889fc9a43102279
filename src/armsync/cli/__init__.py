"""Command line: parse -> build -> call -> print/save.

The commands are defined in :mod:`armsync.cli.simulate` (run, batch, compare, design,
reproduce, exosystem: they simulate), :mod:`armsync.cli.inspect` (list, show, init, plot,
animate, report: they read scenarios and saved runs) and :mod:`armsync.cli.ik` (ik). Each
module adds its subparsers with their help and examples; this one assembles them and maps
errors to exit codes.
"""

from __future__ import annotations

import argparse
import errno
import os
import signal
import sys
import warnings
from pathlib import Path

from armsync.cli import ik, inspect, simulate
from armsync.cli.common import (EXIT_BAD_INPUT, EXIT_BROKEN_PIPE, EXIT_INTERRUPTED, EXIT_OK,
                                EXIT_RUN_STOPPED, EXIT_TERMINATED, Terminated,
                                stop_on_signals)
from armsync.cli.simulate import write_run_figures
from armsync.cli.terminal import safe_streams
from armsync.config import ensure_configured
from armsync.errors import ArmsyncError

__all__ = ["EXIT_BAD_INPUT", "EXIT_BROKEN_PIPE", "EXIT_INTERRUPTED", "EXIT_OK",
           "EXIT_RUN_STOPPED", "EXIT_TERMINATED", "main", "write_run_figures"]

EPILOG = """\
SCENARIO is a TOML file or a built-in name (`armsync list`); RUN is a folder written by
`armsync run`.

exit codes:
  0  success
  1  a run stopped early with a status (singular, diverged, desired, stalled, max_steps):
     everything up to the stop is still written; `armsync run paper-fig4` is one, so a
     `set -e` script should allow it (`armsync run paper-fig4 --out out/f4 || [ $? = 1 ]`)
  2  bad input (the message names the field, the value and what was expected); an
     output path (--out) is checked before anything is simulated
  130, 143  interrupted by SIGINT (Ctrl-C) or SIGTERM: the command stopped at once, left
     no half-written file or folder (a run's previous --out folder stays whole) and said
     so in one line
  141  stdout was closed early by its reader (`armsync show paper-fig4 | head`): the
     rest of the output is dropped quietly, as a program ended by SIGPIPE would

`armsync COMMAND --help` shows each command's options and examples.
"""


def main(argv=None) -> int:
    """The command line: exit code of the command ``argv`` (default ``sys.argv[1:]``).
    Everything printed goes through :func:`armsync.cli.terminal.safe_streams` (control
    characters of user strings escaped)."""
    with safe_streams(), warnings.catch_warnings():
        warnings.showwarning = one_line_warning
        return _main(argv)


def one_line_warning(message, category, filename, lineno, file=None, line=None):
    """A warning as one line naming where it arose, not Python's two (the second quotes a
    line of source code): ``armsync: warning: overflow encountered in multiply (RuntimeWarning
    in armsync/design/eigen.py:134)``. Most come from numpy meeting an input near the limits
    of float64; the input checks refuse those they know of."""
    parts = Path(filename).parts
    where = "/".join(parts[parts.index("armsync"):]) if "armsync" in parts else Path(
        filename).name
    print(f"armsync: warning: {message} ({category.__name__} in {where}:{lineno})",
          file=sys.stderr if file is None else file)


def _main(argv) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "compiles", True):
        ensure_configured()  # the persistent compilation cache (armsync.config)
    try:
        with stop_on_signals() as received:
            code = args.func(args)
        if received:  # arrived when its exception could not stop anything: work is whole
            print(f"armsync: {signal.Signals(received[0]).name} received after the work was "
                  "complete; its outputs are whole", file=sys.stderr)
            return EXIT_INTERRUPTED if received[0] == signal.SIGINT else EXIT_TERMINATED
        return code
    except ArmsyncError as exc:
        print(f"armsync: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("armsync: interrupted (SIGINT): stopped; nothing half-written was left",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    except Terminated:
        print("armsync: terminated (SIGTERM): stopped; nothing half-written was left",
              file=sys.stderr)
        return EXIT_TERMINATED
    except BrokenPipeError:
        silence_stdout()
        return EXIT_BROKEN_PIPE
    except OSError as exc:
        if exc.errno not in NO_SPACE:
            raise
        print(f"armsync: error: {no_space_message(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT


# A full file system, or the user's quota spent.
NO_SPACE = (errno.ENOSPC, errno.EDQUOT)


def no_space_message(exc: OSError) -> str:
    """The one line for a write that found the disk full: what was being written, and that
    nothing half-written was left (every file is written beside its place and renamed in,
    a run's folder is swapped in whole)."""
    where = f" writing {exc.filename!r}" if exc.filename else ""
    cause = exc.strerror or "No space left on device"
    return (f"no space left on the device{where} ({cause}); nothing half-written was left "
            "and an earlier output there is unchanged; free some space or choose another "
            "--out")


def silence_stdout():
    """Point stdout at /dev/null after its reader went away (the handling the Python docs
    give for SIGPIPE), so that the interpreter's final flush raises no second
    BrokenPipeError."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # not a real file (a test's capture)
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, fd)
    os.close(devnull)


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
    ik.add_commands(sub)
    return p
