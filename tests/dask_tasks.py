"""Top-level task functions for tests/test_sweep_dask.py: Dask workers import them by name,
so they live in an importable module (tests/ is on the workers' sys.path)."""

import os
import time
import uuid
from pathlib import Path

# How long a task waits for a file another task or the test makes before giving up.
WAIT_S = 60.0


def square(x):
    """x**2."""
    return x * x


def square_or_fail(x):
    """x**2; raises ValueError for x < 0."""
    if x < 0:
        raise ValueError(f"{x} is negative")
    return x * x


def gated_square(x, wait_for=None, then_touch=None):
    """x**2, once the file ``wait_for`` exists (at most WAIT_S, then TimeoutError) and a
    further 0.3 s; creates the file ``then_touch`` before returning."""
    if wait_for is not None:
        deadline = time.monotonic() + WAIT_S
        while not os.path.exists(wait_for):
            if time.monotonic() > deadline:
                raise TimeoutError(f"{wait_for} never appeared")
            time.sleep(0.02)
        time.sleep(0.3)
    if then_touch is not None:
        Path(then_touch).touch()
    return x * x


def logged_square(folder, x, seconds):
    """x**2 after ``seconds``; writes ``start-X-PID`` in ``folder`` when it starts and
    ``done-X-UUID`` when it ends, so a test can see where each task ran and how often it
    finished."""
    folder = Path(folder)
    (folder / f"start-{x}-{os.getpid()}").touch()
    time.sleep(seconds)
    (folder / f"done-{x}-{uuid.uuid4().hex}").touch()
    return x * x


def jax_float64():
    """Whether JAX makes float64 arrays in this worker (armsync's configuration)."""
    import jax.numpy as jnp

    return str(jnp.asarray(1.0).dtype)
