"""What the command line prints never carries a control character raw.

A scenario's ``name`` or ``description``, a robot's name, a path: any user string may hold an
escape sequence (``ESC]0;...BEL`` sets the window title, ``ESC[2J`` clears the screen), a
carriage return that overwrites what came before, or a bidirectional override (U+202E
prints the rest of the line reversed). :func:`safe_streams` wraps ``sys.stdout`` and
``sys.stderr`` for the whole of a command, so every line armsync prints, its own and the
user's text in it, goes through :func:`terminal_text`; the escaped characters are written
as escapes (``\\x1b``, ``\\r``, ``\\u202e``), so they can be seen and read back.
"""

from __future__ import annotations

import contextlib
import io
import sys
import unicodedata
from collections.abc import Iterator

__all__ = ["SafeStream", "safe_streams", "terminal_text"]

# Kept as they are: the two layout characters every line of output uses.
KEPT = frozenset("\n\t")
# Escaped, by Unicode general category: Cc (C0 and C1 controls, DEL), Cf (format
# characters: the bidirectional embeddings, overrides and isolates U+202A-U+202E and
# U+2066-U+2069, U+200E/U+200F, zero-width characters), Zl and Zp (U+2028, U+2029: line
# and paragraph separators some terminals break lines at), Cs (lone surrogates) and Co/Cn
# (private use, unassigned: no terminal draws them the same way).
ESCAPED_CATEGORIES = frozenset({"Cc", "Cf", "Zl", "Zp", "Cs", "Co", "Cn"})


def _escape(char: str) -> str:
    """``\\r``; ``\\xNN`` for the other ASCII controls; ``\\uXXXX`` (``\\UXXXXXXXX``)
    beyond ASCII, which TOML and JSON strings read as the same character: ``armsync show
    --toml`` stays a valid file (its writer escapes C0 controls itself, not C1 or U+202E)."""
    code = ord(char)
    if char == "\r":
        return "\\r"
    if code < 0x80:
        return f"\\x{code:02x}"
    return f"\\u{code:04x}" if code <= 0xFFFF else f"\\U{code:08x}"


def terminal_text(text: str) -> str:
    """``text`` with every character of ``ESCAPED_CATEGORIES`` (but newline and tab)
    written as its escape (``\\x1b``, ``\\r``, ``\\u202e``); the rest as it is."""
    if text.isprintable() or not text:  # the common case: nothing to look at
        return text
    return "".join(_escape(c) if c not in KEPT and unicodedata.category(c)
                   in ESCAPED_CATEGORIES else c for c in text)


class SafeStream(io.TextIOBase):
    """A text stream that writes :func:`terminal_text` of everything to ``stream``.

    ``unescaped`` is the wrapped stream, for armsync's own progress bars only (tqdm draws
    them with carriage returns, and their text is armsync's, never the user's). Everything
    else (``fileno``, ``isatty``, ``encoding``, ``buffer``) is the wrapped stream's."""

    def __init__(self, stream):
        super().__init__()
        self.unescaped = stream

    def write(self, text: str) -> int:
        self.unescaped.write(terminal_text(text))
        return len(text)

    def flush(self) -> None:
        self.unescaped.flush()

    def fileno(self) -> int:
        return self.unescaped.fileno()

    def isatty(self) -> bool:
        return self.unescaped.isatty()

    def writable(self) -> bool:
        return True

    def __getattr__(self, name):  # encoding, errors, buffer, ...
        return getattr(self.unescaped, name)


@contextlib.contextmanager
def safe_streams() -> Iterator[None]:
    """``sys.stdout`` and ``sys.stderr`` as :class:`SafeStream` while the block runs; the
    streams that were there are put back after."""
    previous = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = SafeStream(previous[0]), SafeStream(previous[1])
    try:
        yield
    finally:
        with contextlib.suppress(Exception):  # a closed pipe: main reports it
            sys.stdout.flush()
        sys.stdout, sys.stderr = previous
