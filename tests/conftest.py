"""Test-session set-up shared by every test module."""

import gc

import jax
import pytest

from armsync.engine import clear_compiled


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop each module's compiled programs when the module is done, so that a test process
    holds one module's executables at a time (memory stays flat over the run; the persistent
    compilation cache still serves a later module that needs the same program)."""
    yield
    clear_compiled()
    jax.clear_caches()
    gc.collect()
