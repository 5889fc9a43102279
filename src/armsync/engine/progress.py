"""A progress bar over a run's whole horizon, fed by its segments' solves.

Each segment is a ``diffeqsolve`` of its own, so diffrax's meters would draw a bar per
segment. :class:`HorizonMeter` maps a segment's progress onto the horizon and hands it to the
one bar that :func:`progress_bar` keeps open on the host for the duration of the call.
(Host callbacks keep the compiled solve out of JAX's persistent cache, so runs without a
bar compile without the meter.)
"""

from __future__ import annotations

import contextlib
import sys

import diffrax
import jax
import jax.numpy as jnp

# Steps between two updates of the bar.
REFRESH_STEPS = 200

_BAR = []  # the open bar, if any


class HorizonMeter(diffrax.AbstractProgressMeter):
    """Progress of the segment [t_start, t_end] as a share of the horizon [t0, t1]."""

    t_start: jnp.ndarray
    t_end: jnp.ndarray
    t0: jnp.ndarray
    t1: jnp.ndarray

    def init(self):
        return jnp.zeros((), jnp.int32)

    def step(self, state, progress):
        share = (self.t_start + progress * (self.t_end - self.t_start) - self.t0) / (
            self.t1 - self.t0)
        jax.lax.cond(state % REFRESH_STEPS == 0, lambda: jax.debug.callback(_update, share),
                     lambda: None)
        return state + 1

    def close(self, state):
        return None


def _update(share) -> None:
    if _BAR:
        bar = _BAR[-1]
        bar.n = round(1000 * min(max(float(share), 0.0), 1.0)) / 10
        bar.refresh()


def progress_stream():
    """Where armsync's progress bars draw: stderr, past the command line's escaping of
    control characters (:class:`armsync.cli.terminal.SafeStream` keeps the stream it wraps
    as ``unescaped``): a bar redraws itself with carriage returns, and its text is armsync's
    own, never the user's."""
    return getattr(sys.stderr, "unescaped", sys.stderr)


@contextlib.contextmanager
def progress_bar(enabled: bool, desc: str = "armsync run"):
    """Open the bar that :class:`HorizonMeter` feeds, while the block runs."""
    if not enabled:
        yield
        return
    from tqdm import tqdm

    bar = tqdm(total=100, unit="%", desc=desc, file=progress_stream(), bar_format="{desc}: {percentage:5.1f}%|{bar}| "
                                                           "[{elapsed}<{remaining}]")
    _BAR.append(bar)
    try:
        yield
    finally:
        _BAR.remove(bar)
        bar.n = 100
        bar.close()


def meter(enabled: bool, t_start, t_end, t0, t1):
    return HorizonMeter(t_start, t_end, t0, t1) if enabled else diffrax.NoProgressMeter()

