"""One way for tests to call the command line in-process."""

from __future__ import annotations

from armsync.cli import main


def run_cli(argv, capsys) -> tuple[int, str, str]:
    """``armsync.cli.main(argv)``'s exit code (argparse's SystemExit included), and what it
    printed to stdout and stderr."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err
