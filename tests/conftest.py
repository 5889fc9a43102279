"""Test-session set-up shared by every test module."""

import gc
import os

# One OpenBLAS thread: the scipy references call expm and small solves thousands of times,
# and the thread pool's start-up costs ~10x the work there (120 us against 11 us for a
# 3 x 3 expm), more under load. Set before anything imports numpy's BLAS.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import jax  # noqa: E402
import pytest

from armsync.engine import clear_compiled


@pytest.fixture
def no_simulation(monkeypatch):
    """Any simulation fails the test: a bad input must be refused before one starts."""
    import armsync.scenario
    import armsync.scenario.run

    def refuse(*args, **kwargs):
        raise AssertionError("a bad input reached the simulation")

    monkeypatch.setattr(armsync.scenario, "run_scenario", refuse)
    monkeypatch.setattr(armsync.scenario.run, "simulate", refuse)


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop each module's compiled programs when the module is done, so that a test process
    holds one module's executables at a time (memory stays flat over the run; the persistent
    compilation cache still serves a later module that needs the same program)."""
    yield
    clear_compiled()
    jax.clear_caches()
    gc.collect()
