"""What every command shares: exit codes, how a subparser gets its examples, the check of
``--out`` before anything runs, and stopping cleanly on SIGINT and SIGTERM."""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import re
import signal
import socket
import sys
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path

from armsync.errors import ArmsyncError
from armsync.io import refuse_unless_replaceable

EXIT_OK, EXIT_RUN_STOPPED, EXIT_BAD_INPUT = 0, 1, 2
# The shell's convention for a process ended by a signal: 128 + the signal's number.
EXIT_INTERRUPTED = 128 + signal.SIGINT      # 130, Ctrl-C
EXIT_TERMINATED = 128 + signal.SIGTERM      # 143, kill / a job scheduler
EXIT_BROKEN_PIPE = 128 + 13                 # 141 (SIGPIPE): the reader of stdout went away

EXIT_CODES = ("exit codes: 0 success; 1 a run stopped early with a status (results are still "
              "written); 2 bad input; 130/143 interrupted by SIGINT/SIGTERM (nothing "
              "half-written is left)")

def add_command(sub, name: str, *, help: str, examples: str, func, exits: bool = True):
    """A subparser whose --help ends with ``examples`` (one command a line) and, for a
    command that can end a run early, the exit codes."""
    lines = "\n".join(f"  {line}" for line in examples.strip().splitlines())
    epilog = f"examples:\n{lines}" + (f"\n\n{EXIT_CODES}" if exits else "")
    parser = sub.add_parser(name, help=help, description=help[:1].upper() + help[1:] + ".",
                            epilog=epilog, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.set_defaults(func=func)
    return parser


def check_out(path, *, kind: str = "folder", flag: str = "--out",
              replaces: bool = False) -> Path:
    """Check an output path before anything is computed, so that a bad one costs nothing.

    ``kind`` "folder": ``path`` must be a folder or not exist yet; "file": it must not be a
    folder. Either way the nearest existing folder on the way to it must be writable (what
    is missing gets created there), and no file may stand where a folder is needed.
    ``replaces`` (``armsync run``, whose folder is swapped in whole): an existing folder
    must be one that armsync may replace (:func:`armsync.io.replace_problems`: empty, or a
    run folder exactly as armsync wrote it), and must not hold the working directory, so
    that no file armsync did not write is ever removed.

    Returns ``path`` as a Path; raises ArmsyncError naming ``flag``, the path and what was
    expected.
    """
    out = Path(path)
    shown = f"{flag} {str(out)!r}"
    if kind == "folder" and out.exists() and not out.is_dir():
        raise ArmsyncError(f"{shown} is a file: expected a folder (a new one, or one written "
                           "before by this command)")
    if kind == "file" and out.is_dir():
        raise ArmsyncError(f"{shown} is a folder: expected a file name (e.g. "
                           f"{str(out / 'report.html')!r})")
    existing = out if kind == "folder" and out.is_dir() else out.parent
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise ArmsyncError(f"{shown}: {str(existing)!r} is a file, so nothing can be created "
                           "below it; expected a path through folders")
    # A run's folder is swapped in beside the old one: its parent is written, not itself.
    writable_at = existing.parent if replaces and existing == out else existing
    _probe_writable(writable_at, shown)
    if replaces and out.is_dir():
        _check_replaceable(out, shown)
    return out


def _probe_writable(folder: Path, shown: str):
    """Create and remove a folder in ``folder``: the one test that also catches a
    read-only file system and holds for root (os.access says yes to root)."""
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".armsync-probe-", dir=folder))
    except OSError as exc:
        raise ArmsyncError(f"{shown}: the folder {str(folder)!r} is not writable "
                           f"({exc.strerror}); expected a place this user may write to") from None


def _check_replaceable(out: Path, shown: str):
    here = Path.cwd().resolve()
    if out.resolve() == here or out.resolve() in here.parents:
        raise ArmsyncError(f"{shown} holds the working directory; expected a folder of its "
                           "own, which is replaced whole by each run")
    refuse_unless_replaceable(out, shown=shown)


def finite_number(text: str) -> float:
    """An argparse type: a finite number (a time such as --settle-time or --t0)."""
    try:
        value = float(text)
    except ValueError:
        value = None
    if value is None or not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r}: expected a finite number")
    return value


def positive_number(text: str) -> float:
    """An argparse type: a finite number > 0 (a gain cap, a bound, a frequency)."""
    value = finite_number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a number > 0")
    return value


def positive_integer(text: str) -> int:
    """An argparse type: an integer >= 1 (a count such as --fps)."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: expected an integer >= 1")
    return value


SIZE_UNITS = {"": 1, "b": 1, "k": 1e3, "kb": 1e3, "m": 1e6, "mb": 1e6, "g": 1e9, "gb": 1e9,
              "t": 1e12, "tb": 1e12}


def byte_size(text: str) -> float:
    """An argparse type: ``"2GB"``, ``"500M"``, ``"1e9"`` -> bytes (powers of 1000)."""
    match = re.fullmatch(r"\s*([0-9.eE+-]+)\s*([a-zA-Z]*)\s*", text)
    unit = match and match.group(2).lower()
    try:
        value = float(match.group(1)) * SIZE_UNITS[unit] if match else None
    except (ValueError, KeyError):
        value = None
    if value is None or not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r}: expected a size > 0 such as 500MB, 2GB "
                                         "or 1e9 (bytes)")
    return value


class Terminated(BaseException):
    """SIGTERM arrived: raised in the main thread like KeyboardInterrupt for SIGINT, so
    that every ``finally`` and ``except BaseException`` on the way (the temporary files and
    folders of :mod:`armsync.io`) cleans up before the command exits."""


# The signals received inside stop_on_signals, in order. Kept because the exception a
# handler raises is lost when Python happens to run the handler inside a garbage-collector
# callback or a __del__ (seen with JAX's _xla_gc_callback): raise_if_signalled raises it
# again at the next checkpoint.
RECEIVED_SIGNALS: list[int] = []


def signal_exception(signum: int) -> BaseException:
    """KeyboardInterrupt for SIGINT, :class:`Terminated` for SIGTERM."""
    return KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum)


def raise_if_signalled():
    """A checkpoint: raise the exception of a signal received in :func:`stop_on_signals`
    whose first raise was swallowed; nothing when none arrived."""
    if RECEIVED_SIGNALS:
        raise signal_exception(RECEIVED_SIGNALS[0])


# How long a signal may wait for Python to run its handler before the process ends
# anyway [s]. Python runs handlers between bytecodes only: a signal that comes inside a
# compiled solve (one XLA call may last minutes) or a compilation would otherwise wait for
# it to return. Every output is made in a temporary place and renamed into its own at the
# end, so ending there leaves every output as it was; 2 s is far above the time the
# handler takes where Python is running.
SIGNAL_GRACE_S = 2.0


@contextlib.contextmanager
def stop_on_signals() -> Iterator[list[int]]:
    """Within the block SIGINT raises KeyboardInterrupt and SIGTERM :class:`Terminated`,
    and both are recorded in ``RECEIVED_SIGNALS`` (yielded; cleared on entry); the previous
    handlers are put back after. A SIGINT that the shell set to be ignored (a background
    job) stays ignored.

    A signal that arrives while the process is inside compiled code (a solve, a
    compilation), where Python cannot run the handler, ends the process after
    ``SIGNAL_GRACE_S`` with exit code 128 + the signal and a one-line message
    (:func:`watch_for_stuck_signals`); nothing of the outputs has been changed then, and a
    hidden temporary folder, if one was being filled, is removed by the next write."""
    def stop(signum, frame):
        RECEIVED_SIGNALS.append(signum)
        raise signal_exception(signum)

    def quiet_unraisable(unraisable):
        # the lost raise of a signal handled here: raise_if_signalled raises it again
        if not isinstance(unraisable.exc_value, (KeyboardInterrupt, Terminated)):
            previous_hook(unraisable)

    RECEIVED_SIGNALS.clear()
    previous_hook, sys.unraisablehook = sys.unraisablehook, quiet_unraisable
    previous = {}
    try:
        for signum in (signal.SIGINT, signal.SIGTERM):
            if signal.getsignal(signum) is not signal.SIG_IGN:
                previous[signum] = signal.signal(signum, stop)
    except ValueError:  # not the main thread: signals stay as they are
        pass
    watch = watch_for_stuck_signals() if previous else contextlib.nullcontext()
    try:
        with watch:
            yield RECEIVED_SIGNALS
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        sys.unraisablehook = previous_hook


@contextlib.contextmanager
def watch_for_stuck_signals(grace_s: float = SIGNAL_GRACE_S) -> Iterator[None]:
    """A thread woken at once by every signal (``signal.set_wakeup_fd``: the interpreter's
    C handler writes the signal's number to a socket before Python runs its handler). If
    the block has not ended ``grace_s`` after a SIGINT or SIGTERM (the main thread is stuck
    in compiled code), the thread prints one line and ends the process with 128 + the
    signal's number (``os._exit``: no Python cleanup runs, none is needed, see
    :func:`stop_on_signals`)."""
    reader, writer = socket.socketpair()
    writer.setblocking(False)
    ended = threading.Event()

    def watch():
        while True:
            try:
                data = reader.recv(1)
            except OSError:
                return
            if not data or ended.is_set():
                return
            if data[0] in (signal.SIGINT, signal.SIGTERM) and not ended.wait(grace_s):
                name = signal.Signals(data[0]).name
                os.write(2, f"armsync: {name} arrived inside compiled code: stopped; no "
                            "output was changed\n".encode())
                os._exit(128 + data[0])

    previous_fd = signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)
    thread = threading.Thread(target=watch, name="armsync-signal-watch", daemon=True)
    thread.start()
    try:
        yield
    finally:
        ended.set()
        signal.set_wakeup_fd(previous_fd)
        writer.close()  # wakes the thread: recv returns b""
        thread.join()
        reader.close()


SET_HELP = ("set one key of the scenario, validated as the file is: PATH=VALUE with a dotted "
            "TOML path and a TOML value, e.g. control.c=20, solver.rtol=1e-8, "
            "agents[2].q0=[0.1,1.2], control.inverse=damped; repeatable; saved with the run")


def add_set_argument(parser) -> None:
    """``--set PATH=VALUE`` (repeatable): :func:`load_with_overrides` applies them."""
    parser.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                        dest="set_values", help=SET_HELP)


def load_with_overrides(args, **changes):
    """The scenario ``args.scenario`` with every ``--set`` and the named ``changes``
    (dotted paths; None values skipped: a flag not given) applied through
    :meth:`armsync.scenario.schema.Scenario.replace`, so that what runs is what is saved."""
    from armsync.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    edits = overrides_of(args, **changes)
    return scenario.replace(edits) if edits else scenario


def overrides_of(args, **changes) -> dict:
    """The dotted-path changes of ``--set`` and of the named ``changes`` (None skipped)."""
    from armsync.scenario.overrides import parse_assignment

    edits = dict(parse_assignment(text) for text in getattr(args, "set_values", []) or [])
    edits.update({path: value for path, value in changes.items() if value is not None})
    return edits
